"""The ``rsg`` command line. Each part of the project adds its subcommands here."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any

from rsg.cli_types import (
    LEARN_HELP,
    LIBRARY_HELP,
    add_llm_arguments,
    add_ray_argument,
    episodes,
    port,
    positive_upto,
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



ENVIRONMENT = """environment variables:
  GEMINI_API_KEY, GOOGLE_API_KEY  the key of --llm gemini (the first one set)
  GOOGLE_GEMINI_BASE_URL          Gemini's endpoint (default: Google's)
  OPENAI_API_KEY                  the key of --llm openai (a server named by a base URL may
                                  need none)
  OPENAI_BASE_URL                 the OpenAI-compatible server (default: OpenAI's)
  RSG_LLM_DEADLINE_S              seconds one LLM call may take, retries included (default: 10)
  RSG_HOME                        the user's library, classifier and crash reports (default:
                                  $XDG_DATA_HOME/rsg, else ~/.local/share/rsg)
  MUJOCO_GL                       MuJoCo's rendering backend (default: egl, offscreen)"""


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Each option's help with its default (none shown for a flag's False, an unset option's
    None or an empty list); descriptions and the epilog keep their lines."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


class _Version(argparse.Action):
    """``--version``: the installed package's version, read from its metadata when asked."""

    def __init__(self, option_strings: list[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            print(f"{parser.prog} {version('rsg-a1')}")
        except PackageNotFoundError:
            print(f"{parser.prog}: not installed, no version (pip install -e .)")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rsg", description="Robot Skill Graph for the A1.",
                                     epilog=ENVIRONMENT, formatter_class=HelpFormatter)
    parser.add_argument("--version", action=_Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, summary: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=summary, description=summary,
                              formatter_class=HelpFormatter)

    demo = command("demo", "film the A1 on the default course, print a summary")
    demo.add_argument("--out", default="out/demo",
                      help="folder for demo.mp4, terrains.png and summary.json")
    demo.add_argument("--seconds", type=float, default=12.0, help="simulated seconds")
    demo.add_argument("--seed", type=seed, default=0, help="the simulation's seed")
    demo.add_argument("--no-gallery", action="store_true", help="skip terrains.png")
    demo.set_defaults(func=_demo)
    bench = command("bench", "benchmarks: env overhead (sim), query latency (graph), the "
                    "adaptation experiments (adapt jfc|slope|sketch), the agent's speed "
                    "(agent), parkour over seeds (parkour)")
    bench.add_argument("what", nargs="?", choices=["sim", "graph", "adapt", "agent", "parkour"],
                       default="sim", help="the benchmark")
    bench.add_argument("experiment", nargs="?", choices=["jfc", "slope", "sketch"],
                       help="adapt: jfc (jump to form a circle), slope, sketch")
    bench.add_argument("--path", type=Path, help=LIBRARY_HELP)
    bench.add_argument("--seeds", type=episodes, help="adapt: seeds (5); parkour: runs (20)")
    bench.add_argument("--first-seed", type=seed, default=0, help="parkour: the first run seed")
    bench.add_argument("--course", help="parkour: default, random (course seed = run seed) "
                       "or a course JSON file (default: default)")
    bench.add_argument("--knock-at", type=float, help="parkour: knock the robot over at (s)")
    bench.add_argument("--no-pushes", action="store_true", help="parkour: random pushes off")
    bench.add_argument("--workers", type=workers, default=2,
                       help="parkour, adapt jfc|sketch: worker processes")
    add_ray_argument(bench, "parkour, adapt jfc|sketch")
    bench.add_argument("--learn", action="store_true", help=f"parkour: {LEARN_HELP}, once "
                       "every run is over")
    bench.add_argument("--evaluations", type=episodes, default=50, help="adapt: BO budget")
    bench.add_argument("--scratch-steps", type=steps, default=2_000_000,
                       help="adapt sketch: PPO steps from scratch")
    bench.add_argument("--finetune-steps", type=steps, default=200_000,
                       help="adapt sketch: PPO steps fine-tuning")
    bench.add_argument("--out", help="adapt, parkour: folder for JSON and plots "
                       "(default: out/adapt, out/bench_parkour)")
    bench.add_argument("--seconds", type=float, default=20.0, help="agent: simulated seconds")
    bench.add_argument("--json", action="store_true", help="print the figures as JSON")
    bench.set_defaults(func=_bench)
    library = command("library", "build, describe, verify (every checksum) or evaluate the "
                      "skill library; let skills adopt other classes' better policies "
                      "(transfer); forget a grown skill")
    library.add_argument("action", choices=["build", "info", "verify", "report", "contexts",
                                            "transfer", "forget"], help="what to do")
    library.add_argument("skill_id", nargs="?", metavar="ID", help="forget: the grown skill")
    library.add_argument("--path", type=Path, help=LIBRARY_HELP)
    library.add_argument("--quick", action="store_true", help="build: three skills, tiny budget")
    library.add_argument("--workers", type=workers, default=2,
                         help="build, report, contexts, transfer: processes")
    add_ray_argument(library, "build, report, contexts, transfer")
    library.add_argument("--rebuild", action="append", default=[], metavar="NAME",
                         help="build: drop this skill (id), or the skills of this env class "
                              "or task, first (repeatable)")
    library.add_argument("--json", action="store_true", help="info, report: print JSON")
    library.add_argument("--episodes", type=episodes, default=20, help="report: episodes per skill")
    library.add_argument("--skill", action="append",
                         help="report, contexts, transfer: only these skill ids "
                         "(repeatable)")
    library.add_argument("--pushes", action="store_true", help="report: random pushes on")
    library.add_argument("--plot", help="report: write the return heat map to this file")
    library.set_defaults(func=_run("rsg.skills.cli", "library"))
    perceive = command("perceive", "a camera frame -> environment query (JSON)")
    perceive.add_argument("source", nargs="?",
                          help="an image file, or an instance as JSON (inline or a file)")
    perceive.add_argument("--render", metavar="CLASS", help="render a frame of this class")
    perceive.add_argument("--seed", type=seed, default=0, help="--render: the instance's seed")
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
    graph = command("graph", "the skill graph's structure: counts, export")
    graph.add_argument("action", choices=["info", "export"],
                       help="info: node counts per class; export: write the graph")
    graph.add_argument("--path", type=Path, help=LIBRARY_HELP)
    graph.add_argument("--out", help="export: FILE.graphml or FILE.json; the skill level "
                       "(skills, classes, tasks, scores) with the contexts as arrays in "
                       "FILE.contexts.npz")
    graph.add_argument("--contexts-as-nodes", action="store_true",
                       help="export: every context a node instead (68k nodes when shipped)")
    graph.add_argument("--json", action="store_true", help="info: print the counts as JSON")
    graph.set_defaults(func=_run("rsg.graph.cli", "graph_info"))
    query = command("query", "rank the skills for an environment and a task")
    query.add_argument("--env", metavar="CLASS", help="an env class (its midpoint)")
    query.add_argument("--friction", type=float, help="with --flatness and --slope: an "
                       "instance instead of a class")
    query.add_argument("--flatness", type=float, help="roughness (stairs: step height in cm)")
    query.add_argument("--slope", type=float, help="rad, uphill positive")
    query.add_argument("--task", help="a task name (its profile from the library)")
    query.add_argument("--task-profile", help="JSON: an 11 x 7 list, or a TaskQuery object")
    query.add_argument("--k", type=episodes, default=5, help="how many skills to list")
    query.add_argument("--execute", type=float,
                       help="execute threshold (default: the graph's calibrated one)")
    query.add_argument("--compose", type=float,
                       help="compose threshold (default: the graph's calibrated one)")
    query.add_argument("--path", type=Path, help=LIBRARY_HELP)
    query.add_argument("--json", action="store_true", help="print the ranking as JSON")
    query.set_defaults(func=_run("rsg.graph.cli", "query"))
    from agent.cli import add_arguments

    run = command("run", "run a natural-language command, or walk a sketch, on a course")
    run.add_argument("text", metavar="COMMAND", nargs="?",
                     help='e.g. "walk forward slowly, then turn left and jump"')
    run.add_argument("--sketch", metavar="FILE", help="instead of a COMMAND: walk a drawn "
                     "CoM path, a JSON list of [x, y] metres or an image of a dark stroke")
    run.add_argument("--speed", type=positive_upto(2.5, "a speed (m/s)"), default=0.4,
                     help="--sketch: walking speed (m/s)")
    run.add_argument("--metres-per-pixel", type=positive_upto(1.0, "a scale (m/px)"),
                     default=0.005,
                     help="--sketch: an image's scale (that of the shipped S)")
    add_arguments(run, "out/run", "flat")
    run.add_argument("--env", metavar="CLASS", help="run on a course of this terrain class "
                     "(its midpoint instance) instead of --course")
    run.add_argument("--plan-only", action="store_true",
                     help="print the parsed plan (intents with task, command and how long) "
                          "and run nothing")
    run.set_defaults(func=_run("agent.cli", "run"))
    ui = command("ui", "the sketch pad: a local web page to draw a path, pick a terrain, see "
                 "the ranked skills and run the agent on it (pip install 'rsg-a1[ui]')")
    ui.add_argument("--host", default="127.0.0.1", help="the address to serve on")
    ui.add_argument("--port", type=port, default=8765, help="the port (0: a free one)")
    ui.add_argument("--out", default="out/ui", help="folder for the runs, one folder each")
    ui.add_argument("--path", type=Path, help=LIBRARY_HELP)
    ui.set_defaults(func=_run("agent.ui.serve", "serve"))
    parkour = command("parkour", "cross the parkour course autonomously")
    add_arguments(parkour, "out/parkour", "default")
    parkour.add_argument("--knock-at", type=float, help="knock the robot over at this time (s)")
    parkour.set_defaults(func=_run("agent.cli", "parkour"))
    train = command("train", "train a learned component")
    train.add_argument("what", choices=["perception", "graph"], help="the component")
    train.add_argument("--per-class", type=episodes, default=30,
                       help="perception: frames per class")
    train.add_argument("--method", choices=["transh", "transe"], default="transh",
                       help="graph: the embedding")
    train.add_argument("--steps", type=steps, help="graph: optimiser steps (default: 8000)")
    train.add_argument("--path", type=Path, help=LIBRARY_HELP)
    train.add_argument("--refit", action="append", default=[], metavar="SKILL_ID",
                       help="graph: refit only this rebuilt skill's vector, all else kept "
                            "(repeatable)")
    train.set_defaults(func=_by_what({"perception": ("perception.cli", "train"),
                                      "graph": ("rsg.graph.cli", "train")}))
    evaluate = command("eval", "measure a component on held-out data")
    evaluate.add_argument("what", choices=["perception", "graph", "choice", "decisions"],
                          help="the component")
    evaluate.add_argument("--per-class", type=episodes, default=20,
                          help="perception: frames per class")
    evaluate.add_argument("--course", help="perception: along a course instead (default, "
                          "random, or a course JSON file)")
    evaluate.add_argument("--courses", type=episodes, default=10,
                          help="perception --course random: seeds 0 to N - 1")
    evaluate.add_argument("--steps", type=steps, help="graph: optimiser steps (default: 8000)")
    evaluate.add_argument("--path", type=Path, help=LIBRARY_HELP)
    evaluate.add_argument("--out", default="out/eval", help="folder for the JSON and plots")
    evaluate.add_argument("--task", default="Forward Walking", help="choice: the named task")
    evaluate.add_argument("--episodes", type=episodes, default=20, help="choice: per skill")
    evaluate.add_argument("--workers", type=workers, default=2, help="choice, decisions: processes")
    add_ray_argument(evaluate, "choice, decisions")
    evaluate.add_argument("--quick", action="store_true",
                          help="decisions: 3 instances per class, 5 tasks, 4 out of range")
    evaluate.add_argument("--json", action="store_true", help="print the figures as JSON")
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

    changes = ((args.command == "library" and args.action in ("build", "contexts", "transfer"))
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
