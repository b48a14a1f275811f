"""The gymnasium env and its batched form: interface, determinism, termination, pushes."""

import numpy as np
import pytest
import torch

from sim.core import ACTOR_OBS_DIM, PRIVILEGED_OBS_DIM, QuadrupedSim, SimConfig
from sim.course import single_env_course
from sim.env import QuadrupedEnv
from sim.tasks import get_task
from sim.terrain import get_env_class
from sim.vec_env import BatchedQuadrupedEnv
from sim.world import build_world, shared_world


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
                          for _ in range(102)]
    np.testing.assert_allclose(speeds[True][:50], speeds[False][:50])  # none before 1 s
    assert max(speeds[False][40:]) < 0.02  # standing still
    assert speeds[True][50] > 0.05  # kicked at the end of step 50, seen at step 51
    assert speeds[True][100] > speeds[True][99] + 0.05  # and again after step 100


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


def test_batches_of_one_instance_share_its_world_and_step_as_on_a_fresh_one():
    """A compiled world serves the next batch of its course and seed unchanged: a batch on
    it, after another batch randomised and stepped its robots, steps bit for bit as one on
    a world compiled anew."""
    course = single_env_course(get_env_class("Grass and Pebble").sample(
        np.random.default_rng(2)))
    actions = np.random.default_rng(7).uniform(-1.0, 1.0, (30, 4, 12))

    def trace(sim: QuadrupedSim) -> list[np.ndarray]:
        sim.reset(np.arange(4), np.random.default_rng(0), seeds=np.arange(4))
        return [sim.obs.copy()] + [sim.step(a)[0].copy() for a in actions]

    def batch(world):
        return QuadrupedSim(world, get_task("Forward Mass"), 4)

    first = batch(shared_world(course, 5))
    trace(first)
    again = batch(shared_world(course, 5))
    assert again.world is first.world is BatchedQuadrupedEnv(
        1, course=course, terrain_seed=5).world
    assert shared_world(course, 6) is not first.world
    for a, b in zip(trace(again), trace(batch(build_world(course, 5))), strict=True):
        np.testing.assert_array_equal(a, b)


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


def test_threaded_physics_steps_the_same_trajectories_bit_for_bit():
    """Robots stepped on 3 threads (7 blocks of one, each taken by the first thread free) or
    one after another: the same trajectories to the last bit, through resets, pushes,
    randomisation and noise."""
    config = SimConfig(episode_length_s=0.6, push_interval_s=0.2)  # resets and pushes
    actions = torch.from_numpy(np.random.default_rng(5).uniform(-1.5, 1.5, (70, 7, 12)))

    def run(threads: int) -> list[np.ndarray]:
        venv = BatchedQuadrupedEnv(7, task="Forward Walking", seed=3, config=config,
                                   threads=threads)
        assert venv.sim.threads == threads
        obs, _ = venv.reset()
        trace = [obs.numpy()]
        for a in actions:
            obs, reward, terminated, truncated, info = venv.step(a.float())
            trace += [obs.numpy(), reward.numpy(), terminated.numpy(), truncated.numpy(),
                      info["privileged_obs"].numpy(), np.stack([d.qpos for d in venv.sim.datas]),
                      np.stack([d.qvel for d in venv.sim.datas])]
        return trace

    serial, threaded = run(1), run(3)
    assert sum(t.sum() for t in serial[4::7]) == 2 * 7  # every robot's episode ended twice
    for a, b in zip(serial, threaded, strict=True):
        np.testing.assert_array_equal(a, b)


def test_rsl_adapter_keeps_rsl_rls_vec_env_contract():
    from rsl_rl.env import VecEnv
    from tensordict import TensorDict

    from sim.rsl_env import RslVecEnv

    env = RslVecEnv(BatchedQuadrupedEnv(4, seed=0, config=SimConfig(episode_length_s=0.1)),
                    seeds=np.arange(4))
    obs = env.get_observations()
    assert isinstance(env, VecEnv) and isinstance(obs, TensorDict)
    assert obs["policy"].shape == (4, ACTOR_OBS_DIM)
    assert obs["privileged"].shape == (4, PRIVILEGED_OBS_DIM)
    returns = torch.zeros(4)
    for _ in range(5):
        obs, reward, dones, extras = env.step(torch.zeros(4, 12))
        returns += reward
    assert dones.all() and torch.equal(extras["time_outs"], dones)
    assert "episode" not in extras  # the runner's logger would read it before "log"
    terms = [v for k, v in extras["log"].items() if k.startswith("Episode_Reward/")]
    assert len(terms) == len(env.venv.task.reward_scales)
    torch.testing.assert_close(sum(terms), returns)  # the terms of each episode's return
    assert extras["log"]["Episode_Termination/fell"].tolist() == [0.0] * 4
    assert env.episode_length_buf.tolist() == [0] * 4  # reset at once


QUIET = SimConfig(pushes=False, domain_randomization=False, observation_noise=False)


def test_task_command_reaches_the_tracking_rewards():
    env = QuadrupedEnv(config=QUIET)
    env.reset(seed=0, options={"task": "Forward Walking"})
    for _ in range(30):
        info = env.step(np.zeros(12, dtype=np.float32))[4]
    # Standing still against a 0.6 m/s command: 5 exp(-0.6^2 / 0.25) dt per step.
    expected = 5 * np.exp(-0.36 / 0.25) * 0.02
    assert info["reward_terms"]["lin_vel_tracking"] == pytest.approx(expected, rel=0.03)
    env.sim.set_command(0, np.zeros(6))
    info = env.step(np.zeros(12, dtype=np.float32))[4]
    assert info["reward_terms"]["lin_vel_tracking"] == pytest.approx(5 * 0.02, rel=0.01)


def test_partial_reset_leaves_the_other_robots_alone():
    def run(reset_second: bool) -> list[np.ndarray]:
        venv = BatchedQuadrupedEnv(2, seed=0, config=QUIET)
        venv.reset()
        actions = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (30, 2, 12)))
        trace = []
        for k, a in enumerate(actions):
            obs = venv.step(a.float())[0]
            if k == 10 and reset_second:
                before = (venv.sim.obs[0].copy(), venv.sim.state.foot_air_time[0].copy())
                venv.sim.reset(np.array([1]), venv.rng)
                np.testing.assert_array_equal(venv.sim.obs[0], before[0])
                np.testing.assert_array_equal(venv.sim.state.foot_air_time[0], before[1])
            trace.append(obs[0].numpy().copy())
        return trace

    for with_reset, without in zip(run(True), run(False), strict=True):
        np.testing.assert_array_equal(with_reset, without)


def test_domain_randomisation_and_noise_ranges_double_for_their_tasks():
    from sim.randomization import OBS_NOISE, Randomization

    rng = np.random.default_rng(0)
    for task, mass_kg in (("Forward Walking", 1.0), ("Forward Mass", 2.0)):
        payloads = [Randomization.sample(rng, QuadrupedEnv(task=task).task.mass_randomization_kg)
                    .payload_kg for _ in range(300)]
        assert mass_kg * 0.95 < max(np.abs(payloads)) <= mass_kg
    for task, scale in (("Forward Walking", 1.0), ("Forward Noise", 2.0)):
        clean, noisy = (QuadrupedEnv(task=task, config=SimConfig(observation_noise=on))
                        for on in (False, True))
        deviation = np.array([noisy.reset(seed=s)[0] - clean.reset(seed=s)[0]
                              for s in range(200)])
        joint_pos = np.abs(deviation[:, 3:15]).max()
        assert scale * OBS_NOISE["joint_pos"] * 0.95 < joint_pos <= scale * OBS_NOISE["joint_pos"]
        assert np.abs(deviation[:, 27:39]).max() == 0.0  # no noise on the previous action


def test_privileged_observation_carries_the_randomisation():
    env = QuadrupedEnv(env={"env_class": "Ice Surface", "friction": 0.05, "flatness": 0.0,
                            "slope_rad": 0.0}, privileged=True)
    env.reset(seed=4)
    p = env.step(np.zeros(12, dtype=np.float32))[4]["privileged_obs"]
    model = env.sim.models[0]
    tail = p[-(2 + 2 * 12):]
    assert tail[0] == pytest.approx(0.05)  # ground friction
    assert tail[1] == pytest.approx(model.body_mass[1] - 4.713, abs=1e-5)  # payload
    np.testing.assert_allclose(tail[2:14], model.actuator_gainprm[:, 0] / 28.0, rtol=1e-6)
    np.testing.assert_allclose(tail[14:], -model.actuator_biasprm[:, 2] / 0.7, rtol=1e-6)


def test_mass_randomisation_keeps_derived_masses_consistent():
    env = QuadrupedEnv()
    env.reset(seed=2, options={"course": "default", "spawn_x_m": 25.0})
    model, data = env.sim.models[0], env.data
    assert abs(model.body_mass[1] - 4.713) > 0.01  # a payload was drawn
    assert model.body_subtreemass[1] == pytest.approx(model.body_mass[1:].sum())
    np.testing.assert_allclose(data.subtree_com[1], data.qpos[:3], atol=0.05)


# check_env's advice that holds for this env by design: actions are joint-target offsets
# bounded by the joint limits (not [-1, 1]); observations are unbounded SI quantities.
SPACE_ADVICE = ("symmetric and normalized space", "minimum value is -infinity",
                "maximum value is infinity")


def _check_env_warnings(env) -> list[str]:
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    return [str(w.message) for w in caught
            if not any(advice in str(w.message) for advice in SPACE_ADVICE)]


@pytest.mark.parametrize("kwargs", [{}, {"env": "Grassland", "task": "Trot"}])
def test_registered_with_gymnasium_and_passes_its_checker(kwargs):
    import gymnasium

    from sim import GYM_ID
    from sim.env import DEFAULT_TASK
    from sim.terrain import ANCHOR_ENV

    env = gymnasium.make(GYM_ID, **kwargs)
    assert env.spec is not None and env.spec.kwargs == kwargs
    assert env.unwrapped.task.name == kwargs.get("task", DEFAULT_TASK)
    env.reset(seed=0)
    assert env.unwrapped.world.instances[0].env_class == kwargs.get("env", ANCHOR_ENV)
    assert _check_env_warnings(env.unwrapped) == []
    # the wrapped env: only check_env's notice that gymnasium.make's wrappers are on it
    wrapped = _check_env_warnings(env)
    assert len(wrapped) == 1 and "is different from the unwrapped version" in wrapped[0]


def test_thread_counts_follow_the_cores_and_the_worker_processes(monkeypatch):
    from sim import threads

    monkeypatch.setattr(threads.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3, 4})
    monkeypatch.delenv(threads.THREADS_ENV, raising=False)
    assert threads.sim_threads() == 5
    assert BatchedQuadrupedEnv(3).sim.threads == 3  # at most one per robot
    for processes, each in ((2, "2"), (5, "1"), (8, "1"), (1, "5")):
        threads.share_cores(processes)
        assert threads.os.environ[threads.THREADS_ENV] == each
    monkeypatch.setenv(threads.THREADS_ENV, "0")
    with pytest.raises(ValueError, match="RSG_SIM_THREADS"):
        threads.sim_threads()


def test_a_batch_is_cut_into_blocks_per_thread():
    from sim.threads import BLOCKS_PER_THREAD, robot_blocks

    assert BLOCKS_PER_THREAD == 4
    sizes = [len(b) for b in robot_blocks(list(range(64)), 2)]
    assert sizes == [8] * 8
    # bounds 10 k / 8 rounded half to even: 0, 1, 2, 4, 5, 6, 8, 9, 10
    assert [len(b) for b in robot_blocks(list(range(10)), 2)] == [1, 1, 2, 1, 1, 2, 1, 1]
    assert robot_blocks(list(range(5)), 1) == [list(range(5))]  # one thread: one block
    assert [len(b) for b in robot_blocks(list(range(3)), 2)] == [1, 1, 1]


def test_noise_rows_are_the_per_step_draws_of_each_robots_generator():
    """Drawn three steps at a time, each stream gives the numbers its generator gives drawn
    one row a step; a reseeded stream starts again from its new seed."""
    from sim.noise_rows import UniformRows

    rows = UniformRows(2, 4, -0.1, 0.1, rows=3)
    rows.reseed(0, 11)
    rows.reseed(1, 12)
    drawn = np.stack([rows.draw() for _ in range(7)])  # [7, 2, 4], across two refills
    for robot, seed in ((0, 11), (1, 12)):
        g = np.random.default_rng(seed)
        np.testing.assert_array_equal(drawn[:, robot],
                                      np.stack([g.uniform(-0.1, 0.1, 4) for _ in range(7)]))
    assert (np.abs(drawn) < 0.1).all()
    rows.reseed(1, 12)  # mid-block: robot 0 goes on, robot 1 starts again
    again = rows.draw()
    np.testing.assert_array_equal(again[1], drawn[0, 1])
    g = np.random.default_rng(11)
    np.testing.assert_array_equal(again[0], [g.uniform(-0.1, 0.1, 4) for _ in range(8)][7])


def test_a_forked_worker_steps_a_threaded_batch_after_its_parent_did():
    """The parent's thread pool does not cross a fork (a copy without its threads would
    never run the child's robots)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    first = _threaded_positions()
    with ProcessPoolExecutor(1, mp_context=get_context("fork")) as workers:
        again = workers.submit(_threaded_positions).result(timeout=120)
    np.testing.assert_array_equal(first, again)


def _threaded_positions() -> np.ndarray:
    venv = BatchedQuadrupedEnv(4, threads=2)
    venv.reset()
    for _ in range(5):
        venv.step(torch.zeros(4, 12))
    return venv.sim.state.base_pos.copy()
