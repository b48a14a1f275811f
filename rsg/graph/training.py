"""Training the embedding on the graph's facts with the loss of eq. (7) (appendix algorithm 1).

Each step samples a minibatch of environment and task facts, their soft and wrong-form
partners (``rsg.graph.triples``), and minimises
``L = w_pos (S_pos - 1)^2 + S_neg^2 + w_soft,r max(0, S_soft - 1 + delta) + C (TransH
constraints)`` (the paper's weights are 1; ``TrainConfig`` holds this project's, the soft
one per relation r) with Adam;
the relation normals are renormalised after every step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
from rich.progress import Progress

from rsg.contexts import ContextScale
from rsg.graph.config import ENV_TO_SKILL, TASK_TO_SKILL, TrainConfig
from rsg.graph.data import GraphContexts
from rsg.graph.model import GraphEmbedding, orthonormal
from rsg.graph.scoring import contrastive_loss, transh_constraints
from rsg.graph.triples import ContextArrays, sample_triples


@dataclass
class Tensors:
    """Normalised contexts as tensors, with their triple index structure."""

    env: torch.Tensor  # [Me, 3]
    task: torch.Tensor  # [Mt, 77]
    env_arrays: ContextArrays
    task_arrays: ContextArrays

    @classmethod
    def of(cls, contexts: GraphContexts, scale: ContextScale) -> Tensors:
        env_arrays, task_arrays = contexts.env_arrays(), contexts.task_arrays()
        return cls(torch.as_tensor(scale.env(env_arrays.values), dtype=torch.float32),
                   torch.as_tensor(scale.task(task_arrays.values), dtype=torch.float32),
                   env_arrays, task_arrays)


def step_loss(model: GraphEmbedding, data: Tensors, rng: np.random.Generator,
              config: TrainConfig, env_max: np.ndarray, focus: int | None = None
              ) -> dict[str, torch.Tensor]:
    """The loss terms of one minibatch (half of it the ``focus`` skill's facts if given)."""
    be = sample_triples(data.env_arrays, config.batch, rng, config.delta_scale_env, True,
                        env_max, focus, env_draws=config.env_soft_draws)
    bt = sample_triples(data.task_arrays, config.batch, rng, config.delta_scale_task, False,
                        focus=focus)
    e_pos, e_soft, e_other = (model.encode_env(data.env[torch.as_tensor(i)])
                              for i in (be.pos, be.soft, be.other))
    t_pos, t_soft, t_other = (model.encode_task(data.task[torch.as_tensor(i)])
                              for i in (bt.pos, bt.soft, bt.other))
    s_e, s_t = model.skills[torch.as_tensor(be.skill)], model.skills[torch.as_tensor(bt.skill)]
    s_pos = torch.cat([model.score(e_pos, ENV_TO_SKILL, s_e),
                       model.score(t_pos, TASK_TO_SKILL, s_t)])
    s_soft = torch.cat([model.score(e_soft, ENV_TO_SKILL, s_e),
                        model.score(t_soft, TASK_TO_SKILL, s_t)])
    delta = torch.as_tensor(np.concatenate([be.delta, bt.delta]), dtype=torch.float32)
    soft_weight = torch.cat([torch.full((len(be.delta),), config.soft_weight_env),
                             torch.full((len(bt.delta),), config.soft_weight_task)])
    s_neg = torch.cat([model.score(e_pos, ENV_TO_SKILL, e_other),
                       model.score(t_pos, TASK_TO_SKILL, t_other),
                       model.score(e_pos, TASK_TO_SKILL, s_e),
                       model.score(t_pos, ENV_TO_SKILL, s_t)])
    terms = contrastive_loss(s_pos, s_neg, s_soft, delta, soft_weight)
    terms["positive"] = config.positive_weight * terms["positive"]
    entities = torch.cat([model.skills, e_pos, t_pos])
    aux = transh_constraints(entities, orthonormal(model.normals), model.translations)
    return {**terms, **{k: config.constraint_weight * v for k, v in aux.items()}}


def train_embedding(contexts: GraphContexts, config: TrainConfig = TrainConfig(),
                    progress: bool = True) -> tuple[GraphEmbedding, ContextScale, list[dict]]:
    """Train a fresh embedding on ``contexts``; returns (model, scale, loss history)."""
    scale = contexts.scale()
    data = Tensors.of(contexts, scale)
    model = GraphEmbedding(len(contexts.skills), config.embedding, config.seed)
    history = optimise(model, data, config, np.asarray(scale.env_max), progress)
    return model, scale, history


def optimise(model: GraphEmbedding, data: Tensors, config: TrainConfig, env_max: np.ndarray,
             progress: bool = True, parameters: list[torch.nn.Parameter] | None = None,
             steps: int | None = None, focus: int | None = None) -> list[dict]:
    """Adam with a cosine learning-rate decay on the loss of eq. (7) (all parameters, or
    only ``parameters``; minibatches half made of the ``focus`` skill's facts if given)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    parameters = parameters or list(model.parameters())
    # re-orthonormalising normals that are not trained would still move them by rounding
    renormalise = any(p is model.normals for p in parameters)
    opt = torch.optim.Adam(parameters, lr=config.lr)
    steps = steps or config.steps
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=config.lr / 30)
    history = []
    with Progress(disable=not progress) as bar:
        job = bar.add_task("training the graph", total=steps)
        for step in range(steps):
            terms = step_loss(model, data, rng, config, env_max, focus)
            loss = cast(torch.Tensor, sum(terms.values()))  # the terms are not empty
            opt.zero_grad()
            loss.backward()
            opt.step()
            schedule.step()
            if renormalise:
                model.normalise_()
            if step % 50 == 0 or step == steps - 1:
                history.append({"step": step, "loss": float(loss.detach()),
                                **{k: float(v.detach()) for k, v in terms.items()}})
                bar.update(job, completed=step + 1,
                           description=f"training the graph (loss {float(loss.detach()):.4f})")
    return history
