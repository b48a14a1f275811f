"""The ``rsg`` command line. Each part of the project adds its subcommands here."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on machines without a screen


def _demo(args: argparse.Namespace) -> int:
    from sim.demo import run_demo

    summary = run_demo(Path(args.out), seconds=args.seconds, seed=args.seed,
                       gallery_frames=not args.no_gallery)
    print(json.dumps(summary, indent=2))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from sim import bench

    bench.main(["--json"] if args.json else [])
    return 0


DEFAULT_LIBRARY = Path(__file__).parent / "data" / "library"


def _library(args: argparse.Namespace) -> int:
    from rsg.skills.library import MANIFEST, LibraryError

    if args.action != "build" and not (Path(args.path) / MANIFEST).is_file():
        print(f"rsg: no skill library in {args.path} (build one with `rsg library build`)",
              file=sys.stderr)
        return 2
    try:
        return _library_action(args)
    except (LibraryError, KeyError) as err:
        print(f"rsg: {err}", file=sys.stderr)
        return 2


def _library_action(args: argparse.Namespace) -> int:
    from rsg.skills.library import SkillLibrary

    if args.action == "build":
        from rsg.skills.collect import BuildConfig, build_library

        config = BuildConfig.quick() if args.quick else BuildConfig(workers=args.workers)
        only = None
        if args.quick:
            only = [("Forward Walking", "Indoor Floor"), ("Jump in Place", "Indoor Floor"),
                    ("Forward Walking", "Grassland")]
        library = build_library(str(args.path), config, only=only)
        print(f"{len(library)} skills in {args.path}")
        return 0
    library = SkillLibrary(args.path)
    if args.action == "info":
        records = library.manifest.skills
        info = {"n_skills": len(records), "tasks": sorted({r.meta.task for r in records}),
                "envs": sorted({r.meta.env_class for r in records}), "path": str(args.path),
                "skills": [{"id": r.meta.id, "task": r.meta.task, "env": r.meta.env_class,
                            "family": r.meta.family} for r in records]}
        if args.json:
            print(json.dumps(info))
        else:
            print(f"{info['n_skills']} skills, {len(info['tasks'])} tasks, "
                  f"{len(info['envs'])} environment classes in {args.path}")
            for r in records:
                print(f"  {r.meta.id:55s} {r.meta.family:11s} return {r.meta.train_return}")
        return 0
    from rsg.skills.report import heatmap, report

    rows = report(library, args.skill or None, args.episodes, args.pushes)
    if args.json:
        print(json.dumps(rows))
    else:
        for row in rows:
            print("  ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                            for k, v in row.items()))
    if args.plot:
        heatmap(rows, Path(args.plot))
    return 0


def _perceive_frames(args: argparse.Namespace) -> list:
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
    if path.suffix.lower() in (".png", ".jpg", ".jpeg") :
        import cv2

        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"cannot read the image {path}")
        return [CameraFrame(rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth_m=None,
                            fovy_deg=70.0, world_from_camera=np.eye(3))]
    text = path.read_text() if path.is_file() else source
    return [render_ego(EnvParams.model_validate_json(text), seed=args.seed)]


def _perceive(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from perception.errors import PerceptionError
    from perception.llm import GeminiConfig
    from perception.models import make_terrain_model

    try:
        frames = _perceive_frames(args)
        model = make_terrain_model(args.model, GeminiConfig(model=args.gemini_model))
        query = model.perceive(frames)
    except (ValueError, ValidationError, OSError, PerceptionError) as err:
        print(f"rsg perceive: {err}", file=sys.stderr)
        return 2
    if args.json:
        print(query.model_dump_json())
    else:
        print(json.dumps(query.model_dump(), indent=2))
    return 0


def _train(args: argparse.Namespace) -> int:
    from perception.evaluate import train

    accuracy = train(per_class=args.per_class)
    print(f"terrain classifier trained on {args.per_class} frames per class: "
          f"training accuracy {accuracy:.1%}")
    return 0


def _eval(args: argparse.Namespace) -> int:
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
              f"frames; figures in {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rsg", description="Robot Skill Graph for the A1.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="film the A1 on the default course, print a summary")
    demo.add_argument("--out", default="out/demo", help="folder for demo.mp4, summary.json")
    demo.add_argument("--seconds", type=float, default=12.0)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--no-gallery", action="store_true", help="skip terrains.png")
    demo.set_defaults(func=_demo)
    bench = sub.add_parser("bench", help="env overhead against bare physics (sim.bench)")
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(func=_bench)
    library = sub.add_parser("library", help="build, describe or evaluate the skill library")
    library.add_argument("action", choices=["build", "info", "report"])
    library.add_argument("--path", type=Path, default=DEFAULT_LIBRARY)
    library.add_argument("--quick", action="store_true", help="build: three skills, tiny budget")
    library.add_argument("--workers", type=int, default=2)
    library.add_argument("--json", action="store_true")
    library.add_argument("--episodes", type=int, default=20, help="report: episodes per skill")
    library.add_argument("--skill", action="append", help="report: only these skill ids")
    library.add_argument("--pushes", action="store_true", help="report: random pushes on")
    library.add_argument("--plot", help="report: write the return heat map to this file")
    library.set_defaults(func=_library)
    perceive = sub.add_parser("perceive", help="a camera frame -> environment query (JSON)")
    perceive.add_argument("source", nargs="?",
                          help="an image file, or an instance as JSON (inline or a file)")
    perceive.add_argument("--render", metavar="CLASS", help="render a frame of this class")
    perceive.add_argument("--seed", type=int, default=0)
    perceive.add_argument("--model", choices=["auto", "offline", "gemini", "fused"],
                          default="auto", help="auto: fused Gemini with a key, else offline")
    perceive.add_argument("--gemini-model", default="gemini-2.5-flash")
    perceive.add_argument("--json", action="store_true", help="one line of JSON")
    perceive.set_defaults(func=_perceive)
    train = sub.add_parser("train", help="train a learned component")
    train.add_argument("what", choices=["perception"])
    train.add_argument("--per-class", type=int, default=30, help="frames per class")
    train.set_defaults(func=_train)
    evaluate = sub.add_parser("eval", help="measure a component on held-out data")
    evaluate.add_argument("what", choices=["perception"])
    evaluate.add_argument("--per-class", type=int, default=20, help="frames per class")
    evaluate.add_argument("--out", default="out/eval", help="folder for the JSON and plots")
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(func=_eval)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
