"""The k largest of N values in O(N), in the order of a stable sort: what every ranking of
skills returns (``rsg.graph.inference``, ``rsg.graph.arrays``)."""

from __future__ import annotations

import numpy as np

TOP_K_SAMPLE = 1024  # values sampled to bound the k-th largest (``top_k``)


def top_k(values: np.ndarray, k: int, among: np.ndarray | None = None) -> np.ndarray:
    """The indices of the ``k`` largest ``values`` [N] (of the indices ``among`` only, in
    ascending order, when given), largest first and ties in index order: the first k of a
    stable ``argsort(-values)``, in O(N). The k-th largest of a sample of about
    ``TOP_K_SAMPLE`` values bounds the k-th largest of all from below, so one comparison
    leaves a few candidates that hold every one of the k, and only those are partitioned."""
    v = values if among is None else values[among]
    if len(v) > k:
        keep = np.flatnonzero(v >= _kth_largest(v[::max(1, len(v) // TOP_K_SAMPLE)], k))
        keep = keep[v[keep] >= _kth_largest(v[keep], k)]
    else:
        keep = np.arange(len(v))
    keep = keep[np.argsort(-v[keep], kind="stable")[:k]]
    return keep if among is None else among[keep]


def _kth_largest(values: np.ndarray, k: int) -> float:
    """The k-th largest of ``values`` (the smallest when there are fewer than k)."""
    at = max(len(values) - k, 0)
    return float(np.partition(values, at)[at])
