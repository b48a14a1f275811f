"""The jump measures of ``rsg.skills.flight``, against numbers worked out by hand."""

import numpy as np
import pytest

from rsg.skills.flight import (
    FlightCounter,
    along_and_left,
    per_jump,
    travel_score,
    travelled,
)


def test_a_displacement_splits_along_the_command_and_to_its_left():
    along, left = along_and_left(np.array([[1.0, 1.0], [-0.3, 0.4]]), np.array([0.6, 0.0]))
    np.testing.assert_allclose(along, [1.0, -0.3])
    np.testing.assert_allclose(left, [1.0, 0.4])
    # Jump Right's command (0, -0.75): 1 m of x is 1 m to the command's left, -1 m of y along
    assert along_and_left(np.array([1.0, -1.0]), np.array([0.0, -0.75])) == (1.0, 1.0)
    assert along_and_left(np.array([-0.3, 0.4]), np.array([-1.0, 0.0])) == (0.3, -0.4)
    assert along_and_left(np.array([0.5, 0.5]), np.zeros(2)) == (0.0, 0.0)


def test_travel_and_off_axis_are_per_jump_and_an_episode_without_a_jump_travels_nothing():
    travel, off = per_jump(np.array([0.9, 0.3]), np.array([0.3, 0.0]), np.array([3, 0]))
    np.testing.assert_allclose(travel, [0.3, 0.3])  # no jump: the whole displacement
    np.testing.assert_allclose(off, [0.1, 0.0])
    # 0.3 m a jump within 0.1 m passes; 0.19 m a jump does not; 0.11 m off the line does not
    np.testing.assert_array_equal(
        travelled(np.array([0.9, 0.3, 0.57, 0.6]), np.array([0.3, 0.0, 0.0, 0.22]),
                  np.array([3, 0, 3, 2])),
        [True, False, False, False])


def test_travel_score_caps_the_travel_and_charges_drift_short_flights_falls_and_tipping():
    score = travel_score(
        along_m=np.array([0.6, 2.0, 0.2, 0.4, 0.4, 0.6, 0.4]),
        left_m=np.array([0.05, 0.0, 0.0, -0.2, 0.0, 0.0, 0.0]),
        jumps=np.array([2, 2, 0, 2, 2, 1, 2]),
        airborne_s=np.array([0.3, 0.3, 0.0, 0.3, 0.1, 0.3, 0.1]),
        fell=np.array([False, False, False, False, True, False, True]),
        upright=np.array([True, True, True, True, True, False, False]))
    # 0.3 m and 0.025 m a jump: min(1.5, 1.5) - 0.25; 1 m a jump is capped at 1.5;
    # no jump: no travel, short flight; 0.2 m and -0.1 m a jump: 1 - 1; fell: 1 - 1 - 2;
    # one 0.6 m jump left tipped: 1.5 - 2; fell and tipped pays once: 1 - 1 - 2
    np.testing.assert_allclose(score, [1.25, 1.5, -1.0, 0.0, -2.0, -0.5, -2.0])


def test_the_flight_counter_counts_flights_of_a_tenth_of_a_second_and_the_longest():
    counter = FlightCounter(2, dt_s=0.02)
    down, up = np.ones((2, 4), bool), np.zeros((2, 4), bool)
    one_foot = np.array([[False, True, False, False]] * 2)
    steps = [down] + [up] * 6 + [one_foot] + [up] * 3 + [down]  # 0.12 s, then 0.06 s
    for k, contact in enumerate(steps):
        counter.update(contact, live=np.array([True, k < 4]))  # robot 1 stops in the air
    np.testing.assert_array_equal(counter.jumps, [1, 0])
    np.testing.assert_allclose(counter.longest_s, [0.12, 0.06])
    np.testing.assert_allclose(counter.flight_s, [0.0, 0.06])


@pytest.mark.parametrize("lean, sign", [(0.3, 1.0), (-0.3, -1.0)])
def test_a_jump_lean_turns_every_hip_the_same_way(lean, sign):
    import torch

    from rsg.skills.motion import leg_pose

    pose = leg_pose(torch.tensor([lean], dtype=torch.float64),
                    (torch.tensor([0.9]), torch.tensor([-1.8])),
                    (torch.tensor([1.1]), torch.tensor([-2.0]))).reshape(4, 3)
    np.testing.assert_allclose(pose[:, 0], [sign * 0.3] * 4)  # FR, FL, RR, RL all alike
    np.testing.assert_allclose(pose[:, 1], [0.9, 0.9, 1.1, 1.1])
    np.testing.assert_allclose(pose[:, 2], [-1.8, -1.8, -2.0, -2.0])


def test_a_twist_leans_the_front_hips_one_way_and_the_rear_the_other():
    import torch

    from rsg.skills.motion import leg_pose

    pose = leg_pose(torch.tensor([0.2], dtype=torch.float64),
                    (torch.tensor([0.9]), torch.tensor([-1.8])),
                    (torch.tensor([1.1]), torch.tensor([-2.0])),
                    twist=torch.tensor([0.05], dtype=torch.float64)).reshape(4, 3)
    np.testing.assert_allclose(pose[:, 0], [0.25, 0.25, 0.15, 0.15])  # FR, FL, RR, RL


def test_a_jump_turns_its_twist_with_the_heading_it_has_turned():
    import torch

    from rsg.skills.collect import make_skill
    from rsg.skills.motion import JUMP_DEFAULT_PARAMS, JUMP_RANGES, YAW_RATE_OBS

    names = list(JUMP_RANGES)
    params = list(JUMP_DEFAULT_PARAMS)
    params[names.index("yaw_gain")] = 1.0  # +1 rad of twist per rad turned
    params[names.index("push_hip")] = 0.5  # no lean
    jump = make_skill("Jump Left", "Indoor Floor", params)
    jump.reset(1)
    obs = torch.zeros(1, 44)
    obs[0, 2] = -1.0  # level
    obs[0, YAW_RATE_OBS] = 1.0  # turning left at 1 rad/s
    for _ in range(25):  # 0.5 s: 0.5 rad turned
        jump.structured(obs)
    np.testing.assert_allclose(jump.yaw_rad.numpy(), [0.5])
    for _ in range(10):  # 0.2 s more, crouching: the hips move towards +-0.7 rad
        action = jump.structured(obs)
    hips = action.reshape(4, 3)[:, 0].numpy()
    assert hips[0] > 0.05 and hips[1] > 0.05 and hips[2] < -0.05 and hips[3] < -0.05


def test_a_mirrored_jump_negates_its_lean_and_twist_and_keeps_its_gains():
    from rsg.skills.base import decode_params
    from rsg.skills.motion import JUMP_DEFAULT_PARAMS, JUMP_RANGES, mirrored_jump

    names = list(JUMP_RANGES)
    params = list(JUMP_DEFAULT_PARAMS)
    params[names.index("push_hip")] = 0.75  # +0.4 rad (range +-0.8)
    params[names.index("twist")] = 0.6  # +0.06 rad (range +-0.3)
    params[names.index("roll_gain")] = 0.8  # +1.8 per rad (range +-3)
    mirrored = decode_params(JUMP_RANGES, np.array(mirrored_jump(params)))
    original = decode_params(JUMP_RANGES, np.array(params))
    np.testing.assert_allclose([mirrored["push_hip"], mirrored["twist"]], [-0.4, -0.06])
    for name in names:
        if name not in ("push_hip", "twist"):
            np.testing.assert_allclose(mirrored[name], original[name])
    assert mirrored_jump(mirrored_jump(params)) == params


def test_a_mirrored_jump_acts_as_the_jump_seen_in_a_mirror():
    """Left and right legs swap, every hip angle changes sign, thighs and calves are kept,
    when the mirrored jump sees the mirrored roll and heading."""
    import torch

    from rsg.skills.collect import make_skill
    from rsg.skills.motion import JUMP_STARTS, YAW_RATE_OBS, mirrored_jump
    from sim import constants as c

    left = make_skill("Jump Left", "Indoor Floor", list(JUMP_STARTS["Jump Left"]))
    right = make_skill("Jump Right", "Indoor Floor", mirrored_jump(list(JUMP_STARTS["Jump Left"])))
    obs = torch.zeros(1, 44)
    obs[0, :3] = torch.tensor([0.05, 0.1, -0.99])  # pitched and rolled a little
    obs[0, YAW_RATE_OBS] = 0.4
    seen = obs.clone()
    seen[0, 1], seen[0, YAW_RATE_OBS] = -obs[0, 1], -obs[0, YAW_RATE_OBS]
    left.reset(1)
    right.reset(1)
    default = torch.as_tensor(c.DEFAULT_JOINT_POS)
    for _ in range(30):  # through the stand and into the crouch and push
        a = left.structured(obs).double() * c.ACTION_SCALE + default
        b = right.structured(seen).double() * c.ACTION_SCALE + default
    a, b = a.reshape(4, 3), b.reshape(4, 3)
    swap = [1, 0, 3, 2]  # FL <-> FR, RL <-> RR
    np.testing.assert_allclose(b[:, 0], -a[swap, 0], atol=1e-6)
    np.testing.assert_allclose(b[:, 1:], a[swap, 1:], atol=1e-6)
    assert a[:, 0].abs().max() > 0.1  # the jump leans: the check is not of zeros
