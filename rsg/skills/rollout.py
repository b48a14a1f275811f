"""Running a skill in the simulator directly (``QuadrupedSim``: no auto-reset, so the end of
an episode stays visible), for evaluations and context recordings."""

from __future__ import annotations

import numpy as np
import torch

from rsg.skills.base import Skill
from sim.core import QuadrupedSim, SimConfig
from sim.course import single_env_course
from sim.tasks import Task, get_task
from sim.terrain import EnvParams
from sim.world import build_world


def task_sim(params: EnvParams, task: Task, n: int, seed: int, pushes: bool = False
             ) -> QuadrupedSim:
    """``n`` robots doing ``task`` on instance ``params`` (terrain and robots seeded with
    ``seed``), reset."""
    world = build_world(single_env_course(params), seed=seed)
    sim = QuadrupedSim(world, task, n, SimConfig(pushes=pushes))
    sim.reset(np.arange(n), np.random.default_rng(seed))
    return sim


def skill_sim(skill: Skill, params: EnvParams, n: int, seed: int, pushes: bool = False,
              task: Task | None = None) -> QuadrupedSim:
    """``task_sim`` for the skill's task (or ``task``), with the skill reset for them."""
    sim = task_sim(params, task or get_task(skill.meta.task), n, seed, pushes)
    skill.reset(n)
    return sim


def act(skill: Skill, sim: QuadrupedSim):
    """One policy step of the skill's mean action; returns what ``sim.step`` returns."""
    with torch.no_grad():
        action, _ = skill(torch.from_numpy(sim.obs.astype(np.float32)))
    return sim.step(action.numpy())
