"""Composition: the composite policy's maths (appendix B) against hand values, the target
command from a profile, and BO / CMA-ES on objectives whose optimum is known."""

import json

import numpy as np
import pytest
import torch

from rsg.adapt.compose import ComposeConfig, compose, gaussian_process
from rsg.adapt.composite import BIAS_MAX, CompositePolicy, encode, mix, weights_and_bias
from rsg.adapt.realize import best_alone
from rsg.adapt.target import (
    COMMAND_OBS_DIM,
    PROFILE_PERIOD_S,
    TARGET_REWARD_SCALES,
    profile_command,
    profile_observation,
    target_task,
)
from rsg.contexts import constant_profile
from rsg.skills.base import Skill, SkillMeta
from sim.rewards import REWARD_TERMS


class Constant(Skill):
    """A skill whose mean action is a constant vector."""

    def __init__(self, value: float, std: float):
        meta = SkillMeta(id=f"c{value}", task="Forward Walking", env_class="Indoor Floor",
                         family="locomotion", kind="constant", params=[])
        super().__init__(meta, action_std=std)
        self.value = value

    def structured(self, obs):
        return torch.full((obs.shape[0], 12), self.value, dtype=torch.float64)


def test_mix_is_appendix_b_by_hand():
    means = torch.tensor([1.0, 3.0])[:, None, None].expand(2, 1, 12)
    stds = torch.tensor([0.3, 0.4])[:, None, None].expand(2, 1, 12)
    mean, std = mix(means, stds, torch.tensor([0.25, 0.75]), torch.full((12,), 0.1))
    # 0.25 * 1 + 0.75 * 3 + 0.1 = 2.6;  sqrt((0.25 * 0.3)^2 + (0.75 * 0.4)^2) = 0.30923
    assert torch.allclose(mean, torch.full((1, 12), 2.6))
    assert torch.allclose(std, torch.full((1, 12), 0.309233), atol=1e-6)


def test_weights_stay_on_the_simplex_and_the_bias_bounded():
    x = torch.rand(64, 3 + 12, generator=torch.Generator().manual_seed(0)) * 1.4 - 0.2
    w, b = weights_and_bias(x, 3)
    assert torch.allclose(w.sum(-1), torch.ones(64)) and (w > 0).all()
    assert b.abs().max() <= BIAS_MAX
    w0, b0 = weights_and_bias(torch.as_tensor(encode([0.9, 0.6, 0.3])), 3)
    assert torch.allclose(w0, torch.tensor([0.5, 1 / 3, 1 / 6], dtype=w0.dtype))  # scores
    assert torch.equal(b0, torch.zeros(12, dtype=b0.dtype))


def test_the_composite_combines_its_skills_per_robot():
    policy = CompositePolicy([Constant(1.0, 0.3), Constant(3.0, 0.4)], [0.25, 0.75])
    policy.reset(2)
    mean, std = policy(torch.zeros(2, 44))
    assert torch.allclose(mean, torch.full((2, 12), 2.5)) and std.shape == (2, 12)
    policy.set_params(np.stack([encode([1.0, 0.0 + 1e-9]), encode([1e-9, 1.0])]))
    with torch.no_grad():
        mean, _ = policy(torch.zeros(2, 44))
    # the log-weight ratio is clipped at 2 x 3: weights 0.9975 and 0.0025
    assert mean[0, 0].item() == pytest.approx(1.005, abs=1e-3)
    assert mean[1, 0].item() == pytest.approx(2.995, abs=1e-3)
    with pytest.raises(ValueError, match="values"):
        policy.set_params(np.zeros(5))


def test_the_target_reward_and_its_periodic_command():
    assert set(TARGET_REWARD_SCALES) <= set(REWARD_TERMS)
    assert target_task().reward_scales["lin_vel_tracking"] == 5.0
    profile = constant_profile(0.6, 0.0, -0.4)
    profile[3] = constant_profile(0.0, 0.3, 0.8)[3]  # point 3 sidesteps left and turns left
    cmd = profile_command(profile, np.array([0.0, 0.61, 0.65, 2.2 + 0.61]))
    np.testing.assert_allclose(cmd[0], [0.6, 0, 0, 0, 0, -0.4])
    np.testing.assert_allclose(cmd[1], [0.0, 0.3, 0, 0, 0, 0.8])  # 0.61 s: point 3
    np.testing.assert_allclose(cmd[3], cmd[1])  # periodic: 2.2 s later the same point


def test_the_observed_command_is_the_profiles_command_and_phase_by_hand():
    assert COMMAND_OBS_DIM == 5
    assert pytest.approx(2.2) == PROFILE_PERIOD_S
    walk = constant_profile(0.6, 0.0, 0.0)  # 0.6 m/s straight ahead throughout
    obs = profile_observation(walk, np.array([0.0, 0.55, 1.1, 1.65, 2.2]))
    assert obs.shape == (5, 5)
    # phase 2 pi t / 2.2: a quarter period at 0.55 s, half at 1.1 s, three quarters, a full
    np.testing.assert_allclose(obs, [[0.6, 0, 0, 0, 1], [0.6, 0, 0, 1, 0],
                                     [0.6, 0, 0, 0, -1], [0.6, 0, 0, -1, 0],
                                     [0.6, 0, 0, 0, 1]], atol=1e-12)
    turn = constant_profile(0.4, 0.0, -0.8)  # forward while turning right
    turn[3] = constant_profile(0.0, 0.3, 0.5)[3]  # point 3 (0.6-0.8 s) sidesteps, turns left
    obs = profile_observation(turn, np.array([[0.0, 0.61], [0.8, 2.2 + 0.61]]))
    assert obs.shape == (2, 2, 5)
    np.testing.assert_allclose(obs[0, 0], [0.4, 0, -0.8, 0, 1], atol=1e-12)
    a = 2 * np.pi * 0.61 / 2.2
    np.testing.assert_allclose(obs[0, 1], [0.0, 0.3, 0.5, np.sin(a), np.cos(a)], atol=1e-12)
    b = 2 * np.pi * 0.8 / 2.2  # 0.8 s: point 4, the right turn again
    np.testing.assert_allclose(obs[1, 0], [0.4, 0, -0.8, np.sin(b), np.cos(b)], atol=1e-12)
    np.testing.assert_allclose(obs[1, 1], obs[0, 1], atol=1e-12)  # one period later
    # the three values are profile_command's; the three it leaves out are always 0
    cmd = profile_command(turn, np.arange(0, 2.2, 0.02))
    assert not cmd[:, 2:5].any()


def test_the_ppo_env_tells_the_command_the_sim_is_given_next():
    from rsg.adapt.ppo import PPOConfig, SkillVecEnv
    from sim.terrain import get_env_class

    profile = constant_profile(0.4, 0.0, -0.8)
    profile[1] = constant_profile(0.0, 0.3, 0.5)[1]  # 0.2-0.4 s: sidestep and turn left
    config = PPOConfig(num_envs=3, steps_per_env=8, episode_s=0.3)  # 15-step episodes
    venv = SkillVecEnv(get_env_class("Indoor Floor").midpoint(), profile, config)
    obs = venv.get_observations()
    assert obs["command"].shape == (3, 5) and obs["command"].dtype == torch.float32
    np.testing.assert_allclose(obs["command"], np.tile([0.4, 0, -0.8, 0, 1], (3, 1)))
    zero = torch.zeros(3, 12)
    for step in range(1, 15):
        told = venv.get_observations()["command"].numpy()
        obs, *_ = venv.step(zero)
        # the command in force for that step is the one told in the observation before it
        np.testing.assert_allclose(told[:, :3], venv.venv.sim.state.command[:, [0, 1, 5]],
                                   rtol=1e-6)
        if step == 10:  # t = 0.2 s: point 1
            a = 2 * np.pi * 0.2 / 2.2
            np.testing.assert_allclose(obs["command"], np.tile(
                [0.0, 0.3, 0.5, np.sin(a), np.cos(a)], (3, 1)), rtol=1e-6, atol=1e-7)
    obs, *_ = venv.step(zero)  # the 15th step ends the episodes: time 0 again
    np.testing.assert_allclose(obs["command"], np.tile([0.4, 0, -0.8, 0, 1], (3, 1)))


def test_the_gp_has_the_tables_fixed_hyperparameters():
    x, y = np.array([[0.0], [1.0]]), np.array([0.0, 1.0])
    gp = gaussian_process().fit(x, y)
    params = gp.kernel_.get_params()
    assert params["k1__constant_value"] == 4.0 and params["k2__length_scale"] == 1.0
    assert gp.alpha == pytest.approx(1e-8)
    # posterior mean at x = 2 by hand: k = 4 exp(-d^2 / 2); y standardised to (-1, 1)
    # (mean 0.5, sd 0.5): 0.5 + 0.5 k*^T K^-1 (-1, 1), K = [[4, 4e^-.5], [4e^-.5, 4]]
    k_star = 4 * np.exp(-np.array([4.0, 1.0]) / 2)
    big_k = 4 * np.array([[1.0, np.exp(-0.5)], [np.exp(-0.5), 1.0]])
    expected = 0.5 + 0.5 * k_star @ np.linalg.solve(big_k, [-1.0, 1.0])
    assert gp.predict(np.array([[2.0]]))[0] == pytest.approx(expected, rel=1e-6)
    assert expected == pytest.approx(1.0987, abs=1e-4)


@pytest.mark.parametrize(("method", "budget"), [("bo", 40), ("cmaes", 120)])
def test_both_searches_climb_a_known_objective(method, budget):
    optimum = np.full(5, 0.7)

    def objective(xs):
        return -np.sum((xs - optimum) ** 2, axis=1)

    result = compose(objective, np.full(5, 0.3), method, ComposeConfig(evaluations=budget))
    assert len(result.returns) == budget
    assert result.returns[0] == pytest.approx(-0.8)
    assert result.best_return > -0.1  # from 0.8 to under 0.1 of squared distance
    assert np.all(np.diff(result.best_so_far) >= 0)


def test_batched_bo_evaluates_a_round_in_one_call_and_spreads_its_picks():
    optimum = np.full(5, 0.7)
    calls = []

    def objective(xs):
        calls.append(len(xs))
        return -np.sum((xs - optimum) ** 2, axis=1)

    result = compose(objective, np.full(5, 0.3), "bo", ComposeConfig(evaluations=30, batch=4))
    assert calls == [1] + [4] * 7 + [1]  # the start, seven rounds of 4, the budget's last
    assert len(result.returns) == 30
    assert result.best_return > -0.1  # climbs as the sequential search does (its test above)
    # believed at its predicted mean, a pick shrinks sigma where it lies: a round's picks
    # are distinct points, not the same UCB maximum four times
    assert len(set(np.round(result.returns[1:5], 12))) == 4
    with pytest.raises(ValueError, match="batch"):
        compose(objective, np.full(5, 0.3), "bo", ComposeConfig(batch=0))


@pytest.mark.parametrize("method", ["bo", "cmaes"])
def test_every_start_is_evaluated_first_and_a_better_one_is_kept(method):
    from rsg.adapt.composite import vertex_x

    starts = np.vstack([np.full(15, 0.5), vertex_x(3)])  # the scores' start, each skill alone

    def objective(xs):  # the second skill alone is what works
        return -np.sum((xs - starts[2]) ** 2, axis=1)

    result = compose(objective, starts, method, ComposeConfig(evaluations=6))
    assert result.returns[:4] == pytest.approx(list(objective(starts)))
    assert result.returns[2] == 0.0 and result.best_return == 0.0
    np.testing.assert_array_equal(result.best_x, starts[2])


def test_the_target_objective_scores_candidates_deterministically():
    from rsg.adapt.target import target_objective
    from rsg.skills.collect import make_skill
    from sim.terrain import get_env_class

    walk = make_skill("Forward Walking", "Indoor Floor")
    stand = Constant(0.0, 0.1)
    policy = CompositePolicy([walk, stand], [0.5, 0.5])
    objective = target_objective(policy, [get_env_class("Indoor Floor").midpoint()],
                                 constant_profile(0.6, 0.0, 0.0), episode_s=2.0)
    xs = np.stack([encode([1.0, 1e-9]), encode([1e-9, 1.0])])
    first, second = objective(xs), objective(xs)
    np.testing.assert_array_equal(first, second)
    assert first[0] > first[1]  # walking at 0.6 m/s out-scores standing for a 0.6 m/s command
    assert torch.equal(policy.params01, torch.as_tensor(encode([0.5, 0.5])))  # restored


def test_a_named_composite_is_stored_and_rebuilt_by_the_library(tmp_path):
    from rsg.adapt.target import target_task
    from rsg.skills.collect import make_skill
    from rsg.skills.library import SkillLibrary
    from rsg.skills.recording import task_contexts
    from sim.terrain import get_env_class

    library = SkillLibrary(tmp_path)
    parts = [make_skill("Forward Walking", "Indoor Floor"), make_skill("Sidestep Left",
                                                                      "Indoor Floor")]
    for part in parts:
        library.add(part)
    composite = CompositePolicy(parts, [0.7, 0.3])
    composite.set_params(encode([0.6, 0.4], np.linspace(-0.2, 0.2, 12)))
    composite.named("diagonal--indoor_floor", "Diagonal", "Indoor Floor", train_return=1.5)
    floor = get_env_class("Indoor Floor")
    instances = [floor.midpoint(), floor.sample(np.random.default_rng(0))]
    contexts = task_contexts(composite, instances, 3, seed=0, task=target_task("Diagonal"))
    assert contexts.shape == (3, 11, 7)  # two rollouts on the first instance, one on the next
    library.add(composite, {"task_contexts": contexts.astype(np.float32)})
    loaded = library.load("diagonal--indoor_floor")
    assert loaded.meta.parts == [p.meta.id for p in parts] and loaded.meta.family == "composite"
    obs = torch.zeros(2, 44)
    for policy in (composite, loaded):
        policy.reset(2)
    with torch.no_grad():
        torch.testing.assert_close(composite(obs), loaded(obs))


def test_ppo_fine_tunes_the_composite_through_its_stored_skill_actions():
    from rsg.adapt.ppo import PPOConfig, SkillVecEnv, _actor_class, train_ppo
    from rsg.skills.collect import make_skill
    from sim.terrain import get_env_class

    env = get_env_class("Indoor Floor").midpoint()
    profile = constant_profile(0.6, 0.0, 0.0)
    config = PPOConfig(num_envs=4, steps_per_env=8, iterations=3, episode_s=0.3,
                       num_mini_batches=2)
    parts = [make_skill("Forward Walking", "Indoor Floor"),
             make_skill("Sidestep Left", "Indoor Floor")]
    composite = CompositePolicy(parts, [0.8, 0.2])
    # the actor's mean from the stored structured actions is the composite's own action
    reference = CompositePolicy([make_skill("Forward Walking", "Indoor Floor"),
                                 make_skill("Sidestep Left", "Indoor Floor")], [0.8, 0.2])
    venv = SkillVecEnv(env, profile, config, parts)
    obs = venv.get_observations()
    actor = _actor_class()(obs, {"actor": ["policy", "base_actions"]}, "actor", 12, composite,
                           0.1)
    reference.reset(4)
    with torch.no_grad():
        expected, _ = reference(obs["policy"])
        torch.testing.assert_close(actor(obs), expected, atol=1e-5, rtol=1e-5)
    start = composite.x.detach().clone()
    result = train_ppo(env, profile, config, composite, progress=False)
    assert result.steps == [32, 64, 96]
    assert np.isfinite(result.mean_return[-1])  # 15-step episodes ended and were counted
    assert not torch.equal(result.actor.mlp.x.detach().double(), start)  # w, b were trained
    # the composite's groups are as they were: no command (it would change what it learns)
    assert result.actor.obs_groups == ["policy", "base_actions"]
    assert result.critic.obs_groups == ["policy", "privileged"]
    assert result.critic.mlp[0].in_features == 44 + 169


def test_ppo_runs_through_rsl_rls_runner_into_tensorboard(tmp_path, capsys):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from rsg.adapt.ppo import PPOConfig, train_ppo
    from sim.terrain import get_env_class

    config = PPOConfig(num_envs=4, steps_per_env=8, iterations=2, episode_s=0.1,
                       num_mini_batches=2, critic_hidden=(16,), scratch_hidden=(16,))
    result = train_ppo(get_env_class("Indoor Floor").midpoint(), constant_profile(0.6, 0, 0),
                       config, progress=False, log_dir=tmp_path)
    assert result.steps == [32, 64] and capsys.readouterr().out == ""  # the report muted
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {f"Episode_Reward/{k}" for k in target_task().reward_scales} <= tags
    assert {"Episode_Termination/fell", "Train/mean_reward", "Loss/surrogate"} <= tags


def test_ppo_from_scratch_has_the_tables_actor():
    from rsg.adapt.ppo import PPOConfig, train_ppo
    from sim.terrain import get_env_class

    result = train_ppo(get_env_class("Indoor Floor").midpoint(), constant_profile(0.6, 0, 0),
                       PPOConfig(num_envs=4, steps_per_env=8, iterations=1, num_mini_batches=2),
                       progress=False)
    sizes = [m.out_features for m in result.actor.mlp if isinstance(m, torch.nn.Linear)]
    assert sizes == [512, 256, 128, 12]
    # the fair baseline: actor and critic are told the command and the phase
    assert result.actor.obs_groups == ["policy", "command"]
    assert result.actor.mlp[0].in_features == 44 + COMMAND_OBS_DIM
    assert result.critic.obs_groups == ["policy", "privileged", "command"]
    assert result.critic.mlp[0].in_features == 44 + 169 + COMMAND_OBS_DIM


TINY_SKILLS = (("Jump Forward", "Indoor Floor"), ("Jump in Place", "Indoor Floor"),
               ("Forward Walking", "Indoor Floor"), ("Forward Walking", "Marble Slope Uphill"),
               ("Spin Counter-clockwise", "Indoor Floor"))


def test_a_tuned_composite_acts_only_when_it_beats_each_of_its_skills_on_unseen_episodes():
    tuned = np.array([0.3, -0.2])
    parts = np.array([[2.0, -2.0], [-2.0, 2.0], [-2.0, -2.0]])  # each skill alone
    asked = []

    def objective(returns):
        def score(xs):
            asked.append(xs.copy())
            return np.array(returns)
        return score

    assert best_alone(objective([0.6, 0.5, 0.1, 0.2]), tuned, parts) is None
    np.testing.assert_array_equal(asked[0], np.vstack([tuned, parts]))  # all, one batch
    assert best_alone(objective([0.2, 0.5, 0.1, 0.0]), tuned, parts) == 0
    # it beats the first-ranked skill but not the second: the second acts alone
    assert best_alone(objective([0.6, 0.5, 0.9, 0.2]), tuned, parts) == 1
    assert best_alone(objective([0.5, 0.5, 0.5, 0.1]), tuned, parts) == 0  # ties: higher-ranked
    assert best_alone(objective([0.0] * 4), parts[2].copy(), parts) == 2
    assert len(asked) == 4  # BO's best already one skill alone: nothing to check


def tiny_graph(root, skills=TINY_SKILLS):
    """A library of five default skills with synthetic contexts and a graph trained until its
    ranking is clear (a spin among them, so that yaw rates are normalised by a real range).
    With 300 steps of 64 every task score was about 2e-5 and the order noise a different CPU
    flipped; with 1000 of 128 Forward Walking on Indoor Floor scores 0.99, the next skill 0.56
    (``assert_clear_ranking``)."""
    from rsg.graph.data import GraphContexts, SkillInfo
    from rsg.graph.trained import TrainedGraph
    from rsg.graph.training import TrainConfig
    from rsg.skills.collect import make_skill
    from rsg.skills.library import SkillLibrary
    from sim.tasks import get_task
    from sim.terrain import ENV_CLASSES

    rng = np.random.default_rng(0)
    library = SkillLibrary(root)
    infos, env, task = [], [], []
    for name, env_class in skills:
        skill = make_skill(name, env_class)
        vx, vy, vz, _, _, wz = get_task(name).command
        e = [[p.friction, p.flatness, p.slope_rad] for p in
             (ENV_CLASSES[env_class].sample(rng) for _ in range(8))]
        t = constant_profile(vx, vy, wz, vz) + rng.normal(0, 0.02, (8, 11, 7))
        library.add(skill, {"env_contexts": np.float32(e), "task_contexts": np.float32(t)})
        infos.append(SkillInfo(skill.meta.id, name, env_class))
        env.append(e)
        task.append(t)
    order = np.argsort([i.id for i in infos])  # the library's order
    contexts = GraphContexts(tuple(infos[k] for k in order), np.array(env)[order],
                             np.array(task)[order])
    # uniform environment soft heads and the paper's soft weights: the agent tests set their
    # execute threshold between the floor's and the marble's top scores, 0.02 apart so, 0.016
    # with 4 draws
    graph = TrainedGraph.train(contexts, TrainConfig(
        steps=1000, batch=128, env_soft_draws=1, soft_weight_env=1.0, soft_weight_task=1.0),
        progress=False)
    return graph, library


def assert_clear_ranking(graph, env_class: str, task: str, first: str, margin: float = 0.2):
    """The graph ranks ``first`` first for (class midpoint, named task) by at least
    ``margin``: tests that expect a skill first must not ride on rounding."""
    from rsg.contexts import EnvQuery, TaskQuery
    from rsg.graph.data import named_task_profile
    from sim.terrain import get_env_class

    env = EnvQuery(**get_env_class(env_class).midpoint().model_dump())
    query = TaskQuery.from_array(named_task_profile(graph.contexts, task), task)
    ranked = graph.infer(env, query, k=2).ranked
    assert ranked[0].skill == first, ranked
    assert ranked[0].score - ranked[1].score >= margin, ranked


def test_the_adaptation_benchmarks_run_end_to_end_on_a_tiny_graph(tmp_path, monkeypatch):
    from rsg.adapt import experiments, jfc, sketch
    from rsg.adapt.experiments import SCRATCH_LABEL, bench_slope
    from rsg.adapt.jfc import CONTROLS, bench_jfc
    from rsg.adapt.ppo import PPOConfig
    from rsg.adapt.sketch import QUERIES, bench_sketch

    legends: dict[str, list[str]] = {}  # per plot, its curves' labels
    save = experiments.save_figure

    def recording_save(fig, path, *args, **kwargs):
        legends[path.name] = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        save(fig, path, *args, **kwargs)

    monkeypatch.setattr(experiments, "save_figure", recording_save)
    monkeypatch.setattr(jfc, "save_figure", recording_save)
    monkeypatch.setattr(sketch, "save_figure", recording_save)
    graph, library = tiny_graph(tmp_path / "lib", (*TINY_SKILLS, ("Forward Left", "Indoor Floor")))
    circle = bench_jfc(graph, library, tmp_path, seeds=2, evaluations=3, episode_s=0.4,
                       ppo_iterations=1, workers=1, progress=False)
    assert circle["inferred"][0]["task"].startswith("Jump")  # a jump for a jumping profile
    assert len(circle["curves"]["score_init"]) == 3 and (tmp_path / "jfc.png").is_file()
    assert circle["scratch_obs_groups"]["actor"] == ["policy", "command"]
    assert f"{SCRATCH_LABEL}, same env steps" in legends["jfc.png"]  # the fair baseline
    finals = circle["final_per_seed"]  # the mean curve ends at the seeds' mean final return
    assert np.mean(finals["score_init"]) == pytest.approx(circle["bo_final_return"], abs=1e-4)
    assert circle["warm_boot"]["score_wins"] + circle["warm_boot"]["uniform_wins"] <= 2
    controls = circle["controls"]
    assert set(controls) == set(CONTROLS) and controls["circles"]["skill"] == (
        "forward_left--indoor_floor")
    assert all(len(c["returns"]) == 2 for c in controls.values())
    others = max(c["mean"] for name, c in controls.items() if name != "circles")
    assert circle["circle_margin"] == pytest.approx(controls["circles"]["mean"] / others - 1)
    slope = bench_slope(graph, library, tmp_path, slopes=(0.3,), evaluations=2, episode_s=0.4,
                        seeds=2, progress=False)
    row = slope["slopes"][0]
    assert all(np.isfinite(row[k]) for k in ("composed", "best_single", "standing_pose"))
    assert len(row["runs"]) == 2 and all(
        sum(run["weights"]) + run["standing_weight"] == pytest.approx(1.0) for run in row["runs"])
    assert row["standing_weight"] == pytest.approx(
        np.mean([run["standing_weight"] for run in row["runs"]]))
    assert 0.0 < row["standing_weight"] < 1.0 and (tmp_path / "slope.png").is_file()
    tiny_ppo = PPOConfig(num_envs=4, steps_per_env=8, num_mini_batches=2, episode_s=0.2,
                         critic_hidden=(16,), scratch_hidden=(16,))
    drawn = bench_sketch(graph, library, tmp_path, seeds=2, scratch_steps=64,
                         finetune_steps=32, config=tiny_ppo, workers=1, progress=False)
    assert drawn["seeds"] == 2 and set(drawn["queries"]) == set(QUERIES)
    for figures in drawn["queries"].values():
        assert len(figures["finetune_steps_to_scratch_return"]) == 2
        assert [len(c[0]) for c in figures["curves"]["scratch"]] == [2, 2]  # 64 steps of 32
        assert figures["scratch_obs_groups"]["critic"] == ["policy", "privileged", "command"]
        reached = figures["finetune_steps_to_scratch_return"]
        assert figures["finetune_share_of_scratch_budget"] == [
            None if r is None else r / 64 for r in reached]
    saved = json.loads((tmp_path / "sketch_runs.json").read_text())["runs"]
    assert len(saved) == 8 and {r["run"] for r in saved} == {"finetune", "scratch"}
    assert (tmp_path / "sketch.png").is_file()
    assert legends["sketch.png"] == ["fine-tuning the inferred skills", SCRATCH_LABEL]
    assert len(list(tmp_path.glob("runs/sketch-*/*-seed*/events.out.tfevents.*"))) == 8


def test_the_critic_starts_from_a_given_value_net():
    from rsg.adapt.ppo import PPOConfig, train_ppo
    from sim.terrain import get_env_class

    env = get_env_class("Indoor Floor").midpoint()
    config = PPOConfig(num_envs=4, steps_per_env=8, iterations=1, num_mini_batches=2,
                       learning_rate=1e-12, critic_hidden=(16,))
    first = train_ppo(env, constant_profile(0.6, 0, 0), config, progress=False)
    given = {k: v + 0.5 for k, v in first.critic.state_dict().items()}
    second = train_ppo(env, constant_profile(0.6, 0, 0), replace_iterations(config, 0),
                       progress=False, critic_state=given)
    for k, v in second.critic.state_dict().items():
        torch.testing.assert_close(v, given[k])


def replace_iterations(config, n):
    from dataclasses import replace

    return replace(config, iterations=n)


KILL_SCRIPT = """
import sys
import numpy as np
from rsg.skills.collect import make_skill
from rsg.skills.library import SkillLibrary
library = SkillLibrary(sys.argv[1])
print("ready", flush=True)
for k in range(10_000):
    skill = make_skill("Forward Walking", "Indoor Floor")
    skill.meta = skill.meta.model_copy(update={"id": f"s{k % 7}"})
    library.add(skill, {"env_contexts": np.random.rand(2000, 3).astype(np.float32)})
"""


def test_a_library_killed_mid_save_stays_loadable(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from rsg.skills.library import SkillLibrary

    for delay_s in (0.8, 1.3, 1.9):
        proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(tmp_path)],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        library = SkillLibrary(tmp_path)
        assert len(library) >= 1
        for skill_id in library.ids:  # every listed skill loads and passes its checksum
            library.load(skill_id)


def test_a_composed_skill_joins_the_graph_and_is_found_first_for_its_query(tmp_path):
    from rsg.adapt.new_skill import add_new_skill
    from rsg.contexts import EnvQuery, TaskQuery
    from rsg.graph.cli import load_graph

    graph, library = tiny_graph(tmp_path)
    graph.save(tmp_path)
    parts = [library.load("forward_walking--indoor_floor"),
             library.load("forward_walking--marble_slope_uphill")]
    composite = CompositePolicy(parts, [0.5, 0.5])
    env = EnvQuery(friction=0.4, flatness=1.0, slope_rad=0.1)  # between the known classes
    info = add_new_skill(graph, library, composite, "walk_blend--new", "Walk Blend", env)
    assert info.id in library.ids and library.load(info.id).meta.family == "composite"
    reloaded = load_graph(tmp_path)  # saved with the library
    own_task = TaskQuery.from_array(library.arrays(info.id)["task_contexts"].mean(0))
    top = reloaded.infer(env, own_task, k=1).ranked[0]
    # found first (a 5-skill graph trained for 1000 steps: the 0.9 is measured on
    # the shipped graph)
    assert top.skill == "walk_blend--new" and top.score >= 0.8


def test_a_composite_of_one_gait_acts_as_its_parts_mixed_one_by_one():
    """Three trots fused into one stacked call (``CompositePolicy.reset``) give the mean and
    std that mixing the three parts' own outputs gives, over steps (their clocks and filters
    advance) and after a partial reset, with the gradient in x and the parts' log-stds."""
    from rsg.skills.collect import make_skill
    from rsg.skills.rollout import skill_sim
    from sim.terrain import get_env_class

    tasks = ("Forward Walking", "Sidestep Left", "Spin Clockwise")
    composite = CompositePolicy([make_skill(t, "Grassland") for t in tasks], [0.5, 0.3, 0.2])
    parts = [make_skill(t, "Grassland") for t in tasks]
    parts[1].log_std.data.fill_(-1.0)
    composite.skills[1].log_std.data.fill_(-1.0)
    composite.set_params(np.stack([encode([0.5, 0.3, 0.2]), encode([0.1, 0.1, 0.8])]))
    sim = skill_sim(composite, get_env_class("Grassland").midpoint(), 2, seed=0)
    assert composite._fused is not None  # three trots: one call a step
    for part in parts:
        part.reset(2)
    for step in range(40):
        if step == 20:
            composite.reset(2, torch.tensor([1]))
            for part in parts:
                part.reset(2, torch.tensor([1]))
        obs = torch.from_numpy(sim.obs.astype(np.float32))
        mean, std = composite(obs)
        outputs = [part(obs) for part in parts]
        w, b = weights_and_bias(composite.x, 3)
        ref_mean, ref_std = mix(torch.stack([m.double() for m, _ in outputs]),
                                torch.stack([s.double() for _, s in outputs]), w, b)
        torch.testing.assert_close(mean, ref_mean.float(), atol=1e-5, rtol=0)
        torch.testing.assert_close(std, ref_std.float(), atol=1e-6, rtol=0)
        sim.step(mean.detach().numpy())
    (std.sum() + mean.sum()).backward()
    assert composite.x.grad is not None and composite.skills[1].log_std.grad is not None
    assert composite.skills[1].log_std.grad.abs().sum() > 0


def test_a_composite_takes_each_policy_once(tmp_path):
    """Ranked Forward Walking of Grassland, its copy of Indoor Floor (one policy), then
    Sidestep Left, at a compose score: the composite is of the walk and the sidestep."""
    from rsg.adapt.realize import PolicyRealizer, RealizeConfig
    from rsg.contexts import EnvQuery, TaskQuery
    from rsg.graph.inference import Inference, RankedSkill
    from rsg.skills.collect import make_skill
    from rsg.skills.library import SkillLibrary
    from sim.terrain import get_env_class

    library = SkillLibrary(tmp_path)
    ranked = []
    for (task, env_class), score in zip([("Forward Walking", "Grassland"),
                                         ("Forward Walking", "Indoor Floor"),
                                         ("Sidestep Left", "Grassland")], [0.8, 0.79, 0.75],
                                        strict=True):
        skill = library.add(make_skill(task, env_class)).meta
        ranked.append(RankedSkill(skill=skill.id, task=task, env_class=env_class, score=score,
                                  score_task=score, score_env=1.0))
    config = RealizeConfig(compose_evaluations=4, compose_episode_s=0.5, check_episodes=0)
    env = EnvQuery(**get_env_class("Grassland").midpoint().model_dump())
    profile = TaskQuery.from_array(np.zeros((11, 7)))
    chosen = PolicyRealizer(library, config).realize(
        Inference(ranked=ranked, mode="compose", kind="locomotion"), env, profile)
    assert chosen.mode == "compose"
    assert chosen.parts == ("forward_walking--grassland", "sidestep_left--grassland")


def test_the_warm_boot_comparison_pairs_seeds_and_tests_their_differences():
    """Differences 1, 2, 3, 4, 5: all positive, so of the 2^5 equally likely sign patterns
    only this one has a rank sum of negatives 0 and its mirror one of positives 0: the exact
    two-sided p-value is 2 / 32 = 0.0625. Equal finals on every seed leave nothing to test."""
    from rsg.adapt.jfc import paired_test

    test = paired_test([11.0, 12.0, 13.0, 14.0, 15.0], [10.0] * 5)
    assert test["p_value"] == pytest.approx(0.0625)
    assert test["mean_difference"] == pytest.approx(3.0)
    assert test["sd_difference"] == pytest.approx(np.sqrt(2.0))  # std of 1..5
    assert (test["score_wins"], test["uniform_wins"]) == (5, 0)
    tied = paired_test([4.0, 5.0], [4.0, 5.0])
    assert tied["p_value"] is None and tied["mean_difference"] == 0.0


def test_the_circle_margin_is_over_the_best_other_control():
    from rsg.adapt.jfc import circle_margin

    controls = {"circles": {"mean": 36.0}, "jumps_in_place": {"mean": 20.0},
                "walks_straight": {"mean": 30.0}}
    assert circle_margin(controls) == pytest.approx(0.2)  # 36 / 30 - 1


def test_the_standing_skill_scales_the_other_parts_towards_the_default_pose():
    """A composite of one skill and the standing skill (zero action, zero std) at weights
    0.25 and 0.75, no bias: a* = 0.25 a + 0.75 * 0 and std = sqrt((0.25 sigma)^2 + 0) =
    0.25 sigma."""
    from rsg.adapt.composite import CompositePolicy, encode
    from rsg.skills.collect import make_skill
    from rsg.skills.hold import HoldPose

    skill = make_skill("Forward Walking", "Indoor Floor")
    composite = CompositePolicy([skill, HoldPose()], [0.25, 0.75])
    composite.set_params(encode([0.25, 0.75]))
    obs = torch.zeros(3, 44)
    skill.reset(3)
    alone, sigma = skill(obs)
    composite.reset(3)
    mean, std = composite(obs)
    assert composite.meta.parts == [skill.meta.id, "hold"]
    torch.testing.assert_close(mean, 0.25 * alone, atol=1e-6, rtol=0)
    torch.testing.assert_close(std, 0.25 * sigma, atol=1e-6, rtol=0)
