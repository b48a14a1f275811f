"""Observation noise and domain randomisation: the paper's appendix table "Definition of robot
parameters and domain randomization" as data.

Noise is additive and uniform in [-r, r]; a task's ``noise_scale`` and
``mass_randomization_kg`` widen the ranges (the "Forward Noise" and "Forward Mass" tasks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.constants import NUM_JOINTS

# Half-widths of the additive uniform observation noise, per actor-observation block.
OBS_NOISE: dict[str, float] = {
    "projected_gravity": 0.05,
    "joint_pos": 0.03,  # rad
    "joint_vel": 1.5,  # rad/s
    "base_ang_vel": 0.3,  # rad/s
    "base_lin_vel_xy": 0.1,  # m/s
}
HEIGHT_SCAN_NOISE_M = 0.1  # privileged height measurements
GAIN_FACTOR_RANGE = (0.9, 1.1)  # Kp and Kd scaling, per joint
PUSH_INTERVAL_S = 7.0
PUSH_SPEED_RANGE_MPS = (0.0, 1.0)


@dataclass(frozen=True)
class Randomization:
    """One robot's draw: base-mass offset and per-joint PD gain factors."""

    payload_kg: float
    kp_factor: np.ndarray  # [12]
    kd_factor: np.ndarray  # [12]

    @classmethod
    def nominal(cls) -> Randomization:
        return cls(0.0, np.ones(NUM_JOINTS), np.ones(NUM_JOINTS))

    @classmethod
    def sample(cls, rng: np.random.Generator, mass_range_kg: float) -> Randomization:
        """Base mass + U[-m, m] kg, Kp and Kd factors U[0.9, 1.1] per joint."""
        return cls(
            float(rng.uniform(-mass_range_kg, mass_range_kg)),
            rng.uniform(*GAIN_FACTOR_RANGE, size=NUM_JOINTS),
            rng.uniform(*GAIN_FACTOR_RANGE, size=NUM_JOINTS),
        )


def push_velocity(rng: np.random.Generator, n: int) -> np.ndarray:
    """[n, 2] planar base velocities that pushes set (the paper "emulates an impulse by setting
    a randomized base velocity"): uniform direction, speed uniform in PUSH_SPEED_RANGE_MPS."""
    angle = rng.uniform(0.0, 2 * np.pi, size=n)
    speed = rng.uniform(*PUSH_SPEED_RANGE_MPS, size=n)
    return np.stack([np.cos(angle), np.sin(angle)], axis=1) * speed[:, None]
