"""Task profiles from intents and sketches, against paths whose motion is known."""

import json

import cv2
import numpy as np
import pytest

from agent.intents import TaskIntent
from agent.profiles import intent_profile
from rsg.contexts import constant_profile
from rsg.graph.data import GraphContexts, SkillInfo
from rsg.sketches import load_sketch, path_from_image, sketch_profile

HALF_CIRCLE = np.stack([np.sin(np.linspace(0, np.pi, 60)),
                        1 - np.cos(np.linspace(0, np.pi, 60))], 1)  # r = 1 m, turning left


def test_walking_a_circle_turns_at_speed_over_radius():
    q = sketch_profile(HALF_CIRCLE, 0.5).array()
    np.testing.assert_allclose(q[:, :4], [[1, 0, 0, 0.5]] * 11, atol=1e-9)
    assert (q[:, 4] == 1).all()  # counter-clockwise
    np.testing.assert_allclose(q[:, 6], 0.5, rtol=0.1)  # v / r
    fixed = sketch_profile(HALF_CIRCLE, 0.5, heading="fixed").array()
    np.testing.assert_allclose(fixed[5, :2], [0, 1], atol=0.05)  # halfway: moving sideways
    np.testing.assert_allclose(fixed[10, :2], [-1, 0], atol=0.1)
    assert (fixed[:, 6] == 0).all()


def test_a_drawn_stroke_becomes_its_path(tmp_path):
    t = np.linspace(0, np.pi, 80)
    img = np.full((260, 300, 3), 255, np.uint8)
    pts = np.stack([50 + 100 * np.sin(t), 230 - 100 * (1 - np.cos(t))], 1).astype(np.int32)
    cv2.polylines(img, [pts], False, (0, 0, 0), 5)
    path = path_from_image(img, metres_per_pixel=0.01)
    np.testing.assert_allclose(path[-1], [0.0, 2.0], atol=0.05)  # from the lower end up
    assert np.abs(np.linalg.norm(path - [0.0, 1.0], axis=1) - 1.0).max() < 0.06
    yaw = sketch_profile(path, 0.5).array()[:, 6]
    np.testing.assert_allclose(yaw[2:], 0.5, rtol=0.1)  # the stroke's first cells are rougher
    np.testing.assert_allclose(yaw[:2], 0.5, rtol=0.4)
    cv2.imwrite(str(tmp_path / "s.png"), img)
    np.testing.assert_allclose(load_sketch(tmp_path / "s.png"), path)
    with pytest.raises(ValueError, match="no stroke"):
        path_from_image(np.full((50, 50), 255, np.uint8))


def test_json_sketches_and_their_errors(tmp_path):
    (tmp_path / "p.json").write_text(json.dumps(HALF_CIRCLE.tolist()))
    np.testing.assert_allclose(load_sketch(tmp_path / "p.json"), HALF_CIRCLE)
    (tmp_path / "bad.json").write_text(json.dumps([1, 2, 3]))
    with pytest.raises(ValueError, match="list of"):
        load_sketch(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="two distinct"):
        sketch_profile(np.zeros((5, 2)), 0.5)
    with pytest.raises(ValueError, match="positive"):
        sketch_profile(HALF_CIRCLE, 0.0)


def test_the_shipped_sketch_is_an_s():
    from rsg.sketches import SHIPPED_SKETCH

    q = sketch_profile(load_sketch(SHIPPED_SKETCH, 0.005), 0.4).array()
    signs = q[:, 4] - q[:, 5]
    assert signs[2] == 1 and signs[8] == -1  # left, then right


def test_intent_profiles_named_and_free():
    profile = constant_profile(0.6, 0.0, 0.0)
    contexts = GraphContexts((SkillInfo("fw", "Forward Walking", "Indoor Floor"),),
                             np.zeros((1, 4, 3)), np.repeat(profile[None, None], 4, axis=1))
    named = intent_profile(TaskIntent(task="Forward Walking"), contexts)
    np.testing.assert_allclose(named.array(), profile)
    free = intent_profile(TaskIntent(vx_mps=0.2, vy_mps=0.2, yaw_rate_radps=-0.3), contexts)
    np.testing.assert_allclose(free.array(), constant_profile(0.2, 0.2, -0.3))
    with pytest.raises(ValueError, match="no skill for the task"):
        intent_profile(TaskIntent(task="Crawl"), contexts)


def test_a_named_task_means_its_skills_weighted_by_the_environment_scores():
    """Two Forward Walking skills, on the floor at 0.6 m/s and on stairs at 0.3 m/s, and a
    spin: with S_env = (0.9, 0.8, 1.0) the weights are softmax((0.9, 0.8) / 0.05) =
    (e^2, 1) / (e^2 + 1) = (0.8808, 0.1192); the spin's score does not count."""
    floor, stairs = constant_profile(0.6, 0.0, 0.0), constant_profile(0.3, 0.0, 0.0)
    spin = constant_profile(0.0, 0.0, 4.0)
    contexts = GraphContexts(
        (SkillInfo("fw-floor", "Forward Walking", "Indoor Floor"),
         SkillInfo("fw-stairs", "Forward Walking", "UpStairs"),
         SkillInfo("spin", "Spin Counter-clockwise", "Indoor Floor")),
        np.zeros((3, 2, 3)), np.stack([np.repeat(p[None], 2, axis=0)
                                       for p in (floor, stairs, spin)]))
    named = intent_profile(TaskIntent(task="Forward Walking"), contexts,
                           np.array([0.9, 0.8, 1.0])).array()
    w = np.exp(2.0) / (np.exp(2.0) + 1.0)
    np.testing.assert_allclose(w, 0.880797, atol=1e-6)
    np.testing.assert_allclose(named[:, 3], w * 0.6 + (1 - w) * 0.3)  # the speeds blend
    np.testing.assert_allclose(named[:, :3], [[1.0, 0.0, 0.0]] * 11)
    stairs_first = intent_profile(TaskIntent(task="Forward Walking"), contexts,
                                  np.array([0.2, 0.95, 1.0])).array()
    np.testing.assert_allclose(stairs_first[:, 3], 0.3, atol=1e-6)  # e^-15: the floor is gone
    # without scores: the anchor class's skill
    np.testing.assert_allclose(intent_profile(TaskIntent(task="Forward Walking"),
                                              contexts).array(), floor)
