"""The gymnasium env and its batched form: interface, determinism, termination, pushes."""

import numpy as np
import pytest
import torch

from sim.core import ACTOR_OBS_DIM, PRIVILEGED_OBS_DIM, SimConfig
from sim.env import QuadrupedEnv
from sim.vec_env import BatchedQuadrupedEnv


def rollout(env: QuadrupedEnv, seed: int, steps: int = 40, **options):
    obs, _ = env.reset(seed=seed, options=options or None)
    actions = np.random.default_rng(123).uniform(-0.5, 0.5, size=(steps, 12)).astype(np.float32)
    trace = [obs]
    for a in actions:
        obs, reward, *_ = env.step(a)
        trace.append(np.append(obs, reward))
    return trace


def test_spaces_and_info():
    env = QuadrupedEnv(privileged=True)
    obs, info = env.reset(seed=0)
    assert obs.shape == (ACTOR_OBS_DIM,) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    for _ in range(10):  # land from the spawn height
        obs, reward, terminated, truncated, info = env.step(np.zeros(12, dtype=np.float32))
    assert isinstance(reward, float) and not terminated and not truncated
    assert set(info) >= {"reward_terms", "base_lin_vel", "base_ang_vel", "foot_contact",
                         "privileged_obs"}
    assert info["privileged_obs"].shape == (PRIVILEGED_OBS_DIM,)
    assert set(info["reward_terms"]) == set(env.task.reward_scales)
    assert sum(info["reward_terms"].values()) == pytest.approx(reward)
    assert info["foot_contact"].all()  # standing on four feet


def test_seeded_resets_are_deterministic():
    env_a, env_b = QuadrupedEnv(), QuadrupedEnv()
    for x, y in zip(rollout(env_a, seed=5), rollout(env_b, seed=5), strict=True):
        np.testing.assert_array_equal(x, y)
    different = rollout(env_a, seed=6)
    assert not np.allclose(different[1], rollout(env_b, seed=5)[1])


def test_reset_options_switch_task_and_terrain():
    env = QuadrupedEnv()
    env.reset(seed=0, options={"env": "Grassland", "task": "Spin Clockwise"})
    assert env.task.name == "Spin Clockwise"
    assert env.world.instances[0].env_class == "Grassland"
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"friction": 0.5})
    with pytest.raises(ValueError, match="unknown task"):
        env.reset(options={"task": "Moonwalk"})


def test_flipped_robot_terminates_except_when_lying_is_the_task():
    env = QuadrupedEnv(config=SimConfig(pushes=False))
    env.reset(seed=0, options={"task": "Forward Walking", "init_pose": "back"})
    _, _, terminated, _, _ = env.step(np.zeros(12, dtype=np.float32))
    assert terminated
    env.reset(seed=0, options={"task": "Roll", "init_pose": "back"})
    for _ in range(25):
        _, _, terminated, truncated, _ = env.step(np.zeros(12, dtype=np.float32))
        assert not (terminated or truncated)
    assert env.sim.fallen()[0]


def test_episode_truncates_at_its_length():
    env = QuadrupedEnv(config=SimConfig(episode_length_s=0.5, pushes=False))
    env.reset(seed=0)
    flags = [env.step(np.zeros(12, dtype=np.float32))[3] for _ in range(25)]
    assert flags == [False] * 24 + [True]


def test_pushes_kick_the_base_every_interval():
    zero = np.zeros(12, dtype=np.float32)
    speeds = {}
    for pushes in (False, True):
        env = QuadrupedEnv(config=SimConfig(pushes=pushes, push_interval_s=1.0,
                                            domain_randomization=False))
        env.reset(seed=0)
        speeds[pushes] = [np.linalg.norm(env.step(zero)[4]["base_lin_vel"][:2])
                          for _ in range(52)]
    np.testing.assert_allclose(speeds[True][:50], speeds[False][:50])  # none before 1 s
    assert max(speeds[False][40:]) < 0.02  # standing still
    assert speeds[True][50] > 0.05  # kicked at the end of step 50, seen at step 51


def test_batched_env_of_one_matches_single_env():
    single = QuadrupedEnv()
    obs, _ = single.reset(seed=9)
    batched = BatchedQuadrupedEnv(1, seed=9)
    bobs, privileged = batched.reset()
    np.testing.assert_allclose(bobs[0].numpy(), obs, rtol=1e-6)
    assert privileged.shape == (1, PRIVILEGED_OBS_DIM)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(20, 12)).astype(np.float32)
    for a in actions:
        obs, reward, *_ = single.step(a)
        bobs, breward, *_ = batched.step(torch.from_numpy(a[None]))
        np.testing.assert_allclose(bobs[0].numpy(), obs, rtol=1e-5, atol=1e-6)
        assert breward[0].item() == pytest.approx(reward, rel=1e-5, abs=1e-6)


def test_batched_env_shapes_and_auto_reset():
    venv = BatchedQuadrupedEnv(4, task="Forward Walking", seed=0,
                               config=SimConfig(episode_length_s=0.1))
    obs, privileged = venv.reset()
    assert obs.shape == (4, ACTOR_OBS_DIM) and obs.dtype == torch.float32
    assert privileged.shape == (4, PRIVILEGED_OBS_DIM)
    for _ in range(5):
        obs, reward, _, truncated, info = venv.step(torch.zeros(4, 12))
        assert reward.shape == (4,) and set(info["reward_terms"]) == set(venv.task.reward_scales)
    assert truncated.all() and torch.equal(info["time_outs"], truncated)
    assert info["episode"]["length"].tolist() == [5, 5, 5, 5]
    assert (venv.sim.steps == 0).all()  # reset at once
