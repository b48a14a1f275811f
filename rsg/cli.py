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
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
