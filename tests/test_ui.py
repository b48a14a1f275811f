"""The sketch pad (``rsg ui``) on the shipped graph: the JSON API ranks the skills for a
sketch, refuses bad input naming the field, and finds runs by id only; in headless Chromium
the page draws an S and a straight line, ranks different skills for them, plots their
profiles and plays a run's video."""

import json
import os
import re
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from devtools import chromium_or_skip, open_page
from fastapi.testclient import TestClient

from agent.ui.app import create_app
from rsg.paths import SHIPPED_LIBRARY
from rsg.sketches import SHIPPED_SKETCH, load_sketch
from sim.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
FLOOR = {"env_class": "Indoor Floor", "friction": 0.75, "flatness": 0, "slope_rad": 0}
LINE = {"points": [[0, 0], [1, 0], [2, 0]], "speed_mps": 0.6, "env": FLOOR}
S_PATH = load_sketch(SHIPPED_SKETCH, 0.005)


def forward_walk(skill_id: str) -> bool:
    """Whether the skill's task walks straight ahead (vx > 0, no sideways speed, no turn)."""
    task = next(t for t in TASKS.values()
                if skill_id.startswith(t.name.lower().replace(" ", "_") + "--"))
    vx, vy, _, _, _, wz = task.command
    return task.kind == "locomotion" and vx > 0 and vy == 0 and wz == 0


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    app = create_app(SHIPPED_LIBRARY, tmp_path_factory.mktemp("runs"), ["127.0.0.1"])
    with TestClient(app, base_url="http://127.0.0.1") as client:
        yield client


def test_a_straight_line_on_the_floor_ranks_a_forward_walk_first(client):
    # as `curl -d` sends it: a form's content type, the body JSON all the same
    response = client.post("/api/query", content=json.dumps(LINE),
                           headers={"content-type": "application/x-www-form-urlencoded"})
    assert response.status_code == 200, response.text
    answer = response.json()
    top = answer["ranked"][0]
    assert forward_walk(top["skill"]) and top["env_class"] == "Indoor Floor", top
    assert answer["mode"] == "execute" and len(answer["ranked"]) == 5
    for r in answer["ranked"]:
        assert r["score"] == pytest.approx(r["score_task"] * r["score_env"])
    profile = np.array(answer["profile"])
    assert profile.shape == (11, 7) and len(answer["profile_times_s"]) == 11
    np.testing.assert_allclose(profile[:, :4], [[1, 0, 0, 0.6]] * 11, atol=1e-9)
    np.testing.assert_allclose(profile[:, 6], 0.0, atol=1e-9)  # no turning
    assert answer["walk_s"] == pytest.approx(2 / 0.6, abs=0.01)


def test_the_s_ranks_a_turning_walk_first_and_its_profile_turns_both_ways(client):
    s = {"points": S_PATH.tolist(), "speed_mps": 0.4, "env": FLOOR, "k": 3}
    answer = client.post("/api/query", json=s).json()
    assert answer["ranked"][0]["skill"] == "forward_left--indoor_floor"
    assert TASKS[answer["ranked"][0]["task"]].command[5] != 0  # it turns
    yaw = np.array([(r[4] - r[5]) * r[6] for r in answer["profile"]])
    assert yaw.max() > 0.1 and yaw.min() < -0.1  # left, then right
    line = client.post("/api/query", json=LINE).json()
    assert line["ranked"][0]["skill"] != answer["ranked"][0]["skill"]


@pytest.mark.parametrize(("body", "field"), [
    ({**LINE, "speed_mps": None}, ["body", "speed_mps"]),
    ({**LINE, "speed_mps": -1}, ["body", "speed_mps"]),
    ({k: v for k, v in LINE.items() if k != "points"}, ["body", "points"]),
    ({**LINE, "points": [[0, 0]]}, ["body", "points"]),
    ({**LINE, "points": [[1, 1], [1, 1]]}, ["body", "points"]),
    ({**LINE, "points": [[0, 0], [1e9, 0]]}, ["body", "points", 1, 0]),
    ({**LINE, "points": [[0, 0], [1, 0, 2]]}, ["body", "points", 1]),
    ({**LINE, "env": {**FLOOR, "friction": 5}}, ["body", "env", "friction"]),
    ({**LINE, "env": {**FLOOR, "env_class": "Moon"}}, ["body", "env", "env_class"]),
    ({**LINE, "k": 0}, ["body", "k"]),
    ({**LINE, "path": "/etc/passwd"}, ["body", "path"]),
])
def test_a_malformed_query_is_a_422_naming_the_field(client, body, field):
    response = client.post("/api/query", json=body)
    assert response.status_code == 422
    assert field in [e["loc"] for e in response.json()["detail"]], response.text


def test_bodies_that_are_no_json_or_hold_nan_are_422s_too(client):
    for raw, loc in (("{not json", ["body"]), (json.dumps(LINE).replace("0.6", "NaN"),
                                               ["body", "speed_mps"])):
        for route in ("/api/query", "/api/run"):
            response = client.post(route, content=raw,
                                   headers={"content-type": "application/json"})
            assert response.status_code == 422, (route, response.text)
            assert response.json()["detail"][0]["loc"][:len(loc)] == loc
    seconds = client.post("/api/run", json={**LINE, "seconds": 0})
    assert seconds.status_code == 422 and seconds.json()["detail"][0]["loc"] == [
        "body", "seconds"]


def test_runs_are_found_by_their_id_only_and_another_site_cannot_start_one(client):
    assert client.get("/api/run/" + "0" * 32).status_code == 404
    assert client.get("/api/run/" + "0" * 32 + "/video").status_code == 404
    assert client.get("/api/run/not-an-id").status_code == 422
    assert client.get("/api/run/..%2F..%2Fsummary.json").status_code in (404, 422)
    # a form posted from another page: no JSON content type, no run
    form = client.post("/api/run", content=json.dumps(LINE),
                       headers={"content-type": "application/x-www-form-urlencoded"})
    assert form.status_code == 422
    assert client.get("/", headers={"host": "rebound.example"}).status_code == 400


def test_rsg_ui_without_the_extra_names_the_install(tmp_path):
    code = ("import sys\nsys.modules['fastapi'] = None\nfrom rsg.cli import main\n"
            "sys.exit(main(['ui', '--port', '0']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2
    assert "pip install 'rsg-a1[ui]'" in done.stderr and "fastapi" in done.stderr


@pytest.fixture
def server(tmp_path):
    """``rsg ui`` on a free port of 127.0.0.1: its URL."""
    process = subprocess.Popen(
        [sys.executable, "-m", "rsg.cli", "ui", "--port", "0", "--out", str(tmp_path / "runs"),
         "--path", str(SHIPPED_LIBRARY)], cwd=ROOT, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        line = process.stderr.readline()
        match = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert match, line + process.stderr.read() if process.poll() is not None else line
        yield match.group()
    finally:
        process.terminate()
        process.wait(timeout=60)


# on the 400 px pad of 4 m: an S 2.4 m up the page, a line 3 m to the right
S_DRAWN = [(200 + 40 * np.sin(2 * np.pi * t), 330 - 240 * t) for t in np.linspace(0, 1, 60)]
LINE_DRAWN = [(50 + 10 * k, 200) for k in range(31)]
SETTLED = ("!state.inFlight && !state.pending && "
           "document.querySelectorAll('#ranked tr').length === 5")
RANKED = "[...document.querySelectorAll('#ranked tr')].map(r => r.cells[0].textContent)"
PLOT_INK = ("(() => { const d = plot.getContext('2d').getImageData(0, 0, plot.width, "
            "plot.height).data; let n = 0; for (let i = 0; i < d.length; i += 4) "
            "n += d[i] + d[i + 1] + d[i + 2] < 600; return [n, plot.toDataURL()]; })()")


def _type(page, selector: str, text: str) -> None:
    """Replace an input's text as typing does (its input event fires)."""
    page.evaluate(f"document.querySelector({selector!r}).select()")
    page.call("Input.insertText", text=text)
    assert page.evaluate(f"document.querySelector({selector!r}).value") == text


def _draw(page, points) -> tuple[list[str], list]:
    """Draw a stroke on the pad with the mouse; the ranked skills and the plot's ink."""
    pad = page.evaluate("(() => { const r = pad.getBoundingClientRect(); "
                        "return [r.x, r.y]; })()")
    page.drag([(pad[0] + x, pad[1] + y) for x, y in points])
    page.wait_for(SETTLED)
    return page.evaluate(RANKED), page.evaluate(PLOT_INK)


def test_the_page_ranks_a_drawn_s_and_line_and_plays_a_run(server, tmp_path):
    chromium = chromium_or_skip()
    with open_page(chromium, server, tmp_path / "profile") as page:
        page.wait_for("document.querySelectorAll('#env-class option').length === 12")
        assert page.evaluate("document.getElementById('env-class').value") == "Indoor Floor"
        _type(page, "#speed", "0.4")
        s_ranked, (s_ink, s_plot) = _draw(page, S_DRAWN)
        assert s_ranked[0] in ("forward_left--indoor_floor", "forward_right--indoor_floor")
        _type(page, "#speed", "0.6")
        line_ranked, (line_ink, line_plot) = _draw(page, LINE_DRAWN)
        assert forward_walk(line_ranked[0]) and line_ranked != s_ranked, line_ranked
        assert page.evaluate("document.getElementById('mode').textContent") == "execute"
        assert s_ink > 1500 and line_ink > 1500 and s_plot != line_plot  # drawn, redrawn
        _type(page, "#seconds", "2")
        page.click("#run")
        page.wait_for("document.getElementById('video').readyState >= 2 || "
                      "document.getElementById('video').error", timeout_s=240)
        video = page.wait_for("(() => { const v = document.getElementById('video'); "
                              "return v.currentTime > 0 && {error: v.error, readyState: "
                              "v.readyState, duration: v.duration, src: v.src}; })()", 20)
        assert video["error"] is None and video["readyState"] >= 2, video
        assert video["duration"] == pytest.approx(2.0, abs=0.2)
        assert page.evaluate("document.getElementById('run-state').textContent"
                             ).startswith("done")
        shown = page.evaluate("[...document.querySelectorAll('#decisions tbody tr')]"
                              ".map(r => r.cells[1].textContent)")
    run_url = video["src"].removesuffix("/video")
    with urllib.request.urlopen(run_url, timeout=10) as response:
        run = json.load(response)
    assert shown == [d["event"] for d in run["decisions"]] and shown[0] == "query"
    assert run["decisions"][0]["skill"] == line_ranked[0]  # the agent chose what was shown
    assert run["summary"]["sim_s"] == pytest.approx(2.0)
