"""Reward terms of the paper's appendix table "Name and definition of reward functions".

Each term is a pure function ``term(state, task) -> [N]`` of the batched :class:`SimState`; a
task (``sim.tasks``) weights the terms it uses by name, and the env sums
``scale * term * dt`` (dt = 0.02 s, appendix "Data collection details").

Where the table is ambiguous the reading is written in the term's docstring. Names follow the
table's long names, so "Jump Position" (JP in the jump rows) and "Joint Power" (JP in the
roll/stand-up/gait rows) are different functions, and "AS" in the gait rows is the table's
"Joint Smoothness" (second difference of actions).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from sim.constants import FOOT_RADIUS_M, HIP_JOINT_IDS, LIE_JOINT_POS
from sim.state import SimState, roll_pitch

if TYPE_CHECKING:
    from sim.tasks import Task

TRACKING_SIGMA = 0.25  # the 0.25 in every exp(-x / 0.25) of the table
_INV_SIGMA = -1.0 / TRACKING_SIGMA


def _sq(x: np.ndarray) -> np.ndarray:
    """Sum of squares over the last axis."""
    return (x * x).sum(-1)


def _norm(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt((x * x).sum(-1))

RewardTerm = Callable[[SimState, "Task"], np.ndarray]


def lin_vel_tracking(s: SimState, task: Task) -> np.ndarray:
    """LVT = exp(-||v_xy - v_xy^cmd||^2 / 0.25)."""
    return np.exp(_sq(s.base_lin_vel[:, :2] - s.command[:, :2]) * _INV_SIGMA)


def ang_vel_tracking(s: SimState, task: Task) -> np.ndarray:
    """AVT = exp(-(w_yaw - w_yaw^cmd)^2 / 0.25)."""
    return np.exp(np.square(s.base_ang_vel[:, 2] - s.command[:, 5]) * _INV_SIGMA)


def torques(s: SimState, task: Task) -> np.ndarray:
    """TS = sum_j tau_j^2 (N^2 m^2)."""
    return _sq(s.torque)


def action_rate(s: SimState, task: Task) -> np.ndarray:
    """AR = sum_j (a_{t-1} - a_t)^2."""
    return _sq(s.last_action - s.action)


def joint_acc(s: SimState, task: Task) -> np.ndarray:
    """JA = sum_j qdd_j^2."""
    return _sq(s.joint_acc())


def joint_power(s: SimState, task: Task) -> np.ndarray:
    """JP (roll, stand-up and gait rows) = sum_j |tau_j qd_j| (W)."""
    return np.abs(s.torque * s.joint_vel).sum(1)


def base_height(s: SimState, task: Task) -> np.ndarray:
    """BH = (h_base - h_target)^2, h_base above the terrain under the trunk."""
    return np.square(s.base_height - task.base_height_target_m)


def feet_clearance(s: SimState, task: Task) -> np.ndarray:
    """FC = sum_j [(h_base - p_fz_j) - p_des]^2 ||v_f_xy_j||, as the table writes it.

    ``p_fz_j`` is the foot centre's height above the terrain and ``p_des`` the task's
    ``foot_clearance_target_m``; the foot speed weight makes only moving (swing) feet count.
    """
    depth = s.base_height[:, None] - s.foot_height
    speed = _norm(s.foot_vel[:, :, :2])
    return (np.square(depth - task.foot_clearance_target_m) * speed).sum(1)


def feet_air_time(s: SimState, task: Task) -> np.ndarray:
    """FAT = sum_j (t_air_j - 0.5), counted at touchdown as in legged_gym.

    The table's sum would otherwise pay -0.5 per stance foot every step; like legged_gym the
    term is zero when the commanded planar speed is below 0.1 m/s.
    """
    air = ((s.foot_air_time - 0.5) * s.foot_first_contact).sum(1)
    moving = _norm(s.command[:, :2]) > 0.1
    return air * moving


def joint_power_distribution(s: SimState, task: Task) -> np.ndarray:
    """JPD = var_j(tau_j qd_j)^2, the variance over the 12 joints, squared."""
    return np.square(np.var(s.torque * s.joint_vel, axis=1))


def lin_vel_z(s: SimState, task: Task) -> np.ndarray:
    """LVP = v_z^2 (body frame)."""
    return np.square(s.base_lin_vel[:, 2])


def ang_vel_xy(s: SimState, task: Task) -> np.ndarray:
    """AVP = ||w_xy||^2 (body frame)."""
    return _sq(s.base_ang_vel[:, :2])


def orientation(s: SimState, task: Task) -> np.ndarray:
    """BOP = ||g_xy||^2: the table's |g|^2 is 1 for any unit gravity, so the tilt part is used."""
    return _sq(s.projected_gravity[:, :2])


def action_smoothness(s: SimState, task: Task) -> np.ndarray:
    """JS ("AS" in the gait rows) = sum_j (a_t - 2 a_{t-1} + a_{t-2})^2."""
    return _sq(s.action - 2.0 * s.last_action + s.last_last_action)


def lie_orientation(s: SimState, task: Task) -> np.ndarray:
    """LO = exp(-|g_3 - g_default,3| / 0.25) with g_default = (0, 0, -1): 1 when upright."""
    return np.exp(-np.abs(s.projected_gravity[:, 2] + 1.0) / TRACKING_SIGMA)


def foot_full_contact(s: SimState, task: Task) -> np.ndarray:
    """FFC = sum_j 1(contact_j), the number of feet on the ground."""
    return s.foot_contact.sum(1).astype(np.float64)


def jump_position(s: SimState, task: Task) -> np.ndarray:
    """JP (Jump in Place) = exp(-||p - p_target|| / 0.25) v_z if v_z > 0 else 0.

    ``p`` is the trunk's horizontal offset from its reset position and its height above the
    terrain, so the in-place jump is paid for height and for staying where it started;
    ``p_target`` is the task's ``jump_target_m`` = (0, 0, 0.6).
    """
    p = np.concatenate(
        [s.base_pos[:, :2] - s.start_pos[:, :2], s.base_height[:, None]], axis=1
    )
    dist = _norm(p - np.asarray(task.jump_target_m))
    vz = s.base_lin_vel[:, 2]
    return np.where(vz > 0.0, np.exp(-dist / TRACKING_SIGMA) * vz, 0.0)


def jump_body_height(s: SimState, task: Task) -> np.ndarray:
    """JBH = exp(-|h_base - h_target,z| / 0.25) v_z if v_z > 0 else 0."""
    dist = np.abs(s.base_height - task.jump_target_m[2])
    vz = s.base_lin_vel[:, 2]
    return np.where(vz > 0.0, np.exp(-dist / TRACKING_SIGMA) * vz, 0.0)


def lie_position(s: SimState, task: Task) -> np.ndarray:
    """LP = exp(-sum_j |q_j - q_lie,j| / 0.25) if |roll| <= 0.3 else 0."""
    dist = np.abs(s.joint_pos - LIE_JOINT_POS).sum(1)
    level = np.abs(roll_pitch(s.projected_gravity)[:, 0]) <= 0.3
    return np.where(level, np.exp(-dist / TRACKING_SIGMA), 0.0)


def base_uprightness(s: SimState, task: Task) -> np.ndarray:
    """BU = 1 - g_3: 2 upright, 0 on the back."""
    return 1.0 - s.projected_gravity[:, 2]


def yaw_stillness(s: SimState, task: Task) -> np.ndarray:
    """YAV = exp(-|w_yaw| / 0.25)."""
    return np.exp(-np.abs(s.base_ang_vel[:, 2]) / TRACKING_SIGMA)


def stand_hip_position(s: SimState, task: Task) -> np.ndarray:
    """SHP = exp(-sum_legs |q_hip| / 0.25).

    The table indexes q_{3i+3}, i = 0..3; read as the hip (abduction) joint of each leg, which
    the term's name says (the calf joints sit near -1.5 rad and would make the term vanish).
    """
    return np.exp(-np.abs(s.joint_pos[:, HIP_JOINT_IDS]).sum(1) / TRACKING_SIGMA)


def lie_orientation_rpy(s: SimState, task: Task) -> np.ndarray:
    """LORPY = exp(-||(roll, pitch)|| / 0.25); yaw is not part of any task, so it is left out."""
    return np.exp(-_norm(roll_pitch(s.projected_gravity)) / TRACKING_SIGMA)


def feet_distance(s: SimState, task: Task) -> np.ndarray:
    """FDP = sum_j |p_f,y,j|, the feet's lateral distance from the body's midline (m)."""
    return np.abs(s.foot_pos_body[:, :, 1]).sum(1)


def leg_phase_offsets(theta: tuple[float, float, float]) -> np.ndarray:
    """Per-leg phase offsets (FL, FR, RL, RR) from walk-these-ways' theta = (phase, offset, bound).

    Trot (0.5, 0, 0) -> (0.5, 0, 0, 0.5); pace (0, 0, 0.5) -> (0.5, 0, 0.5, 0);
    bound (0, 0.5, 0) -> (0.5, 0.5, 0, 0) (Margolis & Agrawal 2023, the paper's ref. 66).
    """
    phase, offset, bound = theta
    return np.array([phase + offset + bound, offset, bound, phase]) % 1.0


def swing_height_tracking(s: SimState, task: Task) -> np.ndarray:
    """FSHT = sum_j (p_fz_j - p_fz_j^cmd)^2 over the legs the gait clock puts in swing.

    As in walk-these-ways, a leg's phase is ``t f_gait + offset_j``; the first half of the
    cycle is stance, the second swing, where the commanded foot height rises linearly to
    ``swing_height_m`` (plus the foot radius) at mid-swing and falls back.
    """
    gait_phase = s.time_s() * task.gait_frequency_hz
    foot_phase = (gait_phase[:, None] + leg_phase_offsets(task.gait_theta)) % 1.0
    swing = foot_phase >= 0.5
    tri = 1.0 - np.abs(1.0 - 2.0 * np.clip(2.0 * foot_phase - 1.0, 0.0, 1.0))
    target = task.swing_height_m * tri + FOOT_RADIUS_M
    return (np.square(s.foot_height - target) * swing).sum(1)


REWARD_TERMS: dict[str, RewardTerm] = {
    f.__name__: f
    for f in (
        lin_vel_tracking, ang_vel_tracking, torques, action_rate, joint_acc, joint_power,
        base_height, feet_clearance, feet_air_time, joint_power_distribution, lin_vel_z,
        ang_vel_xy, orientation, action_smoothness, lie_orientation, foot_full_contact,
        jump_position, jump_body_height, lie_position, base_uprightness, yaw_stillness,
        stand_hip_position, lie_orientation_rpy, feet_distance, swing_height_tracking,
    )
}
