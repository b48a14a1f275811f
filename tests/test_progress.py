"""What ``rsg run`` and ``rsg parkour`` show a person: the status line on a terminal and in a
log, the readable plan and summary, and a run from the command line with both."""

import io
import json

import pytest

from agent.progress import RunStatus, StatusLine, plan_text, summary_text
from rsg.cli import main

STATUS = RunStatus(t_s=2.5, x_m=3.25, course_length_m=20.0, segment=1, segments=9,
                   env_class="Grassland", mode="execute", skill="forward_walking--grassland",
                   falls=0)


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_the_status_is_one_line_rewritten_in_place():
    stream = Terminal()
    line = StatusLine(stream, every_s=0.0)
    line(STATUS)
    line(RunStatus(**{**STATUS.__dict__, "x_m": 3.5}))
    line.close()
    text = stream.getvalue()
    assert text.count("\r\x1b[K") == 2 and text.endswith("\n") and text.count("\n") == 1
    assert ("t   2.5 s  x   3.5/20.0 m  segment 2/9 Grassland  execute "
            "forward_walking--grassland  falls 0") in text


def test_in_a_log_the_status_is_a_line_per_change_of_segment_mode_skill_or_falls():
    stream = io.StringIO()
    line = StatusLine(stream)
    for status in (STATUS, RunStatus(**{**STATUS.__dict__, "x_m": 3.5, "t_s": 2.6}),
                   RunStatus(**{**STATUS.__dict__, "falls": 1}),
                   RunStatus(**{**STATUS.__dict__, "falls": 1, "mode": "recover"})):
        line(status)
    line.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and "\r" not in stream.getvalue()
    assert lines[1].endswith("falls 1") and "recover" in lines[2]


def test_the_plan_reads_as_one_line_per_intent():
    plan = {"intents": [
        {"task": "Backward Walking", "jump": False, "hold": False, "duration_s": None,
         "distance_m": 2.0, "until_env": None, "text": "walk back for two meters",
         "command": {"vx_mps": -0.6, "vy_mps": 0.0, "yaw_rate_radps": 0.0}, "seconds": 3.333},
        {"task": None, "jump": False, "hold": True, "duration_s": 3.0, "distance_m": None,
         "until_env": None, "text": "stand still for 3 s",
         "command": {"vx_mps": 0.0, "vy_mps": 0.0, "yaw_rate_radps": 0.0}, "seconds": 3.0}],
        "unknown_words": [], "ignored_words": ["for"], "source": "offline"}
    assert plan_text(plan).splitlines() == [
        "plan (offline):",
        "  1. Backward Walking for 2 m (about 3.3 s): vx -0.60 m/s, vy 0.00 m/s, yaw rate "
        "0.00 rad/s  ('walk back for two meters')",
        "  2. hold the pose for 3.0 s: vx 0.00 m/s, vy 0.00 m/s, yaw rate 0.00 rad/s  "
        "('stand still for 3 s')",
        "ignored words: for"]


def test_run_prints_a_readable_summary_and_a_status_line(tmp_path, capsys):
    assert main(["run", "walk forward 0.5 m", "--no-video", "--no-pushes",
                 "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    with pytest.raises(json.JSONDecodeError):
        json.loads(out)
    summary = json.loads((tmp_path / "summary.json").read_text())  # the agent's, as run
    lines = out.splitlines()
    assert lines[:4] == summary_text(summary, []).splitlines()[:4]
    assert lines[0].startswith(f"distance: {summary['distance_m']:.2f} m of a 30.0 m course")
    assert lines[1].startswith("falls: 0;") and lines[4].startswith("intents: offline")
    assert lines[-1] == f"wrote {tmp_path / 'decisions.jsonl'}, {tmp_path / 'summary.json'}"
    assert err.splitlines()[0].startswith("t   0.0 s  x   1.5/30.0 m  segment 1/1 Indoor "
                                          "Floor  execute ")
