"""Courses: the shipped default, segment lookup and height continuity, file validation."""

import json

import numpy as np
import pytest

from sim.course import Course, Segment, approach_course, build_terrain_map, load_course
from sim.terrain import EnvParams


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
