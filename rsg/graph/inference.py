"""Skill inference (section 3.4, appendix algorithm 2): rank every skill for an environment
and a task query by ``S = S_task * S_env`` and pick the mode of use from the top score.

Rankers share one contract, ``scores(env [B, 3], task [B, 11, 7]) -> (S_env, S_task)`` [B, N]
on raw contexts, so RSG (TransH), TransE and the similarity-based method (SBM) are compared
through the same ``infer``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, cast

import numpy as np
from pydantic import BaseModel

from rsg.contexts import PROFILE_POINTS, TASK_FEATURES, ContextScale, EnvQuery, TaskQuery
from rsg.graph.arrays import EmbeddingArrays
from rsg.graph.data import GraphContexts, SkillInfo, kinds_of, named_task_profile, tasks_of
from rsg.graph.topk import top_k
from sim.tasks import TaskKind

Mode = Literal["execute", "compose", "finetune"]
SBM_TEMPERATURE = 3.0  # tau of appendix F
# Kinds of task whose skills are executed whatever the score: they start lying and are judged
# by the pose they reach, while composition and fine-tuning optimise R_target, the tracking of
# the profile's velocities from a standing start (``docs/design.md``, "Modes by kind of task").
EXECUTED_KINDS: frozenset[TaskKind] = frozenset({"roll", "standup"})


@dataclass(frozen=True)
class Thresholds:
    """Appendix algorithm 2: execute when S >= ``execute``, compose when S >= ``compose``,
    fine-tune below (the paper's alpha_high = 0.9, alpha_low = 0.7)."""

    execute: float = 0.9
    compose: float = 0.7

    def __post_init__(self) -> None:
        if not 0.0 <= self.compose <= self.execute <= 1.0:
            raise ValueError("thresholds need 0 <= compose <= execute <= 1")

    def mode(self, score: float, kind: TaskKind | None = None) -> Mode:
        """The mode for a top ``score`` on an intent of ``kind`` (``EXECUTED_KINDS``: execute)."""
        if score >= self.execute or kind in EXECUTED_KINDS:
            return "execute"
        return "compose" if score >= self.compose else "finetune"


class Ranker(Protocol):
    skills: tuple[SkillInfo, ...]
    kinds: np.ndarray  # [N] each skill's ``SkillInfo.kind``, in the skills' order
    tasks: np.ndarray  # [N] each skill's task, in the skills' order

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S_env, S_task) [B, N] for raw environment [B, 3] and task [B, 11, 7] contexts."""
        ...

    def best(self, env: np.ndarray, task: np.ndarray, k: int, among: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``k`` skills (of the indices ``among`` only, ascending, when given) of largest
        S = S_task * S_env for one raw query, environment [3] and task [11, 7]: their indices,
        largest S first and ties in index order, and their S_env and S_task [k]."""
        ...


def best_by_scores(ranker: Ranker, env: np.ndarray, task: np.ndarray, k: int,
                   among: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``Ranker.best`` from every skill's scores (``top_k``)."""
    s_env, s_task = (s[0] for s in ranker.scores(env[None], task[None]))
    rows = top_k(s_env * s_task, k, among)
    return rows, s_env[rows], s_task[rows]


class EmbeddingRanker:
    """A trained embedding (RSG with TransH, or TransE) with its context scale, scored from
    its arrays (``GraphEmbedding.arrays()``)."""

    def __init__(self, arrays: EmbeddingArrays, scale: ContextScale,
                 skills: tuple[SkillInfo, ...]) -> None:
        if arrays.n_skills != len(skills):
            raise ValueError(f"{arrays.n_skills} skill vectors for {len(skills)} skills")
        self.arrays, self.scale, self.skills = arrays, scale, tuple(skills)
        self.kinds, self.tasks = kinds_of(self.skills), tasks_of(self.skills)

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.arrays.scores(self.scale.env(env), self.scale.task(task))

    def best(self, env: np.ndarray, task: np.ndarray, k: int, among: np.ndarray | None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``Ranker.best`` by ``EmbeddingArrays.best``'s bounded float32 scan."""
        return self.arrays.best(self.scale.env(env[None])[0],
                                self.scale.task(task[None]).reshape(-1), k, among)


class SimilarityRanker:
    """Appendix F's similarity-based method: ``s = exp(-tau kappa)`` with ``kappa`` the
    distance of the query to the centroid of the skill's contexts, normalised by the largest
    such distance over the data (``norm_c``). The paper prints ``exp(tau kappa)``; the sign
    is read as a typo, since the score must fall with the distance."""

    def __init__(self, contexts: GraphContexts, temperature: float = SBM_TEMPERATURE) -> None:
        self.skills, self.kinds = contexts.skills, kinds_of(contexts.skills)
        self.tasks = tasks_of(contexts.skills)
        self.scale = contexts.scale()
        self.env_centroids = self.scale.env(contexts.env).mean(axis=1)  # [N, 3]
        self.task_centroids = self.scale.task(contexts.task).mean(axis=1)  # [N, 77]
        self.env_max = _largest_distance(self.scale.env(contexts.env), self.env_centroids)
        self.task_max = _largest_distance(self.scale.task(contexts.task), self.task_centroids)
        self.temperature = temperature

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        def score(x: np.ndarray, centroids: np.ndarray, x_max: float) -> np.ndarray:
            dist = np.linalg.norm(x[:, None, :] - centroids[None], axis=-1)
            return np.exp(-self.temperature * np.minimum(dist / x_max, 1.0))

        return (score(self.scale.env(env), self.env_centroids, self.env_max),
                score(self.scale.task(task), self.task_centroids, self.task_max))

    best = best_by_scores


def _largest_distance(values: np.ndarray, centroids: np.ndarray) -> float:
    """Largest distance of any context [K, M, F] to any centroid [K, F], from
    ``|x - c|^2 = |x|^2 + |c|^2 - 2 x.c`` (one matrix product: 0.1 s for the shipped graph's
    34 000 task contexts, against 7 s for the differences themselves)."""
    flat = values.reshape(-1, values.shape[-1])
    squared = ((flat ** 2).sum(axis=1)[:, None] + (centroids ** 2).sum(axis=1)[None]
               - 2.0 * flat @ centroids.T)
    return float(np.sqrt(max(squared.max(), 0.0)))


class RankedSkill(BaseModel):
    skill: str
    task: str
    env_class: str
    score: float
    score_task: float
    score_env: float


class Inference(BaseModel):
    """The ranked skills for one query, the kind of task and the named task they were
    restricted to (None: not restricted so) and the mode the top score selects."""

    ranked: list[RankedSkill]
    mode: Mode
    kind: TaskKind | None = None
    task: str | None = None


def env_scores(ranker: Ranker, env: EnvQuery) -> np.ndarray:
    """S_env [N] of one environment query for every skill of the ranker."""
    env_x = np.array([[env.friction, env.flatness, env.slope_rad]])
    s_env, _ = ranker.scores(env_x, np.zeros((1, PROFILE_POINTS, TASK_FEATURES)))
    return s_env[0]


def named_task_query(ranker: Ranker, contexts: GraphContexts, task: str, env: EnvQuery
                     ) -> TaskQuery:
    """A named task's query as meant on ``env`` (``rsg.graph.data.named_task_profile``
    weighted by the ranker's own environment scores); ``contexts`` in the ranker's order."""
    if [s.id for s in contexts.skills] != [s.id for s in ranker.skills]:
        raise ValueError("the contexts are not the ranker's skills in its order")
    profile = named_task_profile(contexts, task, env_scores(ranker, env))
    return TaskQuery.from_array(profile, task)


def ranked_rows(ranker: Ranker, kind: TaskKind | None, task: str | None
                ) -> tuple[np.ndarray | None, TaskKind | None, str | None]:
    """The skills a query ranks (None: all of them) and the kind and task that restrict them:
    a named ``task``'s own skills where the ranker has any, else those of ``kind``, else all.
    A named task asks for its own motion (a crawl is not a trot that tracks its CoM speed,
    ``docs/design.md``, "A named task ranks its own skills"), as a kind asks for its kind."""
    if task is not None:
        own = np.flatnonzero(ranker.tasks == task)
        if len(own):
            return own, kind or cast(TaskKind, str(ranker.kinds[own[0]])), task
    if kind is not None:
        of_kind = np.flatnonzero(ranker.kinds == kind)
        if len(of_kind):
            return of_kind, kind, None
    return None, None, None


def infer(ranker: Ranker, env: EnvQuery, task: TaskQuery, k: int = 5,
          thresholds: Thresholds = Thresholds(), kind: TaskKind | None = None,
          named: str | None = None) -> Inference:
    """The top ``k`` skills for one query, with S = S_task * S_env and both factors.

    ``kind``: the intent's kind of task (a named task's, a free jump's); only skills of that
    kind are ranked, so a jump is never a walk that matches its CoM speed and a composite's
    parts all do the motion asked for (``SkillInfo.kind``; a kind no skill has ranks all).
    ``named``: the intent's named task; only its skills are ranked where the graph has any
    (``ranked_rows``)."""
    rows_among, kind, named = ranked_rows(ranker, kind, named)
    rows, s_env, s_task = ranker.best(np.array([env.friction, env.flatness, env.slope_rad]),
                                      task.array(), k, rows_among)
    ranked = [RankedSkill(skill=ranker.skills[i].id, task=ranker.skills[i].task,
                          env_class=ranker.skills[i].env_class, score=float(e * t),
                          score_task=float(t), score_env=float(e))
              for i, e, t in zip(rows, s_env, s_task, strict=True)]
    return Inference(ranked=ranked, mode=thresholds.mode(ranked[0].score, kind), kind=kind,
                     task=named)
