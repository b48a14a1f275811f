"""Sketches in the agent: a drawn path becomes one intent (its profile the sketch's, the speed
ahead and the path's net turn) that ``rsg run --sketch`` runs like a command's."""

import json

import numpy as np
import pytest

from agent.profiles import intent_profile, sketch_intent
from rsg.cli import main
from rsg.contexts import EnvQuery
from rsg.graph.cli import load_graph
from rsg.paths import SHIPPED_LIBRARY
from rsg.sketches import SHIPPED_SKETCH, load_sketch, sketch_profile
from sim.tasks import TASKS

S_PATH = load_sketch(SHIPPED_SKETCH, 0.005)


def test_a_sketch_intent_walks_the_path_at_its_speed_with_its_profile():
    left = np.stack([np.sin(np.linspace(0, np.pi, 60)), 1 - np.cos(np.linspace(0, np.pi, 60))],
                    1)  # a half circle of 1 m radius, turning left
    intent = sketch_intent(left, 0.5)
    assert intent.command == pytest.approx((0.5, 0.0, 0.5), abs=0.02)  # v / r
    assert intent.seconds() == pytest.approx(np.pi / 0.5, rel=0.01)
    assert intent.kind == "locomotion"
    np.testing.assert_allclose(intent_profile(intent, None).array(),  # no contexts needed
                               sketch_profile(left, 0.5).array())
    s = sketch_intent(S_PATH, 0.4, seconds=2.0)  # an S turns back: it walks straight
    assert s.command == (0.4, 0.0, 0.0) and s.seconds() == 2.0
    with pytest.raises(ValueError, match="at most 5000 points"):
        sketch_intent(np.zeros((5001, 2)), 0.4)


def test_rsg_run_walks_a_sketch_file_and_asks_the_graph_for_its_profile(tmp_path, capsys):
    points = [[0, 0], [0.3, 0], [0.6, 0]]  # 1 s at 0.6 m/s
    (tmp_path / "line.json").write_text(json.dumps(points))
    out = tmp_path / "run"
    assert main(["run", "--sketch", str(tmp_path / "line.json"), "--speed", "0.6", "--env",
                 "Indoor Floor", "--no-pushes", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["intents_source"] == "sketch" and summary["sim_s"] == pytest.approx(1.0)
    assert (out / "run.mp4").stat().st_size > 0
    query = json.loads((out / "decisions.jsonl").read_text().splitlines()[0])
    assert query["event"] == "query" and query["intent"] == "sketch line.json"
    floor = EnvQuery(env_class="Indoor Floor", friction=0.75, flatness=0.0, slope_rad=0.0)
    ranked = load_graph(SHIPPED_LIBRARY).infer(floor, sketch_profile(np.array(points), 0.6),
                                               kind="locomotion").ranked
    assert [r["skill"] for r in query["top3"]] == [r.skill for r in ranked[:3]]
    vx, vy, *_, wz = TASKS[ranked[0].task].command
    assert vx > 0 and vy == wz == 0  # a forward walk


def test_rsg_run_plans_the_shipped_s_and_refuses_a_command_with_a_sketch(capsys):
    assert main(["run", "--sketch", str(SHIPPED_SKETCH), "--plan-only", "--json"]) == 0
    (intent,) = json.loads(capsys.readouterr().out)["intents"]
    assert intent["text"] == "sketch sketch_s_curve.png" and intent["seconds"] > 5
    assert intent["command"] == {"vx_mps": 0.4, "vy_mps": 0.0, "yaw_rate_radps": 0.0}
    assert main(["run", "walk", "--sketch", str(SHIPPED_SKETCH)]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["run", "--plan-only"]) == 2
    assert "--sketch FILE" in capsys.readouterr().err


@pytest.mark.slow
def test_rsg_run_walks_the_shipped_s_with_its_video_and_decisions(tmp_path, capsys):
    assert main(["run", "--sketch", str(SHIPPED_SKETCH), "--out", str(tmp_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["skills_used"][0] == "forward_left--indoor_floor"
    assert (tmp_path / "run.mp4").stat().st_size > 0
    log = [json.loads(line) for line in (tmp_path / "decisions.jsonl").read_text().splitlines()]
    assert log[0]["event"] == "query" and log[0]["intent"] == "sketch sketch_s_curve.png"
