"""The training triples of section 3.3, sampled as index arrays into the contexts.

Per positive fact (c, r, s) of a minibatch:

* positive: the fact itself, ``(e, r_es, s)`` or ``(t, r_ts, s)``;
* soft: the head replaced by a context of another class (another environment class for
  r_es, another task for r_ts), ``(c_new, r, s)``, with margin ``delta = min(1, scale *
  kappa(c_o, c_new) / kappa_max)`` (eqs. 5-6; kappa_max is 1 for environments, 22 for tasks).
  Which other context the paper leaves open: a task head is drawn uniformly, an environment
  head is the nearest (smallest kappa) of ``env_draws`` drawn so (one: uniform);
* negative, the four wrong-form triples: ``(e, r_es, e')``, ``(t, r_ts, t')``,
  ``(e, r_ts, s)``, ``(t, r_es, s)`` with e', t' random contexts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rsg.contexts import PROFILE_POINTS, kappa_env, kappa_task

KAPPA_TASK_MAX = 2.0 * PROFILE_POINTS  # both sums of eq. (6) are at most 2 per point


@dataclass(frozen=True)
class ContextArrays:
    """Contexts of one relation: rows, the skill each belongs to, and that skill's class."""

    values: np.ndarray  # [M, ...] raw contexts
    skill: np.ndarray  # [M] skill index
    label: np.ndarray  # [M] class index (env class or task) of the skill

    def __len__(self) -> int:
        return len(self.skill)

    @cached_property
    def _by_label(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rows sorted by label, count per label, offset of each label in that order)."""
        counts = np.bincount(self.label)
        return (np.argsort(self.label, kind="stable"), counts,
                np.concatenate([[0], np.cumsum(counts)[:-1]]))

    def rows_of_other_classes(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """For each row, a uniformly drawn row of another (non-empty) class."""
        order, counts, offsets = self._by_label
        present = np.flatnonzero(counts)
        if len(present) < 2:
            raise ValueError("soft triples need contexts of at least two classes")
        own = np.searchsorted(present, self.label[rows])
        other = present[(own + rng.integers(1, len(present), size=len(rows))) % len(present)]
        pick = (rng.random(len(rows)) * counts[other]).astype(np.int64)
        return order[offsets[other] + pick]


@dataclass(frozen=True)
class TripleBatch:
    """Index arrays of one minibatch for one relation's positives (B each)."""

    pos: np.ndarray  # context rows of the positive facts
    skill: np.ndarray  # their skills
    soft: np.ndarray  # rows of other classes' contexts (soft heads)
    delta: np.ndarray  # soft margins in [0, 1]
    other: np.ndarray  # random rows of the same relation (wrong-form tails)


def sample_triples(contexts: ContextArrays, batch: int, rng: np.random.Generator,
                   delta_scale: float, env: bool, env_max: np.ndarray | None = None,
                   focus: int | None = None, env_draws: int = 1) -> TripleBatch:
    """One minibatch of ``batch`` facts of a relation and their soft and negative partners
    (``env_draws``: module docstring); with ``focus`` (a skill index) half the facts are that
    skill's (growth)."""
    pos = rng.integers(0, len(contexts), size=batch)
    if focus is not None:
        own = np.flatnonzero(contexts.skill == focus)
        half = rng.random(batch) < 0.5
        pos[half] = own[rng.integers(0, len(own), size=int(half.sum()))]
    soft = contexts.rows_of_other_classes(pos, rng)
    if env:
        assert env_max is not None, "environment triples need env_max"
        kappa = kappa_env(contexts.values[pos], contexts.values[soft], env_max)
        for _ in range(env_draws - 1):  # the nearest of ``env_draws`` other-class heads
            again = contexts.rows_of_other_classes(pos, rng)
            kappa_again = kappa_env(contexts.values[pos], contexts.values[again], env_max)
            closer = kappa_again < kappa
            soft[closer], kappa[closer] = again[closer], kappa_again[closer]
    else:
        kappa = kappa_task(contexts.values[pos], contexts.values[soft]) / KAPPA_TASK_MAX
    return TripleBatch(pos=pos, skill=contexts.skill[pos], soft=soft,
                       delta=np.minimum(1.0, delta_scale * kappa),
                       other=rng.integers(0, len(contexts), size=batch))
