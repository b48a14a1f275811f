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
from rsg.graph.topk import top_k

Layers = tuple[tuple[np.ndarray, np.ndarray], ...]  # (weight [out, in], bias [out]) per layer
# Skills from which one query's top k scans in float32 first (``EmbeddingArrays.best``): at
# 340 the float64 scan took 0.19 ms a query, the bounded float32 one 0.25
FLOAT32_SCAN_FROM = 4096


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
    def _scan(self) -> _Scan:
        """What every query scans, prepared once (``_Scan``)."""
        folded, shifts, tail_rows = [], [], []
        for r, layers in enumerate((self.env_layers, self.task_layers)):
            w = self.normals[r] if self.normals is not None else self.skills[:0]
            p = np.eye(self.skills.shape[1]) - w.T @ w
            d = self.translations[r]
            weight, bias = layers[-1]
            folded.append((*layers[:-1], (p @ weight, p @ bias + d)))
            shifts.append(-(d @ w.T) @ w)
            tails = self.skills @ p
            tail_rows.append((tails * tails).sum(-1))
        tail_sq = np.stack(tail_rows, axis=1)
        return _Scan(folded[0], folded[1], np.stack(shifts), np.ascontiguousarray(self.skills),
                     tail_sq, self.skills.astype(np.float32), tail_sq.astype(np.float32),
                     float(np.sqrt((self.skills * self.skills).sum(-1).max(initial=0.0))),
                     np.sqrt(tail_sq.max(axis=0, initial=0.0)))

    def _heads(self, env: np.ndarray, task: np.ndarray) -> np.ndarray:
        """Both relations' heads [B_env + B_task, D] (``_Scan``)."""
        scan = self._scan
        return np.concatenate([_forward(scan.env_layers, env), _forward(scan.task_layers, task)])

    def best(self, env: np.ndarray, task: np.ndarray, k: int, among: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``k`` skills (of the indices ``among``, ascending and not empty, when given)
        of largest ``S = S_env S_task`` for one normalised query, env [3] and task [77]: their
        indices (largest first, ties in index order) and their S_env and S_task [k], as
        ``scores``.

        S falls with the sum of the two distances, so the skills are ranked by that sum.
        A float32 scan gives every sum to within ``2 delta`` (``delta = sum_r delta_r``,
        ``delta_r = sqrt(E_r)``, ``E_r`` a bound on the float32 error of the expanded square
        of relation r, and ``|sqrt(a) - sqrt(b)| <= sqrt(|a - b|)``). Every one of the true k
        lies within ``2 delta`` of the float32 k-th smallest sum, and only those candidates
        are measured again in float64 from the differences (the definition). At 10^5 skills
        this reads 19 MB once instead of 38. Below ``FLOAT32_SCAN_FROM`` skills the float64
        scan of ``scores`` is the quicker."""
        if self.n_skills < FLOAT32_SCAN_FROM:
            s_env, s_task = (s[0] for s in self.scores(env[None], task[None]))
            rows = top_k(s_env * s_task, k, among)
            return rows, s_env[rows], s_task[rows]
        scan = self._scan
        heads = self._heads(env[None], task[None])  # [2, D]
        q = -2.0 * (heads + scan.shifts)
        distances = scan.skills32 @ q.T.astype(np.float32)  # [N, 2], squared first
        distances += scan.tail_sq32
        distances += (heads * heads).sum(-1).astype(np.float32)
        np.sqrt(np.maximum(distances, 0.0, out=distances), out=distances)
        sums = distances[:, 0] + distances[:, 1]
        rows = np.arange(self.n_skills) if among is None else among
        sums = sums if among is None else sums[among]
        # gamma bounds the relative error of a float32 dot product of D terms and the
        # rounding of its inputs (2 D + 8 units of 2^-24, twice over)
        gamma = (2 * q.shape[1] + 8) * 2.0 ** -23
        sizes = (np.linalg.norm(heads, axis=-1) + scan.tail_max) ** 2 + (
            np.linalg.norm(q, axis=-1) * scan.skill_max)
        margin = 2.0 * np.sqrt(gamma * sizes).sum()
        kth = sums[top_k(-sums, k)[-1]]
        candidates = rows[sums <= kth + margin]
        s_env, s_task = self._exact(heads, candidates)
        order = np.argsort(-(s_env * s_task), kind="stable")[:k]
        return candidates[order], s_env[order], s_task[order]

    def _exact(self, heads: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """S_env and S_task [R] of one query's ``heads`` [2, D] for the skills ``rows``,
        ``exp(-lambda |h_r - P_r t|)`` from the differences."""
        t = self.skills[rows]
        out = []
        for r in range(2):
            tails = t if self.normals is None else t - (t @ self.normals[r].T) @ self.normals[r]
            out.append(np.exp(-self.lam * np.linalg.norm(heads[r] - tails, axis=-1)))
        return out[0], out[1]

    def scores(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S_env, S_task) [B, N] for normalised environments [B, 3] and task profiles
        [B, 77]: ``exp(-lambda ||h_perp + d_r - t_perp||)`` of every query with every skill,
        both relations' heads against the skill vectors in one matrix product."""
        scan = self._scan
        heads = self._heads(env, task)
        b = len(heads) - len(task)
        squared = scan.skills @ (-2.0 * (heads + np.repeat(scan.shifts, [b, len(task)], 0))).T
        squared[:, :b] += scan.tail_sq[:, :1]
        squared[:, b:] += scan.tail_sq[:, 1:]
        squared += (heads * heads).sum(-1)
        np.sqrt(np.maximum(squared, 0.0, out=squared), out=squared)
        scores = np.exp(np.multiply(squared, -self.lam, out=squared), out=squared)
        return scores[:, :b].T, scores[:, b:].T


@dataclass(frozen=True)
class _Scan:
    """A query's side of the scores folded into its encoders, so that both relations' heads
    dot the raw skill vectors in one scan. Relation r projects with the symmetric, idempotent
    ``P_r = I - W_r^T W_r`` (I for TransE); a head is ``h = P_r e + d_r`` with e the encoder's
    output, and its squared distance to skill t is
    ``|h - P_r t|^2 = |h|^2 + |P_r t|^2 - 2 (h + shift_r) . t``, ``shift_r = P_r d_r - d_r``."""

    env_layers: Layers  # the encoders with P_r and d_r folded into their last layer
    task_layers: Layers
    shifts: np.ndarray  # [2, D]
    skills: np.ndarray  # [N, D], contiguous
    tail_sq: np.ndarray  # [N, 2]: |P_r t|^2 per skill and relation
    skills32: np.ndarray  # the same in float32, for ``EmbeddingArrays.best``'s bound
    tail_sq32: np.ndarray
    skill_max: float  # the largest |t|
    tail_max: np.ndarray  # [2]: the largest |P_r t| per relation


def _forward(layers: Layers, x: np.ndarray) -> np.ndarray:
    """An MLP of ``rsg.graph.model.mlp``: Linear layers with ELU between them."""
    x = np.asarray(x, dtype=np.float64)
    for i, (weight, bias) in enumerate(layers):
        x = x @ weight.T
        x += bias
        if i < len(layers) - 1:  # ELU: max(x, 0) + expm1(min(x, 0))
            negative = np.expm1(np.minimum(x, 0.0))
            x = np.maximum(x, 0.0, out=x)
            x += negative
    return x
