"""The consistency rule (``perception.consistency``): hand-worked answers against the table's
ranges, and the rule on the paths the agent's queries take (the worker, the depth models).

Distances below are ``nearest_class``'s: per property, the distance to the class's range over
the table's span (friction 1.49, flatness 25.375, slope 0.7), squared and summed."""

import numpy as np
import pytest
from test_perception import plane_frame

from agent.perception_worker import PerceptionWorker
from perception.consistency import consistent, slope_fits, slope_range, slope_window
from perception.errors import ModelUnavailable
from perception.fake import ScriptedTerrainModel
from perception.ground import GroundFit
from perception.models import FusedTerrainModel
from perception.offline import OfflineTerrainModel, query_from_ground
from rsg.contexts import EnvQuery
from sim.terrain import ENV_CLASSES


def query(env_class, friction, flatness, slope_rad, **kw) -> EnvQuery:
    return EnvQuery(env_class=env_class, friction=friction, flatness=flatness,
                    slope_rad=slope_rad, **kw)


def values(q: EnvQuery) -> tuple:
    return q.env_class, q.friction, q.flatness, q.slope_rad


def test_the_windows_come_from_the_table():
    assert slope_range(ENV_CLASSES["UpStairs"]) == (0.05, 0.4)  # the table: 0 to 0.4
    assert slope_range(ENV_CLASSES["DownStairs"]) == (-0.26, -0.05)  # the table: -0.26 to 0
    assert slope_range(ENV_CLASSES["Grassland Slope Uphill"]) == (0.06, 0.1)
    assert slope_window(ENV_CLASSES["UpStairs"]) == (0.05, pytest.approx(0.45))
    assert slope_window(ENV_CLASSES["Indoor Floor"]) == (-0.05, 0.05)
    assert slope_window(ENV_CLASSES["Marble Slope Uphill"]) == pytest.approx((0.10, 0.30))
    assert slope_window(ENV_CLASSES["Grassland Slope Uphill"]) == pytest.approx((0.05, 0.15))


def test_level_stairs_are_read_as_the_level_class_the_values_point_to():
    # the parkour crest: "UpStairs, slope 0, flatness 8". Slope 0 fits the six level classes;
    # Uneven Terrains is nearest: (1.3 - 1.2) / 1.49 -> 0.0045, against Grassland's
    # ((1.3 - 0.7) / 1.49)^2 = 0.162 and Indoor Floor's (0.4 / 1.49)^2 + (8 / 25.375)^2 = 0.171
    q = consistent(query("UpStairs", 1.3, 8.0, 0.0, source="llm"))
    assert values(q) == ("Uneven Terrains", 1.2, 8.0, 0.0) and q.source == "llm"
    assert q.corrections == (
        "UpStairs contradicted by slope_rad 0 (fits 0.05 to 0.45): read as Uneven Terrains, "
        "the nearest class it fits",
        "friction 1.3 clamped to 1.2 (range 0.6 to 1.2)")


def test_a_slope_class_on_level_ground_is_read_as_a_level_class():
    # Marble Slope Uphill fits 0.1 to 0.3 rad; at slope 0 Uneven Terrains holds every value
    # (distance 0), Indoor Floor is (2.4 / 25.375)^2 = 0.009 away
    q = consistent(query("Marble Slope Uphill", 0.9, 2.4, 0.0))
    assert values(q) == ("Uneven Terrains", 0.9, 2.4, 0.0)
    assert q.corrections == ("Marble Slope Uphill contradicted by slope_rad 0 (fits 0.1 to 0.3): "
                             "read as Uneven Terrains, the nearest class it fits",)


def test_stairs_read_as_climbing_while_the_slope_descends_become_downstairs():
    # -0.2 fits DownStairs, Marble Slope Downhill and Grassland Slope Downhill; DownStairs holds
    # all three values
    q = consistent(query("UpStairs", 1.3, 10.0, -0.2))
    assert values(q) == ("DownStairs", 1.3, 10.0, -0.2) and len(q.corrections) == 1


@pytest.mark.parametrize("name", list(ENV_CLASSES))
def test_an_answer_in_range_is_returned_as_it_is(name):
    q = ENV_CLASSES[name].midpoint()
    answer = query(name, q.friction, q.flatness, q.slope_rad, corrections=("earlier",))
    assert consistent(answer) is answer
    assert consistent(query(None, 0.9, 2.4, 0.0)).env_class is None  # no class: passes through


def test_a_slope_just_inside_the_tolerance_keeps_the_class_and_is_clamped():
    q = consistent(query("Marble Slope Uphill", 0.9, 2.4, 0.11))  # 0.04 below the range
    assert values(q) == ("Marble Slope Uphill", 0.9, 2.4, 0.15)
    assert q.corrections == ("slope_rad 0.11 clamped to 0.15 (range 0.15 to 0.25)",)
    q = consistent(query("Grassland", 0.6, 3.0, 0.04))  # level within 0.05
    assert values(q) == ("Grassland", 0.6, 3.0, 0.0)
    assert q.corrections == ("slope_rad 0.04 clamped to 0 (range 0 to 0)",)
    steep_enough = query("UpStairs", 1.3, 8.0, 0.06)
    assert consistent(steep_enough) is steep_enough


def test_a_slope_just_outside_the_tolerance_changes_the_class():
    # 0.09 fits UpStairs and Grassland Slope Uphill (0.05 to 0.15); the latter is nearer:
    # ((0.9 - 0.7) / 1.49)^2 = 0.018 against UpStairs' ((1.2 - 0.9) / 1.49)^2 = 0.041
    q = consistent(query("Marble Slope Uphill", 0.9, 2.4, 0.09))
    assert values(q) == ("Grassland Slope Uphill", 0.7, 2.4, 0.09)
    assert q.corrections[0].startswith("Marble Slope Uphill contradicted by slope_rad 0.09")
    assert q.corrections[1] == "friction 0.9 clamped to 0.7 (range 0.5 to 0.7)"
    q = consistent(query("UpStairs", 1.3, 8.0, 0.04))
    assert q.env_class == "Uneven Terrains"
    q = consistent(query("Grassland", 0.6, 3.0, 0.06))
    assert q.env_class == "Grassland Slope Uphill" and q.slope_rad == 0.06


def test_flatness_and_friction_are_clamped_but_never_change_the_class():
    q = consistent(query("UpStairs", 1.3, 30.0, 0.3))
    assert values(q) == ("UpStairs", 1.3, 13.125, 0.3)
    assert q.corrections == ("flatness 30 clamped to 13.125 (range 0 to 13.125)",)
    q = consistent(query("Ice Surface", 0.9, 0.0, 0.0))
    assert values(q) == ("Ice Surface", 0.1, 0.0, 0.0)


def test_a_slope_that_fits_no_class_keeps_the_named_one_and_its_value():
    # the decision benchmark's steep descents: -0.42 rad on marble reaches the graph as it
    # is, not as Marble Slope Downhill's -0.3
    q = consistent(query("UpStairs", 1.3, 8.0, 0.5, corrections=("earlier",)))
    assert values(q) == ("UpStairs", 1.3, 8.0, 0.5)
    assert q.corrections == (
        "earlier",
        "UpStairs contradicted by slope_rad 0.5 (fits 0.05 to 0.45), and no class fits it: "
        "UpStairs kept")
    q = consistent(query("Marble Slope Downhill", 0.9, 3.2, -0.42))
    assert values(q) == ("Marble Slope Downhill", 0.9, 3.2, -0.42)


@pytest.mark.parametrize("answer", [
    ("UpStairs", 1.3, 8.0, 0.0), ("Marble Slope Uphill", 0.9, 2.4, 0.0),
    ("Marble Slope Uphill", 0.9, 2.4, 0.09), ("Ice Surface", 0.05, 0.0, 0.3),
    ("UpStairs", 1.5, 30, -0.6)])
def test_the_rule_is_idempotent_and_ends_inside_the_chosen_class(answer):
    once = consistent(query(*answer))
    assert consistent(once) is once
    chosen = ENV_CLASSES[once.env_class]
    if any(slope_fits(c, answer[3]) for c in ENV_CLASSES.values()):
        assert chosen.contains(once)
    else:  # beyond every class: the slope as measured, the rest inside
        assert once.slope_rad == answer[3]
        assert chosen.contains(once.model_copy(update={"slope_rad": chosen.slope_rad[0]}))


def test_flatness_only_breaks_ties_between_the_classes_the_slope_fits():
    # friction 0.05 and slope 0 fit Ice Surface and Grass and Pebble alike; flatness 20 lies
    # in Grass and Pebble's range only
    assert consistent(query("Marble Slope Uphill", 0.05, 20.0, 0.0)).env_class == \
        "Grass and Pebble"
    # the offline estimator at x 21.5 m of the default course, the marble's crest ahead: the
    # depth fit's 20.5 units across the change of slope do not outweigh friction. Slope 0.096
    # fits UpStairs and Grassland Slope Uphill: ((0.9 - 0.7) / 1.49)^2 = 0.018 for the latter,
    # ((1.2 - 0.9) / 1.49)^2 = 0.041 for UpStairs, which flatness would make the nearer:
    # 0.041 + (7.375 / 25.375)^2 = 0.125 against 0.018 + (14.375 / 25.375)^2 = 0.339
    q = consistent(query("Marble Slope Uphill", 0.9, 20.5, 0.096))
    assert values(q) == ("Grassland Slope Uphill", 0.7, 6.125, 0.096)


# ---------------------------------------------------------------- on the agent's paths
def test_the_worker_hands_the_agent_a_consistent_answer():
    worker = PerceptionWorker(ScriptedTerrainModel(["[UpStairs, 1.3, 8, 0]"]), latency_steps=0)
    try:
        worker.submit([], step=0)
        q = worker.wait_first()
    finally:
        worker.close()
    assert values(q) == ("Uneven Terrains", 1.2, 8.0, 0.0) and q.source == "llm"
    assert q.corrections[0].startswith("UpStairs contradicted by slope_rad 0")


def test_the_fallback_answer_is_made_consistent_too():
    failing = ScriptedTerrainModel([ModelUnavailable("fake timeout")])
    worker = PerceptionWorker(failing, ScriptedTerrainModel(["[DownStairs, 1.3, 6, 0]"]),
                              latency_steps=0)
    try:
        worker.submit([], step=0)
        q = worker.wait_first()
    finally:
        worker.close()
    assert q.env_class == "Uneven Terrains" and worker.failures == ["fake timeout"]


def test_a_measured_slope_is_judged_before_it_is_clamped():
    # the offline estimator's crest: Marble Slope Uphill with the depth fit level (0.003 rad)
    # and 1.81 cm rough (4.525 units): before, the slope was clamped to 0.15 and the
    # contradiction hidden
    marble = ENV_CLASSES["Marble Slope Uphill"]
    q = query_from_ground(marble, GroundFit(0.003, 0.0181, 500), "offline")
    assert values(q) == ("Uneven Terrains", 0.9, pytest.approx(4.525), 0.0)
    assert q.corrections == (
        "Marble Slope Uphill contradicted by slope_rad 0.003 (fits 0.1 to 0.3): read as Uneven "
        "Terrains, the nearest class it fits", "slope_rad 0.003 clamped to 0 (range 0 to 0)")
    kept = query_from_ground(marble, GroundFit(0.003, 0.0181, 500), "offline", clamp=False)
    assert values(kept) == ("Marble Slope Uphill", 0.9, pytest.approx(4.525), 0.003)


def test_the_roughness_is_read_with_the_surfaces_gain():
    # Grassland (smooth noise) with 0.6 cm of roughness in the near band: 1.5 units read with
    # gain 1, 4.5 with the noise gain 3; a stair class's gain does not apply to it
    grass = ENV_CLASSES["Grassland"]
    level = GroundFit(0.0, 0.006, 500)
    assert query_from_ground(grass, level, "offline").flatness == pytest.approx(1.5)
    read = query_from_ground(grass, level, "offline", flatness_gains={"noise": 3.0})
    assert read.flatness == pytest.approx(4.5)
    other = query_from_ground(grass, level, "offline", flatness_gains={"stairs": 3.0})
    assert other.flatness == pytest.approx(1.5)


def test_fusion_of_an_llm_class_with_level_depth_follows_the_depth():
    llm = ScriptedTerrainModel(["[UpStairs, 1.3, 8, 0.3]"])
    q = FusedTerrainModel(llm).perceive([plane_frame(0.3, 0.0)])  # level ground, 30 cm below
    assert values(q) == ("Uneven Terrains", 1.2, pytest.approx(0.0, abs=1e-6), 0.0)
    assert q.source == "fused" and q.corrections[0].startswith("UpStairs contradicted by")


# ---------------------------------------------------------------- with the classifier's odds
# Flat floor read as UpStairs (the offline estimator, friction its class's midpoint 1.35):
# slope 0 fits the six level classes. Ranked on friction, Uneven Terrains is nearest
# ((1.35 - 1.2) / 1.49)^2 = 0.010, Indoor Floor ((1.35 - 0.9) / 1.49)^2 = 0.091 away; by the
# classifier's odds Indoor Floor, its runner-up, is the most probable class that fits.
FLOOR_AS_STAIRS = {"UpStairs": 0.62, "Indoor Floor": 0.25, "DownStairs": 0.08,
                   "Uneven Terrains": 0.03, "Grassland": 0.02}


def test_given_the_odds_the_most_probable_class_the_slope_fits_is_chosen():
    answer = query("UpStairs", 1.35, 0.5, 0.0)
    q = consistent(answer, FLOOR_AS_STAIRS)
    assert values(q) == ("Indoor Floor", 0.9, 0.0, 0.0)
    assert q.corrections == (
        "UpStairs contradicted by slope_rad 0 (fits 0.05 to 0.45): read as Indoor Floor, "
        "the most probable class it fits (p 0.25)",
        "friction 1.35 clamped to 0.9 (range 0.6 to 0.9)",
        "flatness 0.5 clamped to 0 (range 0 to 0)")
    assert consistent(answer).env_class == "Uneven Terrains"  # without them: unchanged
    # descending, the odds pick Marble Slope Downhill over the nearest, DownStairs
    odds = {"UpStairs": 0.5, "Marble Slope Downhill": 0.3, "DownStairs": 0.1}
    assert consistent(query("UpStairs", 1.35, 8.0, -0.2), odds).env_class == \
        "Marble Slope Downhill"
    assert consistent(query("UpStairs", 1.35, 8.0, -0.2)).env_class == "DownStairs"


def test_the_odds_change_nothing_where_the_slope_fits_and_ties_fall_to_the_ranking():
    fits = query("UpStairs", 1.35, 8.0, 0.3)
    assert consistent(fits, {"Indoor Floor": 0.9, "UpStairs": 0.1}) is fits
    # no fitting class has any probability: the ranking decides, as without odds
    q = consistent(query("UpStairs", 1.35, 0.5, 0.0), {"UpStairs": 1.0})
    assert q.env_class == "Uneven Terrains"
    assert q.corrections[0].endswith("read as Uneven Terrains, the most probable class it "
                                     "fits (p 0)")
    # a slope no class fits keeps the named class, odds or not
    assert consistent(query("UpStairs", 1.3, 8.0, 0.5), FLOOR_AS_STAIRS).env_class == \
        "UpStairs"


def test_the_offline_estimator_hands_its_odds_to_the_rule(monkeypatch):
    stairs = ENV_CLASSES["UpStairs"]
    level = GroundFit(0.0, 0.002, 500)
    assert query_from_ground(stairs, level, "offline").env_class == "Uneven Terrains"
    q = query_from_ground(stairs, level, "offline", probabilities=FLOOR_AS_STAIRS)
    assert values(q) == ("Indoor Floor", 0.9, 0.0, 0.0)
    model = OfflineTerrainModel()
    odds = np.array([FLOOR_AS_STAIRS.get(c, 0.0) for c in model.classes])
    monkeypatch.setattr(model, "classify", lambda frames: ("UpStairs", odds / odds.sum()))
    q = model.perceive([plane_frame(0.3, 0.0)])  # level ground
    assert q.env_class == "Indoor Floor" and q.source == "offline"
    assert consistent(q) is q  # the worker's pass leaves it as it is
