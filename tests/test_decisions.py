"""The decision benchmark's measures and its regret figures, on hand-built outcomes; the
choice evaluation's verdict; the label lookup."""

import numpy as np
import pytest

from agent.decision_episodes import performance
from agent.decision_figures import pair_figures, summarise
from agent.decisions import lookup_skill, out_of_range_instances
from rsg.contexts import EnvQuery
from rsg.graph.choice import _row
from sim.tasks import get_task
from sim.terrain import ENV_CLASSES


def _outcome(**values):
    n = len(next(iter(values.values())))
    base = {"fell": np.zeros(n, bool), "displacement": np.zeros((n, 2)),
            "mean_velocity": np.zeros((n, 2)), "mean_yaw_rate": np.zeros(n),
            "jumps": np.zeros(n, int), "airborne_s": np.zeros(n),
            "roll_rad": np.zeros(n),
            "upright_at_end": np.ones(n, bool), "standing_at_end": np.zeros(n, bool)}
    return {**base, **{k: np.asarray(v) for k, v in values.items()}}


def test_each_task_kind_is_measured_by_its_own_figure():
    # a gait: 1 - the report's tracking error of the mean velocity after the first second.
    # Forward Walking commands 0.6 m/s: 0.3 is half, 0.9 as far off, (0.6, 0.6) off by the
    # whole command, and a fall is 0 whatever it walked
    walk = _outcome(mean_velocity=[[0.3, 0.0], [0.9, 0.0], [0.6, 0.6], [0.6, 0.0]],
                    fell=[False, False, False, True])
    np.testing.assert_allclose(performance(get_task("Forward Walking"), walk),
                               [0.5, 0.5, 0.0, 0.0])
    # Forward Right (0.4 m/s, -0.4 rad/s): judged on its turn too, the larger error counts:
    # turning at -0.2 is 0.5 off; 0.3 m/s at the commanded turn is 0.25 off; walking straight
    # at 0.4 m/s, which a share of the distance walked along x would have scored best, is 0
    turn = _outcome(mean_velocity=[[0.4, 0.0], [0.3, 0.0], [0.4, 0.0]],
                    mean_yaw_rate=[-0.2, -0.4, 0.0])
    np.testing.assert_allclose(performance(get_task("Forward Right"), turn), [0.5, 0.75, 0.0])
    # Spin Clockwise Slow (-0.8 rad/s): -0.4 is half, turning the other way is 0
    spin = _outcome(mean_yaw_rate=[-0.4, 0.5])
    np.testing.assert_allclose(performance(get_task("Spin Clockwise Slow"), spin), [0.5, 0.0])
    # Jump in Place: its flight when it lands upright
    jump = _outcome(airborne_s=[0.3, 0.3], upright_at_end=[True, False])
    np.testing.assert_allclose(performance(get_task("Jump in Place"), jump), [0.3, 0.0])
    # Jump Forward: 0.3 m in 2 jumps is 0.15 m a jump, 3/4 of 0.20 m; 0.5 m in one is capped
    # at 1; backwards, no jump, or landing tipped are 0
    ahead = _outcome(displacement=[[0.3, 0.1], [0.5, 0.0], [-0.4, 0.0], [0.3, 0.0], [0.4, 0.0]],
                     jumps=[2, 1, 2, 0, 2], upright_at_end=[True, True, True, True, False])
    np.testing.assert_allclose(performance(get_task("Jump Forward"), ahead),
                               [0.75, 1.0, 0.0, 0.0, 0.0])
    # Jump Right (vy < 0): 0.3 m to the right in 2 jumps is 0.75
    right = _outcome(displacement=[[0.0, -0.3]], jumps=[2])
    np.testing.assert_allclose(performance(get_task("Jump Right"), right), [0.75])
    roll = _outcome(roll_rad=[np.pi, -3 * np.pi])
    np.testing.assert_allclose(performance(get_task("Roll"), roll), [0.5, 1.0])
    stand = _outcome(standing_at_end=[True, False])
    np.testing.assert_allclose(performance(get_task("Standup"), stand), [1.0, 0.0])


def _row_of(group, task, candidates, chosen):
    return {"group": group, "task": task, "candidates": candidates,
            "chosen": {r: {"policy": p, "mode": "execute", "performance": perf, "fell": fell}
                       for r, (p, perf, fell) in chosen.items()}}


def test_regret_against_the_oracle_over_a_pairs_instances():
    """Two instances of one pair: skill a scores (0.8, 0.6), b (1.0, 0.0, a fall): the oracle
    is a (mean 0.7, against b's 0.5). RSG picks a both times: regret 0; SBM picks b: regret
    1 - 0.5 / 0.7 = 0.2857, one fall more than the oracle in 2 episodes (> 1 in 5)."""
    rows = [
        _row_of("Grassland", "Forward Walking", {"a": (0.8, False), "b": (1.0, False)},
                {"rsg": ("a", 0.8, False), "sbm": ("b", 1.0, False),
                 "lookup": ("a", 0.8, False)}),
        _row_of("Grassland", "Forward Walking", {"a": (0.6, False), "b": (0.0, True)},
                {"rsg": ("a", 0.6, False), "sbm": ("b", 0.0, True),
                 "lookup": ("b", 0.0, True)})]
    [pair] = pair_figures(rows)
    assert pair["oracle"] == "a" and pair["oracle_performance"] == pytest.approx(0.7)
    assert pair["rsg"]["regret"] == pytest.approx(0.0)
    assert pair["sbm"]["regret"] == pytest.approx(1 - 0.5 / 0.7)
    assert pair["lookup"]["regret"] == pytest.approx(1 - 0.4 / 0.7)
    assert pair["sbm"]["falls"] == 1 and pair["sbm"]["oracle_falls"] == 0
    figures = summarise([pair])
    assert figures["rsg"] == {"median_regret": 0.0, "within_0_10": 1.0, "pairs": 1,
                              "worse_falls": 0}
    assert figures["sbm"]["within_0_10"] == 0.0 and figures["sbm"]["worse_falls"] == 1


def test_an_oracle_that_scores_nothing_leaves_no_regret():
    rows = [_row_of("UpStairs", "Standup", {"a": (0.0, False)},
                    {r: ("a", 0.0, False) for r in ("rsg", "sbm", "lookup")})]
    assert pair_figures(rows)[0]["rsg"]["regret"] == 0.0


def test_lookup_takes_the_perceived_class_or_the_nearest_that_has_the_task():
    ids = {"forward_walking--upstairs", "forward_walking--indoor_floor",
           "jump_forward--indoor_floor", "jump_forward--marble_slope_uphill"}
    stairs = EnvQuery(env_class="UpStairs", friction=1.3, flatness=8.0, slope_rad=0.3)
    assert lookup_skill(ids, "Forward Walking", stairs) == "forward_walking--upstairs"
    # no jump on stairs: of the classes with a jump, Marble Slope Uphill is nearest a
    # 0.3 rad slope
    assert lookup_skill(ids, "Jump Forward", stairs) == "jump_forward--marble_slope_uphill"
    with pytest.raises(ValueError, match="no skill for the task"):
        lookup_skill(ids, "Crawl", stairs)


def test_out_of_range_instances_lie_outside_every_class():
    for instance in out_of_range_instances(8):
        assert instance.label is None
        assert not any(c.contains(instance.params) for c in ENV_CLASSES.values())


def test_the_choice_verdict():
    """First-ranked 'a' walks 4.6 m against the best 'b' 5.0 (0.92 of it) with the same falls:
    passed; 4.4 m (0.88) fails, as does 4.8 m with one fall more."""
    def row(first_m, first_falls):
        figures = {"a": {"distance_m": first_m, "falls": first_falls, "episodes": 20},
                   "b": {"distance_m": 5.0, "falls": 0, "episodes": 20}}
        return _row("Grassland", "a", figures)

    assert row(4.6, 0)["passed"] and row(4.6, 0)["best"] == "b"
    assert row(4.6, 0)["distance_share"] == pytest.approx(0.92)
    assert not row(4.4, 0)["passed"] and not row(4.8, 1)["passed"]


def test_the_benchmark_runs_the_agents_decision_path_end_to_end(tmp_path):
    """On the five-skill test graph: one held-out instance per class, Forward Walking only;
    its skills exist on Indoor Floor and Marble Slope Uphill, so those are the two pairs."""
    from test_adapt import tiny_graph

    from agent.decisions import DecisionConfig, evaluate_decisions

    graph, _ = tiny_graph(tmp_path)
    graph.save(tmp_path)
    config = DecisionConfig(instances_per_class=1, out_of_range=0, episode_scale=0.5,
                            oracle_top=3, tasks=("Forward Walking",), workers=1)
    result = evaluate_decisions(tmp_path, config, progress=False)
    groups = [(p["group"], p["task"]) for p in result["pairs"]]
    assert groups == [("Indoor Floor", "Forward Walking"),
                      ("Marble Slope Uphill", "Forward Walking")]
    floor = result["pairs"][0]
    assert floor["oracle_performance"] > 0.5  # the floor walk tracks 0.6 m/s within half
    assert floor["lookup"]["policies"] == ["forward_walking--indoor_floor"]
    for ranker in ("rsg", "sbm", "lookup"):
        assert result[ranker]["pairs"] == 2
        assert all(p[ranker]["regret"] <= 1.0 for p in result["pairs"])
    assert result["out_of_range"]["rsg"]["pairs"] == 0
    # one row per instance of a class with the task; each graph ranker's top 3 of the named
    # task (the tiny graph has 2 Forward Walking skills), best first, the chosen skill the
    # first where executed
    assert sorted(r["group"] for r in result["rows"]) == [g for g, _ in groups]
    for row in result["rows"]:
        assert set(row["query"]) >= {"friction", "flatness", "slope_rad", "env_class"}
        for ranker in ("rsg", "sbm"):
            chosen = row["chosen"][ranker]
            scores = [score for _, score in chosen["ranked"]]
            assert len(scores) == 2 and scores == sorted(scores, reverse=True)
            assert all(skill.startswith("forward_walking--") for skill, _ in chosen["ranked"])
            if chosen["mode"] == "execute":
                assert chosen["policy"] == chosen["ranked"][0][0]
        assert row["chosen"]["lookup"]["ranked"] == []
    seconds = result["worker_seconds"]
    spent = seconds["perceive_s"] + seconds["decide_s"] + seconds["episodes_s"]
    assert seconds["episodes_s"] > 0 and seconds["perceive_s"] > 0
    assert spent < seconds["wall_s"] * config.workers


def test_quick_episodes_shorten_walks_and_jumps_but_not_poses():
    """``--quick`` runs 0.75 of a walk's 4 s and a jump's 3 s, but a roll or a stand-up, judged
    by the pose at the end, keeps its 5 s."""
    from agent.decisions import DecisionConfig

    quick = DecisionConfig.quick()
    assert [quick.episode_s(k) for k in ("locomotion", "jump", "roll", "standup")] == [
        3.0, 2.25, 5.0, 5.0]
    assert DecisionConfig().episode_s("locomotion") == 4.0


def test_an_episode_does_not_depend_on_the_batch_it_runs_in(monkeypatch):
    """The benchmark runs every candidate of the tasks of one ``dynamics_key`` in shared
    batches, gaits and composites stacked: each robot's episode must be what it is alone."""
    import agent.decision_episodes as episodes
    from rsg.adapt.composite import CompositePolicy, stack_policies
    from rsg.skills.collect import make_skill
    from sim.terrain import get_env_class

    def walk(task):
        return make_skill(task, "Grassland")

    policies = [walk("Forward Walking"), walk("Sidestep Left"),
                CompositePolicy([walk("Forward Walking"), walk("Sidestep Left")], [0.7, 0.3]),
                CompositePolicy([walk("Forward Walking"), walk("Sidestep Left")], [0.2, 0.8])]
    assert [rows for rows, _ in stack_policies(policies)] == [[0, 1], [2, 3]]
    params, task = get_env_class("Grassland").midpoint(), get_task("Forward Walking")
    monkeypatch.setattr(episodes, "MAX_ROBOTS_PER_SIM", 3)  # two batches, of 3 and 1
    together = episodes.run_policies(policies, params, task, seed=3, episode_s=1.0)
    assert together["displacement"][0, 0] > 0.2 and together["displacement"][1, 1] > 0.1
    for k, policy in enumerate(policies):
        alone = episodes.run_policies([policy], params, task, seed=3, episode_s=1.0)
        for key, values in alone.items():
            np.testing.assert_allclose(together[key][k], values[0], atol=1e-6, err_msg=key)


def test_tasks_share_episodes_only_where_their_dynamics_agree():
    from agent.decision_episodes import dynamics_key

    assert dynamics_key(get_task("Forward Walking")) == dynamics_key(get_task("Spin Clockwise"))
    assert dynamics_key(get_task("Forward Walking")) != dynamics_key(get_task("Forward Noise"))
    assert dynamics_key(get_task("Jump Forward")) == dynamics_key(get_task("Jump in Place"))
    assert dynamics_key(get_task("Roll")) != dynamics_key(get_task("Standup"))


def test_skills_of_one_policy_act_as_its_first(tmp_path):
    """Untuned, Forward Walking of Indoor Floor and of Grassland hold one policy (the task's
    defaults), as an adopted policy repeats: the benchmark runs it once, a composite takes
    it once; Sidestep Left is its own."""
    from rsg.skills.collect import make_skill
    from rsg.skills.library import SkillLibrary

    library = SkillLibrary(tmp_path)
    for task, env_class in [("Forward Walking", "Indoor Floor"), ("Sidestep Left", "Grassland"),
                            ("Forward Walking", "Grassland")]:
        library.add(make_skill(task, env_class))
    ids = ["forward_walking--grassland", "sidestep_left--grassland",
           "forward_walking--indoor_floor"]
    assert library.first_of_policy(ids) == {ids[0]: ids[0], ids[1]: ids[1], ids[2]: ids[0]}


def test_a_composite_is_its_own_policy_and_a_structured_one_is_its_parameters():
    """Two records of one gait, command and parameters share a fingerprint (an adopted
    policy); other parameters, or a composite of the same numbers, do not."""
    from rsg.skills.library import SkillRecord
    from rsg.skills.meta import SkillMeta

    def record(sid, family="locomotion", params=(0.5, 0.25)):
        meta = SkillMeta(id=sid, task="Forward Walking", env_class="Grassland", family=family,
                         kind="trot", params=list(params))
        return SkillRecord(meta=meta, command=(0.6, 0.0, 0.0), file=f"skills/{sid}.npz",
                           sha256="0" * 64)

    assert record("a").policy_fingerprint() == record("b").policy_fingerprint()
    assert record("a").policy_fingerprint() != record("a", params=(0.5, 0.3)).policy_fingerprint()
    assert (record("a", "composite").policy_fingerprint()
            != record("b", "composite").policy_fingerprint())

