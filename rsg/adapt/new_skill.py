"""A composed or fine-tuned policy becomes a skill: saved in the library with its contexts and
added to the graph with the growth step (section 3.4, "RSG evolution").

Its environment contexts are ``count`` instances around the query's environment (the
instance it was adapted on, jittered by ``ENV_JITTER``: it is a skill for that place, not for
a whole class; around each of the queries it answered in turn, when it answered several);
its task contexts are its own rollouts on the first of those instances, as for every skill
(``rsg.skills.recording.task_contexts``). A skill that answered known queries (a learned
one, ``rsg.adapt.learned``) has its vector fitted on them too (``TrainedGraph.grow``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rsg.adapt.composite import CompositePolicy
from rsg.adapt.target import target_task
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.data import SkillInfo
from rsg.graph.trained import TrainedGraph
from rsg.skills.library import SkillLibrary
from rsg.skills.recording import context_instances, task_contexts
from sim.terrain import nearest_class

ENV_JITTER = (0.05, 0.5, 0.02)  # friction, flatness, slope (rad): half-widths
CONTEXTS = 100


def env_instances(env: EnvQuery | Sequence[EnvQuery], count: int, rng: np.random.Generator
                  ) -> np.ndarray:
    """[count, 3] (friction, flatness, slope) around the query (around each of several in
    turn), within physical bounds."""
    envs = [env] if isinstance(env, EnvQuery) else list(env)
    centres = np.array([[e.friction, e.flatness, e.slope_rad] for e in envs])
    centre = centres[np.arange(count) % len(centres)]
    x = centre + rng.uniform(-1.0, 1.0, size=(count, 3)) * np.asarray(ENV_JITTER)
    return np.clip(x, [0.01, 0.0, -0.6], [2.0, 30.0, 0.6])


def add_new_skill(graph: TrainedGraph, library: SkillLibrary, policy: CompositePolicy,
                  skill_id: str, task_name: str, env: EnvQuery,
                  train_return: float | None = None, seed: int = 0, steps: int = 1000,
                  fine_tune_steps: int = 500,
                  answers: Sequence[tuple[EnvQuery, TaskQuery]] = ()) -> SkillInfo:
    """Store ``policy`` as skill ``skill_id`` (library and graph, both saved to disk);
    ``answers``: the queries it is known to answer (``TrainedGraph.grow``)."""
    env_class = env.env_class or nearest_class(env).name
    rng = np.random.default_rng(seed)
    contexts = graph.contexts.env.shape[1]
    env_ctx = env_instances([e for e, _ in answers] or env, contexts, rng)
    task_ctx = task_contexts(policy, context_instances(env_ctx, env_class), contexts, seed,
                             task=target_task(task_name))
    policy.named(skill_id, task_name, env_class, train_return)
    library.add(policy, {"env_contexts": env_ctx.astype(np.float32),
                         "task_contexts": task_ctx.astype(np.float32)})
    info = SkillInfo(skill_id, task_name, env_class)
    graph.grow(info, env_ctx, task_ctx, steps=steps, fine_tune_steps=fine_tune_steps,
               answers=answers)
    graph.save(library.root)
    return info
