"""Contexts of skills: the task vector of the paper's eq. (3) (environment contexts are
``sim.terrain.EnvParams`` as (friction, flatness, slope)).

A task instance is a rollout's CoM (trunk) velocity reduced to ``PROFILE_POINTS`` x 7: at
each time of ``PROFILE_TIMES_S``, ``[vx/|v|, vy/|v|, vz/|v|, |v|, 1(w >= 0), 1(w < 0), |w|]``
with v the body-frame linear velocity (m/s) and w the yaw rate (rad/s).
"""

from __future__ import annotations

import numpy as np

from sim.constants import POLICY_DT_S

PROFILE_TIMES_S = tuple(1.0 + 0.2 * k for k in range(11))  # after the first second: 1 to 3 s
PROFILE_POINTS = len(PROFILE_TIMES_S)
TASK_FEATURES = 7
PROFILE_STEPS = tuple(round(t / POLICY_DT_S) for t in PROFILE_TIMES_S)


def task_vector(lin_vel: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """Eq. (3): [..., T, 3] body-frame velocities and [..., T] yaw rates sampled at every
    policy step from reset -> [..., 11, 7] (T must reach the last profile time)."""
    v = np.asarray(lin_vel)[..., PROFILE_STEPS, :]
    w = np.asarray(yaw_rate)[..., PROFILE_STEPS]
    speed = np.linalg.norm(v, axis=-1)
    direction = np.divide(v, speed[..., None], out=np.zeros_like(v),
                          where=speed[..., None] > 1e-9)
    return np.concatenate([direction, speed[..., None], (w >= 0)[..., None], (w < 0)[..., None],
                           np.abs(w)[..., None]], axis=-1)
