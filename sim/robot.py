"""The Unitree A1 built with ``mujoco.MjSpec`` from the reference numbers, primitives only.

Joint-position PD control runs inside the physics: each joint has a MuJoCo position actuator
with gain Kp and damping Kd (``tau = Kp (q_target - q) - Kd qd``, clipped to +-33.5 N m),
evaluated at every 200 Hz physics step, so the policy only writes targets at 50 Hz.
Robot geoms collide with the terrain but not with each other (contype 1, conaffinity 0).
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim import constants as c

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 1, 0
TRUNK_TOUCH_SITE = "trunk_touch"
EGO_CAMERA = "ego"
EGO_CAMERA_PITCH_RAD = 0.6  # the first-person camera looks down this much below the horizon
EGO_CAMERA_X_M = 0.24  # ahead of the front hips, so they stay out of view


def look_quat(forward: np.ndarray, up_hint: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Quaternion of a MuJoCo camera (it looks along its -z, image up +y) looking ``forward``."""
    z = -np.asarray(forward, dtype=np.float64)
    z /= np.linalg.norm(z)
    x = np.cross(up_hint, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.stack([x, y, z], axis=1).ravel())
    return quat


def _add_inertial(body: mujoco.MjsBody, mass: float, com: tuple, inertia: tuple) -> None:
    body.explicitinertial = True
    body.mass = mass
    body.ipos = list(com)
    body.inertia = list(inertia)


def _collision(geom: mujoco.MjsGeom, rgba: tuple) -> mujoco.MjsGeom:
    geom.contype, geom.conaffinity = ROBOT_CONTYPE, ROBOT_CONAFFINITY
    geom.rgba = list(rgba)
    return geom


def add_a1(spec: mujoco.MjSpec, pos: tuple[float, float, float]) -> mujoco.MjsBody:
    """Add the A1 (trunk with a free joint, 4 legs, 12 PD actuators, foot and trunk touch
    sensors, the first-person camera) to ``spec`` with its trunk at ``pos``; returns the trunk."""
    dark, grey = (0.15, 0.15, 0.17, 1.0), (0.55, 0.55, 0.6, 1.0)
    trunk = spec.worldbody.add_body(name="trunk", pos=list(pos))
    trunk.add_freejoint(name="root")
    _add_inertial(trunk, c.TRUNK_MASS_KG, c.TRUNK_COM_M, c.TRUNK_INERTIA)
    half = [s / 2 for s in c.TRUNK_SIZE_M]
    _collision(trunk.add_geom(name="trunk", type=mujoco.mjtGeom.mjGEOM_BOX, size=half), dark)
    trunk.add_site(name=TRUNK_TOUCH_SITE, type=mujoco.mjtGeom.mjGEOM_BOX,
                   size=[h + 0.01 for h in half], rgba=[0, 0, 0, 0])
    trunk.add_site(name="imu", pos=[0, 0, 0])
    forward = np.array([np.cos(EGO_CAMERA_PITCH_RAD), 0.0, -np.sin(EGO_CAMERA_PITCH_RAD)])
    trunk.add_camera(name=EGO_CAMERA, pos=[EGO_CAMERA_X_M, 0.0, 0.0],
                     quat=list(look_quat(forward)), fovy=70.0)

    for leg, side, front in zip(c.LEGS, c.LEG_SIDE, c.LEG_FRONT, strict=True):
        hip = trunk.add_body(name=f"{leg}_hip",
                             pos=[front * c.HIP_OFFSET_X_M, side * c.HIP_OFFSET_Y_M, 0.0])
        _add_inertial(hip, c.HIP_MASS_KG, (0.0, 0.0, 0.0), c.HIP_INERTIA)
        _add_joint(hip, f"{leg}_hip", axis=(1, 0, 0), limb="hip")
        _collision(hip.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.046, 0.02, 0],
                                quat=[0.7071068, 0.7071068, 0, 0]), grey)

        thigh = hip.add_body(name=f"{leg}_thigh", pos=[0.0, side * c.THIGH_OFFSET_Y_M, 0.0])
        com = (c.THIGH_COM_M[0], -side * c.THIGH_COM_M[1], c.THIGH_COM_M[2])
        _add_inertial(thigh, c.THIGH_MASS_KG, com, c.THIGH_INERTIA)
        _add_joint(thigh, f"{leg}_thigh", axis=(0, 1, 0), limb="thigh")
        _collision(thigh.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.022, 0, 0],
                                  fromto=[0, 0, 0, 0, 0, -c.THIGH_LENGTH_M + 0.02]), grey)

        calf = thigh.add_body(name=f"{leg}_calf", pos=[0.0, 0.0, -c.THIGH_LENGTH_M])
        _add_inertial(calf, c.CALF_MASS_KG, c.CALF_COM_M, c.CALF_INERTIA)
        _add_joint(calf, f"{leg}_calf", axis=(0, 1, 0), limb="calf")
        _collision(calf.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.013, 0, 0],
                                 fromto=[0, 0, 0, 0, 0, -c.CALF_LENGTH_M + 0.03]), dark)
        foot = _collision(calf.add_geom(name=f"{leg}_foot", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                        size=[c.FOOT_RADIUS_M, 0, 0],
                                        pos=[0, 0, -c.CALF_LENGTH_M]), dark)
        foot.friction = [c.FOOT_FRICTION, 0.005, 0.0001]
        calf.add_site(name=f"{leg}_foot", pos=[0, 0, -c.CALF_LENGTH_M],
                      size=[c.FOOT_RADIUS_M + 0.005, 0, 0], rgba=[0, 0, 0, 0])

    for name in c.JOINT_NAMES:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=c.KP, kv=c.KD)
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = list(c.JOINT_RANGE_RAD[name.split("_")[1]])
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-c.TORQUE_LIMIT_NM, c.TORQUE_LIMIT_NM]
    _add_sensors(spec)
    return trunk


def _add_joint(body: mujoco.MjsBody, name: str, axis: tuple, limb: str) -> None:
    body.add_joint(name=name, axis=list(axis), range=list(c.JOINT_RANGE_RAD[limb]),
                   limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=c.JOINT_DAMPING,
                   armature=c.JOINT_ARMATURE, frictionloss=c.JOINT_FRICTION_LOSS)


# Everything the env reads after a step is a sensor, so one copy of ``sensordata`` per robot
# gathers it. Names and sizes, in ``sensordata`` order (see ``_add_sensors``).
SENSOR_LAYOUT: tuple[tuple[str, int], ...] = (
    ("joint_pos", c.NUM_JOINTS), ("joint_vel", c.NUM_JOINTS), ("base_ang_vel", 3),
    ("base_lin_vel", 3), ("torque", c.NUM_JOINTS), ("base_pos", 3), ("base_rot", 9),
    ("foot_pos", 3 * c.NUM_LEGS), ("foot_pos_body", 3 * c.NUM_LEGS),
    ("foot_vel", 3 * c.NUM_LEGS), ("touch", c.NUM_LEGS + 1),
)


def sensor_slices() -> dict[str, slice]:
    """Where each block of ``SENSOR_LAYOUT`` lies in ``sensordata``."""
    out, start = {}, 0
    for name, size in SENSOR_LAYOUT:
        out[name] = slice(start, start + size)
        start += size
    return out


def _add_sensors(spec: mujoco.MjSpec) -> None:
    """Sensors in ``SENSOR_LAYOUT`` order. ``base_rot`` holds the trunk's x, y and z axes in
    the world frame (the columns of its rotation matrix); ``touch`` is the four feet's and the
    trunk's summed normal contact force."""
    s, obj = mujoco.mjtSensor, mujoco.mjtObj

    def add(kind, objtype, objname, **kw):
        spec.add_sensor(type=kind, objtype=objtype, objname=objname, **kw)

    for kind in (s.mjSENS_JOINTPOS, s.mjSENS_JOINTVEL):
        for name in c.JOINT_NAMES:
            add(kind, obj.mjOBJ_JOINT, name)
    add(s.mjSENS_GYRO, obj.mjOBJ_SITE, "imu")
    add(s.mjSENS_VELOCIMETER, obj.mjOBJ_SITE, "imu")
    for name in c.JOINT_NAMES:
        add(s.mjSENS_ACTUATORFRC, obj.mjOBJ_ACTUATOR, name)
    # XBODY: the trunk's own frame (BODY would be its inertial frame, centred on the CoM).
    add(s.mjSENS_FRAMEPOS, obj.mjOBJ_XBODY, "trunk")
    for kind in (s.mjSENS_FRAMEXAXIS, s.mjSENS_FRAMEYAXIS, s.mjSENS_FRAMEZAXIS):
        add(kind, obj.mjOBJ_XBODY, "trunk")
    for leg in c.LEGS:
        add(s.mjSENS_FRAMEPOS, obj.mjOBJ_SITE, f"{leg}_foot")
    for leg in c.LEGS:
        add(s.mjSENS_FRAMEPOS, obj.mjOBJ_SITE, f"{leg}_foot", reftype=obj.mjOBJ_XBODY,
            refname="trunk")
    for leg in c.LEGS:
        add(s.mjSENS_FRAMELINVEL, obj.mjOBJ_SITE, f"{leg}_foot")
    for site in [f"{leg}_foot" for leg in c.LEGS] + [TRUNK_TOUCH_SITE]:
        add(s.mjSENS_TOUCH, obj.mjOBJ_SITE, site)
