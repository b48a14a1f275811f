"""The mode thresholds of a ranker, calibrated to its own scale of scores.

Appendix algorithm 2 executes the top skill at S >= alpha_high = 0.9 and composes at
S >= alpha_low = 0.7, values set for the paper's graph. How high a trained ranker scores a
query its library covers depends on the ranker and its loss weights (this project's graph
scores held-out contexts of a skill's own class at a median 0.90, SBM at 0.39), so a fixed
0.9 composes on queries a library skill answers: on the decision benchmark's in-range
instances composing never beat the first-ranked skill alone (``docs/design.md``, "Modes
calibrated to the ranker"). Here alpha_high is the ``EXECUTE_QUANTILE`` quantile of the top
scores of in-distribution queries, every skill's own environment contexts each asked for its
task as the agent asks a named task there; alpha_low keeps the paper's ratio to it, 0.7/0.9.
"""

from __future__ import annotations

import numpy as np

from rsg.graph.data import GraphContexts, named_task_profile
from rsg.graph.inference import EXECUTED_KINDS, Ranker, Thresholds
from sim.tasks import TASKS

EXECUTE_QUANTILE = 0.05  # share of in-distribution queries that compose
COMPOSE_RATIO = 0.7 / 0.9  # alpha_low / alpha_high, the paper's
CONTEXTS_PER_SKILL = 10  # evenly spaced among a skill's M environment contexts
CHUNK = 512  # queries scored at once


def in_distribution_top_scores(ranker: Ranker, contexts: GraphContexts) -> np.ndarray:
    """[Q] the top S = S_task * S_env, among the skills of the query's task (as
    ``inference.ranked_rows`` ranks a named task), of each query
    (environment context m of skill i [3], the named task profile of i's task as meant there
    [11, 7]), for every skill of a table task whose kind a mode applies to (not
    ``EXECUTED_KINDS``; a learned or sketched skill's task names no query) and
    ``CONTEXTS_PER_SKILL`` of its environment contexts; ``contexts`` in the ranker's order."""
    rows = [i for i, s in enumerate(contexts.skills)
            if s.task in TASKS and s.kind not in EXECUTED_KINDS]
    picked = np.unique(np.linspace(0, contexts.env.shape[1] - 1, CONTEXTS_PER_SKILL).astype(int))
    env = contexts.env[rows][:, picked].reshape(-1, 3)  # [Q, 3], skill-major
    asking = np.repeat(rows, len(picked))  # [Q] the skill whose context and task each is
    s_env, _ = ranker.scores(env, np.zeros((len(env), *contexts.task.shape[2:])))
    task = np.stack([named_task_profile(contexts, contexts.skills[i].task, s_env[q])
                     for q, i in enumerate(asking)])
    same_task = ranker.tasks[None, :] == ranker.tasks[asking][:, None]  # [Q, N]
    tops = []
    for start in range(0, len(env), CHUNK):
        chunk = slice(start, start + CHUNK)
        s_env_c, s_task_c = ranker.scores(env[chunk], task[chunk])
        tops.append(np.where(same_task[chunk], s_env_c * s_task_c, -np.inf).max(axis=1))
    return np.concatenate(tops)


def calibrated_thresholds(ranker: Ranker, contexts: GraphContexts,
                          quantile: float = EXECUTE_QUANTILE) -> Thresholds:
    """alpha_high = the ``quantile`` of ``in_distribution_top_scores``, alpha_low =
    ``COMPOSE_RATIO`` of it (module docstring)."""
    execute = float(np.quantile(in_distribution_top_scores(ranker, contexts), quantile))
    return Thresholds(execute=round(execute, 4), compose=round(COMPOSE_RATIO * execute, 4))
