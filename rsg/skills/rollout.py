"""Running a skill in the simulator directly (``QuadrupedSim``: no auto-reset, so the end of
an episode stays visible), for evaluations and context recordings."""

from __future__ import annotations

import numpy as np
import torch

from rsg.skills.base import Skill
from sim.core import QuadrupedSim, SimConfig
from sim.course import Course, single_env_course
from sim.tasks import Task, get_task
from sim.terrain import EnvParams
from sim.world import build_world


def course_sim(course: Course, task: Task, n: int, seed: int, pushes: bool = False
               ) -> QuadrupedSim:
    """``n`` robots doing ``task`` on ``course`` (terrain and robots seeded with ``seed``),
    reset."""
    sim = QuadrupedSim(build_world(course, seed=seed), task, n, SimConfig(pushes=pushes))
    sim.reset(np.arange(n), np.random.default_rng(seed))
    return sim


def task_sim(params: EnvParams, task: Task, n: int, seed: int, pushes: bool = False
             ) -> QuadrupedSim:
    """``course_sim`` on a one-instance world of ``params``."""
    return course_sim(single_env_course(params), task, n, seed, pushes)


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
