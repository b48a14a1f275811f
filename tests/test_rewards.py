"""Reward terms (sim.rewards) against values worked out by hand on constructed states.

Every test builds a two-row ``SimState.zeros(2)`` with different rows, so batching is
exercised, and writes the expected numbers as literals or short arithmetic.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sim import rewards as R
from sim.rewards import REWARD_TERMS, leg_phase_offsets
from sim.state import SimState, roll_pitch
from sim.tasks import TASKS

TASK = TASKS["Forward Walking"]  # defaults: h_target 0.25, clearance 0.26, jump (0, 0, 0.6)
LIE_POSE = np.array([0.0, 1.56, -2.7] * 4)  # q_lie of the Roll task, written out


@pytest.fixture
def s() -> SimState:
    return SimState.zeros(2)


def gravity(roll: float, pitch: float) -> np.ndarray:
    """Unit gravity in the body frame for a trunk at (roll, pitch), derived by hand."""
    return np.array([np.sin(pitch), -np.cos(pitch) * np.sin(roll), -np.cos(pitch) * np.cos(roll)])


def close(actual, expected) -> None:
    np.testing.assert_allclose(actual, expected, rtol=1e-9, atol=1e-12)


# --- registry and tasks ---


def test_registry_has_the_25_terms_under_their_own_names():
    assert len(REWARD_TERMS) == 25
    assert all(f.__name__ == name for name, f in REWARD_TERMS.items())


def test_there_are_31_tasks_and_they_name_only_known_terms():
    assert len(TASKS) == 31
    for task in TASKS.values():
        assert set(task.reward_scales) <= set(REWARD_TERMS), task.name


@pytest.mark.parametrize("name", sorted(REWARD_TERMS))
def test_term_output_shape_is_batch(name):
    rng = np.random.default_rng(0)
    state = SimState.zeros(3)
    for field in ("base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "torque", "action"):
        getattr(state, field)[:] = rng.normal(size=getattr(state, field).shape)
    out = REWARD_TERMS[name](state, TASKS["Trot"])
    assert out.shape == (3,)
    assert np.all(np.isfinite(out))


# --- roll_pitch and gait offsets ---


def test_roll_pitch_roll_only(s):
    s.projected_gravity[0] = (0.0, -np.sin(0.2), -np.cos(0.2))  # roll 0.2 rad
    close(roll_pitch(s.projected_gravity), [[0.2, 0.0], [0.0, 0.0]])


def test_roll_pitch_from_rotation_matrices():
    r, p, y = 0.3, -0.4, 0.7
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    g_body = (rz @ ry @ rx).T @ np.array([0.0, 0.0, -1.0])
    pitch_only = (np.sin(0.3), 0.0, -np.cos(0.3))
    close(roll_pitch(np.array([g_body, pitch_only])), [[0.3, -0.4], [0.0, 0.3]])


@pytest.mark.parametrize(
    ("theta", "expected"),
    [
        ((0.5, 0.0, 0.0), (0.5, 0.0, 0.0, 0.5)),  # trot: FL+RR, FR+RL
        ((0.0, 0.0, 0.5), (0.5, 0.0, 0.5, 0.0)),  # pace: left pair, right pair
        ((0.0, 0.5, 0.0), (0.5, 0.5, 0.0, 0.0)),  # bound: front pair, rear pair
    ],
    ids=["trot", "pace", "bound"],
)
def test_leg_phase_offsets(theta, expected):
    close(leg_phase_offsets(theta), expected)


# --- tracking and penalty terms ---


def test_lin_vel_tracking(s):
    s.base_lin_vel[0] = (0.1, 0.2, 5.0)  # v_z is not tracked
    s.base_lin_vel[1] = (0.6, -0.2, 0.0)
    s.command[1, :2] = (0.3, 0.1)
    close(R.lin_vel_tracking(s, TASK),
          [np.exp(-(0.1**2 + 0.2**2) / 0.25), np.exp(-(0.3**2 + 0.3**2) / 0.25)])


def test_ang_vel_tracking(s):
    s.base_ang_vel[0, 2], s.command[0, 5] = 1.0, 0.5
    s.base_ang_vel[1] = (3.0, 0.0, -0.2)  # roll rate is not tracked
    s.command[1, 5] = 0.2
    close(R.ang_vel_tracking(s, TASK), [np.exp(-0.25 / 0.25), np.exp(-0.4**2 / 0.25)])


def test_torques(s):
    s.torque[0, 0], s.torque[0, 5] = 2.0, -3.0
    s.torque[1, 11] = 0.5
    close(R.torques(s, TASK), [4.0 + 9.0, 0.25])


def test_action_rate(s):
    s.action[0, 0], s.last_action[0, 0] = 0.5, 0.2
    s.last_action[1, 3] = 1.0
    s.last_last_action[1, 3] = 7.0  # a_{t-2} is not part of AR
    close(R.action_rate(s, TASK), [0.3**2, 1.0])


def test_joint_acc(s):
    s.joint_vel[0, 0], s.prev_joint_vel[0, 0] = 1.0, 0.5  # (1.0 - 0.5) / 0.02 = 25 rad/s^2
    s.joint_vel[1, 2] = -0.2  # -10 rad/s^2
    close(R.joint_acc(s, TASK), [25.0**2, 10.0**2])


def test_joint_power(s):
    s.torque[0, :2], s.joint_vel[0, :2] = (2.0, 1.0), (-3.0, 1.0)
    s.torque[1, 4] = 5.0  # no velocity, no power
    s.torque[1, 7], s.joint_vel[1, 7] = -1.5, 2.0
    close(R.joint_power(s, TASK), [6.0 + 1.0, 3.0])


@pytest.mark.parametrize(("task_name", "target"), [("Forward Walking", 0.25), ("Crawl", 0.15)])
def test_base_height(s, task_name, target):
    s.base_height[:] = (0.3, 0.1)
    close(R.base_height(s, TASKS[task_name]), [(0.3 - target) ** 2, (0.1 - target) ** 2])


def test_feet_clearance(s):
    task = replace(TASK, foot_clearance_target_m=0.06)
    s.base_height[:] = (0.3, 0.3)
    s.foot_height[0] = (0.1, 0.0, 0.2, 0.05)
    s.foot_vel[0, 0] = (0.3, 0.4, 0.0)  # planar speed 0.5
    s.foot_vel[0, 2] = (0.0, 2.0, 5.0)  # planar speed 2, v_z ignored
    s.foot_height[1] = (0.1, 0.1, 0.1, 0.1)
    s.foot_vel[1, :, 2] = 1.0  # purely vertical motion: zero weight
    expected0 = (0.2 - 0.06) ** 2 * 0.5 + (0.1 - 0.06) ** 2 * 2.0
    close(R.feet_clearance(s, task), [expected0, 0.0])


def test_feet_air_time_pays_at_first_contact_only(s):
    s.command[:, 0] = 0.3
    s.foot_air_time[:] = (0.7, 0.2, 0.9, 0.4)
    s.foot_first_contact[0] = (True, True, False, False)
    s.foot_contact[1] = True  # in stance but no touchdown this step
    close(R.feet_air_time(s, TASK), [(0.7 - 0.5) + (0.2 - 0.5), 0.0])


def test_feet_air_time_is_zero_below_a_planar_command_of_0_1(s):
    s.command[0, :3] = (0.0, -0.3, 0.0)
    s.command[1, :3] = (0.05, 0.05, 2.0)  # planar |v| = 0.0707; v_z and w do not count
    s.command[1, 5] = 4.0
    s.foot_air_time[:] = 0.8
    s.foot_first_contact[:, 1] = True
    close(R.feet_air_time(s, TASK), [0.3, 0.0])


def test_joint_power_distribution(s):
    s.torque[0, 0], s.joint_vel[0, 0] = 3.0, 4.0  # powers (12, 0 x 11): var = 144/12 - 1 = 11
    s.torque[1], s.joint_vel[1] = 1.0, 2.0  # equal powers: var 0
    close(R.joint_power_distribution(s, TASK), [11.0**2, 0.0])


def test_lin_vel_z(s):
    s.base_lin_vel[0, 2] = 0.5
    s.base_lin_vel[1] = (1.0, 2.0, -0.3)
    close(R.lin_vel_z(s, TASK), [0.25, 0.09])


def test_ang_vel_xy(s):
    s.base_ang_vel[0] = (0.3, 0.4, 9.0)
    s.base_ang_vel[1] = (0.0, -2.0, 0.0)
    close(R.ang_vel_xy(s, TASK), [0.25, 4.0])


def test_orientation(s):
    s.projected_gravity[0] = gravity(0.2, 0.0)
    s.projected_gravity[1] = gravity(0.0, 0.3)
    close(R.orientation(s, TASK), [np.sin(0.2) ** 2, np.sin(0.3) ** 2])


def test_action_smoothness(s):
    s.action[0, 0], s.last_action[0, 0], s.last_last_action[0, 0] = 1.0, 0.5, 0.5
    s.action[0, 1], s.last_action[0, 1], s.last_last_action[0, 1] = 0.3, 0.2, 0.1  # linear ramp
    s.last_action[1, 6] = 1.0
    close(R.action_smoothness(s, TASK), [(1.0 - 1.0 + 0.5) ** 2, (-2.0) ** 2])


def test_lie_orientation(s):
    s.projected_gravity[1] = (0.0, np.sqrt(0.75), -0.5)
    close(R.lie_orientation(s, TASK), [1.0, np.exp(-0.5 / 0.25)])
    s.projected_gravity[1] = (0.0, 0.0, 1.0)  # on its back
    close(R.lie_orientation(s, TASK)[1], np.exp(-2.0 / 0.25))


def test_foot_full_contact(s):
    s.foot_contact[0] = (True, True, False, True)
    out = R.foot_full_contact(s, TASK)
    close(out, [3.0, 0.0])
    assert out.dtype == np.float64


# --- jump terms ---


@pytest.mark.parametrize("vz1", [0.0, -0.5])
def test_jump_position_pays_only_while_rising(s, vz1):
    s.start_pos[:] = (1.0, 0.5, 0.3)
    s.base_pos[:] = (1.2, 0.5, 10.0)  # world z is not used; height above terrain is
    s.base_height[:] = 0.45
    s.base_lin_vel[:, 2] = (1.5, vz1)
    # p - p_target = (0.2, 0, 0.45 - 0.6): distance sqrt(0.04 + 0.0225) = 0.25
    close(R.jump_position(s, TASKS["Jump in Place"]), [np.exp(-0.25 / 0.25) * 1.5, 0.0])


def test_jump_position_at_the_target(s):
    s.base_height[:] = (0.6, 0.6)
    s.base_pos[1, :2] = (0.3, -0.4)  # 0.5 m from the reset position
    s.base_lin_vel[:, 2] = 2.0
    close(R.jump_position(s, TASKS["Jump in Place"]), [2.0, np.exp(-0.5 / 0.25) * 2.0])


@pytest.mark.parametrize("vz1", [0.0, -1.0])
def test_jump_body_height_pays_only_while_rising(s, vz1):
    s.base_height[:] = (0.4, 0.6)
    s.base_pos[0, :2] = (3.0, 3.0)  # horizontal position does not count here
    s.base_lin_vel[:, 2] = (2.0, vz1)
    close(R.jump_body_height(s, TASKS["Jump Forward"]), [np.exp(-0.2 / 0.25) * 2.0, 0.0])


# --- roll and stand-up terms ---


@pytest.mark.parametrize(
    ("roll", "pitch", "paid"),
    [(0.0, 0.0, True), (0.25, 0.0, True), (-0.25, 0.6, True), (0.35, 0.0, False),
     (-0.35, 0.0, False), (np.pi, 0.0, False)],
)
def test_lie_position_gated_on_roll(s, roll, pitch, paid):
    s.joint_pos[:] = LIE_POSE
    s.joint_pos[0, 1] += 0.1
    s.joint_pos[0, 5] -= 0.05
    s.projected_gravity[:] = gravity(roll, pitch)
    expected = [np.exp(-0.15 / 0.25), 1.0] if paid else [0.0, 0.0]
    close(R.lie_position(s, TASKS["Roll"]), expected)


def test_base_uprightness(s):
    s.projected_gravity[1] = (0.0, 0.0, 1.0)  # on its back
    close(R.base_uprightness(s, TASKS["Roll"]), [2.0, 0.0])
    s.projected_gravity[1] = (0.0, 1.0, 0.0)  # on its side
    close(R.base_uprightness(s, TASKS["Roll"]), [2.0, 1.0])


def test_yaw_stillness(s):
    s.base_ang_vel[0] = (4.0, 4.0, 0.5)  # only the yaw rate counts
    s.base_ang_vel[1, 2] = -0.25
    close(R.yaw_stillness(s, TASKS["Roll"]), [np.exp(-0.5 / 0.25), np.exp(-1.0)])


def test_stand_hip_position(s):
    s.joint_pos[0, [0, 3]] = (0.1, -0.1)  # FL and FR hips
    s.joint_pos[0, [1, 2]] = (5.0, -1.5)  # thigh and calf are not hips
    s.joint_pos[1, [6, 9]] = (0.05, 0.2)  # RL and RR hips
    close(R.stand_hip_position(s, TASKS["Standup"]), [np.exp(-0.2 / 0.25), np.exp(-0.25 / 0.25)])


def test_lie_orientation_rpy(s):
    s.projected_gravity[0] = gravity(0.2, 0.0)
    s.projected_gravity[1] = gravity(0.3, 0.4)  # ||(0.3, 0.4)|| = 0.5
    close(R.lie_orientation_rpy(s, TASK), [np.exp(-0.2 / 0.25), np.exp(-0.5 / 0.25)])


def test_feet_distance(s):
    s.foot_pos_body[0, :, 1] = (0.13, -0.13, 0.12, -0.12)
    s.foot_pos_body[0, :, 0] = 0.2  # x and z do not count
    s.foot_pos_body[1, :, 1] = (0.05, 0.05, 0.0, 0.0)
    s.foot_pos_body[1, :, 2] = -0.3
    close(R.feet_distance(s, TASKS["Small Steps"]), [0.5, 0.1])


# --- gait clock ---


def test_swing_height_tracking_trot(s):
    task = replace(TASKS["Trot"], gait_theta=(0.5, 0.0, 0.0), gait_frequency_hz=3.0,
                   swing_height_m=0.08)
    # Row 0: t = 0, foot phases (0.5, 0, 0, 0.5): FL and RR start swing, target 0 + 0.02.
    s.foot_height[0] = (0.05, 0.3, 0.3, 0.02)
    # Row 1: t = 5 * 0.02 = 0.1 s, clock 0.3, foot phases (0.8, 0.3, 0.3, 0.8): FL and RR
    # are 0.05 past mid-swing (0.75), so the target is 0.08 * (1 - 0.05 / 0.25) + 0.02.
    s.step_count[1] = 5
    s.foot_height[1] = (0.1, 0.0, 0.0, 0.084)
    close(R.swing_height_tracking(s, task), [(0.05 - 0.02) ** 2, (0.1 - 0.084) ** 2])


def test_swing_height_tracking_pace_other_frequency(s):
    task = replace(TASKS["Pace"], gait_theta=(0.0, 0.0, 0.5), gait_frequency_hz=2.5,
                   swing_height_m=0.1)
    # t = 3 * 0.02 = 0.06 s, clock 0.15, foot phases (0.65, 0.15, 0.65, 0.15): the left legs
    # swing, 0.15 into the 0.25-long rise, so the target is 0.1 * 0.6 + 0.02 = 0.08.
    s.step_count[:] = 3
    s.foot_height[0] = (0.08, 0.5, 0.1, 0.5)  # stance legs (FR, RR) at any height: no cost
    s.foot_height[1] = (0.0, 0.0, 0.0, 0.0)
    close(R.swing_height_tracking(s, task), [(0.1 - 0.08) ** 2, 2 * 0.08**2])


def test_swing_height_tracking_ignores_stance_legs(s):
    # Trot at t = 0: FR and RL are at phase 0 (stance), so their height is never penalised.
    s.foot_height[:] = (0.02, 1.0, -1.0, 0.02)
    close(R.swing_height_tracking(s, TASKS["Trot"]), [0.0, 0.0])
