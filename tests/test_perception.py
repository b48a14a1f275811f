"""Perception: the depth geometry against hand-built frames, the offline estimator on held-out
rendered frames, fusion, and the command line."""

import json
import math

import numpy as np
import pytest

from perception.evaluate import (
    AGENT_FRAME_SIZE,
    HELD_OUT_SEED,
    classes_ahead,
    evaluate,
    evaluate_courses,
    render_frames,
)
from perception.fake import ScriptedTerrainModel
from perception.ground import (
    NEAR_X_M,
    fit_ground,
    ground_ahead,
    level_points,
    measure_ground,
)
from perception.models import FusedTerrainModel
from perception.offline import (
    OfflineTerrainModel,
    class_probabilities,
    gain_through_origin,
    load_classifier,
    rgb_features,
    roughness_gains,
    train_classifier,
)
from rsg.cli import main
from sim.cameras import CameraFrame, save_png
from sim.course import Course, Segment, load_course
from sim.terrain import ENV_CLASSES


def camera_rotation(pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """World-from-camera of a camera looking along heading ``yaw``, ``pitch`` below the
    horizon (columns: image right, image up, backwards)."""
    s, c = math.sin(pitch_rad), math.cos(pitch_rad)
    level = np.array([[0.0, s, -c], [-1.0, 0.0, 0.0], [0.0, c, s]])
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    return np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]]) @ level


def plane_frame(height_m: float, slope_rad: float, pitch_rad: float = 0.6,
                yaw_rad: float = 0.5, size: tuple[int, int] = (60, 80)) -> CameraFrame:
    """The depth frame of the ground z = -h + tan(slope) x' (x' along the heading) seen from
    the origin: depth t along the optical axis solves t (R d)_z = -h + tan(slope) t (R d)_x'."""
    h, w = size
    f = (h / 2) / math.tan(math.radians(35.0))
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack([(u + 0.5 - w / 2) / f, -(v + 0.5 - h / 2) / f, -np.ones((h, w))], -1)
    rot = camera_rotation(pitch_rad, yaw_rad)
    world = rays @ rot.T
    along = world[..., 0] * math.cos(yaw_rad) + world[..., 1] * math.sin(yaw_rad)
    denom = world[..., 2] - math.tan(slope_rad) * along
    depth = np.where(denom < -1e-6, -height_m / np.minimum(denom, -1e-6), np.inf)
    return CameraFrame(rgb=np.zeros((h, w, 3), np.uint8), depth_m=depth, fovy_deg=70.0,
                       world_from_camera=rot)


@pytest.mark.parametrize("slope", [0.0, 0.2, -0.25])
def test_a_plane_is_recovered_exactly_whatever_the_heading(slope):
    frame = plane_frame(0.3, slope)
    points = level_points(frame)
    fit = fit_ground(points)
    assert fit.slope_rad == pytest.approx(slope, abs=1e-9)
    assert fit.roughness_m == pytest.approx(0.0, abs=1e-9)
    # every point lies on the ground, tan(slope) x - 0.3 below the camera, in the level frame
    np.testing.assert_allclose(points[:, 2], math.tan(slope) * points[:, 0] - 0.3, atol=1e-9)
    assert len(points) == np.isfinite(frame.depth_m).sum() > 1000


def test_steps_read_as_their_mean_slope_and_their_height():
    # a staircase of 5 cm steps every 25 cm: slope atan(0.2), residual peak-to-peak 5 cm
    x = np.linspace(0.25, 2.0, 4000)
    y = np.tile(np.linspace(-0.5, 0.5, 10), 400)
    z = 0.05 * np.floor(x / 0.25)
    fit = fit_ground(np.stack([x, y, z], 1))
    assert fit.slope_rad == pytest.approx(math.atan(0.2), abs=0.01)
    assert fit.roughness_m == pytest.approx(0.05, rel=0.1)
    assert fit_ground(np.zeros((10, 3))) is None  # too few points ahead


def kinked_ground(kink_x_m: float, near_slope_rad: float, far_slope_rad: float) -> np.ndarray:
    """Points 0.28 m below the camera at x = 0, 0-2 m ahead and 1.2 m wide, inclined at
    ``near_slope`` up to x = kink and at ``far_slope`` after it (one continuous surface)."""
    x, y = np.meshgrid(np.linspace(0.0, 2.0, 801), np.linspace(-0.6, 0.6, 13))
    z = (-0.28 + math.tan(near_slope_rad) * np.minimum(x, kink_x_m)
         + math.tan(far_slope_rad) * np.maximum(x - kink_x_m, 0.0))
    return np.stack([x.ravel(), y.ravel(), z.ravel()], 1)


def test_the_near_band_decides_the_ground_the_feet_reach():
    # level up to the near band's end (0.75 m), 0.3 rad after: the near band reads level
    points = kinked_ground(NEAR_X_M[1], 0.0, 0.3)
    near = ground_ahead(points)
    assert near.slope_rad == pytest.approx(0.0, abs=1e-9)
    assert near.roughness_m == pytest.approx(0.0, abs=1e-9)
    # one plane through the whole window 0.25-2 m (length L 1.75, mean m 1.125, T = 1.25 m of
    # it past the kink k): b = tan(0.3) (T^3 / 3 - (m - k) T^2 / 2) / (L^3 / 12) = 0.248,
    # atan 0.243 rad: stairs, under feet still on level ground
    assert fit_ground(points).slope_rad == pytest.approx(0.243, abs=0.002)
    # the reverse: a slope ending in level ground reads as the slope while the feet are on it
    assert ground_ahead(kinked_ground(NEAR_X_M[1], -0.2, 0.0)).slope_rad == pytest.approx(-0.2)
    # ground hidden in the near band (less than MIN_POINTS points there): the whole window
    far = kinked_ground(0.0, 0.0, 0.1)
    far = far[far[:, 0] > NEAR_X_M[1]]
    assert ground_ahead(far) == fit_ground(far)
    assert ground_ahead(far).slope_rad == pytest.approx(0.1)


def test_a_long_tread_of_the_classified_stairs_keeps_the_whole_window():
    # 10 cm risers every 1 m (0.1 rad stairs), the first at x = 1 m: the near band is one
    # level tread; the whole window 0.25-2 m climbs: b = 0.1 (T^2 / 2 - (m - k) T) / (L^3 / 12)
    # = 0.084 with L 1.75, m 1.125, the riser at k = 1 and T = 1 m past it
    x, y = np.meshgrid(np.linspace(0.0, 2.0, 801), np.linspace(-0.6, 0.6, 13))
    z = -0.28 + 0.1 * np.floor(x)
    points = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    upstairs, floor = ENV_CLASSES["UpStairs"], ENV_CLASSES["Indoor Floor"]
    assert ground_ahead(points).slope_rad == pytest.approx(0.0, abs=1e-9)
    assert ground_ahead(points, floor).slope_rad == pytest.approx(0.0, abs=1e-9)
    # the classifier's UpStairs contradicts the level tread and fits the window: kept
    assert ground_ahead(points, upstairs) == fit_ground(points)
    assert fit_ground(points).slope_rad == pytest.approx(0.084, abs=0.002)
    # a class that fits neither band's slope: the near band decides
    assert ground_ahead(points, ENV_CLASSES["DownStairs"]).slope_rad == pytest.approx(0.0)


def test_class_probabilities_are_a_softmax_of_the_standardised_features():
    weights = {"mean": np.array([1.0, 0.0]), "scale": np.array([2.0, 1.0]),
               "coef": np.array([[1.0, 0.0], [0.0, 1.0]]), "intercept": np.array([0.0, 0.5])}
    p = class_probabilities(np.array([[3.0, 0.5]]), weights)  # logits (1, 1)
    np.testing.assert_allclose(p, [[0.5, 0.5]])


@pytest.fixture(scope="module")
def held_out():
    return render_frames(2, HELD_OUT_SEED + 500, progress=False)


def test_the_shipped_estimator_reads_held_out_frames(held_out):
    model = OfflineTerrainModel()
    right = [model.perceive([f]).env_class == p.env_class for p, f in held_out]
    slope = [abs(model.perceive([f]).slope_rad - p.slope_rad) <= 0.05 for p, f in held_out]
    assert np.mean(right) >= 0.9 and np.mean(slope) >= 0.9
    raw = [abs(measure_ground([f]).slope_rad - p.slope_rad) for p, f in held_out]
    assert max(raw) < 0.05  # the depth fit alone, before clamping into the class


def test_the_roughness_gain_is_least_squares_through_the_origin():
    # t = (3, 6, 10), m = (1, 2, 3): g = (3 + 12 + 30) / (1 + 4 + 9) = 45 / 14
    assert gain_through_origin(np.array([3.0, 6.0, 10.0]), np.array([1.0, 2.0, 3.0])) == \
        pytest.approx(45 / 14)


def test_the_shipped_estimator_reads_roughness_without_bias(held_out):
    # the near band of smooth noise shows about a third of the field's peak-to-peak height:
    # read with gain 1, Grassland's 0.25-9 reads 0.1-2.7; with the fitted gain the reading's
    # median ratio to the truth is near 1 on every rough surface
    model = OfflineTerrainModel(clamp=False)
    assert 2.5 < model.flatness_gains["noise"] < 4.0
    ratios: dict[str, list[float]] = {}
    for p, f in held_out:
        if p.resolved_class.surface not in ("flat", "stairs") and p.flatness > 0.5:
            ratios.setdefault(p.resolved_class.surface, []).append(
                model.perceive([f]).flatness / p.flatness)
    assert set(ratios) == {"noise", "pebbles", "blocks"}
    for surface, r in ratios.items():
        assert 0.7 < np.median(r) < 1.4, (surface, r)


def test_evaluate_counts_every_frame_in_the_confusion_matrix():
    result = evaluate(OfflineTerrainModel(), per_class=1, seed=HELD_OUT_SEED + 900,
                      progress=False)
    assert result["frames"] == 12 == np.sum(result["confusion"])
    assert result["class_accuracy"] == np.trace(result["confusion"]) / 12
    assert set(result["flatness_ratio_median"]) <= {"stairs", "noise", "pebbles", "blocks"}


def test_a_trained_classifier_is_plain_arrays_and_a_stale_one_is_refused(held_out, tmp_path):
    path = tmp_path / "clf.npz"
    frames, params = [f for _, f in held_out], [p for p, _ in held_out]
    assert train_classifier(frames, params, path) == 1.0  # it can fit its own training set
    weights = load_classifier(path)
    assert weights["coef"].shape == (12, rgb_features(frames[0].rgb).size)
    gains = dict(zip(weights["gain_surfaces"].tolist(), weights["gain_values"], strict=True))
    assert gains == roughness_gains(frames, params)
    assert set(gains) == {"stairs", "noise", "pebbles", "blocks"}  # flat ground has none
    np.savez(path, **{**weights, "feature_version": np.array(-1)})
    with pytest.raises(ValueError, match="rebuild"):
        load_classifier(path)


def test_fusion_keeps_the_llm_class_and_measures_the_slope(held_out):
    params, frame = next((p, f) for p, f in held_out if p.env_class == "Marble Slope Uphill")
    llm = ScriptedTerrainModel(["[Marble Slope Uphill, 0.9, 2.4, 0.25]"])
    q = FusedTerrainModel(llm).perceive([frame])
    assert (q.env_class, q.friction, q.source) == ("Marble Slope Uphill", 0.9, "fused")
    assert abs(q.slope_rad - params.slope_rad) < 0.02 < abs(0.25 - params.slope_rad)
    assert llm.calls[0][2] == 1 and "Marble Slope Uphill: friction" in llm.calls[0][0]


def test_the_cli_perceives_a_rendered_class_and_an_image(held_out, tmp_path, capsys):
    assert main(["perceive", "--render", "Grassland", "--model", "offline", "--json"]) == 0
    q = json.loads(capsys.readouterr().out)
    assert q["env_class"] == "Grassland" and q["source"] == "offline"
    params, frame = held_out[0]
    save_png(tmp_path / "frame.png", frame.rgb)
    assert main(["perceive", str(tmp_path / "frame.png"), "--model", "offline", "--json"]) == 0
    q = json.loads(capsys.readouterr().out)
    assert q["env_class"] == params.env_class
    assert any("no depth" in c for c in q["corrections"])


def test_the_cli_names_the_missing_key(monkeypatch, capsys):
    monkeypatch.delenv("GEMINI_API_KEY", raising=False)
    monkeypatch.delenv("GOOGLE_API_KEY", raising=False)
    assert main(["perceive", "--render", "Grassland", "--model", "gemini"]) == 2
    assert "GEMINI_API_KEY" in capsys.readouterr().err


def test_classify_multiplies_the_odds_of_its_frames(held_out):
    model = OfflineTerrainModel()
    (_, a), (_, b) = held_out[0], held_out[5]
    pa, pb = (class_probabilities(rgb_features(f.rgb)[None], model.weights)[0] for f in (a, b))
    name, p = model.classify([a])
    np.testing.assert_allclose(p, pa, rtol=1e-9)
    assert name == model.classes[int(pa.argmax())]
    _, p = model.classify([a, b])
    np.testing.assert_allclose(p, pa * pb / (pa * pb).sum(), rtol=1e-6, atol=1e-12)


# ---------------------------------------------------------------- along a course
def test_the_ground_ahead_is_every_class_within_half_a_metre():
    course = load_course("default")  # edges 0, 4, 8, 11, 12.5, 15.5, ...
    assert classes_ahead(course, 3.4) == ["Indoor Floor"]
    assert classes_ahead(course, 3.6) == ["Indoor Floor", "Grassland"]
    assert classes_ahead(course, 3.5) == ["Indoor Floor", "Grassland"]  # the end counts
    assert classes_ahead(course, 10.75) == ["UpStairs", "Indoor Floor"]
    assert classes_ahead(course, 11.0) == ["Indoor Floor"]
    assert classes_ahead(course, 12.0, ahead_m=4.0) == ["Indoor Floor", "DownStairs",
                                                        "Grass and Sand"]
    assert classes_ahead(course, 40.0) == ["Indoor Floor"]  # past the end: the last


TINY = Course(name="tiny", spawn_x_m=1.5, segments=[
    Segment(env_class="Indoor Floor", length_m=2.5, friction=0.75),
    Segment(env_class="Grassland", length_m=2.5, friction=0.6, flatness=4.0)])


def test_a_course_is_scored_frame_by_frame_from_spawn_to_the_goal():
    # frames at 1.5, 1.75, ..., 4.5 (0.5 m short of the end): 13; an answer that is always
    # floor is right at 1.5 to 2.25 (the floor ends at 2.5, which is grass)
    model = ScriptedTerrainModel(["[Indoor Floor, 0.75, 0, 0]"])
    result = evaluate_courses(model, [TINY], frame_size=(160, 90), progress=False)
    assert result["frames"] == 13 == len(model.calls)
    assert result["right"] == pytest.approx(4 / 13)
    assert result["courses"] == [{"course": "tiny", "frames": 13, "right": 4 / 13}]
    assert result["misses"][0] == {"course": "tiny", "x_m": 2.5, "true": ["Grassland"],
                                   "answered": "Indoor Floor"}
    assert result["miss_counts"] == {"Grassland -> Indoor Floor": 9}
    # an answer the slope contradicts is made consistent first, as the worker does
    stairs = ScriptedTerrainModel(["[UpStairs, 1.3, 8, 0]"])
    result = evaluate_courses(stairs, [TINY], frame_size=(160, 90), progress=False)
    assert {m["answered"] for m in result["misses"]} == {"Uneven Terrains"}


def test_the_agent_sees_frames_of_the_size_measured():
    from agent.loop import AgentConfig

    assert AgentConfig().video_size == AGENT_FRAME_SIZE


def test_the_cli_measures_perception_along_a_course_file(tmp_path, capsys):
    path = tmp_path / "tiny.json"
    path.write_text(TINY.model_dump_json())
    assert main(["eval", "perception", "--course", str(path), "--out", str(tmp_path),
                 "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 13 and result["courses"][0]["course"] == "tiny"
    assert len(result["misses"]) == round((1 - result["right"]) * 13)
    assert json.loads((tmp_path / "perception_courses.json").read_text()) == result
    with pytest.raises(SystemExit) as exit_info:  # argparse refuses it (rsg.cli_types.episodes)
        main(["eval", "perception", "--course", "random", "--courses", "0"])
    assert exit_info.value.code == 2 and "--courses" in capsys.readouterr().err
