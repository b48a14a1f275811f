"""Courses: the shipped default, segment lookup and height continuity, file validation."""

import json
import re

import numpy as np
import pytest

from sim.course import (
    Course,
    Segment,
    approach_course,
    build_terrain_map,
    is_staircase,
    load_course,
    random_course,
)
from sim.terrain import ENV_CLASSES, EnvParams
from sim.world import build_world


def test_default_course_has_six_distinct_classes_with_stairs_both_ways():
    course = load_course("default")
    classes = [s.env_class for s in course.segments]
    assert len(course.segments) >= 6
    assert len(set(classes)) >= 6
    assert {"UpStairs", "DownStairs"} <= set(classes)


def test_segment_index_follows_x():
    course = load_course("default")
    terrain = build_terrain_map(course, course.instances(0), seed=0)
    edges = np.cumsum([0.0] + [s.length_m for s in course.segments])
    mids = (edges[:-1] + edges[1:]) / 2
    np.testing.assert_array_equal(terrain.segment_index(mids), np.arange(len(mids)))
    assert terrain.segment_index(-1.0) == 0
    assert terrain.segment_index(edges[-1] + 5) == len(mids) - 1


def test_segments_join_at_the_height_where_the_last_one_ended():
    course = Course(segments=[Segment(env_class="UpStairs", length_m=3.0, friction=1.3,
                                      flatness=10.0, slope_rad=0.3),
                              Segment(env_class="Indoor Floor", length_m=2.0, friction=0.7)])
    terrain = build_terrain_map(course, course.instances(0), seed=0)
    top = terrain.height_at(np.array([2.98, 0.0]))
    landing = terrain.height_at(np.array([[3.5, 4.5], [0.0, 0.0]]))
    np.testing.assert_allclose(landing, top, atol=0.11)  # at most one riser apart
    assert top > 0.5


def test_an_approach_starts_on_floor_a_metre_before_the_stairs():
    stairs = EnvParams(env_class="UpStairs", friction=1.3, flatness=10.0, slope_rad=0.3)
    course = approach_course(Segment.of(stairs, 10.0))
    assert course.instances(0)[1] == stairs  # the segment keeps its instance
    terrain = build_terrain_map(course, course.instances(0), seed=0)
    x0 = course.spawn_x_m
    tread = 0.10 / np.tan(0.3)  # 0.324 m
    xs = x0 + np.array([-1.5, 0.0, 0.95, 1.0 + tread / 2, 1.0 + 1.5 * tread, 1.0 + 5.5 * tread])
    heights = terrain.height_at(np.stack([xs, np.zeros_like(xs)]))
    np.testing.assert_allclose(heights, [0.0, 0.0, 0.0, 0.0, 0.10, 0.50], atol=1e-6)


def test_missing_instance_values_are_drawn_from_the_class(tmp_path):
    course = Course(segments=[Segment(env_class="Grassland", length_m=2.0)])
    a, b = course.instances(1)[0], course.instances(1)[0]
    assert a == b and 0.5 <= a.friction <= 0.7


def test_bad_course_files_say_what_is_wrong(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"segments": [{"env_class": "Lava", "length_m": 2}]}))
    with pytest.raises(ValueError, match="Lava"):
        load_course(path)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="invalid course file"):
        load_course(path)
    with pytest.raises(FileNotFoundError):
        load_course(tmp_path / "missing.json")


def test_courses_too_large_or_ending_before_their_spawn_are_refused(tmp_path):
    floor = {"env_class": "Indoor Floor", "length_m": 2.0}
    cases = {"many": ({"segments": [floor] * 1000}, "at most 100 items"),
             "long": ({"segments": [{**floor, "length_m": 200.0}] * 3}, "at most 500 m long"),
             "spawn": ({"spawn_x_m": 1.5, "segments": [floor]},
                       "at least 1 m before the course's end (2 m), not at 1.5 m")}
    for name, (data, message) in cases.items():
        path = tmp_path / f"{name}.json"
        path.write_text(json.dumps(data))
        with pytest.raises(ValueError, match=re.escape(message)):
            load_course(path)
    assert Course(spawn_x_m=1.0, segments=[Segment(**floor)]).length_m == 2.0


# ---------------------------------------------------------------- random courses
SEEDS = range(30)


@pytest.fixture(scope="module")
def random_courses() -> list[Course]:
    return [random_course(seed) for seed in SEEDS]


def test_random_courses_are_named_by_their_seed_and_drawn_the_same_each_time(random_courses):
    assert [c.name for c in random_courses] == [f"random-{s}" for s in SEEDS]
    assert random_course(7) == random_courses[7]
    assert len({c.model_dump_json(exclude={"name"}) for c in random_courses}) == len(SEEDS)


def test_random_courses_keep_the_default_frame_and_end_on_a_flat_run_out(random_courses):
    default = load_course("default")
    for course in random_courses:
        assert (course.width_m, course.spawn_x_m) == (4.0, 1.5) == (default.width_m,
                                                                   default.spawn_x_m)
        assert 6 <= len(course.segments) - 1 <= 10
        run_out = course.segments[-1]
        assert run_out == Segment(env_class="Indoor Floor", length_m=4.0, friction=0.75,
                                  flatness=0.0, slope_rad=0.0)
        terrain = build_terrain_map(course, course.instances(0), seed=0)
        xs = np.linspace(course.length_m - 3.9, course.length_m, 20)
        heights = terrain.height_at(np.stack([xs, np.zeros_like(xs)]))
        np.testing.assert_allclose(heights, heights[0], atol=1e-9)  # flat to the end


def test_random_segments_hold_values_inside_their_class(random_courses):
    for course in random_courses:
        drawn = course.segments[:-1]
        first = drawn[0]
        assert first.length_m >= 2.5 and "Stairs" not in first.env_class  # 1 m past spawn
        instances = course.instances(123)  # every value is given: no seed changes them
        for seg, nxt, params in zip(drawn, course.segments[1:], instances, strict=False):
            assert seg.env_class != nxt.env_class
            assert 1.5 <= seg.length_m <= 4.0 and round(seg.length_m * 10) == seg.length_m * 10
            assert params == EnvParams(env_class=seg.env_class, friction=seg.friction,
                                       flatness=seg.flatness, slope_rad=seg.slope_rad)
            assert ENV_CLASSES[seg.env_class].contains(params, tol=0.0)
            if "Stairs" in seg.env_class:
                assert is_staircase(params, seg.length_m)
    classes = {s.env_class for c in random_courses for s in c.segments[:-1]}
    assert classes == set(ENV_CLASSES)  # 30 courses meet every class


def test_a_staircase_needs_risers_a_slope_treads_and_two_steps():
    def stairs(flatness, slope):
        return EnvParams(env_class="UpStairs", friction=1.3, flatness=flatness, slope_rad=slope)

    assert is_staircase(stairs(8.0, 0.3), 3.0)  # 8 cm risers, 0.26 m treads: 11 steps
    assert not is_staircase(stairs(0.4, 0.3), 3.0)  # 4 mm risers: a ramp
    assert not is_staircase(stairs(8.0, 0.04), 3.0)  # level: 2 m treads
    assert not is_staircase(stairs(2.0, 0.4), 3.0)  # 2 cm / tan(0.4) = 4.7 cm treads
    assert not is_staircase(stairs(13.0, 0.08), 3.0)  # 1.62 m treads: one riser in 3 m
    assert is_staircase(stairs(13.0, 0.08), 3.3)  # two in 3.3 m


def test_every_random_course_builds(random_courses):
    for course in random_courses:
        world = build_world(course)
        assert world.model.ngeom > len(course.segments)
        assert world.instances == course.instances(0)


def test_a_level_map_answers_its_height_everywhere_as_the_interpolation_does():
    from sim.course import TerrainMap

    edges, cols = np.array([0.0, 2.0]), ((0, 20),)
    level = TerrainMap(np.full((11, 21), 0.25), 0.0, -0.5, 0.1, edges, cols)
    bumpy = TerrainMap(np.full((11, 21), 0.25), 0.0, -0.5, 0.1, edges, cols)
    bumpy.heights[3, 4] = 0.3  # one cell off level: interpolated
    points = np.array([[0.05, 1.0, -3.0, 9.0], [0.0, 0.2, 0.0, -7.0]])  # two off the map
    np.testing.assert_array_equal(level.height_at(points), np.full(4, 0.25))
    out = np.empty((2, 2))
    assert level.height_at(points.reshape(2, 2, 2), out=out) is out
    np.testing.assert_array_equal(out, np.full((2, 2), 0.25))
    np.testing.assert_allclose(bumpy.height_at(points), np.full(4, 0.25))  # far from (3, 4)
    assert bumpy.height_at(np.array([0.4, -0.2]))[()] == pytest.approx(0.3)
