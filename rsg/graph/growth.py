"""Fitting one skill's vector with everything else fixed: where a new or rebuilt skill's
contexts land, the fit of eq. (7), and a learned skill's fit on the queries it answers
(``TrainedGraph.grow`` and ``refit``)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from rsg.contexts import ContextScale, EnvQuery, TaskQuery
from rsg.graph.config import ENV_TO_SKILL, TASK_TO_SKILL, TrainConfig
from rsg.graph.data import GraphContexts
from rsg.graph.model import GraphEmbedding
from rsg.graph.scoring import project
from rsg.graph.training import Tensors, optimise

ANCHOR_STEPS = 200  # Adam steps fitting a learned skill's vector on the queries it answers


def start_vector(model: GraphEmbedding, scale: ContextScale, env: np.ndarray,
                 task: np.ndarray) -> torch.Tensor:
    """Where a skill's contexts land, both relations' ``mean(h_perp) + d`` averaged [D]."""
    with torch.no_grad():
        e = model.encode_env(torch.as_tensor(scale.env(env), dtype=torch.float32))
        t = model.encode_task(torch.as_tensor(scale.task(task), dtype=torch.float32))
        return torch.stack([_landing(model, e, 0), _landing(model, t, 1)]).mean(0)


def fit_vector(model: GraphEmbedding, contexts: GraphContexts, scale: ContextScale,
               config: TrainConfig, index: int, steps: int) -> None:
    """Fit skill ``index``'s vector with the loss of eq. (7), all else fixed."""
    data = Tensors.of(contexts, scale)
    free = torch.zeros(model.n_skills, 1)
    free[index] = 1.0
    handle = model.skills.register_hook(lambda g: g * free)
    try:
        optimise(model, data, config, np.asarray(scale.env_max), progress=False,
                 parameters=[model.skills], steps=steps, focus=index)
    finally:
        handle.remove()


def anchor_vector(model: GraphEmbedding, scale: ContextScale, lr: float,
                  answers: Sequence[tuple[EnvQuery, TaskQuery]],
                  steps: int = ANCHOR_STEPS) -> None:
    """Fit the last skill's vector alone on the mean ``(1 - S)^2``, S = S_env S_task of
    section 3.4, over the queries it answers (Adam at the graph's learning rate ``lr``)."""
    env = np.array([[e.friction, e.flatness, e.slope_rad] for e, _ in answers])
    task = np.stack([t.array() for _, t in answers])
    with torch.no_grad():
        heads = (model.encode_env(torch.as_tensor(scale.env(env), dtype=torch.float32)),
                 model.encode_task(torch.as_tensor(scale.task(task), dtype=torch.float32)))
    vector = model.skills[-1].detach().clone().requires_grad_(True)
    opt = torch.optim.Adam([vector], lr=lr)
    for _ in range(steps):
        tails = vector.expand(len(answers), -1)
        score = (model.score(heads[0], ENV_TO_SKILL, tails)
                 * model.score(heads[1], TASK_TO_SKILL, tails))
        loss = ((1.0 - score) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        model.skills[-1] = vector.detach()


def _landing(model: GraphEmbedding, heads: torch.Tensor, r: int) -> torch.Tensor:
    """Where a relation carries its heads on average: ``mean(h_perp) + d_r`` [D]."""
    w, d = model.relation(r)
    return (heads if w is None else project(heads, w)).mean(0) + d
