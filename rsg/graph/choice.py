"""``rsg eval choice``: does the skill a ranker puts first for a named task do that task on
each class as well as the library's best?

For one named task (Forward Walking by default) and every class that has a skill of the
task's group (same command: Forward Walking, Forward Mass, Forward Noise), the environment
query is the class's midpoint and the task query the named task's as meant there
(``named_task_query``). The ranker's first skill, every skill of the group on the class, the
ranker's top ``k`` of the named task and its top ``k`` of the task's kind are run on the same
seeded report episodes of the class under the named task (``rsg.skills.report.evaluate``):
metres along the command, falls, and on the stair classes the 10 cm steps taken. A class
passes when the first skill walks at least ``DISTANCE_SHARE`` of the best candidate's
distance with no more falls, and on the stairs climbs (or descends) 5 steps in at least
``STAIR_SHARE`` of the episodes.
"""

from __future__ import annotations

from pathlib import Path

from rich.progress import track

from rsg.cluster import worker_pool
from rsg.contexts import EnvQuery
from rsg.graph.data import GraphContexts
from rsg.graph.inference import Ranker, infer, named_task_query
from rsg.skills.report import evaluate_in_worker
from sim.tasks import TASKS, get_task, task_group
from sim.terrain import get_env_class

DISTANCE_SHARE = 0.9
STAIR_SHARE = 0.8  # 16 of 20 episodes with five 10 cm steps


def evaluate_choice(ranker: Ranker, contexts: GraphContexts, library_root: Path,
                    task: str = "Forward Walking", episodes: int = 20, k: int = 3,
                    workers: int = 2, progress: bool = True,
                    ray_address: str | None = None) -> dict:
    """Per class, the first skill's figures against the best candidate's (module
    docstring); ``contexts`` are the ranker's skills' (in its order); the skills run on
    ``workers`` processes or the Ray cluster at ``ray_address``."""
    spec = get_task(task)
    group = task_group(spec.name)
    group_tasks = {t for t in TASKS if task_group(t) == group}
    classes = sorted({s.env_class for s in ranker.skills if s.task in group_tasks})
    plan: dict[str, tuple[str, list[str]]] = {}
    for env_class in classes:
        env = EnvQuery(**get_env_class(env_class).midpoint().model_dump())
        profile = named_task_query(ranker, contexts, task, env)
        ranked = [r.skill for r in infer(ranker, env, profile, k, kind=spec.kind,
                                         named=spec.name).ranked]
        of_kind = [r.skill for r in infer(ranker, env, profile, k, kind=spec.kind).ranked]
        own = [s.id for s in ranker.skills
               if s.env_class == env_class and s.task in group_tasks]
        plan[env_class] = ranked[0], list(dict.fromkeys([*ranked, *of_kind, *own]))
    jobs = [(c, sid) for c, (_, ids) in plan.items() for sid in ids]
    with worker_pool(workers, ray_address) as pool:
        futures = [pool.submit(evaluate_in_worker, str(library_root), sid, episodes, False,
                               c, task) for c, sid in jobs]
        figures = {job: f.result() for job, f in zip(jobs, track(
            futures, description="evaluating choices", disable=not progress), strict=True)}
    rows = [_row(c, first, {sid: figures[c, sid] for sid in ids})
            for c, (first, ids) in plan.items()]
    return {"task": task, "episodes": episodes, "classes": rows,
            "passed": sum(r["passed"] for r in rows), "n_classes": len(rows)}


def _row(env_class: str, first: str, figures: dict[str, dict]) -> dict:
    """One class's verdict from the figures of its candidates (keyed by skill id)."""
    best = max(figures, key=lambda sid: (figures[sid]["distance_m"], -figures[sid]["falls"]))
    chosen, top = figures[first], figures[best]
    share = chosen["distance_m"] / top["distance_m"] if top["distance_m"] > 0 else 1.0
    passed = share >= DISTANCE_SHARE and chosen["falls"] <= top["falls"]
    if "stairs_5_steps" in chosen:
        passed = passed and chosen["stairs_5_steps"] >= STAIR_SHARE * chosen["episodes"]
    keep = ("distance_m", "falls", "steps_10cm", "stairs_5_steps")
    return {"env": env_class, "first": first, "best": best, "distance_share": share,
            "passed": bool(passed),
            "candidates": {sid: {k: f[k] for k in keep if k in f} for sid, f in figures.items()}}


def plot_choice(result: dict, path: Path) -> None:
    """Per class, metres walked by the first-ranked skill and by the best candidate."""
    import numpy as np

    from rsg.plots import pyplot, save_figure

    plt = pyplot()
    rows = result["classes"]
    x = np.arange(len(rows))
    first = [r["candidates"][r["first"]]["distance_m"] for r in rows]
    best = [r["candidates"][r["best"]]["distance_m"] for r in rows]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.bar(x - 0.2, first, 0.4, label="ranked first")
    ax.bar(x + 0.2, best, 0.4, label="best candidate")
    for i, r in enumerate(rows):
        ax.text(i, max(first[i], best[i]) + 0.1, "ok" if r["passed"] else "miss",
                ha="center", fontsize=7)
    ax.set_xticks(x, [r["env"] for r in rows], rotation=45, ha="right", fontsize=7)
    ax.set_ylabel(f"m along the command in 10 s (mean of {result['episodes']})")
    ax.set_title(f"{result['task']}: the graph's first skill against the best, per class")
    ax.set_ylim(0, 1.15 * max(max(first), max(best), 1e-3))
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    save_figure(fig, path)
