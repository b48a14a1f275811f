"""The command line: the demo writes its video and summary; the benchmark reports its figures."""

import json

import cv2

from rsg.cli import main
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
    figures = bench.run(steps=20, envs=2, repeats=1)
    assert set(figures) >= {"env_steps_per_s", "physics_steps_per_s", "ratio", "batched_ratio"}
    assert all(v > 0 for v in figures.values())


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
