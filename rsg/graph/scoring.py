"""The maths of the embedding as pure, shape-documented torch functions (section 3.3).

TransH (Wang et al. 2014): a relation r has a unit normal ``w_r`` and a translation ``d_r``
on its hyperplane; entities are projected on the hyperplane, ``x_perp = x - (w_r^T x) w_r``,
and a triple (h, r, t) is plausible when ``h_perp + d_r ~ t_perp``. The score is
``S = exp(-lambda ||h_perp + d_r - t_perp||)`` with lambda = 3 (the paper's value). TransE is
the same without the projection.

A relation may also have K orthonormal normals ``W_r`` [K, D] (K = 1 is TransH): the
projection ``x_perp = x - W_r^T W_r x`` then removes K directions instead of one. With one
normal per relation, a skill vector that scores high with its task's contexts and with its
environment's must hold its task on the environment relation's normal and its environment
on the task relation's: one axis for 31 tasks and one for 12 classes.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rsg.graph.config import LAMBDA


def project(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """[..., D] entities on the hyperplane of unit normal ``w`` [D], or on the subspace
    orthogonal to the orthonormal rows of ``w`` [K, D]."""
    w = w.reshape(-1, w.shape[-1])
    return x - (x @ w.T) @ w


def translate(x: torch.Tensor, w: torch.Tensor | None, d: torch.Tensor) -> torch.Tensor:
    """The head's side of a triple: ``x_perp + d`` (TransE when ``w`` is None)."""
    return (x if w is None else project(x, w)) + d


def triple_score(head: torch.Tensor, tail: torch.Tensor, w: torch.Tensor | None,
                 d: torch.Tensor, lam: float = LAMBDA) -> torch.Tensor:
    """Scores [B] of B triples: heads and tails [B, D], relation ``w``, ``d`` [B, D] or [D]."""
    tail = tail if w is None else project(tail, w)
    return torch.exp(-lam * torch.linalg.vector_norm(translate(head, w, d) - tail, dim=-1))


def all_pairs_score(heads: torch.Tensor, tails: torch.Tensor, w: torch.Tensor | None,
                    d: torch.Tensor, lam: float = LAMBDA) -> torch.Tensor:
    """Scores [B, N] of every head [B, D] with every tail [N, D] under one relation (w, d
    [D]): one distance matrix, so inference is O(B N D) in a single call."""
    tails = tails if w is None else project(tails, w)
    return torch.exp(-lam * torch.cdist(translate(heads, w, d), tails))


def contrastive_loss(s_pos: torch.Tensor, s_neg: torch.Tensor, s_soft: torch.Tensor,
                     delta: torch.Tensor, soft_weight: torch.Tensor | None = None
                     ) -> dict[str, torch.Tensor]:
    """Eq. (7) term by term, each a mean over its triples: ``(S_pos - 1)^2``, ``S_neg^2``,
    ``w max(0, S_soft - 1 + delta)`` with ``w`` [B] each soft triple's weight (None: 1)."""
    soft = F.relu(s_soft - 1.0 + delta)
    return {"positive": ((s_pos - 1.0) ** 2).mean(), "negative": (s_neg ** 2).mean(),
            "soft": (soft if soft_weight is None else soft_weight * soft).mean()}


def transh_constraints(entities: torch.Tensor, w: torch.Tensor, d: torch.Tensor,
                       epsilon: float = 1e-3) -> dict[str, torch.Tensor]:
    """TransH's soft constraints (its eq. 4): entity norms at most 1,
    ``sum [||e||^2 - 1]_+`` (mean here), and translations on the hyperplanes,
    ``sum_r [||W_r d_r||^2 / ||d_r||^2 - eps^2]_+`` for ``w`` [R, K, D] (or [R, D]) and
    ``d`` [R, D]."""
    scale = F.relu((entities ** 2).sum(-1) - 1.0).mean()
    w = w.reshape(d.shape[0], -1, d.shape[-1])
    along = (torch.einsum("rkd,rd->rk", w, d) ** 2).sum(-1)
    orthogonal = F.relu(along / (d ** 2).sum(-1).clamp_min(1e-12) - epsilon ** 2).sum()
    return {"scale": scale, "orthogonal": orthogonal}
