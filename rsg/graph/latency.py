"""Query latency of skill inference against the number of skills (the paper's O(cN)).

For each size the embedding is a fresh model with that many skill vectors (scores do not
depend on training): one query at a time through ``infer`` (encode, score all skills, rank),
and a batch of queries scored in one call, per query.
"""

from __future__ import annotations

import time

import numpy as np

from rsg.contexts import ContextScale, EnvQuery, TaskQuery, constant_profile
from rsg.graph.data import SkillInfo
from rsg.graph.inference import EmbeddingRanker, Ranker, infer
from rsg.graph.model import GraphEmbedding

DEFAULT_SCALE = ContextScale(env_max=(1.5, 25.4, 0.4), speed_max=2.0, yaw_rate_max=4.0)


def synthetic_ranker(n_skills: int, scale: ContextScale = DEFAULT_SCALE) -> EmbeddingRanker:
    skills = tuple(SkillInfo(f"s{i}", "Forward Walking", "Indoor Floor")
                   for i in range(n_skills))
    return EmbeddingRanker(GraphEmbedding(n_skills).arrays(), scale, skills)


def time_queries(ranker: Ranker, queries: int = 200, batch: int = 256) -> tuple[float, float]:
    """(ms per single query through ``infer``, ms per query scored in batches of ``batch``)."""
    rng = np.random.default_rng(0)
    envs = [EnvQuery(friction=rng.uniform(0.1, 1.4), flatness=rng.uniform(0, 10),
                     slope_rad=rng.uniform(-0.3, 0.3)) for _ in range(queries)]
    task = TaskQuery.from_array(constant_profile(0.6, 0.0, 0.0))
    infer(ranker, envs[0], task)  # warm-up
    start = time.perf_counter()
    for env in envs:
        infer(ranker, env, task)
    single = (time.perf_counter() - start) / queries
    env_x = np.array([[e.friction, e.flatness, e.slope_rad] for e in envs[:1]] * batch)
    task_x = np.repeat(task.array()[None], batch, axis=0)
    start = time.perf_counter()
    repeats = max(1, queries // batch)
    for _ in range(repeats):
        s_env, s_task = ranker.scores(env_x, task_x)
        np.argpartition(-(s_env * s_task), min(4, s_env.shape[1] - 1), axis=1)
    batched = (time.perf_counter() - start) / (repeats * batch)
    return 1e3 * single, 1e3 * batched


def run(shipped: Ranker | None = None, sizes: tuple[int, ...] = (10_000, 100_000)) -> dict:
    """Latency for the shipped graph (when given) and synthetic graphs of ``sizes``."""
    rankers = ([shipped] if shipped is not None else []) + [synthetic_ranker(n) for n in sizes]
    out: dict[str, list] = {"n_skills": [], "ms_per_query": [], "ms_per_query_batched": []}
    for ranker in rankers:
        single, batched = time_queries(ranker, queries=200 if len(ranker.skills) < 50_000 else 40)
        out["n_skills"].append(len(ranker.skills))
        out["ms_per_query"].append(round(single, 4))
        out["ms_per_query_batched"].append(round(batched, 4))
    return out
