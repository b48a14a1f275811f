"""Optimise a skill's structured parameters with CMA-ES (``cma``) on its task's reward.

A generation is evaluated in batches: per environment instance (sampled from the skill's
class, domain randomisation on) one ``BatchedQuadrupedEnv`` with a robot per candidate, for
whole episodes; a candidate's fitness is its mean episode return (the sum of the task's
reward terms until the episode ends), or for roll and stand-up the roll made or the time
stood (``TuneConfig.fitness``). The instances
and their seeds stay the same across generations, so the objective is deterministic and
CMA-ES's ranking is not noise; generalisation is for a held-out evaluation to show.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import cma
import numpy as np
import torch
from rich.progress import Progress

from rsg.skills.base import Skill
from rsg.skills.rollout import SETTLE_STEPS, roll_change, standing
from sim.constants import POLICY_DT_S
from sim.core import SimConfig
from sim.state import roll_pitch
from sim.tasks import Task
from sim.terrain import EnvParams
from sim.vec_env import BatchedQuadrupedEnv

ROLL_TURNS_CAP = 2.0  # turns an episode counts at most: rolling on and on earns nothing more


@dataclass(frozen=True)
class TuneConfig:
    """CMA-ES budget; episodes as long as the ones skills are judged on (10 s)."""

    generations: int = 40
    popsize: int = 12
    sigma0: float = 0.2
    episode_s: float = 10.0
    seed: int = 0
    terms: tuple[str, ...] | None = None  # optimise these reward terms only (None: all)
    clip_negative: bool = True
    pushes: bool = False  # random pushes during the evaluation episodes
    # What CMA-ES maximises, an ``EpisodeStats`` field: the return, or for motions the task
    # reward cannot judge, the roll made or the time stood
    fitness: Literal["returns", "roll_turns", "standing_s"] = "returns"


@dataclass(frozen=True)
class EpisodeStats:
    """Per candidate [C], over the instances: mean episode ``returns``, ``falls`` (episodes
    ended by a fall, summed), ``velocity`` [C, 3] (vx, vy, wz in the trunk frame, mean after
    ``SETTLE_STEPS`` while the robot is in its first episode), ``roll_turns`` and
    ``standing_s`` (means over instances)."""

    returns: np.ndarray
    falls: np.ndarray
    velocity: np.ndarray
    roll_turns: np.ndarray  # full turns about the long axis, capped at ROLL_TURNS_CAP
    standing_s: np.ndarray  # time at the standing height, upright (``rollout.standing``)


def episode_stats(skill: Skill, params01: np.ndarray, instances: list[EnvParams],
                  episode_s: float, seed: int, terms: tuple[str, ...] | None = None,
                  clip_negative: bool = False, pushes: bool = False,
                  task: Task | None = None,
                  command: Callable[[float], np.ndarray] | None = None) -> EpisodeStats:
    """One seeded episode per candidate and instance: the task's reward (or the terms
    ``terms`` only), each step floored at zero with ``clip_negative`` (legged_gym's
    ``only_positive_rewards``, so that ending an episode early never pays), summed until the
    episode ends. Candidates of an instance share its seed (common random numbers).

    ``skill`` is anything with the skill's ``params01`` / ``set_params`` / ``reset`` /
    ``forward`` contract (a composite too); ``task`` replaces its own, and ``command(t_s)``
    sets a time-varying (vx, vy, vz, wx, wy, wz) command before each step."""
    n_cand = params01.shape[0]
    own_params = skill.params01
    config = SimConfig(episode_length_s=episode_s, pushes=pushes)
    returns = np.zeros((len(instances), n_cand))
    falls = np.zeros((len(instances), n_cand))
    velocity = np.zeros((len(instances), n_cand, 3))
    roll_rad = np.zeros((len(instances), n_cand))
    standing_s = np.zeros((len(instances), n_cand))
    try:
        skill.set_params(torch.from_numpy(params01))
        for k, params in enumerate(instances):
            venv = BatchedQuadrupedEnv(n_cand, env=params, task=task or skill.meta.task,
                                       config=config, seed=seed + k, terrain_seed=seed + k)
            obs, _ = venv.reset(seeds=np.full(n_cand, seed + k))
            skill.reset(n_cand)
            alive = np.ones(n_cand, dtype=bool)
            judged = np.zeros(n_cand)
            state = venv.sim.state
            roll_before = roll_pitch(state.projected_gravity)[:, 0]
            for step in range(venv.max_episode_length):
                if command is not None:
                    venv.sim.set_command(np.arange(n_cand), command(step * POLICY_DT_S))
                with torch.no_grad():
                    action, _ = skill(obs)
                obs, reward, terminated, truncated, info = venv.step(action)
                if terms is not None:
                    reward = sum(info["reward_terms"][t] for t in terms)
                if clip_negative:
                    reward = reward.clamp(min=0.0)
                returns[k] += reward.numpy() * alive
                ended = (terminated | truncated).numpy()
                falls[k] += terminated.numpy() * alive
                live = alive & ~ended  # the state after the step, before a reset
                roll_now = roll_pitch(state.projected_gravity)[:, 0]
                roll_rad[k] += roll_change(roll_before, roll_now) * live
                roll_before = roll_now
                standing_s[k] += standing(state) * live * POLICY_DT_S
                if step >= SETTLE_STEPS:
                    velocity[k, live] += np.c_[state.base_lin_vel[live, :2],
                                               state.base_ang_vel[live, 2]]
                    judged += live
                alive &= ~ended  # the env resets them: ignored
                if not alive.any():
                    break
            velocity[k] /= np.maximum(judged, 1)[:, None]
    finally:
        skill.set_params(own_params)  # evaluating does not change the skill
    turns = np.minimum(np.abs(roll_rad) / (2 * np.pi), ROLL_TURNS_CAP)
    return EpisodeStats(returns.mean(0), falls.sum(0), velocity.mean(0), turns.mean(0),
                        standing_s.mean(0))


def episode_returns(skill: Skill, params01: np.ndarray, instances: list[EnvParams],
                    episode_s: float, seed: int, terms: tuple[str, ...] | None = None,
                    clip_negative: bool = False, pushes: bool = False,
                    task: Task | None = None,
                    command: Callable[[float], np.ndarray] | None = None) -> np.ndarray:
    """Mean episode return per candidate [C] over ``instances`` (``episode_stats``)."""
    return episode_stats(skill, params01, instances, episode_s, seed, terms, clip_negative,
                         pushes, task, command).returns


def config_stats(skill: Skill, params01: np.ndarray, instances: list[EnvParams],
                 config: TuneConfig, seed_offset: int = 0) -> EpisodeStats:
    """``episode_stats`` under a tuning config (episodes seeded ``config.seed + seed_offset``)."""
    return episode_stats(skill, params01, instances, config.episode_s,
                         config.seed + seed_offset, config.terms, config.clip_negative,
                         config.pushes)


def fitness(skill: Skill, params01: np.ndarray, instances: list[EnvParams],
            config: TuneConfig) -> np.ndarray:
    """What CMA-ES maximises per candidate [C]: ``config.fitness`` of ``config_stats``."""
    return getattr(config_stats(skill, params01, instances, config), config.fitness)


class TuneResult(NamedTuple):
    """What a CMA-ES run found: the ``best`` parameters [P] and their ``best_return``, the
    ``history`` of the best return per generation, and the ``ranked`` [K, P] best candidates
    seen (the start counts as one), best first."""

    best: np.ndarray
    best_return: float
    history: list[float]
    ranked: np.ndarray


def tune(skill: Skill, instances: list[EnvParams], config: TuneConfig = TuneConfig(),
         progress: bool = True, keep: int = 1) -> TuneResult:
    """CMA-ES from the skill's parameters, keeping the ``keep`` best candidates; the skill
    keeps the best parameters."""
    start = skill.params01.numpy().copy()
    es = cma.CMAEvolutionStrategy(start, config.sigma0, {
        "popsize": config.popsize, "bounds": [0.0, 1.0], "seed": config.seed % 2**31 + 1,
        "verbose": -9})
    # The start is a candidate too, so tuning never returns worse than it began.
    seen_x, history = [start], []
    seen_f = [float(fitness(skill, start[None], instances, config)[0])]
    with Progress(disable=not progress) as bar:
        job = bar.add_task(f"CMA-ES {skill.meta.id}", total=config.generations)
        for _ in range(config.generations):
            xs = np.array(es.ask())
            returns = fitness(skill, xs, instances, config)
            es.tell(list(xs), list(-returns))
            seen_x.extend(xs)
            seen_f.extend(returns.tolist())
            history.append(max(seen_f))
            bar.update(job, advance=1,
                       description=f"CMA-ES {skill.meta.id} best {history[-1]:.2f}")
    order = np.argsort(seen_f, kind="stable")[::-1][:keep]
    ranked = np.stack([seen_x[i] for i in order])
    skill.set_params(torch.from_numpy(ranked[0]))
    return TuneResult(ranked[0], seen_f[order[0]], history, ranked)
