"""Terrain classes: the table, instance validation, and the built worlds measured by rays."""

import mujoco
import numpy as np
import pytest
from pydantic import ValidationError

from sim.course import single_env_course
from sim.terrain import (
    ENV_CLASSES,
    EnvParams,
    get_env_class,
    nearest_class,
    roughness_m,
    step_height_m,
)
from sim.world import TERRAIN_GROUP, build_world

GROUPS = np.array([1 if g == TERRAIN_GROUP else 0 for g in range(6)], dtype=np.uint8)


def ray_heights(world, xs: np.ndarray, ys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground height and hit geom at (x, y) points, by casting rays down onto the terrain."""
    m, d = world.model, mujoco.MjData(world.model)
    mujoco.mj_forward(m, d)
    heights, geoms = [], []
    geom_id = np.zeros(1, dtype=np.int32)
    for x, y in zip(xs, ys, strict=True):
        top = 50.0
        dist = mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), GROUPS,
                             1, -1, geom_id)
        assert dist >= 0, f"ray at ({x}, {y}) hit nothing"
        heights.append(top - dist)
        geoms.append(int(geom_id[0]))
    return np.array(heights), np.array(geoms)


def test_table_has_twelve_classes_with_the_prompt_ranges():
    assert len(ENV_CLASSES) == 12
    assert get_env_class("Marble Slope Downhill").slope_rad == (-0.3, -0.18)
    assert get_env_class("Grassland Slope Downhill").slope_rad == (-0.25, -0.15)
    assert get_env_class("uneven terrains").friction == (0.6, 1.2)
    assert get_env_class("Grass and Pebble").flatness == (0.0, 25.375)


@pytest.mark.parametrize("name", list(ENV_CLASSES))
def test_built_world_matches_sampled_instance(name):
    cls = get_env_class(name)
    params = cls.sample(np.random.default_rng(7))
    if cls.surface == "stairs":  # make sure the staircase has steps worth measuring
        params = params.model_copy(update={"flatness": max(params.flatness, 6.0),
                                           "slope_rad": params.slope_rad or 0.0})
        if abs(params.slope_rad) < 0.05:
            params = params.model_copy(update={"slope_rad": 0.2 if cls.slope_rad[1] > 0 else -0.2})
    world = build_world(single_env_course(params), seed=3)
    x0 = world.course.spawn_x_m
    xs = np.arange(x0 - 4.0, x0 + 12.0, 0.01)
    heights, geoms = ray_heights(world, xs, np.zeros_like(xs))

    slope = np.arctan(np.polyfit(xs, heights, 1)[0])
    assert slope == pytest.approx(params.slope_rad, abs=0.02)
    np.testing.assert_allclose(world.model.geom_friction[geoms, 0], params.friction)
    if cls.surface == "stairs":  # treads are flat: step height = gap between tread levels
        treads = heights[1:][np.abs(np.diff(heights)) < 1e-4]
        levels = np.unique(np.round(treads, 3))
        assert np.median(np.diff(levels)) == pytest.approx(step_height_m(params), abs=0.005)
    amplitude = roughness_m(params)
    if amplitude > 0.005:
        gx, gy = np.meshgrid(np.arange(x0, x0 + 3.0, 0.02), np.arange(-1.5, 1.5, 0.02))
        grid, _ = ray_heights(world, gx.ravel(), gy.ravel())
        trend = np.tan(params.slope_rad) * gx.ravel()
        spread = np.ptp(grid - trend)
        assert 0.8 * amplitude < spread < 1.05 * amplitude + 0.003


def test_terrain_map_agrees_with_rays():
    params = get_env_class("Grassland Slope Uphill").midpoint()
    world = build_world(single_env_course(params), seed=1)
    rng = np.random.default_rng(0)
    xs, ys = rng.uniform(0, 20, 50), rng.uniform(-6, 6, 50)
    rays, _ = ray_heights(world, xs, ys)
    np.testing.assert_allclose(world.terrain.height_at(np.stack([xs, ys])), rays, atol=0.005)


def test_contacts_softer_on_sand_and_grass_than_floor():
    timeconst = {}
    for name in ("Indoor Floor", "Grassland", "Grass and Sand"):
        model = build_world(single_env_course(get_env_class(name).midpoint())).model
        ground = [g for g in range(model.ngeom) if model.geom_group[g] == TERRAIN_GROUP]
        timeconst[name] = float(model.geom_solref[ground[0], 0])
    # sand as soft as grass: at 0.05 s the feet sank 14 cm into it and went through
    assert timeconst["Grass and Sand"] == timeconst["Grassland"] > timeconst["Indoor Floor"]
    assert timeconst["Indoor Floor"] == pytest.approx(0.02)


def test_sampling_stays_in_ranges_and_is_seeded():
    rng = np.random.default_rng(0)
    for cls in ENV_CLASSES.values():
        for _ in range(20):
            assert cls.contains(cls.sample(rng))
    a = get_env_class("Grassland").sample(np.random.default_rng(5))
    b = get_env_class("Grassland").sample(np.random.default_rng(5))
    assert a == b


@pytest.mark.parametrize("field,value", [("friction", -0.1), ("friction", 0.0),
                                         ("slope_rad", float("nan")), ("flatness", 1e6),
                                         ("slope_rad", 1.2)])
def test_env_params_reject_unphysical_values(field, value):
    values = {"friction": 0.5, "flatness": 1.0, "slope_rad": 0.0, field: value}
    with pytest.raises(ValidationError, match=field):
        EnvParams(**values)


def test_unknown_class_names_the_known_ones():
    with pytest.raises(ValidationError, match="Indoor Floor"):
        EnvParams(env_class="Lava", friction=0.5, flatness=0.0, slope_rad=0.0)


def test_nearest_class_of_unnamed_instances():
    ice = EnvParams(friction=0.05, flatness=0.0, slope_rad=0.0)
    assert nearest_class(ice).name == "Ice Surface"
    assert nearest_class(EnvParams(friction=0.9, flatness=2.4, slope_rad=0.2)).name == \
        "Marble Slope Uphill"
    assert nearest_class(EnvParams(friction=1.3, flatness=10, slope_rad=-0.2)).name == "DownStairs"
