"""``rsg export-model`` and ``rsg view``: the A1 and a course in MuJoCo's own tools, as MJCF
in a folder or in the interactive viewer. The handlers import the simulator only when they
run (``rsg --help`` stays fast)."""

from __future__ import annotations

import argparse

from rsg.cli_types import seed

COURSE_HELP = "flat, default, random (its seed: --seed) or a course JSON file"


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Register both subcommands on the ``rsg`` parser's subparsers."""
    export = sub.add_parser("export-model", help="write the A1 and a course as MJCF, its "
                            "textures beside it, for MuJoCo's own viewer")
    export.add_argument("--course", default="default", help=COURSE_HELP)
    export.add_argument("--seed", type=seed, default=0,
                        help="draws the values the course leaves out")
    export.add_argument("--out", required=True, help="folder for <model>.xml and textures/")
    export.set_defaults(func=export_model)
    view = sub.add_parser("view", help="the A1 standing on a course in MuJoCo's interactive "
                          "viewer (needs a display)")
    view.add_argument("--course", default="default", help=COURSE_HELP)
    view.add_argument("--seed", type=seed, default=0,
                      help="draws the values the course leaves out")
    view.set_defaults(func=view_course)


def export_model(args: argparse.Namespace) -> int:
    from sim.course import course_by_name
    from sim.export import export_model

    path = export_model(course_by_name(args.course, args.seed), args.out, args.seed)
    print(f"wrote {path}: open it with `python -m mujoco.viewer --mjcf {path}` and load its "
          f"keyframe `stand`, the standing pose")
    return 0


def view_course(args: argparse.Namespace) -> int:
    from sim.course import course_by_name
    from sim.viewer import view

    view(course_by_name(args.course, args.seed), args.seed)
    return 0
