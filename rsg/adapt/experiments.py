"""The adaptation experiments of section 4.3 as benchmarks (``rsg bench adapt ...``); each
returns a JSON-able dict of figures and writes its plots.

1. ``jfc``: jump to form a circle (forward jumps while turning). The top skills inferred
   for its profile are composed with BO started from their scores and from uniform weights
   (the warm-boot ablation), over seeds, against PPO from scratch on the same env steps.
2. ``slope``: balancing (standing still) on slopes beyond the training ranges: BO
   composition against the best single inferred skill and against holding the default pose;
   the spread of the projected gravity; the weight of the standing skill as the slope grows.
3. ``sketch``: the shipped hand-drawn S (low inference score): PPO fine-tuning of the
   inferred skills against PPO from scratch, return against env steps.

PPO from scratch is the fair baseline: its actor and critic also observe the command and the
phase of the profile (``ppo.SCRATCH_OBS_GROUPS``), which the skills' observations do not hold;
the figures record its groups (``scratch_obs_groups``) and the plots label it so.

Each PPO run writes its TensorBoard events and checkpoints to
``<out>/runs/<experiment>-<date>-<time>/<run>`` (``tensorboard --logdir <out>/runs``).
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rsg.adapt.compose import ComposeConfig
from rsg.adapt.composite import CompositePolicy, encode, score_x, uniform_x
from rsg.adapt.ppo import SCRATCH_OBS_GROUPS, PPOConfig, train_ppo
from rsg.adapt.realize import tune_composite
from rsg.adapt.target import target_objective
from rsg.contexts import EnvQuery, TaskQuery, constant_profile
from rsg.graph.data import named_task_profile
from rsg.graph.inference import Inference
from rsg.graph.trained import TrainedGraph
from rsg.plots import pyplot, save_figure
from rsg.skills.library import SkillLibrary
from sim.terrain import get_env_class

CIRCLE_YAW_RATE = 0.8  # rad/s while jumping forward (at 1.5 rad/s the spins outrank the jumps)
SKETCH_SPEED_MPS = 0.4
SKETCH_METRES_PER_PIXEL = 0.005
COMPOSE_TOP_N = 3
SCRATCH_LABEL = "PPO from scratch, fair baseline (sees command, phase)"


def circle_profile(graph: TrainedGraph) -> TaskQuery:
    """Jump Forward's profile, turning left at ``CIRCLE_YAW_RATE`` throughout."""
    profile = named_task_profile(graph.contexts, "Jump Forward").copy()
    profile[:, 4], profile[:, 5], profile[:, 6] = 1.0, 0.0, CIRCLE_YAW_RATE
    return TaskQuery.from_array(profile, "jump in a circle")


def inferred_composite(graph: TrainedGraph, library: SkillLibrary, env: EnvQuery,
                       task: TaskQuery, n: int = COMPOSE_TOP_N
                       ) -> tuple[CompositePolicy, Inference]:
    """The composite of the top ``n`` skills the graph infers, weighted by their scores."""
    result = graph.infer(env, task, k=n)
    skills = [library.load(r.skill) for r in result.ranked]
    return CompositePolicy(skills, [r.score for r in result.ranked]), result


def _ranked(result: Inference) -> list[dict]:
    return [r.model_dump() for r in result.ranked]


def runs_folder(out: Path, experiment: str) -> Path:
    """Where one invocation of ``experiment`` logs its PPO runs (a new folder each time)."""
    return out / "runs" / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"


def bench_jfc(graph: TrainedGraph, library: SkillLibrary, out: Path, seeds: int = 5,
                 evaluations: int = 50, episode_s: float = 4.0, ppo_iterations: int = 0
                 ) -> dict:
    """Experiment 1 (module docstring). ``ppo_iterations`` 0: PPO gets the env steps BO used."""
    env = EnvQuery(**get_env_class("Indoor Floor").midpoint().model_dump())
    task = circle_profile(graph)
    policy, result = inferred_composite(graph, library, env, task)
    curves: dict[str, list[list[float]]] = {"score_init": [], "uniform_init": []}
    for seed in range(seeds):
        config = ComposeConfig(evaluations=evaluations, seed=seed)
        for name, x0 in (("score_init", score_x([r.score for r in result.ranked])),
                         ("uniform_init", uniform_x(len(result.ranked)))):
            tuned = tune_composite(policy, env, task.array(), x0, config, episode_s)
            curves[name].append(tuned.best_so_far.tolist())
    mean = {k: np.mean(v, axis=0) for k, v in curves.items()}
    final = mean["score_init"][-1]
    start = mean["score_init"][0]
    reach = int(np.argmax(mean["score_init"] >= start + 0.9 * (final - start))) + 1
    steps_per_eval = round(episode_s / 0.02)
    ppo_config = PPOConfig(num_envs=16, steps_per_env=24, episode_s=episode_s,
                           iterations=ppo_iterations or max(1, evaluations * steps_per_eval
                                                            // (16 * 24)))
    scratch = train_ppo(env.instance(), task.array(), ppo_config, progress=False,
                        log_dir=runs_folder(out, "jfc") / "scratch")
    figures = {"inferred": _ranked(result), "mode": result.mode, "evaluations": evaluations,
               "seeds": seeds, "bo_final_return": float(final),
               "uniform_start_return": float(mean["uniform_init"][-1]),
               "final_per_seed": {k: [round(c[-1], 4) for c in v] for k, v in curves.items()},
               "bo_evals_to_90pct": reach, "scratch_return": float(scratch.mean_return[-1]),
               "scratch_steps": scratch.steps[-1], "scratch_obs_groups": SCRATCH_OBS_GROUPS,
               "curves": {k: v.tolist() for k, v in mean.items()}}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.arange(1, evaluations + 1)
    for name, values in curves.items():
        v = np.array(values)
        ax.plot(x, v.mean(0), label=f"BO, {name.replace('_', ' ')}")
        ax.fill_between(x, v.min(0), v.max(0), alpha=0.2)
    ppo_x = np.array(scratch.steps) / steps_per_eval
    ax.plot(ppo_x, scratch.mean_return, label=f"{SCRATCH_LABEL}, same env steps")
    ax.set_xlabel("evaluations (episodes)")
    ax.set_ylabel(f"return of R_target per {episode_s:g} s episode")
    ax.set_title("jump to form a circle")
    ax.legend()
    save_figure(fig, out / "jfc.png")
    return figures


def bench_slope(graph: TrainedGraph, library: SkillLibrary, out: Path,
                slopes: tuple[float, ...] = (0.3, 0.4, 0.5), evaluations: int = 30,
                episode_s: float = 4.0, seed: int = 0) -> dict:
    """Experiment 2 (module docstring)."""
    stand = TaskQuery.from_array(constant_profile(0.0, 0.0, 0.0), "stand still")
    rows = []
    for slope in slopes:
        env = EnvQuery(friction=0.9, flatness=2.4, slope_rad=slope)
        policy, result = inferred_composite(graph, library, env, stand)
        objective = target_objective(policy, [env.instance()], stand.array(), episode_s, seed)
        n = len(result.ranked)
        singles = objective(np.stack([encode(np.eye(n)[i] + 1e-9) for i in range(n)]))
        composed = tune_composite(policy, env, stand.array(),
                                  score_x([r.score for r in result.ranked]),
                                  ComposeConfig(evaluations=evaluations, seed=seed), episode_s,
                                  seed)
        weights, _ = policy.weights_and_bias()
        standing = [i for i, r in enumerate(result.ranked) if r.task in ("Standup", "Roll")
                    or r.task.startswith("Jump in Place")]
        rows.append({
            "slope_rad": slope, "inferred": _ranked(result), "mode": result.mode,
            "best_single": float(singles.max()), "composed": composed.best_return,
            "standing_pose": float(_standing_return(env, stand.array(), episode_s, seed)),
            "gravity_xy_sd": {"composed": _tilt_spread(policy, env, episode_s, seed)},
            "weights": weights.detach().tolist(),
            "standing_weight": float(weights.detach()[standing].sum()) if standing else None})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in (("composed", "BO composition"), ("best_single", "best single skill"),
                       ("standing_pose", "default pose")):
        ax.plot(slopes, [r[key] for r in rows], "o-", label=label)
    ax.set_xlabel("slope (rad)")
    ax.set_ylabel(f"return per {episode_s:g} s")
    ax.set_title("balancing on slopes beyond the training ranges")
    ax.legend()
    save_figure(fig, out / "slope.png")
    return {"slopes": rows}


def _standing_return(env: EnvQuery, profile: np.ndarray, episode_s: float, seed: int) -> float:
    """R_target of holding the default pose (zero action)."""
    from rsg.adapt.target import profile_command, target_task
    from rsg.skills.rollout import task_sim
    from sim.constants import POLICY_DT_S

    sim = task_sim(env.instance(), target_task(), 1, seed)
    total = 0.0
    for step in range(round(episode_s / POLICY_DT_S)):
        sim.set_command(np.arange(1), profile_command(profile, step * POLICY_DT_S))
        _, reward, terminated, *_ = sim.step(np.zeros((1, 12)))
        total += float(reward[0])
        if terminated[0]:
            break
    return total


def _tilt_spread(policy: CompositePolicy, env: EnvQuery, episode_s: float, seed: int) -> float:
    """Standard deviation of the projected gravity's planar part over one episode."""
    from rsg.adapt.target import target_task
    from rsg.skills.rollout import act, skill_sim
    from sim.constants import POLICY_DT_S

    sim = skill_sim(policy, env.instance(), 1, seed, task=target_task())
    tilt = []
    for _ in range(round(episode_s / POLICY_DT_S)):
        act(policy, sim)
        tilt.append(sim.state.projected_gravity[0, :2].copy())
    return float(np.linalg.norm(np.std(tilt, axis=0)))


def bench_sketch(graph: TrainedGraph, library: SkillLibrary, out: Path, seeds: int = 5,
                 scratch_steps: int = 2_000_000, finetune_steps: int = 200_000,
                 config: PPOConfig = PPOConfig()) -> dict:
    """Experiment 3 (module docstring). Slow (about 20 min of one core per seed), so the
    figures so far are written to ``<out>/sketch.json`` and the plot after every seed."""
    from rsg.sketches import SHIPPED_SKETCH, load_sketch, sketch_profile
    from sim.files import write_json

    if seeds < 1:
        raise ValueError(f"the sketch bench needs at least one seed, got {seeds}")
    env = EnvQuery(**get_env_class("Indoor Floor").midpoint().model_dump())
    task = sketch_profile(load_sketch(SHIPPED_SKETCH, SKETCH_METRES_PER_PIXEL),
                          SKETCH_SPEED_MPS, name="hand-drawn S")
    result = graph.infer(env, task, k=COMPOSE_TOP_N)
    curves: dict[str, list] = {"finetune": [], "scratch": []}
    runs = runs_folder(out, "sketch")
    for seed in range(seeds):
        policy, _ = inferred_composite(graph, library, env, task)
        for name, steps, composite in (("finetune", finetune_steps, policy),
                                       ("scratch", scratch_steps, None)):
            run = replace(config, seed=seed,
                          iterations=max(1, steps // config.steps_per_iteration))
            curve = train_ppo(env.instance(), task.array(), run, composite,
                              label=f"seed {seed + 1}/{seeds} {name}",
                              log_dir=runs / f"{name}-seed{seed}")
            curves[name].append((curve.steps, curve.mean_return))
        figures = {"inferred": _ranked(result), "mode": result.mode, "seeds": seed + 1,
                   **_sketch_figures(curves, scratch_steps)}
        write_json(out / "sketch.json", figures)
        _plot_sketch(curves, out / "sketch.png")
    return figures


def _sketch_figures(curves: dict[str, list], scratch_steps: int) -> dict:
    """The final return of PPO from scratch (mean over seeds) and, per fine-tuning seed, the
    env steps at which its curve first reached it (None if it never did)."""
    scratch_final = float(np.nanmean([returns[-1] for _, returns in curves["scratch"]]))
    reached = []
    for steps, returns in curves["finetune"]:
        hit = np.flatnonzero(np.nan_to_num(returns, nan=-np.inf) >= scratch_final)
        reached.append(int(steps[hit[0]]) if len(hit) else None)
    return {"scratch_return": scratch_final, "finetune_steps_to_scratch_return": reached,
            "scratch_budget_steps": scratch_steps, "scratch_obs_groups": SCRATCH_OBS_GROUPS,
            "curves": {k: [(s, r) for s, r in v] for k, v in curves.items()}}


def _plot_sketch(curves: dict[str, list], path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, runs in curves.items():
        for k, (steps, returns) in enumerate(runs):
            ax.plot(steps, returns, color="C0" if name == "finetune" else "C1", alpha=0.6,
                    label=("fine-tuning the inferred skills" if name == "finetune"
                           else SCRATCH_LABEL) if k == 0 else None)
    ax.set_xscale("log")
    ax.set_xlabel("env steps")
    ax.set_ylabel("mean episode return (R_target)")
    ax.set_title("hand-drawn S trajectory")
    ax.legend()
    save_figure(fig, path)
