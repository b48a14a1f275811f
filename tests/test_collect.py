"""Collection: the pair rules, and a quick build that writes, reloads and resumes."""

from dataclasses import replace

import numpy as np
import torch

from rsg.skills.budgets import BuildConfig
from rsg.skills.collect import build_library, excluded, pairs, skill_id
from rsg.skills.gait import PARAM_RANGES
from rsg.skills.library import SkillLibrary
from sim.tasks import TASKS


def test_pair_rules():
    assert excluded(TASKS["Jump Forward"], "UpStairs") == "no jumping or rolling on stairs"
    assert excluded(TASKS["Gallop"], "Ice Surface") is not None
    assert excluded(TASKS["Forward Walking"], "Grass and Pebble") is None
    all_pairs = pairs()
    assert len(set(all_pairs)) == len(all_pairs)
    assert all_pairs[0][1] == "Indoor Floor"  # anchors first
    assert {e for _, e in all_pairs} == {
        "Indoor Floor", "Ice Surface", "UpStairs", "DownStairs", "Marble Slope Uphill",
        "Marble Slope Downhill", "Grassland", "Grassland Slope Uphill",
        "Grassland Slope Downhill", "Grass and Pebble", "Uneven Terrains", "Grass and Sand"}


def test_quick_build_writes_reloads_and_resumes(tmp_path):
    only = [("Forward Walking", "Indoor Floor"), ("Jump in Place", "Indoor Floor"),
            ("Forward Walking", "Grassland")]
    library = build_library(tmp_path, BuildConfig.quick(), only=only)
    assert sorted(library.ids) == sorted(skill_id(*p) for p in only)
    arrays = library.arrays(skill_id("Forward Walking", "Grassland"))
    assert arrays["env_contexts"].shape == (8, 3)
    assert arrays["task_contexts"].shape == (8, 11, 7)
    assert (arrays["env_contexts"][:, 0] >= 0.5).all()  # Grassland friction range
    grass = library.record(skill_id("Forward Walking", "Grassland")).meta
    assert grass.train_return is not None and len(grass.params) == len(PARAM_RANGES)
    for skill_name in library.ids:
        skill = SkillLibrary(tmp_path).load(skill_name)
        skill.reset(2)
        mean, _ = skill(torch.zeros(2, 44))
        assert mean.shape == (2, 12) and torch.isfinite(mean).all()
    before = (tmp_path / "manifest.json").read_text()
    build_library(tmp_path, BuildConfig.quick(), only=only)  # nothing left to do
    assert (tmp_path / "manifest.json").read_text() == before
    forward = library.arrays(skill_id("Forward Walking", "Indoor Floor"))["task_contexts"]
    assert np.mean(forward[:, :, 0]) > 0.0  # rollouts head forward


def test_report_and_info_of_a_quick_library(tmp_path, capsys):
    import json

    from rsg.cli import main
    from rsg.skills.report import report

    only = [("Forward Walking", "Indoor Floor"), ("Jump in Place", "Indoor Floor")]
    library = build_library(tmp_path, BuildConfig.quick(), only=only)
    rows = {r["task"]: r for r in report(library, episodes=2)}
    walk, jump = rows["Forward Walking"], rows["Jump in Place"]
    assert walk["episodes"] == 2 and 0 <= walk["falls"] <= 2
    assert {"tracking_error", "distance_ratio", "return"} <= set(walk)
    assert {"airborne_s", "landed_upright"} <= set(jump) and "tracking_error" not in jump
    capsys.readouterr()  # drop the build's progress output
    assert main(["library", "info", "--json", "--path", str(tmp_path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_skills"] == 2 and info["envs"] == ["Indoor Floor"]
    assert {s["family"] for s in info["skills"]} == {"locomotion", "jump"}


def test_held_out_choice_ranks_falls_then_tracking_then_return():
    from rsg.skills.collect import TRACKING_TOLERANCE, held_out_choice

    # fewer falls wins over a better return and better tracking
    assert held_out_choice(np.array([1, 0]), np.array([0.0, 0.5]), np.array([9.0, 1.0])) == 1
    # with equal falls, both above the tolerance: the smaller tracking error
    assert held_out_choice(np.array([0, 0, 0]), np.array([0.4, 0.2, 0.3]),
                           np.array([9.0, 1.0, 5.0])) == 1
    # both within the tolerance: the return decides
    inside = TRACKING_TOLERANCE / 2
    assert held_out_choice(np.array([0, 0]), np.array([0.0, inside]),
                           np.array([1.0, 2.0])) == 1


def test_warm_starts_per_pair_class_and_anchor(tmp_path):
    from rsg.skills.collect import warm_start
    from rsg.skills.gait import CLIMB_PARAMS, WALK_UP_PARAMS

    empty = SkillLibrary(tmp_path)
    assert warm_start("Forward Walking", "UpStairs", empty) == list(CLIMB_PARAMS)
    assert warm_start("Backward Walking", "UpStairs", empty) == list(WALK_UP_PARAMS)
    assert warm_start("Forward Walking", "Indoor Floor", empty) is None
    assert warm_start("Forward Walking", "Grassland", empty) is None  # no anchor built yet


def test_budget_per_family_and_class():
    from rsg.skills.budgets import FOCUS, budget

    config = BuildConfig()
    # Forward Walking transferred to Grass and Pebble: the focus budget, 3 + 16 instances
    walk = budget("Forward Walking", "Grass and Pebble", True, config, seed=5)
    assert walk.tune.generations == FOCUS.tune.generations and walk.tune.seed == 5
    assert (walk.instances, walk.held_out) == (3, 16)
    # the table's terms less the regularisers (torques, action rate)
    assert walk.tune.terms == ("lin_vel_tracking", "ang_vel_tracking", "base_height")
    # its anchor, another task there, and the same task on an easier class
    assert budget("Forward Walking", "Indoor Floor", False, config).tune == replace(
        config.anchor, terms=walk.tune.terms)
    assert budget("Pace", "Grass and Pebble", True, config).tune.generations == (
        config.hard.generations)
    assert budget("Pace", "UpStairs", True, config).tune.generations == (
        config.hard.generations)
    # Forward Walking on UpStairs keeps the start searched for it
    assert budget("Forward Walking", "UpStairs", True, config).tune.generations == 0
    easy = budget("Forward Walking", "Grassland", True, config)
    assert (easy.tune.generations, easy.instances, easy.held_out) == (
        config.transfer.generations, 1, 4)
    # stand-up: the motion budget on the time stood, no reward terms
    rise = budget("Standup", "UpStairs", True, config)
    assert (rise.tune.fitness, rise.tune.terms) == ("standing_s", None)
    # the directional jumps on their travel: forward and back the jump budget (5 s
    # episodes), sideways its own on the report's 10 s; Jump in Place on its return
    ahead = budget("Jump Forward", "Grassland", True, config)
    assert (ahead.tune.fitness, ahead.tune.generations, ahead.tune.episode_s) == (
        "jump_travel", config.jump.generations, 5.0)
    for task in ("Jump Left", "Jump Right"):
        side = budget(task, "Grassland", True, config)
        assert (side.tune.fitness, side.tune.generations, side.tune.episode_s) == (
            "jump_travel", config.sideways_jump.generations, 10.0)
    assert budget("Jump in Place", "Grassland", True, config).tune.generations == (
        config.transfer.generations)
    assert budget("Jump Forward", "Indoor Floor", False, config).tune.fitness == "jump_travel"
    assert budget("Jump in Place", "Indoor Floor", False, config).tune.fitness == "returns"
    focus = budget("Jump Backward", "Marble Slope Uphill", True, config)
    assert (focus.tune.fitness, focus.held_out) == ("jump_travel", FOCUS.held_out)
