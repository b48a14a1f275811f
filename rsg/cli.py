"""The ``rsg`` command line. Each part of the project adds its subcommands here."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

from rsg.cli_types import (
    LEARN_HELP,
    LIBRARY_HELP,
    add_llm_arguments,
    episodes,
    seed,
    steps,
    workers,
)

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on machines without a screen


def _demo(args: argparse.Namespace) -> int:
    from sim.demo import run_demo

    summary = run_demo(Path(args.out), seconds=args.seconds, seed=args.seed,
                       gallery_frames=not args.no_gallery)
    print(json.dumps(summary, indent=2))
    return 0


def _bench(args: argparse.Namespace) -> int:
    if args.what == "graph":
        return _run("rsg.graph.cli", "bench")(args)
    if args.what == "adapt":
        return _run("rsg.adapt.cli", "bench")(args)
    if args.what == "agent":
        return _run("agent.cli", "bench")(args)
    if args.what == "parkour":
        return _run("agent.cli", "bench_parkour")(args)
    from sim import bench

    bench.main(["--json"] if args.json else [])
    return 0


def _run(module: str, name: str):
    """A handler that imports ``module`` only when called (keeps ``rsg --help`` fast)."""

    def handler(args: argparse.Namespace) -> int:
        from importlib import import_module

        return getattr(import_module(module), name)(args)

    return handler


def _by_what(handlers: dict[str, tuple[str, str]]):
    """``rsg train|eval WHAT``: the (module, function) handler of the named part."""
    return lambda args: _run(*handlers[args.what])(args)



def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rsg", description="Robot Skill Graph for the A1.")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="film the A1 on the default course, print a summary")
    demo.add_argument("--out", default="out/demo", help="folder for demo.mp4, summary.json")
    demo.add_argument("--seconds", type=float, default=12.0)
    demo.add_argument("--seed", type=seed, default=0)
    demo.add_argument("--no-gallery", action="store_true", help="skip terrains.png")
    demo.set_defaults(func=_demo)
    bench = sub.add_parser("bench", help="benchmarks: env overhead (sim), query latency "
                           "(graph), the adaptation experiments (adapt jfc|slope|sketch), the "
                           "agent's speed (agent), parkour over seeds (parkour)")
    bench.add_argument("what", nargs="?", choices=["sim", "graph", "adapt", "agent", "parkour"],
                       default="sim")
    bench.add_argument("experiment", nargs="?", choices=["jfc", "slope", "sketch"],
                       help="adapt: jfc (jump to form a circle), slope, sketch")
    bench.add_argument("--path", type=Path, help=LIBRARY_HELP)
    bench.add_argument("--seeds", type=episodes, help="adapt: seeds (5); parkour: runs (20)")
    bench.add_argument("--first-seed", type=seed, default=0, help="parkour: the first run seed")
    bench.add_argument("--course", help="parkour: default, random (course seed = run seed) "
                       "or a course JSON file")
    bench.add_argument("--knock-at", type=float, help="parkour: knock the robot over at (s)")
    bench.add_argument("--no-pushes", action="store_true", help="parkour: random pushes off")
    bench.add_argument("--workers", type=workers, default=2, help="parkour: worker processes")
    bench.add_argument("--learn", action="store_true", help=f"parkour: {LEARN_HELP}, once "
                       "every run is over")
    bench.add_argument("--evaluations", type=episodes, default=50, help="adapt: BO budget")
    bench.add_argument("--scratch-steps", type=steps, default=2_000_000, help="adapt sketch")
    bench.add_argument("--finetune-steps", type=steps, default=200_000, help="adapt sketch")
    bench.add_argument("--out", help="adapt, parkour: folder for JSON and plots "
                       "(out/adapt, out/bench_parkour)")
    bench.add_argument("--seconds", type=float, default=20.0, help="agent: simulated seconds")
    bench.add_argument("--json", action="store_true")
    bench.set_defaults(func=_bench)
    library = sub.add_parser("library", help="build, describe, verify (every checksum) or "
                             "evaluate the skill library; forget a grown skill")
    library.add_argument("action", choices=["build", "info", "verify", "report", "contexts",
                                            "forget"])
    library.add_argument("skill_id", nargs="?", metavar="ID", help="forget: the grown skill")
    library.add_argument("--path", type=Path, help=LIBRARY_HELP)
    library.add_argument("--quick", action="store_true", help="build: three skills, tiny budget")
    library.add_argument("--workers", type=workers, default=2,
                         help="build, report, contexts: processes")
    library.add_argument("--rebuild", action="append", default=[], metavar="NAME",
                         help="build: drop this skill (id), or the skills of this env class "
                              "or task, first (repeatable)")
    library.add_argument("--json", action="store_true")
    library.add_argument("--episodes", type=episodes, default=20, help="report: episodes per skill")
    library.add_argument("--skill", action="append",
                         help="report, contexts: only these skill ids")
    library.add_argument("--pushes", action="store_true", help="report: random pushes on")
    library.add_argument("--plot", help="report: write the return heat map to this file")
    library.set_defaults(func=_run("rsg.skills.cli", "library"))
    perceive = sub.add_parser("perceive", help="a camera frame -> environment query (JSON)")
    perceive.add_argument("source", nargs="?",
                          help="an image file, or an instance as JSON (inline or a file)")
    perceive.add_argument("--render", metavar="CLASS", help="render a frame of this class")
    perceive.add_argument("--seed", type=seed, default=0)
    perceive.add_argument("--model", choices=["auto", "offline", "gemini", "openai", "fused"],
                          default="auto", help="gemini, openai: that LLM's answer; fused: the "
                          "--llm provider's class with the measured slope and roughness; auto: "
                          "fused when the provider is configured (a key or a base URL), else "
                          "offline")
    perceive.add_argument("--llm", choices=["gemini", "openai"], default="gemini",
                          help="the provider of fused and auto")
    add_llm_arguments(perceive)
    perceive.add_argument("--json", action="store_true", help="one line of JSON")
    perceive.set_defaults(func=_run("perception.cli", "perceive"))
    graph = sub.add_parser("graph", help="the skill graph's structure: counts, export")
    graph.add_argument("action", choices=["info", "export"])
    graph.add_argument("--path", type=Path, help=LIBRARY_HELP)
    graph.add_argument("--out", help="export: FILE.graphml or FILE.json")
    graph.add_argument("--json", action="store_true")
    graph.set_defaults(func=_run("rsg.graph.cli", "graph_info"))
    query = sub.add_parser("query", help="rank the skills for an environment and a task")
    query.add_argument("--env", metavar="CLASS", help="an env class (its midpoint)")
    query.add_argument("--friction", type=float)
    query.add_argument("--flatness", type=float)
    query.add_argument("--slope", type=float, help="rad, uphill positive")
    query.add_argument("--task", help="a task name (its profile from the library)")
    query.add_argument("--task-profile", help="JSON: an 11 x 7 list, or a TaskQuery object")
    query.add_argument("--k", type=episodes, default=5)
    query.add_argument("--execute", type=float, default=0.9, help="execute threshold")
    query.add_argument("--compose", type=float, default=0.7, help="compose threshold")
    query.add_argument("--path", type=Path, help=LIBRARY_HELP)
    query.add_argument("--json", action="store_true")
    query.set_defaults(func=_run("rsg.graph.cli", "query"))
    from agent.cli import add_arguments

    run = sub.add_parser("run", help="run a natural-language command on a course")
    run.add_argument("text", metavar="COMMAND",
                     help='e.g. "walk forward slowly, then turn left and jump"')
    add_arguments(run, "out/run")
    run.add_argument("--plan-only", action="store_true",
                     help="print the parsed plan (intents with task, command and how long) "
                          "and run nothing")
    run.set_defaults(func=_run("agent.cli", "run"))
    parkour = sub.add_parser("parkour", help="cross the parkour course autonomously")
    add_arguments(parkour, "out/parkour")
    parkour.add_argument("--knock-at", type=float, help="knock the robot over at this time (s)")
    parkour.set_defaults(func=_run("agent.cli", "parkour"))
    train = sub.add_parser("train", help="train a learned component")
    train.add_argument("what", choices=["perception", "graph"])
    train.add_argument("--per-class", type=episodes, default=30,
                       help="perception: frames per class")
    train.add_argument("--method", choices=["transh", "transe"], default="transh",
                       help="graph: the embedding")
    train.add_argument("--steps", type=steps, help="graph: optimiser steps")
    train.add_argument("--path", type=Path, help=LIBRARY_HELP)
    train.add_argument("--refit", action="append", default=[], metavar="SKILL_ID",
                       help="graph: refit only this rebuilt skill's vector, all else kept "
                            "(repeatable)")
    train.set_defaults(func=_by_what({"perception": ("perception.cli", "train"),
                                      "graph": ("rsg.graph.cli", "train")}))
    evaluate = sub.add_parser("eval", help="measure a component on held-out data")
    evaluate.add_argument("what", choices=["perception", "graph", "choice", "decisions"])
    evaluate.add_argument("--per-class", type=episodes, default=20,
                          help="perception: frames per class")
    evaluate.add_argument("--course", help="perception: along a course instead (default, "
                          "random, or a course JSON file)")
    evaluate.add_argument("--courses", type=episodes, default=10,
                          help="perception --course random: seeds 0 to N - 1")
    evaluate.add_argument("--steps", type=steps, help="graph: optimiser steps")
    evaluate.add_argument("--path", type=Path, help=LIBRARY_HELP)
    evaluate.add_argument("--out", default="out/eval", help="folder for the JSON and plots")
    evaluate.add_argument("--task", default="Forward Walking", help="choice: the named task")
    evaluate.add_argument("--episodes", type=episodes, default=20, help="choice: per skill")
    evaluate.add_argument("--workers", type=workers, default=2, help="choice, decisions: processes")
    evaluate.add_argument("--quick", action="store_true",
                          help="decisions: 3 instances per class, 5 tasks, 4 out of range")
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(func=_by_what({"perception": ("perception.cli", "evaluate"),
                                         "graph": ("rsg.graph.cli", "evaluate"),
                                         "choice": ("rsg.graph.cli", "choice"),
                                         "decisions": ("agent.cli", "decisions")}))
    from rsg.model_cli import add_commands

    add_commands(sub)  # export-model, view
    return parser


def _default_library(args: argparse.Namespace) -> None:
    """``--path`` left out: the library a command changes is the user's (a copy of the
    shipped one), the one it reads the user's when there is one (``rsg.paths``)."""
    if getattr(args, "path", False) is not None:
        return
    from rsg.paths import library_to_read, library_to_write

    changes = ((args.command == "library" and args.action in ("build", "contexts"))
               or (args.command == "train" and args.what == "graph")
               or getattr(args, "learn", False))
    if args.command == "library" and args.action == "forget":  # grown skills are the user's
        from rsg.paths import user_library

        args.path = user_library()
        return
    args.path = library_to_write() if changes else library_to_read()


class _WarningLine(logging.Handler):
    """The project's warnings (a model that failed, the fallback that answers) as one line,
    ``rsg COMMAND: message``, on the stderr of the moment."""

    def __init__(self, command: str) -> None:
        super().__init__(logging.WARNING)
        self.command = command

    def emit(self, record: logging.LogRecord) -> None:
        print(f"rsg {self.command}: {' '.join(record.getMessage().split())}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run one command. The one error boundary: an error the user can fix (bad input, a
    missing or damaged file, a model that cannot answer) is one line on stderr and exit 2;
    anything else is one line naming where its traceback was written, and exit 70."""
    args = build_parser().parse_args(argv)
    warnings = _WarningLine(args.command)
    loggers = [logging.getLogger(name) for name in ("perception", "agent")]
    for logger in loggers:
        logger.addHandler(warnings)
    try:
        _default_library(args)
        return args.func(args)
    except KeyboardInterrupt:
        print(f"rsg {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # the boundary: every error ends as one line
        from rsg.errors import report

        message, status = report(err)
        print(f"rsg {args.command}: {message}", file=sys.stderr)
        return status
    finally:
        for logger in loggers:
            logger.removeHandler(warnings)


if __name__ == "__main__":
    sys.exit(main())
