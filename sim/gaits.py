"""Open-loop joint trajectories, for benchmarks and smoke tests (no feedback: real gaits are
skills, in ``rsg.skills``)."""

from __future__ import annotations

import numpy as np

from sim import constants as c


def open_loop_trot(steps: int, freq_hz: float = 2.0) -> np.ndarray:
    """[steps, 12] actions of a trot in place: diagonal legs lift in turn (thigh and calf
    flex). Without feedback it drifts, backwards on flat ground."""
    t = np.arange(steps) * c.POLICY_DT_S
    actions = np.zeros((steps, c.NUM_JOINTS), dtype=np.float32)
    for leg, phase in enumerate((0.0, np.pi, np.pi, 0.0)):
        lift = np.maximum(np.sin(2 * np.pi * freq_hz * t + phase), 0.0)
        actions[:, 3 * leg + 1] = 1.2 * lift
        actions[:, 3 * leg + 2] = -2.4 * lift
    return actions
