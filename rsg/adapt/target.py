"""The optimisation target of BO composition and PPO fine-tuning (appendix C).

``R_target = 5 LVT + 1.5 AVT + 0.3 LO + 0.3 LORPY - 0.3 FFC + 0.3 JBH - 0.003 AR - 0.00003 TS``,
with the commanded velocities taken from the query's 11-point CoM profile, replayed as a
periodic command: point k holds for one profile spacing (0.2 s, the spacing the profile was
sampled at) and the sequence repeats every 11 points (2.2 s). ``profile_observation`` is what
a policy trained on the target (PPO from scratch) is told of it: the command's planar
velocity and yaw rate and the phase in the period.
"""

from __future__ import annotations

import numpy as np

from rsg.contexts import PROFILE_POINTS, PROFILE_TIMES_S
from sim.tasks import Task

TARGET_REWARD_SCALES: dict[str, float] = {
    "lin_vel_tracking": 5.0, "ang_vel_tracking": 1.5, "lie_orientation": 0.3,
    "lie_orientation_rpy": 0.3, "foot_full_contact": -0.3, "jump_body_height": 0.3,
    "action_rate": -0.003, "torques": -0.00003,
}
PROFILE_SPACING_S = PROFILE_TIMES_S[1] - PROFILE_TIMES_S[0]
PROFILE_PERIOD_S = PROFILE_POINTS * PROFILE_SPACING_S  # the command repeats every 2.2 s
COMMAND_AXES = (0, 1, 5)  # vx, vy, wz: the parts of ``profile_command`` a profile sets
COMMAND_OBS_DIM = len(COMMAND_AXES) + 2  # and the phase's sin, cos


def target_task(name: str = "Target") -> Task:
    """A task whose reward is R_target (its command is set along the episode)."""
    return Task(name, (0.0,) * 6, dict(TARGET_REWARD_SCALES))


def profile_command(profile: np.ndarray, t_s: np.ndarray | float) -> np.ndarray:
    """The (vx, vy, vz, wx, wy, wz) body command [..., 6] at times ``t_s`` of a [11, 7]
    profile: velocity = direction * speed (the planar part; vz is left to the skill), yaw
    rate = sign * |w| with the sign from the one-hot pair."""
    profile = np.asarray(profile, dtype=np.float64)
    k = (np.floor(np.asarray(t_s) / PROFILE_SPACING_S + 1e-9).astype(int)) % PROFILE_POINTS
    row = profile[k]
    v = row[..., :3] * row[..., 3:4]
    wz = (row[..., 4] - row[..., 5]) * row[..., 6]
    zeros = np.zeros_like(wz)
    return np.stack([v[..., 0], v[..., 1], zeros, zeros, zeros, wz], axis=-1)


def profile_observation(profile: np.ndarray, t_s: np.ndarray | float) -> np.ndarray:
    """The profile as observed at times ``t_s`` [..., COMMAND_OBS_DIM]: ``profile_command``'s
    (vx, vy, wz) (its vz, wx, wy are always 0) and the phase, sin and cos of
    2 pi t / ``PROFILE_PERIOD_S``."""
    t = np.asarray(t_s, dtype=np.float64)
    phase = 2.0 * np.pi * t / PROFILE_PERIOD_S
    return np.concatenate([profile_command(profile, t)[..., list(COMMAND_AXES)],
                           np.sin(phase)[..., None], np.cos(phase)[..., None]], axis=-1)


def target_objective(policy, instances: list, profile: np.ndarray, episode_s: float = 10.0,
                     seed: int = 0, pushes: bool = False):
    """The composition objective: candidates ``x`` [C, P] -> mean episode return [C] of
    R_target under the profile's periodic command, on ``instances`` (``EnvParams``), each
    candidate one robot of a batched env with common random numbers."""
    from rsg.skills.tune import episode_returns

    task = target_task()

    def objective(xs: np.ndarray) -> np.ndarray:
        return episode_returns(policy, np.atleast_2d(xs), instances, episode_s, seed,
                               pushes=pushes, task=task,
                               command=lambda t: profile_command(profile, t))

    return objective
