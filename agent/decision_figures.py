"""The decision benchmark's figures (``agent.decisions``): regret per pair and ranker, the
summary per ranker and the plot per class."""

from __future__ import annotations

from pathlib import Path

import numpy as np

RANKERS = ("rsg", "sbm", "lookup")
WITHIN = 0.10  # a pair's regret counted as small


def pair_figures(rows: list[dict]) -> list[dict]:
    """Per (group, task) pair: every candidate's mean performance, the oracle, and per ranker
    the regret against the oracle and the falls."""
    pairs: dict[tuple[str, str], list[dict]] = {}
    for row in rows:
        pairs.setdefault((row["group"], row["task"]), []).append(row)
    out = []
    for (group, task), runs in sorted(pairs.items()):
        ids = sorted(set.intersection(*(set(r["candidates"]) for r in runs)))
        mean = {sid: np.mean([r["candidates"][sid][0] for r in runs]) for sid in ids}
        oracle = max(ids, key=lambda sid: mean[sid])
        oracle_falls = sum(r["candidates"][oracle][1] for r in runs)
        figures = {"group": group, "task": task, "episodes": len(runs), "oracle": oracle,
                   "oracle_performance": float(mean[oracle]),
                   "candidates": {sid: round(float(mean[sid]), 4) for sid in ids}}
        for ranker in RANKERS:
            chosen = float(np.mean([r["chosen"][ranker]["performance"] for r in runs]))
            falls = sum(r["chosen"][ranker]["fell"] for r in runs)
            figures[ranker] = {
                "regret": 1.0 - chosen / mean[oracle] if mean[oracle] > 0 else 0.0,
                "performance": chosen, "falls": int(falls), "oracle_falls": int(oracle_falls),
                "policies": sorted({r["chosen"][ranker]["policy"] for r in runs}),
                "modes": sorted({r["chosen"][ranker]["mode"] for r in runs})}
        out.append(figures)
    return out


def summarise(pairs: list[dict], rankers: tuple[str, ...] = RANKERS) -> dict:
    """median_regret, within_0_10 (share of pairs), pairs, worse_falls (pairs whose chosen
    policy falls in more episodes than the oracle's by more than 1 in 5) per ranker."""
    out = {}
    for ranker in rankers:
        regret = np.array([p[ranker]["regret"] for p in pairs])
        worse = sum((p[ranker]["falls"] - p[ranker]["oracle_falls"]) / p["episodes"] > 0.2
                    for p in pairs)
        out[ranker] = {"median_regret": float(np.median(regret)) if len(regret) else 0.0,
                       "within_0_10": float(np.mean(regret <= WITHIN)) if len(regret) else 0.0,
                       "pairs": len(pairs), "worse_falls": int(worse)}
    return out


def plot_regret(result: dict, path: Path) -> None:
    """Mean regret per class (and out of range, pooled) for each ranker."""
    from rsg.plots import pyplot, save_figure

    plt = pyplot()
    groups = sorted({p["group"] for p in result["pairs"] if not p["group"].startswith("out")})
    groups.append("out of range")
    fig, ax = plt.subplots(figsize=(10, 4))
    x = np.arange(len(groups))
    for k, ranker in enumerate(RANKERS):
        means = [np.mean([p[ranker]["regret"] for p in result["pairs"]
                          if p["group"] == g or (g == "out of range"
                                                 and p["group"].startswith("out of range"))])
                 for g in groups]
        ax.bar(x + (k - 1) * 0.27, means, 0.27, label=ranker)
    ax.set_xticks(x, groups, rotation=45, ha="right", fontsize=7)
    ax.set_ylabel("mean regret (1 - chosen / oracle)")
    ax.set_title("what the agent's skill choices lose against the library's best, per class")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
