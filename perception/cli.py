"""Perception's subcommands (``rsg perceive``, ``rsg train perception``, ``rsg eval
perception``); ``rsg.cli`` builds the parser and calls these."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from perception.llm import LLMConfig, Provider


def frames_of(args: argparse.Namespace) -> list:
    """The frame(s) to perceive: an image file, an instance given as JSON (inline or a file)
    rendered in the sim, or a sampled instance of ``--render CLASS``."""
    import numpy as np

    from sim.cameras import CameraFrame, render_ego
    from sim.terrain import EnvParams, get_env_class

    if args.render:
        params = get_env_class(args.render).sample(np.random.default_rng(args.seed))
        return [render_ego(params, seed=args.seed)]
    source = args.source
    if source is None:
        raise ValueError("give an image file, an instance as JSON, or --render CLASS")
    path = Path(source)
    if path.suffix.lower() in (".png", ".jpg", ".jpeg"):
        from sim.files import read_rgb

        return [CameraFrame(rgb=read_rgb(path), depth_m=None, fovy_deg=70.0,
                            world_from_camera=np.eye(3))]
    text = path.read_text() if path.is_file() else source
    return [render_ego(EnvParams.model_validate_json(text), seed=args.seed)]


def llm_config(args: argparse.Namespace, provider: Provider) -> LLMConfig:
    """The LLM configuration of ``--llm-model`` and ``--llm-base-url`` for ``provider``."""
    from perception.llm import LLMConfig

    return LLMConfig(provider=provider, model=args.llm_model, base_url=args.llm_base_url)


def perceive(args: argparse.Namespace) -> int:
    from perception.models import make_terrain_model

    frames = frames_of(args)
    provider = args.model if args.model in ("gemini", "openai") else args.llm
    query = make_terrain_model(args.model, llm_config(args, provider)).perceive(frames)
    print(query.model_dump_json() if args.json else json.dumps(query.model_dump(), indent=2))
    return 0


def train(args: argparse.Namespace) -> int:
    from perception.evaluate import train
    from perception.offline import OfflineTerrainModel
    from rsg.paths import user_classifier

    path = user_classifier()
    accuracy = train(per_class=args.per_class, path=path)
    gains = OfflineTerrainModel(path).flatness_gains
    print(f"terrain classifier trained on {args.per_class} frames per class: "
          f"training accuracy {accuracy:.1%}; roughness gains "
          + ", ".join(f"{k} {v:.2f}" for k, v in sorted(gains.items()))
          + f"; saved to {path}")
    return 0


def courses_of(name: str, n: int) -> list:
    """``random``: ``sim.course.random_course(seed)`` for seeds 0 to n - 1; else the shipped
    course of that name or a course JSON file."""
    from sim.course import load_course, random_course

    if name == "random":
        if n < 1:
            raise ValueError(f"--courses must be at least 1, got {n}")
        return [random_course(seed) for seed in range(n)]
    return [load_course(name)]


def evaluate_on_courses(args: argparse.Namespace) -> int:
    """``rsg eval perception --course default|random|FILE``: the offline estimator along
    courses (``perception.evaluate.evaluate_courses``)."""
    from perception.evaluate import evaluate_courses
    from perception.offline import OfflineTerrainModel
    from sim.files import write_json

    courses = courses_of(args.course, args.courses)
    result = evaluate_courses(OfflineTerrainModel(), courses, progress=not args.json)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "perception_courses.json", result)
    if args.json:
        print(json.dumps(result))
        return 0
    for row in result["courses"]:
        print(f"{row['course']:12s} {row['frames']:4d} frames  {row['right']:6.1%} right")
    for key, n in result["miss_counts"].items():
        print(f"  missed {n:3d}x  {key}")
    print(f"{result['right']:.1%} of {result['frames']} frames name the ground within "
          f"{result['ahead_m']:g} m ahead; the misses in {out / 'perception_courses.json'}")
    return 0


def evaluate(args: argparse.Namespace) -> int:
    if getattr(args, "course", None):
        return evaluate_on_courses(args)
    from perception.evaluate import evaluate, format_confusion, plot_confusion
    from perception.offline import OfflineTerrainModel

    result = evaluate(OfflineTerrainModel(), per_class=args.per_class, progress=not args.json)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from sim.files import write_json

    write_json(out / "perception.json", result)
    plot_confusion(result, out / "perception_confusion.png")
    if args.json:
        print(json.dumps(result))
    else:
        print(format_confusion(result))
        print(f"class accuracy {result['class_accuracy']:.1%}, slope within 0.05 rad "
              f"{result['slope_within_0_05']:.1%} (raw depth fit "
              f"{result['raw_depth_slope_within_0_05']:.1%}) over {result['frames']} held-out "
              f"frames; flatness read over the truth (median) "
              + ", ".join(f"{k} {v:.2f}" for k, v in result["flatness_ratio_median"].items())
              + f"; figures in {out}")
    return 0
