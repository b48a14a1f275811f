"""Rendered frames for training and measuring the offline estimator, and the measurement.

Training frames come from seeds ``TRAIN_SEED + k``, held-out ones from ``HELD_OUT_SEED + k``:
new terrain instances (values drawn from the class's ranges), roughness patterns and start
poses, never seen in training.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
from rich.progress import track

from perception.ground import fit_ground, level_points
from perception.offline import CLASSIFIER_PATH, OfflineTerrainModel, train_classifier
from sim.cameras import CameraFrame, render_ego
from sim.terrain import ENV_CLASSES, EnvParams

TRAIN_SEED = 0
HELD_OUT_SEED = 10_000
FRAME_SIZE = (160, 120)
SLOPE_TOLERANCE_RAD = 0.05


def render_frames(per_class: int, seed: int, progress: bool = True
                  ) -> list[tuple[EnvParams, CameraFrame]]:
    """``per_class`` first-person frames of instances of every class."""
    jobs = [(name, k) for name in ENV_CLASSES for k in range(per_class)]
    out = []
    for name, k in track(jobs, description="rendering frames", disable=not progress):
        rng = np.random.default_rng([seed + k, zlib.crc32(name.encode())])
        params = ENV_CLASSES[name].sample(rng)
        out.append((params, render_ego(params, seed=seed + k, width=FRAME_SIZE[0],
                                       height=FRAME_SIZE[1])))
    return out


def train(per_class: int = 30, path: Path = CLASSIFIER_PATH, progress: bool = True) -> float:
    """Render training frames and fit the shipped class model; returns training accuracy."""
    data = render_frames(per_class, TRAIN_SEED, progress)
    return train_classifier([f for _, f in data], [p.env_class for p, _ in data], path)


def evaluate(model: OfflineTerrainModel, per_class: int = 20, seed: int = HELD_OUT_SEED,
             progress: bool = True) -> dict:
    """Class accuracy, slope within 0.05 rad (the query, and the raw depth fit before it is
    clamped into the class) and the confusion matrix (rows true, columns predicted) on
    held-out frames."""
    classes = list(ENV_CLASSES)
    confusion = np.zeros((len(classes), len(classes)), dtype=int)
    slope_ok, raw_ok = [], []
    for params, frame in render_frames(per_class, seed, progress):
        query = model.perceive([frame])
        confusion[classes.index(params.env_class), classes.index(query.env_class)] += 1
        slope_ok.append(abs(query.slope_rad - params.slope_rad) <= SLOPE_TOLERANCE_RAD)
        fit = fit_ground(level_points(frame))
        raw_ok.append(fit is not None
                      and abs(fit.slope_rad - params.slope_rad) <= SLOPE_TOLERANCE_RAD)
    return {"frames": int(confusion.sum()),
            "class_accuracy": float(np.trace(confusion) / confusion.sum()),
            "slope_within_0_05": float(np.mean(slope_ok)),
            "raw_depth_slope_within_0_05": float(np.mean(raw_ok)),
            "classes": classes, "confusion": confusion.tolist()}


def plot_confusion(result: dict, path: Path) -> None:
    """The confusion matrix as an image (counts in the cells)."""
    from rsg.plots import pyplot, save_figure

    plt = pyplot()
    confusion = np.array(result["confusion"])
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.imshow(confusion, cmap="Blues")
    ticks = range(len(result["classes"]))
    ax.set_xticks(ticks, result["classes"], rotation=60, ha="right", fontsize=8)
    ax.set_yticks(ticks, result["classes"], fontsize=8)
    for (i, j), n in np.ndenumerate(confusion):
        if n:
            ax.text(j, i, str(n), ha="center", va="center", fontsize=7,
                    color="white" if n > confusion.max() / 2 else "black")
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(f"offline estimator: class accuracy {result['class_accuracy']:.1%}, "
                 f"slope within 0.05 rad {result['slope_within_0_05']:.1%}")
    fig.tight_layout()
    save_figure(fig, path, dpi=120)


def format_confusion(result: dict) -> str:
    """The confusion matrix as text, classes abbreviated to their initials."""
    short = ["".join(w[0] for w in c.split()) for c in result["classes"]]
    rows = ["true\\pred " + " ".join(f"{s:>4}" for s in short)]
    rows += [f"{s:>9} " + " ".join(f"{n:4d}" for n in row)
             for s, row in zip(short, result["confusion"], strict=True)]
    return "\n".join(rows)
