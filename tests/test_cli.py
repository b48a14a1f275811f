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
