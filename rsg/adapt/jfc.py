"""Experiment 1 of section 4.3, jump to form a circle (``rsg bench adapt jfc``).

The query is Jump Forward's profile turning left at ``CIRCLE_YAW_RATE`` on Indoor Floor, and
the target appendix C's R_target under that profile (``rsg.adapt.target``) over an episode
of ``CIRCLE_EPISODE_S``, long enough for a full circle. First the controls: the target's
return for library skills run as they are, one that circles (Forward Left), one that jumps
in place, one that walks straight and one that jumps straight, each over the seeds' episodes;
the target measures the circle when the first scores clearly the highest. Then the warm-boot
claim: the top skills inferred for the query are composed with BO started from their scores
and from uniform weights, one run each per seed on worker processes (the same episodes for
both), and the final returns are compared pair by pair (Wilcoxon signed-rank), against PPO
from scratch on the env steps one BO run uses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.progress import track
from scipy.stats import wilcoxon

from rsg.adapt.compose import ComposeConfig
from rsg.adapt.composite import score_x, uniform_x
from rsg.adapt.experiments import (
    COMPOSE_TOP_N,
    SCRATCH_LABEL,
    ranked_dicts,
    runs_folder,
    scored_composite,
)
from rsg.adapt.ppo import SCRATCH_OBS_GROUPS, PPOConfig, train_ppo
from rsg.adapt.realize import tune_composite
from rsg.adapt.target import target_objective
from rsg.cluster import worker_pool
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.data import named_task_profile
from rsg.graph.trained import TrainedGraph
from rsg.plots import pyplot, save_figure
from rsg.skills.collect import skill_id
from rsg.skills.library import SkillLibrary
from sim.constants import POLICY_DT_S
from sim.terrain import get_env_class

CIRCLE_YAW_RATE = 0.8  # rad/s while jumping forward (at 1.5 rad/s the spins outrank the jumps)
CIRCLE_EPISODE_S = 8.0  # one full turn at CIRCLE_YAW_RATE takes 2 pi / 0.8 = 7.85 s
CIRCLE_CLASS = "Indoor Floor"
# What each control does, by the task of the class's skill that does it
CONTROLS = {"circles": "Forward Left", "jumps_in_place": "Jump in Place",
            "walks_straight": "Forward Walking", "jumps_straight": "Jump Forward"}
INITS = ("score_init", "uniform_init")


def circle_profile(graph: TrainedGraph) -> TaskQuery:
    """Jump Forward's profile, turning left at ``CIRCLE_YAW_RATE`` throughout."""
    profile = named_task_profile(graph.contexts, "Jump Forward").copy()
    profile[:, 4], profile[:, 5], profile[:, 6] = 1.0, 0.0, CIRCLE_YAW_RATE
    return TaskQuery.from_array(profile, "jump in a circle")


def control_returns(library: SkillLibrary, env: EnvQuery, profile: np.ndarray, seeds: int,
                    episode_s: float) -> dict[str, dict]:
    """Per control (``CONTROLS``): its skill and R_target's return per seed's episode, run
    as the skill is (its own parameters), on the instance ``env``."""
    out = {}
    for name, task in CONTROLS.items():
        sid = skill_id(task, CIRCLE_CLASS)
        skill = library.load(sid)
        returns = [float(target_objective(skill, [env.instance()], profile, episode_s,
                                          seed)(skill.params01.numpy()[None])[0])
                   for seed in range(seeds)]
        out[name] = {"skill": sid, "returns": returns, "mean": float(np.mean(returns)),
                     "sd": float(np.std(returns))}
    return out


def circle_margin(controls: dict[str, dict]) -> float:
    """How much more the circling control returns than the best other, as a fraction:
    ``mean_circles / max(mean_other) - 1``."""
    others = max(c["mean"] for name, c in controls.items() if name != "circles")
    return controls["circles"]["mean"] / others - 1.0


def paired_test(score_init: list[float], uniform_init: list[float]) -> dict:
    """Score-initialised against uniform BO, final return per seed paired: the mean and
    standard deviation of the differences, the seeds each side wins, and the two-sided
    Wilcoxon signed-rank p-value (None with fewer than two seeds that differ)."""
    diff = np.asarray(score_init) - np.asarray(uniform_init)
    nonzero = diff[diff != 0]
    p_value = float(wilcoxon(nonzero).pvalue) if len(nonzero) >= 2 else None
    return {"mean_difference": float(diff.mean()), "sd_difference": float(diff.std()),
            "score_wins": int((diff > 0).sum()), "uniform_wins": int((diff < 0).sum()),
            "test": "Wilcoxon signed-rank, two-sided", "p_value": p_value}


def tuned_curve(root: str, skills: list[str], scores: list[float], env: dict,
                profile: np.ndarray, init: str, seed: int, evaluations: int,
                episode_s: float) -> list[float]:
    """One BO run (a worker's unit): the best return so far per evaluation of the composite
    of ``skills``, started from their ``scores`` (``init`` "score_init") or uniform."""
    import torch

    torch.set_num_threads(1)
    policy = scored_composite(SkillLibrary(root), skills, scores)
    x0 = score_x(scores) if init == "score_init" else uniform_x(len(skills))
    tuned = tune_composite(policy, EnvQuery(**env), profile, x0,
                           ComposeConfig(evaluations=evaluations, seed=seed), episode_s)
    return tuned.best_so_far.tolist()


def bench_jfc(graph: TrainedGraph, library: SkillLibrary, out: Path, seeds: int = 5,
              evaluations: int = 50, episode_s: float = CIRCLE_EPISODE_S,
              ppo_iterations: int = 0, workers: int = 2, progress: bool = True,
              ray_address: str | None = None) -> dict:
    """The experiment (module docstring), its BO runs on ``workers`` processes or the Ray
    cluster at ``ray_address``; ``ppo_iterations`` 0: PPO gets the env steps of one BO run."""
    env = EnvQuery(**get_env_class(CIRCLE_CLASS).midpoint().model_dump())
    task = circle_profile(graph)
    profile = task.array()
    result = graph.infer(env, task, k=COMPOSE_TOP_N)  # the workers load its skills
    controls = control_returns(library, env, profile, seeds, episode_s)
    skills, scores = [r.skill for r in result.ranked], [r.score for r in result.ranked]
    jobs = [(init, seed) for seed in range(seeds) for init in INITS]
    with worker_pool(workers, ray_address) as pool:
        futures = [pool.submit(tuned_curve, str(library.root), skills, scores,
                               env.model_dump(), profile, init, seed, evaluations, episode_s)
                   for init, seed in jobs]
        done = [f.result() for f in track(futures, description="BO runs", disable=not progress)]
    curves: dict[str, list[list[float]]] = {init: [] for init in INITS}
    for (init, _), curve in zip(jobs, done, strict=True):
        curves[init].append(curve)
    mean = {k: np.mean(v, axis=0) for k, v in curves.items()}
    final, start = mean["score_init"][-1], mean["score_init"][0]
    reach = int(np.argmax(mean["score_init"] >= start + 0.9 * (final - start))) + 1
    steps_per_eval = round(episode_s / POLICY_DT_S)
    ppo_config = PPOConfig(num_envs=16, steps_per_env=24, episode_s=episode_s,
                           iterations=ppo_iterations or max(1, evaluations * steps_per_eval
                                                            // (16 * 24)))
    scratch = train_ppo(env.instance(), profile, ppo_config, progress=False,
                        log_dir=runs_folder(out, "jfc") / "scratch")
    finals = {k: [round(c[-1], 4) for c in v] for k, v in curves.items()}
    figures = {"inferred": ranked_dicts(result), "mode": result.mode, "episode_s": episode_s,
               "evaluations": evaluations, "seeds": seeds, "controls": controls,
               "circle_margin": circle_margin(controls), "bo_final_return": float(final),
               "uniform_start_return": float(mean["uniform_init"][-1]),
               "final_per_seed": finals,
               "warm_boot": paired_test(finals["score_init"], finals["uniform_init"]),
               "bo_evals_to_90pct": reach, "scratch_return": float(scratch.mean_return[-1]),
               "scratch_steps": scratch.steps[-1], "scratch_obs_groups": SCRATCH_OBS_GROUPS,
               "curves": {k: v.tolist() for k, v in mean.items()}, "curves_per_seed": curves}
    _plot(curves, controls, scratch, steps_per_eval, episode_s, out / "jfc.png")
    return figures


def _plot(curves: dict[str, list[list[float]]], controls: dict[str, dict], scratch,
          steps_per_eval: int, episode_s: float, path: Path) -> None:
    """BO's best return so far per evaluation (mean, the seeds' range shaded), PPO from
    scratch on the same env steps, and the controls' mean returns as horizontal lines."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.arange(1, len(next(iter(curves.values()))[0]) + 1)
    for name, values in curves.items():
        v = np.array(values)
        ax.plot(x, v.mean(0), label=f"BO, {name.replace('_', ' ')}")
        ax.fill_between(x, v.min(0), v.max(0), alpha=0.2)
    ax.plot(np.array(scratch.steps) / steps_per_eval, scratch.mean_return,
            label=f"{SCRATCH_LABEL}, same env steps")
    for name, control in controls.items():
        ax.axhline(control["mean"], ls=":", lw=1, color="grey")
        ax.annotate(f"control: {name.replace('_', ' ')}", (x[-1], control["mean"]),
                    ha="right", va="bottom", fontsize=7, color="grey")
    ax.set_xlabel("evaluations (episodes)")
    ax.set_ylabel(f"return of R_target per {episode_s:g} s episode")
    ax.set_title("jump to form a circle")
    ax.legend(loc="center right", fontsize=8)
    save_figure(fig, path)
