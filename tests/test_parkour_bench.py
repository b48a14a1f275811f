"""``rsg bench parkour``: its figures by hand, and the bench end to end on the tiny graph."""

import json

import pytest
from test_adapt import tiny_graph

from agent.parkour_bench import ParkourBenchConfig, plot_parkour, run_parkour_bench, summarise


def _run(seed, completed, falls, per_class, failed, sim_s, wall_s, composed=(),
         compose_wall_s=0.0):
    return {"seed": seed, "completed": completed, "falls": falls, "falls_per_class": per_class,
            "recovery_failed": failed, "sim_s": sim_s, "wall_s": wall_s,
            "composed": list(composed), "compose_wall_s": compose_wall_s}


def test_summary_by_hand():
    runs = [_run(0, True, 1, {"UpStairs": 1}, 0, 50.0, 40.0),
            _run(1, False, 3, {"UpStairs": 2, "Grassland": 1}, 1, 30.0, 40.0,
                 composed=["q1", "q2"], compose_wall_s=12.25)]
    figures = summarise(runs)
    assert figures["runs"] == 2 and figures["completed"] == 1
    assert figures["falls_mean"] == 2.0 and figures["falls_std"] == 1.0  # (1 + 3) / 2, |1 - 2|
    assert figures["falls_per_class"] == {"Grassland": 1, "UpStairs": 3}
    assert figures["recovery_failed"] == 1
    assert figures["composes"] == 2 and figures["compose_wall_s"] == 12.2  # rounded
    assert figures["sim_s_mean"] == 40.0 and figures["wall_s_mean"] == 40.0
    assert figures["realtime_factor"] == 1.0  # (50 + 30) / (40 + 40)


def test_the_bench_runs_seeds_in_workers_on_a_course_file(tmp_path):
    graph, _ = tiny_graph(tmp_path / "lib")
    graph.save(tmp_path / "lib")
    course = tmp_path / "short.json"
    course.write_text(json.dumps({"name": "short", "width_m": 4.0, "spawn_x_m": 1.0,
                                  "segments": [{"env_class": "Indoor Floor", "length_m": 3.5}]}))
    config = ParkourBenchConfig(seeds=2, first_seed=3, course=str(course), pushes=False,
                                max_sim_s=8.0, workers=2)
    result = run_parkour_bench(tmp_path / "lib", config, progress=False)
    assert [r["seed"] for r in result["per_run"]] == [3, 4]
    assert result["runs"] == 2 and result["config"]["seeds"] == 2
    for run in result["per_run"]:  # 2 m of floor to walk at about 0.5 m/s
        assert run["course"] == "short" and run["completed"] and run["share"] == 1.0
        assert 2.0 <= run["sim_s"] < 8.0 and run["falls"] == 0 and run["wall_s"] > 0
    assert result["completed"] == 2 and result["falls_mean"] == 0.0
    assert result["realtime_factor"] == pytest.approx(
        sum(r["sim_s"] for r in result["per_run"]) / sum(r["wall_s"] for r in result["per_run"]),
        abs=0.01)
    plot_parkour(result, tmp_path / "bench.png")
    assert (tmp_path / "bench.png").stat().st_size > 10_000
