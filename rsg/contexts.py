"""Contexts of skills and queries: the task vector of the paper's eq. (3), and the environment
query (an ``sim.terrain.EnvParams`` (friction, flatness, slope) with where it came from).

A task instance is a rollout's CoM (trunk) velocity reduced to ``PROFILE_POINTS`` x 7: at
each time of ``PROFILE_TIMES_S``, ``[vx/|v|, vy/|v|, vz/|v|, |v|, 1(w >= 0), 1(w < 0), |w|]``
with v the body-frame linear velocity (m/s) and w the yaw rate (rad/s).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sim.constants import POLICY_DT_S
from sim.terrain import EnvParams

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


QuerySource = Literal["user", "llm", "offline", "fused"]


class EnvQuery(EnvParams):
    """An environment query for the graph: an instance (friction, flatness, slope, the class
    when known) plus its provenance: ``source`` and the ``corrections`` made to get it into
    range (a clamped value, a misspelt class name matched), one readable line each."""

    source: QuerySource = "user"
    corrections: tuple[str, ...] = ()
