"""Searching the composite's ``x`` (weights and bias) on the episode return: Bayesian
optimisation (appendix B and the hyperparameter table) or CMA-ES, one budget interface.

BO: a Gaussian process with constant mean 0 and a squared-exponential kernel
``k(x, x') = sigma_f^2 exp(-||x - x'||^2 / (2 l^2))``, sigma_f = 2, l = 1, noise standard
deviation 1e-4, all fixed (scikit-learn's ``GaussianProcessRegressor`` with ``optimizer=None``);
the returns are standardised before fitting (the zero mean and unit-scale kernel are stated
for them). The next point maximises the upper confidence bound ``mu + beta sigma`` over random
candidates: uniform ones and Gaussian steps around the best so far. With ``batch`` > 1 a round
picks that many points, evaluated in one batched episode: after each pick the GP is refitted
with the pick's predicted mean as if observed (the "kriging believer" of Ginsbourger et al.,
2010), which shrinks sigma there, so the next pick goes elsewhere.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import cma
import numpy as np

Objective = Callable[[np.ndarray], np.ndarray]  # [C, P] candidates -> [C] returns
Method = Literal["bo", "cmaes"]

SIGMA_F = 2.0
LENGTH_SCALE = 1.0
NOISE_SD = 1e-4


@dataclass(frozen=True)
class ComposeConfig:
    evaluations: int = 50  # episodes (candidates) in all, the start included
    beta: float = 2.0  # UCB exploration weight
    candidates: int = 2000  # acquisition samples per step
    local_sd: float = 0.1  # spread of the local candidates around the best
    batch: int = 1  # BO points per round, evaluated in one call
    cmaes_sigma0: float = 0.15
    seed: int = 0


@dataclass
class ComposeResult:
    best_x: np.ndarray
    best_return: float
    returns: list[float] = field(default_factory=list)  # per evaluation, in order

    @property
    def best_so_far(self) -> np.ndarray:
        return np.maximum.accumulate(np.asarray(self.returns))


def gaussian_process():
    """The GP of the appendix table, hyperparameters fixed."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    kernel = ConstantKernel(SIGMA_F ** 2, "fixed") * RBF(LENGTH_SCALE, "fixed")
    return GaussianProcessRegressor(kernel=kernel, alpha=NOISE_SD ** 2, optimizer=None,
                                    normalize_y=True)


def _starts(x0: np.ndarray, objective: Objective) -> tuple[list[np.ndarray], list[float]]:
    """The start [P] or starts [S, P], evaluated in one call."""
    starts = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    return list(starts), [float(y) for y in objective(starts)]


def bayesian_optimisation(objective: Objective, x0: np.ndarray,
                          config: ComposeConfig = ComposeConfig()) -> ComposeResult:
    """BO from ``x0`` (a start [P] or starts [S, P], evaluated first) for
    ``config.evaluations`` evaluations in [0, 1]^P, ``config.batch`` per call."""
    if config.batch < 1:
        raise ValueError(f"a BO round picks at least one point, not batch={config.batch}")
    rng = np.random.default_rng(config.seed)
    xs, ys = _starts(x0, objective)
    while len(ys) < config.evaluations:
        picks = _ucb_picks(xs, ys, min(config.batch, config.evaluations - len(ys)), rng,
                           config)
        xs += list(picks)
        ys += [float(y) for y in objective(picks)]
    k = int(np.argmax(ys))
    return ComposeResult(xs[k], ys[k], ys)


def _ucb_picks(xs: list[np.ndarray], ys: list[float], n: int, rng: np.random.Generator,
               config: ComposeConfig) -> np.ndarray:
    """[n, P] UCB maxima over random candidates, each refitting the GP with the picks before
    it believed at their predicted mean (module docstring)."""
    gp = gaussian_process()
    seen_x, seen_y = list(xs), list(ys)
    best = xs[int(np.argmax(ys))]
    half = config.candidates // 2
    picks = []
    for _ in range(n):
        gp.fit(np.array(seen_x), np.array(seen_y))
        pool = np.concatenate([
            rng.random((half, len(best))),
            np.clip(best + config.local_sd * rng.standard_normal((half, len(best))), 0, 1)])
        mean, sd = gp.predict(pool, return_std=True)
        k = int(np.argmax(mean + config.beta * sd))
        picks.append(pool[k])
        seen_x.append(pool[k])
        seen_y.append(float(mean[k]))
    return np.array(picks)


def cmaes(objective: Objective, x0: np.ndarray, config: ComposeConfig = ComposeConfig()
          ) -> ComposeResult:
    """CMA-ES (``cma``) from the best of ``x0``'s starts within the same evaluation budget; a
    generation is evaluated in one call (one batched episode)."""
    starts, ys = _starts(x0, objective)
    k = int(np.argmax(ys))
    best_x, best_y = starts[k], ys[k]
    popsize = 4 + int(3 * np.log(len(best_x)))
    es = cma.CMAEvolutionStrategy(best_x, config.cmaes_sigma0, {
        "popsize": popsize, "bounds": [0.0, 1.0], "seed": config.seed + 1, "verbose": -9})
    while len(ys) < config.evaluations:
        xs = np.array(es.ask())[: config.evaluations - len(ys)]
        returns = objective(xs)
        if len(xs) == popsize:
            es.tell(list(xs), list(-returns))
        ys += [float(r) for r in returns]
        if returns.max() > best_y:
            best_y, best_x = float(returns.max()), xs[int(returns.argmax())]
    return ComposeResult(best_x, best_y, ys)


def compose(objective: Objective, x0: np.ndarray, method: Method = "bo",
            config: ComposeConfig = ComposeConfig()) -> ComposeResult:
    if method == "bo":
        return bayesian_optimisation(objective, x0, config)
    if method == "cmaes":
        return cmaes(objective, x0, config)
    raise ValueError(f"unknown composition method {method!r}; use bo or cmaes")
