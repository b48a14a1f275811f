"""Running a skill in the simulator directly (``QuadrupedSim``: no auto-reset, so the end of
an episode stays visible), for evaluations and context recordings."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch

from rsg.skills.base import Policy
from sim.core import QuadrupedSim, SimConfig
from sim.course import Course, single_env_course
from sim.state import SimState
from sim.tasks import Task, get_task
from sim.terrain import EnvParams
from sim.world import shared_world

SETTLE_STEPS = 50  # velocities are judged after the first second (50 policy steps)
STAND_HEIGHT_M = 0.22  # "reached the standing height": trunk this high, upright
Radians = TypeVar("Radians", float, np.ndarray, torch.Tensor)  # a reading, or readings [...]


def standing(state: SimState, height_m: float = STAND_HEIGHT_M) -> np.ndarray:
    """[N] bool: trunk above ``height_m`` and upright (gravity within 26 degrees of the
    trunk's down axis)."""
    return (state.base_height > height_m) & (state.projected_gravity[:, 2] < -0.9)


def roll_change(before_rad: Radians, after_rad: Radians) -> Radians:
    """The roll turned between two readings in (-pi, pi], as the short way round: summed
    over steps it gives the unwrapped roll."""
    return (after_rad - before_rad + np.pi) % (2 * np.pi) - np.pi


def tracking_error(velocity: np.ndarray, command: np.ndarray) -> np.ndarray:
    """Relative tracking error [...] of mean velocities ``velocity`` [..., 3] (vx, vy, wz)
    against ``command`` [3]: the larger of the planar ``|v - v_cmd| / |v_cmd|`` and the yaw
    ``|w - w_cmd| / |w_cmd|`` over the parts of the command that are not zero (0 for none)."""
    velocity = np.asarray(velocity, dtype=float)
    errors = [np.zeros(velocity.shape[:-1])]
    planar = np.linalg.norm(command[:2])
    if planar > 0:
        errors.append(np.linalg.norm(velocity[..., :2] - command[:2], axis=-1) / planar)
    if abs(command[2]) > 0:
        errors.append(np.abs(velocity[..., 2] - command[2]) / abs(command[2]))
    return np.max(errors, axis=0)


def tracking_score(velocity: np.ndarray, command: np.ndarray) -> np.ndarray:
    """How well mean velocities ``velocity`` [..., 3] follow ``command`` [3] (vx, vy, wz):
    ``1 - tracking_error``, floored at 0 [...]."""
    return np.clip(1.0 - tracking_error(velocity, command), 0.0, 1.0)


def course_sim(course: Course, task: Task, n: int, seed: int, pushes: bool = False,
               config: SimConfig | None = None, common_seed: bool = False) -> QuadrupedSim:
    """``n`` robots doing ``task`` on ``course`` (terrain and robots seeded with ``seed``),
    reset; ``config`` replaces ``SimConfig(pushes=pushes)``; with ``common_seed`` every robot
    is reset with ``seed`` itself (common random numbers for comparing policies)."""
    sim = QuadrupedSim(shared_world(course, seed=seed), task, n,
                       config or SimConfig(pushes=pushes))
    sim.reset(np.arange(n), np.random.default_rng(seed),
              seeds=np.full(n, seed) if common_seed else None)
    return sim


def task_sim(params: EnvParams, task: Task, n: int, seed: int, pushes: bool = False,
             config: SimConfig | None = None, common_seed: bool = False) -> QuadrupedSim:
    """``course_sim`` on a one-instance world of ``params``."""
    return course_sim(single_env_course(params), task, n, seed, pushes, config, common_seed)


def skill_sim(skill: Policy, params: EnvParams, n: int, seed: int, pushes: bool = False,
              task: Task | None = None) -> QuadrupedSim:
    """``task_sim`` for the skill's task (or ``task``), with the skill reset for them."""
    sim = task_sim(params, task or get_task(skill.meta.task), n, seed, pushes)
    skill.reset(n)
    return sim


def act(skill: Policy, sim: QuadrupedSim):
    """One policy step of the skill's mean action; returns what ``sim.step`` returns."""
    with torch.no_grad():
        action, _ = skill(torch.from_numpy(sim.obs.astype(np.float32)))
    return sim.step(action.numpy())
