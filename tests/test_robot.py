"""The A1 model against the reference numbers, and the PD loop."""

import mujoco
import numpy as np
import pytest

from sim import constants as c
from sim.core import SimConfig
from sim.course import single_env_course
from sim.env import QuadrupedEnv
from sim.terrain import get_env_class
from sim.world import build_world

QUIET = SimConfig(pushes=False, domain_randomization=False, observation_noise=False)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_world(single_env_course(get_env_class("Indoor Floor").midpoint())).model


def test_total_mass_matches_reference(model):
    total = float(model.body_mass.sum())
    assert total == pytest.approx(12.45, rel=0.02)
    assert total == pytest.approx(4.713 + 4 * (0.696 + 1.013 + 0.226), abs=1e-6)


def test_joints_actuators_and_ranges_in_constants_order(model):
    names = [model.joint(i).name for i in range(1, model.njnt)]
    assert names == list(c.JOINT_NAMES)
    assert [model.actuator(i).name for i in range(model.nu)] == list(c.JOINT_NAMES)
    np.testing.assert_allclose(model.jnt_range[1:4], [[-0.8029, 0.8029], [-1.0472, 4.1888],
                                                      [-2.6965, -0.9163]])
    np.testing.assert_allclose(model.actuator_forcerange, np.tile([-33.5, 33.5], (12, 1)))
    assert model.opt.timestep == pytest.approx(0.005)


def test_pd_torque_is_kp_error_minus_kd_velocity_clipped():
    env = QuadrupedEnv(config=QUIET)
    env.reset(seed=0)
    action = np.zeros(12, dtype=np.float32)
    action[1] = 8.0  # FL thigh target +2 rad: saturates
    action[4] = 0.4  # FR thigh target +0.1 rad: linear
    env.step(action)
    d = env.data
    mujoco.mj_forward(env.sim.models[0], d)  # forces of the current state
    q, qd = d.qpos[7:], d.qvel[6:]
    expected = np.clip(28.0 * (d.ctrl - q) - 0.7 * qd, -33.5, 33.5)
    np.testing.assert_allclose(d.actuator_force, expected, atol=1e-9)
    assert d.actuator_force[1] == pytest.approx(33.5)
    assert d.ctrl[4] == pytest.approx(0.8 + 0.25 * 0.4)


def test_policy_step_is_four_physics_steps_of_5ms():
    env = QuadrupedEnv(config=QUIET)
    env.reset(seed=0)
    t0 = env.data.time
    env.step(np.zeros(12, dtype=np.float32))
    assert env.data.time - t0 == pytest.approx(0.02)


def test_standing_10s_holds_settled_height_without_falling():
    env = QuadrupedEnv(config=SimConfig(episode_length_s=12.0, pushes=False,
                                        domain_randomization=False, observation_noise=False))
    env.reset(seed=0)
    zero = np.zeros(12, dtype=np.float32)
    for _ in range(50):  # settle for 1 s
        env.step(zero)
    settled = float(env.sim.state.base_height[0])
    heights = []
    for _ in range(500):
        _, _, terminated, truncated, _ = env.step(zero)
        assert not (terminated or truncated)
        heights.append(float(env.sim.state.base_height[0]))
    assert 0.25 < settled < 0.30  # reference: about 0.27 m for this pose under Kp 28
    assert np.max(np.abs(np.array(heights) - settled)) < 0.02
