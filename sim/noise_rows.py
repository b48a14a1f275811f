"""Per-robot streams of uniform noise, one row a step, drawn from each robot's own generator
in blocks of steps.

``numpy.random.Generator.uniform`` fills its output in order, so ``rows`` rows drawn at once
are the numbers of ``rows`` draws of one row each, in the same order: a robot's noise still
depends on its seed alone, and a batch of N robots makes one generator call per robot every
``rows`` steps instead of N calls every step (the height scan's noise, drawn robot by robot,
was 3 % of a 64-robot batch's step).
"""

from __future__ import annotations

import numpy as np


class UniformRows:
    """N streams of rows [width] uniform on [low, high), each from its own generator."""

    def __init__(self, n: int, width: int, low: float, high: float, rows: int = 64):
        self.low, self.high, self.rows = low, high, rows
        self.rngs = [np.random.default_rng(0) for _ in range(n)]
        self._block = np.zeros((n, rows, width))
        self._next = np.full(n, rows)  # the row each stream gives next; ``rows``: draw a block
        self._streams = np.arange(n)

    def reseed(self, i: int, seed: int | np.integer) -> None:
        """Restart stream ``i`` from a generator seeded with ``seed``."""
        self.rngs[i] = np.random.default_rng(seed)
        self._next[i] = self.rows

    def draw(self) -> np.ndarray:
        """The next row of every stream, [N, width]."""
        due = self._next == self.rows
        if due.any():
            for i in np.flatnonzero(due):
                self._block[i] = self.rngs[i].uniform(self.low, self.high,
                                                      self._block.shape[1:])
            self._next[due] = 0
        out = self._block[self._streams, self._next]
        self._next += 1
        return out
