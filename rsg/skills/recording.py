"""The contexts a skill is recorded with: eq.-(3) task vectors of its rollouts on
instances of its own class (``docs/design.md``, "Task contexts")."""

from __future__ import annotations

import numpy as np

from rsg.contexts import PROFILE_STEPS, task_vector
from rsg.skills.base import Policy
from rsg.skills.rollout import act, skill_sim
from sim.tasks import Task
from sim.terrain import EnvParams

CONTEXT_WORLDS = 5  # instances of its class a skill's task contexts are rolled out on


def context_instances(env_contexts: np.ndarray, env_class: str | None,
                      worlds: int = CONTEXT_WORLDS) -> list[EnvParams]:
    """The instances task contexts are rolled out on: the first ``worlds`` rows of a skill's
    environment contexts [K, 3] (friction, flatness, slope)."""
    return [EnvParams(env_class=env_class, friction=float(f), flatness=float(fl),
                      slope_rad=float(sl)) for f, fl, sl in np.asarray(env_contexts)[:worlds]]


def task_contexts(skill: Policy, instances: list[EnvParams], count: int, seed: int,
                  task: Task | None = None) -> np.ndarray:
    """[count, 11, 7] eq.-(3) vectors of ``count`` rollouts, split evenly over ``instances``
    in order (the sim stepped directly, so a robot that falls is recorded falling, not
    reset); ``task`` for a skill whose own task is not in the table (a composite)."""
    shares = np.diff(np.linspace(0, count, len(instances) + 1).round().astype(int))
    vectors = []
    for k, (params, n) in enumerate(zip(instances, shares, strict=True)):
        if n == 0:
            continue
        sim = skill_sim(skill, params, int(n), seed + k, task=task)
        lin, yaw = [], []
        for step in range(PROFILE_STEPS[-1] + 1):
            lin.append(sim.state.base_lin_vel.copy())
            yaw.append(sim.state.base_ang_vel[:, 2].copy())
            if step < PROFILE_STEPS[-1]:
                act(skill, sim)
        vectors.append(task_vector(np.stack(lin, axis=1), np.stack(yaw, axis=1)))
    return np.concatenate(vectors)
