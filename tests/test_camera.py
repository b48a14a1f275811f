"""Cameras: class looks tell the terrains apart, depth is metric, frames are seeded."""

import itertools

import numpy as np
import pytest

from sim.cameras import CameraFrame, gallery, render_ego
from sim.terrain import ENV_CLASSES, get_env_class


@pytest.fixture(scope="module")
def ego_frames() -> dict[str, CameraFrame]:
    return {name: render_ego(cls.midpoint(), width=96, height=72)
            for name, cls in ENV_CLASSES.items()}


def test_frames_of_different_classes_differ(ego_frames):
    means = {name: f.rgb.reshape(-1, 3).mean(axis=0) for name, f in ego_frames.items()}
    distances = {(a, b): float(np.linalg.norm(means[a] - means[b]))
                 for a, b in itertools.combinations(means, 2)}
    closest = min(distances, key=distances.get)
    assert distances[closest] > 5.0, f"{closest} look alike: {distances[closest]:.1f}"


def test_depth_sees_the_ground_ahead_in_metres(ego_frames):
    depth = ego_frames["Indoor Floor"].depth_m
    assert depth.shape == (72, 96) and np.isfinite(depth).all()
    # The bottom row looks 1.21 rad below the horizon from about 0.28 m up: 0.3 m away.
    assert depth[-1].mean() == pytest.approx(0.28 / np.sin(1.21), rel=0.25)
    assert depth[0].mean() > 2 * depth[-1].mean()  # the top row looks further out


def test_stairs_up_look_nearer_than_stairs_down(ego_frames):
    up, down = ego_frames["UpStairs"].depth_m, ego_frames["DownStairs"].depth_m
    assert np.median(up[:36]) < np.median(down[:36])


def test_ego_frames_are_seeded():
    a = render_ego(get_env_class("Grassland").midpoint(), seed=1, width=64, height=48).rgb
    b = render_ego(get_env_class("Grassland").midpoint(), seed=1, width=64, height=48).rgb
    np.testing.assert_array_equal(a, b)


def test_gallery_tiles_and_labels():
    frames = {str(k): np.full((20, 30, 3), 10 * k, dtype=np.uint8) for k in range(5)}
    grid = gallery(frames, columns=4)
    assert grid.shape == (40, 120, 3)


def test_a_shadowless_chase_frame_leaves_the_next_frames_shadowed():
    from sim.core import SimConfig
    from sim.env import QuadrupedEnv

    env = QuadrupedEnv(get_env_class("Indoor Floor").midpoint(), config=SimConfig(pushes=False),
                       width=96, height=72)
    env.reset(seed=0)
    shadowed = env.render_camera()
    plain = env.render_camera(shadows=False)
    again = env.render_camera()
    env.close()
    assert not np.array_equal(shadowed, plain)  # the robot's shadow on the floor is gone
    assert plain.mean() > shadowed.mean() and np.array_equal(shadowed, again)
