"""The adaptation experiments of section 4.3 as benchmarks (``rsg bench adapt ...``); each
returns a JSON-able dict of figures and writes its plots.

1. ``jfc``: jump to form a circle (``rsg.adapt.jfc``, which shares this module's helpers).
2. ``slope``: balancing (standing still) on slopes beyond the training ranges: BO
   composition of the inferred skills and the standing skill (``rsg.skills.hold``, the
   default pose) against the best single inferred skill and against the standing skill alone;
   the spread of the projected gravity; the standing skill's weight as the slope grows.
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
from typing import Any, cast

import numpy as np

from rsg.adapt.compose import ComposeConfig
from rsg.adapt.composite import CompositePolicy, encode
from rsg.adapt.ppo import SCRATCH_OBS_GROUPS, PPOConfig, train_ppo
from rsg.adapt.realize import tune_composite
from rsg.adapt.target import target_objective
from rsg.contexts import EnvQuery, TaskQuery, constant_profile
from rsg.graph.inference import Inference
from rsg.graph.trained import TrainedGraph
from rsg.plots import pyplot, save_figure
from rsg.skills.base import Skill
from rsg.skills.hold import HoldPose
from rsg.skills.library import SkillLibrary
from sim.terrain import get_env_class

SKETCH_SPEED_MPS = 0.4
SKETCH_METRES_PER_PIXEL = 0.005
COMPOSE_TOP_N = 3
SCRATCH_LABEL = "PPO from scratch, fair baseline (sees command, phase)"


def inferred_composite(graph: TrainedGraph, library: SkillLibrary, env: EnvQuery,
                       task: TaskQuery, n: int = COMPOSE_TOP_N, standing: bool = False
                       ) -> tuple[CompositePolicy, Inference]:
    """The composite of the top ``n`` skills the graph infers, weighted by their scores;
    with ``standing``, the standing skill (``HoldPose``, the default pose) its last part,
    weighted as the top skill."""
    result = graph.infer(env, task, k=n)
    skills: list[Skill | CompositePolicy] = [library.load(r.skill) for r in result.ranked]
    scores = [r.score for r in result.ranked]
    if standing:
        skills, scores = [*skills, cast("Skill", HoldPose())], [*scores, scores[0]]
    return CompositePolicy(skills, scores), result


def ranked_dicts(result: Inference) -> list[dict]:
    return [r.model_dump() for r in result.ranked]


def runs_folder(out: Path, experiment: str) -> Path:
    """Where one invocation of ``experiment`` logs its PPO runs (a new folder each time)."""
    return out / "runs" / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"


def bench_slope(graph: TrainedGraph, library: SkillLibrary, out: Path,
                slopes: tuple[float, ...] = (0.3, 0.4, 0.5), evaluations: int = 30,
                episode_s: float = 4.0, seeds: int = 5) -> dict:
    """Experiment 2 (module docstring): per slope one BO run per seed (its episodes seeded
    alike) from the skills' scores, the standing skill weighted as the top one; each inferred
    skill alone and the standing skill alone are measured on the same seeds' episodes."""
    stand = TaskQuery.from_array(constant_profile(0.0, 0.0, 0.0), "stand still")
    rows = []
    for slope in slopes:
        env = EnvQuery(friction=0.9, flatness=2.4, slope_rad=slope)
        policy, result = inferred_composite(graph, library, env, stand, standing=True)
        start = policy.params01.numpy()
        n = len(result.ranked)  # the inferred skills; the standing skill is part n
        alone = np.stack([encode(np.eye(n + 1)[i] + 1e-9) for i in range(n)])
        singles = np.mean([target_objective(policy, [env.instance()], stand.array(), episode_s,
                                            seed)(alone) for seed in range(seeds)], axis=0)
        runs: list[dict[str, Any]] = []
        for seed in range(seeds):
            composed = tune_composite(policy, env, stand.array(), start,
                                      ComposeConfig(evaluations=evaluations, seed=seed),
                                      episode_s, seed)
            weights = policy.weights_and_bias()[0].detach()
            runs.append({"composed": composed.best_return, "weights": weights[:n].tolist(),
                         "standing_weight": float(weights[n]),
                         "gravity_xy_sd": _tilt_spread(policy, env, episode_s, seed)})
        standing = [r["standing_weight"] for r in runs]
        rows.append({
            "slope_rad": slope, "inferred": ranked_dicts(result), "mode": result.mode,
            "best_single": float(singles.max()),
            "composed": float(np.mean([r["composed"] for r in runs])),
            "standing_pose": float(np.mean([_standing_return(env, stand.array(), episode_s,
                                                             seed) for seed in range(seeds)])),
            "standing_weight": float(np.mean(standing)),
            "standing_weight_sd": float(np.std(standing)), "runs": runs})
    _plot_slope(rows, episode_s, out / "slope.png")
    return {"seeds": seeds, "evaluations": evaluations, "slopes": rows}


def _plot_slope(rows: list[dict], episode_s: float, path: Path) -> None:
    """Returns against slope (left) and the standing skill's weight, mean and each seed's,
    against slope (right: the paper's figure 5 g)."""
    plt = pyplot()
    fig, (returns, weight) = plt.subplots(1, 2, figsize=(10, 4))
    slopes = [r["slope_rad"] for r in rows]
    for key, label in (("composed", "BO composition (mean over seeds)"),
                       ("best_single", "best single skill"),
                       ("standing_pose", "standing skill alone (default pose)")):
        returns.plot(slopes, [r[key] for r in rows], "o-", label=label)
    returns.set_xlabel("slope (rad)")
    returns.set_ylabel(f"return per {episode_s:g} s")
    returns.set_title("balancing on slopes beyond the training ranges")
    returns.legend(fontsize=8)
    for r in rows:
        weight.plot([r["slope_rad"]] * len(r["runs"]),
                    [run["standing_weight"] for run in r["runs"]], "x", color="grey")
    weight.errorbar(slopes, [r["standing_weight"] for r in rows],
                    [r["standing_weight_sd"] for r in rows], fmt="o-", capsize=4,
                    label="mean (sd) over seeds; x: each seed")
    weight.set_ylim(-0.05, 1.05)
    weight.set_xlabel("slope (rad)")
    weight.set_ylabel("weight of the standing skill")
    weight.set_title("the standing skill's weight after BO")
    weight.legend(fontsize=8)
    save_figure(fig, path)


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
        figures = {"inferred": ranked_dicts(result), "mode": result.mode, "seeds": seed + 1,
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
