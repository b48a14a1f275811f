"""Experiment 3 of section 4.3, a new skill from a hand-drawn sketch (``rsg bench adapt
sketch``); the sketch itself becomes a task query in ``rsg.sketches``.

The shipped hand-drawn S at ``SKETCH_SPEED_MPS`` is asked on two terrains (``QUERIES``):
Indoor Floor, where the graph's top score is medium on the shipped graph, and flat ground
of friction 0.45, between Grass and Sand's range and Grassland's, where it is low, so that
the fine-tune tier is what the agent would run (the paper's case: top score below 0.7). On
each, per seed, PPO fine-tunes the composite of the top ``COMPOSE_TOP_N`` inferred skills
and PPO learns from scratch (the fair baseline, which observes the command and the phase),
each run a unit on the worker pool; the figure is the env steps at which fine-tuning first
reaches the from-scratch final return.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.progress import track

from rsg.adapt.experiments import (
    COMPOSE_TOP_N,
    SCRATCH_LABEL,
    ranked_dicts,
    runs_folder,
    scored_composite,
)
from rsg.adapt.ppo import SCRATCH_OBS_GROUPS, PPOConfig, train_ppo
from rsg.cluster import worker_pool
from rsg.contexts import EnvQuery
from rsg.graph.trained import TrainedGraph
from rsg.plots import pyplot, save_figure
from rsg.sketches import SHIPPED_SKETCH, load_sketch, sketch_profile
from rsg.skills.library import SkillLibrary
from sim.files import write_json
from sim.terrain import get_env_class

SKETCH_SPEED_MPS = 0.4
SKETCH_METRES_PER_PIXEL = 0.005
QUERIES = {
    "Indoor Floor": EnvQuery(**get_env_class("Indoor Floor").midpoint().model_dump()),
    "friction 0.45, flat (no class)": EnvQuery(friction=0.45, flatness=0.0, slope_rad=0.0),
}
RUNS = ("finetune", "scratch")


def ppo_curve(root: str, skills: list[str], scores: list[float], env: dict,
              profile: np.ndarray, run: str, seed: int, steps: int, config: PPOConfig,
              log_dir: Path) -> tuple[list[int], list[float]]:
    """One PPO run (a worker's unit): fine-tuning the composite of ``skills`` weighted by
    ``scores`` (``run`` "finetune") or from scratch, for about ``steps`` env steps; its
    learning curve (env steps, mean return)."""
    import torch

    torch.set_num_threads(1)
    composite = (scored_composite(SkillLibrary(root), skills, scores)
                 if run == "finetune" else None)
    curve = train_ppo(EnvQuery(**env).instance(), profile,
                      replace(config, seed=seed,
                              iterations=max(1, steps // config.steps_per_iteration)),
                      composite, progress=False, log_dir=log_dir)
    return list(curve.steps), [float(r) for r in curve.mean_return]


def bench_sketch(graph: TrainedGraph, library: SkillLibrary, out: Path, seeds: int = 5,
                 scratch_steps: int = 2_000_000, finetune_steps: int = 200_000,
                 config: PPOConfig = PPOConfig(), workers: int = 2, progress: bool = True,
                 ray_address: str | None = None) -> dict:
    """The experiment (module docstring), per query: the inferred skills, the mode and the
    figures of ``sketch_figures``; about 20 min of a core per seed and query at the default
    budgets, spread over ``workers`` processes or the Ray cluster at ``ray_address``. Each
    finished run's curve is saved to ``<out>/sketch_runs.json`` as it arrives."""
    if seeds < 1:
        raise ValueError(f"the sketch bench needs at least one seed, got {seeds}")
    task = sketch_profile(load_sketch(SHIPPED_SKETCH, SKETCH_METRES_PER_PIXEL),
                          SKETCH_SPEED_MPS, name="hand-drawn S")
    profile = task.array()
    results = {name: graph.infer(env, task, k=COMPOSE_TOP_N) for name, env in QUERIES.items()}
    logs = runs_folder(out, "sketch")
    jobs = [(name, run, seed) for name in QUERIES for seed in range(seeds) for run in RUNS]
    finished: list[dict] = []
    with worker_pool(workers, ray_address) as pool:
        futures = []
        for name, run, seed in jobs:
            ranked = results[name].ranked
            futures.append(pool.submit(
                ppo_curve, str(library.root), [r.skill for r in ranked],
                [r.score for r in ranked], QUERIES[name].model_dump(), profile, run, seed,
                finetune_steps if run == "finetune" else scratch_steps, config,
                logs / f"{_slug(name)}-{run}-seed{seed}"))
        for (name, run, seed), future in zip(jobs, track(futures, description="PPO runs",
                                                         disable=not progress), strict=True):
            finished.append({"query": name, "run": run, "seed": seed, "curve": future.result()})
            write_json(out / "sketch_runs.json", {"runs": finished})  # a killed run keeps these
    curves: dict[str, dict[str, list]] = {name: {run: [] for run in RUNS} for name in QUERIES}
    for r in finished:  # in the jobs' order: seeds ascending per query and run
        curves[r["query"]][r["run"]].append(r["curve"])
    figures = {"seeds": seeds, "speed_mps": SKETCH_SPEED_MPS, "queries": {
        name: {"env": QUERIES[name].model_dump(), "inferred": ranked_dicts(results[name]),
               "mode": results[name].mode, "top_score": results[name].ranked[0].score,
               **sketch_figures(curves[name], scratch_steps, finetune_steps)}
        for name in QUERIES}}
    _plot(curves, out / "sketch.png")
    return figures


def sketch_figures(curves: dict[str, list], scratch_steps: int, finetune_steps: int
                   ) -> dict:
    """The final return of PPO from scratch (mean over seeds) and, per fine-tuning seed,
    its final return and the env steps at which its curve first reached the scratch final
    return (None if it never did), also as a fraction of the scratch budget."""
    scratch_final = float(np.nanmean([returns[-1] for _, returns in curves["scratch"]]))
    reached = []
    for steps, returns in curves["finetune"]:
        hit = np.flatnonzero(np.nan_to_num(returns, nan=-np.inf) >= scratch_final)
        reached.append(int(steps[hit[0]]) if len(hit) else None)
    return {"scratch_return": scratch_final, "finetune_steps_to_scratch_return": reached,
            "finetune_share_of_scratch_budget": [None if r is None else r / scratch_steps
                                                 for r in reached],
            "finetune_final_returns": [float(r[-1]) for _, r in curves["finetune"]],
            "scratch_budget_steps": scratch_steps, "finetune_budget_steps": finetune_steps,
            "scratch_obs_groups": SCRATCH_OBS_GROUPS,
            "curves": {k: [(s, r) for s, r in v] for k, v in curves.items()}}


def _slug(name: str) -> str:
    """A query's name as a folder name: "friction 0.45, flat" -> "friction_0_45_flat"."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def _plot(curves: dict[str, dict[str, list]], path: Path) -> None:
    """Per query a panel: every seed's fine-tuning and from-scratch learning curves."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(curves), figsize=(6.5 * len(curves), 4.5), squeeze=False)
    for ax, (name, runs) in zip(axes[0], curves.items(), strict=True):
        for run, seeds in runs.items():
            for k, (steps, returns) in enumerate(seeds):
                ax.plot(steps, returns, color="C0" if run == "finetune" else "C1", alpha=0.6,
                        label=("fine-tuning the inferred skills" if run == "finetune"
                               else SCRATCH_LABEL) if k == 0 else None)
        ax.set_xscale("log")
        ax.set_xlabel("env steps")
        ax.set_ylabel("mean episode return (R_target)")
        ax.set_title(f"hand-drawn S, {name}")
        ax.legend(fontsize=8)
    save_figure(fig, path)
