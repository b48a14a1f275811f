"""The adaptation experiments of section 4.3 as benchmarks (``rsg bench adapt ...``); each
returns a JSON-able dict of figures and writes its plots.

1. ``jfc``: jump to form a circle (``rsg.adapt.jfc``, which shares this module's helpers).
2. ``slope``: balancing (standing still) on slopes beyond the training ranges: BO
   composition of the inferred skills and the standing skill (``rsg.skills.hold``, the
   default pose) against the best single inferred skill and against the standing skill alone;
   the spread of the projected gravity; the standing skill's weight as the slope grows.
3. ``sketch``: a hand-drawn sketch (``rsg.adapt.sketch``).

PPO from scratch is the fair baseline: its actor and critic also observe the command and the
phase of the profile (``ppo.SCRATCH_OBS_GROUPS``), which the skills' observations do not hold;
the figures record its groups (``scratch_obs_groups``) and the plots label it so.

Each PPO run writes its TensorBoard events and checkpoints to
``<out>/runs/<experiment>-<date>-<time>/<run>`` (``tensorboard --logdir <out>/runs``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, cast

import numpy as np
from rich.progress import track

from rsg.adapt.compose import ComposeConfig
from rsg.adapt.composite import CompositePolicy, encode
from rsg.adapt.realize import tune_composite
from rsg.adapt.target import target_objective
from rsg.contexts import EnvQuery, TaskQuery, constant_profile
from rsg.graph.inference import Inference
from rsg.graph.trained import TrainedGraph
from rsg.plots import pyplot, save_figure
from rsg.skills.base import Skill
from rsg.skills.hold import HoldPose
from rsg.skills.library import SkillLibrary

COMPOSE_TOP_N = 3
SCRATCH_LABEL = "PPO from scratch, fair baseline (sees command, phase)"


def inferred_composite(graph: TrainedGraph, library: SkillLibrary, env: EnvQuery,
                       task: TaskQuery, n: int = COMPOSE_TOP_N, standing: bool = False
                       ) -> tuple[CompositePolicy, Inference]:
    """The composite of the top ``n`` skills the graph infers, weighted by their scores;
    with ``standing``, the standing skill (``HoldPose``, the default pose) its last part,
    weighted as the top skill."""
    result = graph.infer(env, task, k=n)
    ids, scores = [r.skill for r in result.ranked], [r.score for r in result.ranked]
    if not standing:
        return scored_composite(library, ids, scores), result
    skills: list[Skill | CompositePolicy] = [*map(library.load, ids), cast("Skill", HoldPose())]
    return CompositePolicy(skills, [*scores, scores[0]]), result


def scored_composite(library: SkillLibrary, skills: list[str], scores: list[float]
                     ) -> CompositePolicy:
    """The composite of the library's ``skills`` weighted by their inference ``scores``
    (what a bench's worker rebuilds from the ids and scores it is sent)."""
    return CompositePolicy([library.load(s) for s in skills], scores)


def ranked_dicts(result: Inference) -> list[dict]:
    return [r.model_dump() for r in result.ranked]


def runs_folder(out: Path, experiment: str) -> Path:
    """Where one invocation of ``experiment`` logs its PPO runs (a new folder each time)."""
    return out / "runs" / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"


def bench_slope(graph: TrainedGraph, library: SkillLibrary, out: Path,
                slopes: tuple[float, ...] = (0.3, 0.4, 0.5), evaluations: int = 30,
                episode_s: float = 4.0, seeds: int = 5, progress: bool = True) -> dict:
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
        for seed in track(range(seeds), description=f"{slope:g} rad: BO per seed",
                          disable=not progress):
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
