"""Rendered frames for training and measuring the offline estimator, and the measurements.

Training frames come from seeds ``TRAIN_SEED + k``, held-out ones from ``HELD_OUT_SEED + k``:
new terrain instances (values drawn from the class's ranges), roughness patterns and start
poses, never seen in training. ``evaluate_courses`` measures the estimator along courses
instead, where the camera sees the changes of class the agent meets.
"""

from __future__ import annotations

import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.progress import track

from perception.consistency import consistent
from perception.ground import ground_ahead, level_points
from perception.offline import OfflineTerrainModel, train_classifier
from sim.cameras import SETTLE_STEPS, CameraFrame, camera_frame, render_ego
from sim.core import SimConfig
from sim.course import Course
from sim.env import QuadrupedEnv
from sim.terrain import ENV_CLASSES, EnvParams

if TYPE_CHECKING:
    from perception.models import TerrainModel

TRAIN_SEED = 0
HELD_OUT_SEED = 10_000
FRAME_SIZE = (160, 120)
SLOPE_TOLERANCE_RAD = 0.05
MIN_JUDGED_FLATNESS = 0.5  # instances this flat or flatter are not judged by the ratio
COURSE_STEP_M = 0.25  # one frame every this along a course
AHEAD_M = 0.5  # an answer is right when it names a class of the ground this far ahead
GOAL_MARGIN_M = 0.5  # the agent stops this short of a course's end (agent.loop)
AGENT_FRAME_SIZE = (480, 270)  # the agent's camera (agent.loop.AgentConfig.video_size)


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


def train(per_class: int = 30, path: Path | None = None, progress: bool = True) -> float:
    """Render training frames and fit the class model and roughness gains, written to
    ``path`` (default: the user's, ``rsg.paths.user_classifier``; the shipped one is only
    read); returns the training accuracy."""
    from rsg.paths import user_classifier

    path = path or user_classifier()
    data = render_frames(per_class, TRAIN_SEED, progress)
    return train_classifier([f for _, f in data], [p for p, _ in data], path)


def evaluate(model: OfflineTerrainModel, per_class: int = 20, seed: int = HELD_OUT_SEED,
             progress: bool = True) -> dict:
    """Class accuracy, slope within 0.05 rad (the query, and the raw depth fit
    ``perception.ground.ground_ahead`` before it is clamped into the class), per rough
    surface kind the median of the query's flatness over the instance's (frames of
    flatness above ``MIN_JUDGED_FLATNESS``) and the confusion matrix (rows true, columns
    predicted) on held-out frames."""
    classes = list(ENV_CLASSES)
    confusion = np.zeros((len(classes), len(classes)), dtype=int)
    slope_ok, raw_ok = [], []
    flatness_ratios: dict[str, list[float]] = {}
    for params, frame in render_frames(per_class, seed, progress):
        query = model.perceive([frame])
        # sampled from a class, and the offline model always names one
        assert params.env_class is not None and query.env_class is not None
        confusion[classes.index(params.env_class), classes.index(query.env_class)] += 1
        slope_ok.append(abs(query.slope_rad - params.slope_rad) <= SLOPE_TOLERANCE_RAD)
        fit = ground_ahead(level_points(frame))
        raw_ok.append(fit is not None
                      and abs(fit.slope_rad - params.slope_rad) <= SLOPE_TOLERANCE_RAD)
        if params.resolved_class.surface != "flat" and params.flatness > MIN_JUDGED_FLATNESS:
            flatness_ratios.setdefault(params.resolved_class.surface, []).append(
                query.flatness / params.flatness)
    return {"frames": int(confusion.sum()),
            "class_accuracy": float(np.trace(confusion) / confusion.sum()),
            "slope_within_0_05": float(np.mean(slope_ok)),
            "raw_depth_slope_within_0_05": float(np.mean(raw_ok)),
            "flatness_ratio_median": {k: float(np.median(v))
                                      for k, v in sorted(flatness_ratios.items())},
            "classes": classes, "confusion": confusion.tolist()}


def classes_ahead(course: Course, x_m: float, ahead_m: float = AHEAD_M) -> list[str]:
    """The classes of the segments that the stretch [x, x + ahead_m] of the centre line
    touches, in order (one class, or two or more across a segment boundary)."""
    edges = np.cumsum([0.0] + [s.length_m for s in course.segments])
    first, last = (int(np.clip(np.searchsorted(edges[1:-1], v, side="right"), 0,
                               len(course.segments) - 1)) for v in (x_m, x_m + ahead_m))
    return list(dict.fromkeys(s.env_class for s in course.segments[first : last + 1]))


def evaluate_courses(model: TerrainModel, courses: list[Course], step_m: float = COURSE_STEP_M,
                     ahead_m: float = AHEAD_M, frame_size: tuple[int, int] = AGENT_FRAME_SIZE,
                     progress: bool = True) -> dict:
    """The share of frames along ``courses`` whose answer names the ground ahead.

    On each course a frame is taken every ``step_m`` from the spawn point to where the agent
    stops (``GOAL_MARGIN_M`` before the end): the robot is placed standing on the centre
    line at x, facing +x, and settles for ``SETTLE_STEPS`` steps (as ``render_ego``); its
    first-person frame, at the agent's size, goes through ``model.perceive`` and then
    ``perception.consistency.consistent``, the path of the agent's answers
    (``agent.perception_worker``). The answer is right when its class is one of the classes
    of the ground from x to x + ``ahead_m`` (``classes_ahead``): across a boundary either
    side counts. Each course is built with terrain seed 0, as the agent builds it; the k-th
    frame of a course resets the robot with seed k.

    Returns the frame count and right share overall and per course, the misses (course, x,
    true classes, answered class) and the misses counted by "true -> answered".
    """
    width, height = frame_size
    xs = [np.arange(c.spawn_x_m, c.length_m - GOAL_MARGIN_M + 1e-9, step_m) for c in courses]
    bar = track(range(sum(map(len, xs))), description="frames along the courses",
                disable=not progress)
    ticks = iter(bar)
    per_course: list[dict[str, Any]] = []
    misses: list[dict[str, Any]] = []
    for course, course_xs in zip(courses, xs, strict=True):
        env = QuadrupedEnv(config=SimConfig(pushes=False), width=width, height=height)
        right = 0
        for k, x in enumerate(course_xs):
            env.reset(seed=k, options={"course": course, "terrain_seed": 0,
                                       "spawn_x_m": float(x)})
            for _ in range(SETTLE_STEPS):
                env.step(np.zeros(12, dtype=np.float32))
            answer = consistent(model.perceive([camera_frame(env)])).env_class
            truth = classes_ahead(course, float(x), ahead_m)
            if answer in truth:
                right += 1
            else:
                misses.append({"course": course.name, "x_m": round(float(x), 3),
                               "true": truth, "answered": answer})
            next(ticks, None)
        env.close()
        per_course.append({"course": course.name, "frames": len(course_xs),
                           "right": right / max(len(course_xs), 1)})
    for _ in ticks:  # let the progress bar finish
        pass
    total = sum(map(len, xs))
    confusions: dict[str, int] = {}
    for m in misses:
        key = f"{' / '.join(m['true'])} -> {m['answered']}"
        confusions[key] = confusions.get(key, 0) + 1
    return {"frames": total, "right": (total - len(misses)) / max(total, 1),
            "step_m": step_m, "ahead_m": ahead_m, "frame_size": list(frame_size),
            "courses": per_course, "misses": misses,
            "miss_counts": dict(sorted(confusions.items(), key=lambda kv: -kv[1]))}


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
