"""The task vector of eq. (3) against a hand-built trajectory."""

import numpy as np

from rsg.contexts import PROFILE_STEPS, task_vector


def test_task_vector_of_a_hand_built_trajectory():
    steps = PROFILE_STEPS[-1] + 1
    lin = np.zeros((steps, 3))
    lin[:, 0] = 0.3
    lin[:, 1] = 0.4  # |v| = 0.5
    yaw = np.full(steps, -0.8)
    lin[PROFILE_STEPS[3]] = 0.0  # a standstill at the fourth point
    yaw[PROFILE_STEPS[5]] = 0.0
    vec = task_vector(lin, yaw)
    assert vec.shape == (11, 7)
    np.testing.assert_allclose(vec[0], [0.6, 0.8, 0.0, 0.5, 0.0, 1.0, 0.8])
    np.testing.assert_allclose(vec[3], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.8])
    np.testing.assert_allclose(vec[5], [0.6, 0.8, 0.0, 0.5, 1.0, 0.0, 0.0])


def test_task_vector_batches():
    lin = np.random.default_rng(0).normal(size=(5, PROFILE_STEPS[-1] + 1, 3))
    yaw = np.random.default_rng(1).normal(size=(5, PROFILE_STEPS[-1] + 1))
    batched = task_vector(lin, yaw)
    np.testing.assert_allclose(batched[2], task_vector(lin[2], yaw[2]))
    np.testing.assert_allclose(np.linalg.norm(batched[..., :3], axis=-1), 1.0)
