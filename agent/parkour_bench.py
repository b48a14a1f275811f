"""``rsg bench parkour``: the agent across a course over many seeds, in worker processes.

Each run is ``rsg parkour --seed N --no-video`` (offline perception, pushes on unless turned
off): the shipped default course, a generated one (``random``: the course seed is the run
seed) or a course file. The figures are the completion count, falls (mean and per class of
the segment fallen on), recoveries that gave up, and the agent's speed:
``realtime_factor = sum(sim_s) / sum(wall_s)``, each run in its own process (one per core),
and ``composes``, the composites tuned (BO runs) over all runs.

With ``learn`` the bench is one pass of learning: every run reads the library as it was when
the pass began, and returns what it learned (``agent.learning``); once all runs are over,
the driver alone saves those skills into the library in one atomic edit
(``rsg.adapt.learned.save_learned``). The next pass (the next ``rsg bench parkour``) reads
the grown library. Runs of one pass never see each other's skills, so a run still does not
depend on which worker ran what before it, and no two processes write the same files.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from rsg.cluster import worker_pool


@dataclass(frozen=True)
class ParkourBenchConfig:
    seeds: int = 20
    first_seed: int = 0
    course: str = "default"  # default, random or a course file
    knock_at_s: float | None = None
    pushes: bool = True
    max_sim_s: float = 180.0  # the agent's limit per run
    workers: int = 2
    learn: bool = False  # save what the runs learned once they are over (module docstring)


_WORKER: dict = {}  # what a worker process loads once: the graph, the library, perception


def _start_worker(library_root: str, config: ParkourBenchConfig) -> None:
    import torch

    from perception.offline import OfflineTerrainModel
    from rsg.graph.cli import load_graph
    from rsg.skills.library import SkillLibrary

    torch.set_num_threads(1)
    root = Path(library_root)
    _WORKER.update(graph=load_graph(root), library=SkillLibrary(root),
                   terrain=OfflineTerrainModel(), config=config)


def _run_seed(seed: int) -> dict:
    """One run, by a fresh agent (no composites cached from the worker's earlier runs, so a
    run does not depend on which worker ran what before it)."""
    from agent.intents import parkour_intents
    from agent.loop import GOAL_MARGIN_M, Agent, AgentConfig
    from sim.course import course_by_name

    config: ParkourBenchConfig = _WORKER["config"]
    agent = Agent(_WORKER["graph"], _WORKER["library"], _WORKER["terrain"],
                  AgentConfig(video=False, pushes=config.pushes, max_sim_s=config.max_sim_s))
    course = course_by_name(config.course, seed)
    summary = agent.run(parkour_intents(), course, seed, knock_at_s=config.knock_at_s,
                        until_end=True)
    goal_m = course.length_m - GOAL_MARGIN_M - course.spawn_x_m
    return {"seed": seed, "course": course.name, "composed": summary["composed"],
            "learned": agent.learned if config.learn else [],
            "share": round(min(max(summary["distance_m"] / goal_m, 0.0), 1.0), 3),
            **{k: summary[k] for k in (
                "completed", "distance_m", "course_length_m", "falls", "falls_per_class",
                "recoveries", "recovery_failed", "stalls", "sim_s", "wall_s",
                "compose_wall_s")}}


def summarise(per_run: list[dict]) -> dict:
    """The bench's figures from its runs (module docstring)."""
    falls = np.array([r["falls"] for r in per_run], dtype=float)
    per_class: dict[str, int] = {}
    for run in per_run:
        for name, count in run["falls_per_class"].items():
            per_class[name] = per_class.get(name, 0) + count
    sim_s, wall_s = sum(r["sim_s"] for r in per_run), sum(r["wall_s"] for r in per_run)
    return {"runs": len(per_run), "completed": sum(r["completed"] for r in per_run),
            "falls_mean": round(float(falls.mean()), 2) if len(falls) else 0.0,
            "falls_std": round(float(falls.std()), 2) if len(falls) else 0.0,
            "falls_per_class": dict(sorted(per_class.items())),
            "recovery_failed": sum(r["recovery_failed"] for r in per_run),
            "composes": sum(len(r["composed"]) for r in per_run),
            "compose_wall_s": round(sum(r["compose_wall_s"] for r in per_run), 1),
            "sim_s_mean": round(sim_s / max(len(per_run), 1), 1),
            "wall_s_mean": round(wall_s / max(len(per_run), 1), 1),
            "realtime_factor": round(sim_s / wall_s, 2) if wall_s > 0 else 0.0}


def run_parkour_bench(library_root: Path, config: ParkourBenchConfig = ParkourBenchConfig(),
                      progress: bool = True, ray_address: str | None = None) -> dict:
    """Runs seeds ``first_seed .. first_seed + seeds - 1``; returns ``summarise`` of them with
    ``per_run`` (sorted by seed) and the config; on ``config.workers`` processes or the Ray
    cluster at ``ray_address`` (``rsg.cluster.worker_pool``)."""
    from rich.progress import track

    from rsg.adapt.learned import save_learned

    seeds = range(config.first_seed, config.first_seed + config.seeds)
    # spawned, not forked: a fork of a process that has rendered hangs in its next GL context
    with worker_pool(config.workers, ray_address, _start_worker, (str(library_root), config),
                     spawn=True) as pool:
        per_run = list(track(pool.map(_run_seed, seeds), total=len(seeds),
                             description=f"parkour ({config.course})", disable=not progress))
    learned = [item for run in per_run for item in run["learned"]]
    for run in per_run:
        run["learned"] = [item.describe() for item in run["learned"]]
    result = {**summarise(per_run), "config": asdict(config), "per_run": per_run}
    if config.learn:
        started = time.perf_counter()
        result["grown"] = save_learned(library_root, learned)
        result["grow_wall_s"] = round(time.perf_counter() - started, 1)
    return result


def plot_parkour(result: dict, path: Path) -> None:
    """Left: each run's share of its course crossed (green: completed), its falls above the
    bar. Right: falls per run on each class (every class listed; the segment fallen on)."""
    from rsg.plots import pyplot, save_figure
    from sim.terrain import ENV_CLASSES

    plt = pyplot()
    runs = result["per_run"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 3.8),
                                      gridspec_kw={"width_ratios": [1.2, 1]})
    seeds = [str(r["seed"]) for r in runs]
    left.bar(seeds, [r["share"] for r in runs],
             color=["tab:green" if r["completed"] else "tab:red" for r in runs])
    for k, run in enumerate(runs):
        left.text(k, run["share"] + 0.02, str(run["falls"]), ha="center", fontsize=7)
    left.set_ylim(0, 1.12)
    left.set_xlabel("seed (falls above the bar)")
    left.set_ylabel("share of the course crossed")
    left.tick_params(axis="x", labelsize=7)
    left.set_title(f"{result['completed']} of {result['runs']} completed "
                   f"({result['config']['course']} course)", fontsize=10)
    classes = list(ENV_CLASSES)[::-1]
    right.barh(classes, [result["falls_per_class"].get(c, 0) / result["runs"] for c in classes],
               color="tab:orange")
    right.set_xlabel("falls per run")
    gave_up = result["recovery_failed"]
    right.set_title(f"falls: {result['falls_mean']:.2f} per run, {gave_up} "
                    f"{'recovery' if gave_up == 1 else 'recoveries'} gave up", fontsize=10)
    right.tick_params(axis="y", labelsize=8)
    fig.tight_layout()
    save_figure(fig, path)
