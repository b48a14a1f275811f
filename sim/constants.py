"""Unitree A1 constants: the one home for joint names, leg order, default pose and control timing.

Numbers come from the public A1 figures (Unitree's A1 URDF and the widely used MuJoCo
description of it: joint ranges, link lengths and offsets, masses and inertias, the 33.5 N m
torque limit) and the paper's appendix ("Data collection details": PD Kp = 28, Kd = 0.7 at
200 Hz, policy at 50 Hz).
Joint order is legged_gym's: legs FL, FR, RL, RR, each (hip, thigh, calf).
"""

from __future__ import annotations

import numpy as np

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
LEG_JOINTS: tuple[str, ...] = ("hip", "thigh", "calf")
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{j}" for leg in LEGS for j in LEG_JOINTS)
NUM_LEGS = len(LEGS)
NUM_JOINTS = len(JOINT_NAMES)
HIP_JOINT_IDS: tuple[int, ...] = (0, 3, 6, 9)

# +1 for left legs (y > 0), -1 for right legs; +1 for front legs (x > 0), -1 for rear legs.
LEG_SIDE = np.array([1.0, -1.0, 1.0, -1.0])
LEG_FRONT = np.array([1.0, 1.0, -1.0, -1.0])

# --- kinematics (m) ---
HIP_OFFSET_X_M = 0.183
HIP_OFFSET_Y_M = 0.047
THIGH_OFFSET_Y_M = 0.08505
THIGH_LENGTH_M = 0.2
CALF_LENGTH_M = 0.2
FOOT_RADIUS_M = 0.02
FOOT_FRICTION = 0.8

JOINT_RANGE_RAD: dict[str, tuple[float, float]] = {
    "hip": (-0.8029, 0.8029),
    "thigh": (-1.0472, 4.1888),
    "calf": (-2.6965, -0.9163),
}

# --- inertia (kg, m, kg m^2) ---
TRUNK_SIZE_M = (0.267, 0.194, 0.114)
TRUNK_MASS_KG = 4.713
TRUNK_COM_M = (0.0127, 0.0022, 0.0005)
TRUNK_INERTIA = (0.0168, 0.0566, 0.0647)
HIP_MASS_KG = 0.696
HIP_INERTIA = (0.00047, 0.00081, 0.00055)
THIGH_MASS_KG = 1.013
THIGH_COM_M = (-0.0032, 0.0223, -0.0273)  # y flips sign on right legs ("-+" in the reference)
THIGH_INERTIA = (0.0055, 0.0051, 0.0014)
CALF_MASS_KG = 0.226
CALF_COM_M = (0.0064, 0.0, -0.1074)
CALF_INERTIA = (0.0030, 0.0030, 0.00003)
TOTAL_MASS_KG = TRUNK_MASS_KG + NUM_LEGS * (HIP_MASS_KG + THIGH_MASS_KG + CALF_MASS_KG)

# --- passive joint properties (typical MuJoCo values, reference table) ---
JOINT_DAMPING = 1.0  # N m s / rad
JOINT_ARMATURE = 0.01  # kg m^2
JOINT_FRICTION_LOSS = 0.2  # N m

# --- control (paper appendix: PD at 200 Hz, policy at 50 Hz) ---
KP = 28.0  # N m / rad
KD = 0.7  # N m s / rad
TORQUE_LIMIT_NM = 33.5
PHYSICS_DT_S = 0.005
POLICY_DT_S = 0.02
SUBSTEPS = round(POLICY_DT_S / PHYSICS_DT_S)
ACTION_SCALE = 0.25  # rad per unit action (legged_gym's A1 value)

# legged_gym's A1 default pose; settles at a trunk height of about 0.27 m under Kp = 28.
DEFAULT_JOINT_POS = np.array(
    [0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5], dtype=np.float64
)
# Folded legs of the lying pose (paper's "Roll" task, q_default,lie).
LIE_JOINT_POS = np.tile(np.array([0.0, 1.56, -2.7]), NUM_LEGS)
NOMINAL_BASE_HEIGHT_M = 0.25  # h_target of the tasks that do not give one ("Others" row)
SPAWN_HEIGHT_M = 0.30  # trunk height above the ground at reset

# Actions whose targets reach the joint limits: target = default + ACTION_SCALE * action.
JOINT_LIMITS_RAD = np.array([JOINT_RANGE_RAD[j] for _ in LEGS for j in LEG_JOINTS])  # [12, 2]
ACTION_LOW = (JOINT_LIMITS_RAD[:, 0] - DEFAULT_JOINT_POS) / ACTION_SCALE
ACTION_HIGH = (JOINT_LIMITS_RAD[:, 1] - DEFAULT_JOINT_POS) / ACTION_SCALE
