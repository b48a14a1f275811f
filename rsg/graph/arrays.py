"""The trained embedding as numpy arrays: the encoders' forward pass and the all-pairs scores
of ``GraphEmbedding.scores`` (the maths of ``rsg.graph.scoring``), in float64. Loading a
graph and answering a query need neither torch nor the model's module."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rsg.contexts import ENV_FEATURES, PROFILE_POINTS, TASK_FEATURES
from rsg.graph.config import EmbeddingConfig

Layers = tuple[tuple[np.ndarray, np.ndarray], ...]  # (weight [out, in], bias [out]) per layer


def state_shapes(n_skills: int, config: EmbeddingConfig) -> dict[str, tuple[int, ...]]:
    """The names and shapes of a ``GraphEmbedding``'s state for ``n_skills`` and ``config``
    (an encoder's Linear layers sit at every other index, ELU between them)."""
    shapes: dict[str, tuple[int, ...]] = {}
    for name, sizes in (("env_encoder", [ENV_FEATURES, *config.env_hidden, config.dim]),
                        ("task_encoder", [PROFILE_POINTS * TASK_FEATURES, *config.task_hidden,
                                          config.dim])):
        for i, (a, b) in enumerate(itertools.pairwise(sizes)):
            shapes[f"{name}.{2 * i}.weight"], shapes[f"{name}.{2 * i}.bias"] = (b, a), (b,)
    return {**shapes, "skills": (n_skills, config.dim),
            "normals": (2, config.normals, config.dim), "translations": (2, config.dim)}


def orthonormal(w: np.ndarray) -> np.ndarray:
    """[..., K, D] rows made orthonormal in Gram-Schmidt order, as ``rsg.graph.model``'s."""
    q, r = np.linalg.qr(np.swapaxes(w, -1, -2))
    signs = np.sign(np.diagonal(r, axis1=-2, axis2=-1))[..., None, :]
    return np.swapaxes(q * signs, -1, -2)


@dataclass(frozen=True)
class EmbeddingArrays:
    """Encoders, skill vectors [N, D] and relations: normals [2, K, D] (orthonormal rows;
    None for TransE) and translations [2, D]."""

    env_layers: Layers
    task_layers: Layers
    skills: np.ndarray
    normals: np.ndarray | None
    translations: np.ndarray
    lam: float

    @classmethod
    def from_state(cls, state: Mapping[str, np.ndarray], config: EmbeddingConfig,
                   n_skills: int) -> EmbeddingArrays:
        """From a ``GraphEmbedding``'s state as numpy arrays; a state of other names or
        shapes than ``config`` and ``n_skills`` make is refused (ValueError)."""
        expected = state_shapes(n_skills, config)
        if set(state) != set(expected):
            raise ValueError(f"tensors {sorted(set(state) ^ set(expected))} missing or extra")
        wrong = [f"{k} {state[k].shape} not {s}" for k, s in expected.items()
                 if state[k].shape != s]
        if wrong:
            raise ValueError(f"shapes {', '.join(wrong)}")
        f64 = {k: np.asarray(v, dtype=np.float64) for k, v in state.items()}

        def layers(name: str) -> Layers:
            count = sum(k.startswith(f"{name}.") for k in f64) // 2
            return tuple((f64[f"{name}.{2 * i}.weight"], f64[f"{name}.{2 * i}.bias"])
                         for i in range(count))

        return cls(layers("env_encoder"), layers("task_encoder"), f64["skills"],
                   orthonormal(f64["normals"]) if config.transh else None,
                   f64["translations"], config.lam)

    @property
    def n_skills(self) -> int:
        return self.skills.shape[0]

    @cached_property
    def _tails(self) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """Per relation: the skill vectors projected [N, D] and their squared norms [N]."""
        tails = tuple(self._perp(self.skills, r) for r in range(2))
        return tuple((t, (t * t).sum(-1)) for t in tails)

    def _perp(self, x: np.ndarray, r: int) -> np.ndarray:
        if self.normals is None:
            return x
        w = self.normals[r]
        return x - (x @ w.T) @ w

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S_env, S_task) [B, N] for normalised environments [B, 3] and task profiles
        [B, 77]: ``exp(-lambda ||h_perp + d_r - t_perp||)`` of every query with every skill."""
        return (self._all_pairs(_forward(self.env_layers, env), 0),
                self._all_pairs(_forward(self.task_layers, task), 1))

    def _all_pairs(self, heads: np.ndarray, r: int) -> np.ndarray:
        h = self._perp(heads, r) + self.translations[r]
        tails, tail_sq = self._tails[r]
        squared = (h * h).sum(-1)[:, None] + tail_sq[None] - 2.0 * (h @ tails.T)
        return np.exp(-self.lam * np.sqrt(np.maximum(squared, 0.0)))


def _forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """An MLP of ``rsg.graph.model.mlp``: Linear layers with ELU between them."""
    x = np.asarray(x, dtype=np.float64)
    for i, (weight, bias) in enumerate(layers):
        x = x @ weight.T + bias
        if i < len(layers) - 1:
            x = np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))
    return x
