"""The task vector of eq. (3) against hand-built trajectories."""

import numpy as np

from rsg.contexts import PROFILE_STEPS, PROFILE_WINDOW_STEPS, task_vector


def test_task_vector_of_a_hand_built_trajectory():
    assert PROFILE_WINDOW_STEPS == 20  # 0.4 s at 50 Hz
    steps = PROFILE_STEPS[-1] + 1
    lin = np.zeros((steps, 3))
    lin[:, 0] = 0.3
    lin[:, 1] = 0.4  # |v| = 0.5
    yaw = np.full(steps, -0.8)
    # a standstill for the last 10 of the 20 steps up to the fourth point: half the speed
    lin[PROFILE_STEPS[3] - 9: PROFILE_STEPS[3] + 1] = 0.0
    # no turning for the whole window of the sixth point
    yaw[PROFILE_STEPS[5] - 19: PROFILE_STEPS[5] + 1] = 0.0
    vec = task_vector(lin, yaw)
    assert vec.shape == (11, 7)
    np.testing.assert_allclose(vec[0], [0.6, 0.8, 0.0, 0.5, 0.0, 1.0, 0.8])
    np.testing.assert_allclose(vec[3], [0.6, 0.8, 0.0, 0.25, 0.0, 1.0, 0.8])
    np.testing.assert_allclose(vec[5], [0.6, 0.8, 0.0, 0.5, 1.0, 0.0, 0.0])


def test_a_gait_cycles_sway_averages_out():
    """A trunk that yaws at +-1 rad/s on alternate steps and bobs at +-0.2 m/s goes straight:
    over a window of 20 steps both average to exactly zero."""
    steps = PROFILE_STEPS[-1] + 1
    sway = np.where(np.arange(steps) % 2 == 0, 1.0, -1.0)
    lin = np.stack([np.full(steps, 0.6), np.zeros(steps), 0.2 * sway], axis=1)
    vec = task_vector(lin, sway)
    np.testing.assert_allclose(vec, np.tile([1.0, 0.0, 0.0, 0.6, 1.0, 0.0, 0.0], (11, 1)),
                               atol=1e-12)


def test_task_vector_batches():
    lin = np.random.default_rng(0).normal(size=(5, PROFILE_STEPS[-1] + 1, 3))
    yaw = np.random.default_rng(1).normal(size=(5, PROFILE_STEPS[-1] + 1))
    batched = task_vector(lin, yaw)
    np.testing.assert_allclose(batched[2], task_vector(lin[2], yaw[2]))
    np.testing.assert_allclose(np.linalg.norm(batched[..., :3], axis=-1), 1.0)


def test_a_profile_file_that_is_not_a_profile_is_refused_by_name():
    import json
    import re

    import pytest

    from rsg.contexts import TaskQuery, constant_profile

    walk = constant_profile(0.5, 0.0, 0.0)
    assert TaskQuery.from_json(json.dumps(walk.tolist())).array() == pytest.approx(walk)
    too_fast = walk.copy()
    too_fast[3, 3] = 1e300  # finite, and 3e299 times the A1's top speed
    cases = {"5": "not int", "[" * 50_000: "is JSON", "[[1, 2]]": "11 rows of 7",
             json.dumps(too_fast.tolist()): "speed (m/s) lies in [0, 10], not 1e+300",
             " " * 100_001: "at most 100000 characters"}
    for text, message in cases.items():
        with pytest.raises(ValueError, match=re.escape(message)):
            TaskQuery.from_json(text)
