"""The command line: the demo writes its video and summary; the benchmark reports its
figures; errors are one line; a cold start loads only what the command needs; every option
is documented."""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from rsg.cli import build_parser, main
from sim import bench


def test_demo_writes_video_and_summary(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--seconds", "1.8", "--no-gallery"]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    out = capsys.readouterr().out
    assert json.loads(out[out.index("{"):]) == summary
    assert summary["falls"] == 0
    assert len(summary["segments"]) == 9
    assert all(0.2 < s["mean_trunk_height_m"] < 0.4 for s in summary["segments"])  # stays up
    cap = cv2.VideoCapture(str(tmp_path / "demo.mp4"))
    frames = 0
    while cap.read()[0]:
        frames += 1
    assert frames == summary["video_frames"] > 0


def test_bench_reports_its_figures_quickly():
    figures = bench.run(steps=20, envs=2, repeats=1, threads=2)
    assert set(figures) >= {"env_steps_per_s", "physics_steps_per_s", "ratio", "batched_ratio",
                            "threaded_speedup"}
    assert all(v > 0 for v in figures.values()) and figures["threads"] == 2


def test_a_users_mistake_is_one_line_and_exit_2(tmp_path, capsys):
    profile = tmp_path / "profile.json"
    profile.write_text("5")
    assert main(["query", "--env", "Indoor Floor", "--task-profile", str(profile)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rsg query: ") and err.count("\n") == 1
    assert main(["library", "info", "--path", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err == (f"rsg library: no skill library in {tmp_path / 'none'}"
                                       " (build one with `rsg library build`)\n")


def test_a_validation_error_is_one_line_naming_each_field():
    from pydantic import ValidationError

    from rsg.errors import one_line
    from sim.terrain import EnvParams

    try:
        EnvParams(friction=-1.0, flatness="flat", slope_rad=0.0)
    except ValidationError as err:
        line = one_line(err)
    assert "\n" not in line
    assert line.startswith("EnvParams: friction: ") and "; flatness: " in line


def test_a_defect_is_one_line_and_exit_70_with_the_traceback_kept(tmp_path, monkeypatch,
                                                                   capsys):
    import rsg.graph.cli

    def broken(args):
        raise TypeError("unsupported operand")

    monkeypatch.setenv("RSG_HOME", str(tmp_path))
    monkeypatch.setattr(rsg.graph.cli, "query", broken)
    assert main(["query", "--env", "Indoor Floor", "--task", "Trot"]) == 70
    err = capsys.readouterr().err
    (crash,) = (tmp_path / "crash").iterdir()
    assert err == (f"rsg query: internal error, TypeError: unsupported operand; "
                   f"details in {crash}\n")
    assert "in broken" in crash.read_text() and "unsupported operand" in crash.read_text()


ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "mujoco", "networkx", "sklearn", "cv2", "fastapi", "uvicorn")


def run_python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter on this checkout: what a cold ``rsg`` loads."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (
        str(ROOT), os.environ.get("PYTHONPATH"))))}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, cwd=ROOT, timeout=120)


def test_version_comes_from_the_package_metadata(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == f"rsg {version('rsg-a1')}\n"


def test_importing_the_command_line_loads_nothing_heavy():
    done = run_python("import sys, rsg.cli\n"
                      f"print([m for m in {HEAVY!r} if m in sys.modules])")
    assert done.returncode == 0, done.stderr
    assert done.stdout == "[]\n"


def test_a_command_with_nothing_to_do_is_refused_before_anything_heavy_loads():
    done = run_python("import sys\nfrom rsg.cli import main\ncode = main(['run', 'dance'])\n"
                      f"print([m for m in {HEAVY!r} if m in sys.modules])\nsys.exit(code)")
    assert done.returncode == 2
    assert done.stderr == "rsg run: nothing to do in 'dance': did not understand 'dance'\n"
    assert done.stdout == "[]\n"


def test_a_query_loads_neither_torch_nor_networkx(tmp_path):
    done = run_python(f"import os, sys\nos.environ['RSG_HOME'] = {str(tmp_path)!r}\n"
                      "from rsg.cli import main\n"
                      "code = main(['query', '--env', 'Grassland', '--task', 'Forward Walking',"
                      " '--json'])\n"
                      f"print([m for m in {HEAVY!r} if m in sys.modules])\nsys.exit(code)")
    assert done.returncode == 0, done.stderr
    result, loaded = done.stdout.splitlines()
    assert json.loads(result)["ranked"][0]["env_class"] == "Grassland"
    assert loaded == "[]"


def _parsers(parser: argparse.ArgumentParser):
    """The parser and every subcommand's, by name."""
    yield "rsg", parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


def test_every_option_has_help_and_the_help_shows_defaults_and_the_environment():
    parser = build_parser()
    bare = [f"{name} {action.dest}" for name, sub in _parsers(parser) for action in sub._actions
            if not action.help and not isinstance(action, argparse._SubParsersAction)]
    assert not bare
    query = dict(_parsers(parser))["query"].format_help()
    assert "how many skills to list (default: 5)" in " ".join(query.split())
    assert "(default: None)" not in query and "(default: False)" not in query
    top = parser.format_help()
    for variable in ("GEMINI_API_KEY", "GOOGLE_API_KEY", "GOOGLE_GEMINI_BASE_URL",
                     "OPENAI_API_KEY", "OPENAI_BASE_URL", "RSG_LLM_DEADLINE_S", "RSG_HOME",
                     "MUJOCO_GL"):
        assert variable in top
