"""Optimise a skill's structured parameters with CMA-ES (``cma``) on its task's reward.

A generation is evaluated in batches: per environment instance (sampled from the skill's
class, domain randomisation on) one ``BatchedQuadrupedEnv`` with a robot per candidate, for
whole episodes; a candidate's fitness is its mean episode return (the sum of the task's
reward terms until the episode ends), or for roll and stand-up the roll made or the time
stood, for the directional jumps their travel (``TuneConfig.fitness``). The instances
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

from rsg.skills.base import Policy, Skill
from rsg.skills.flight import UPRIGHT_GRAVITY_Z, FlightCounter, along_and_left, travel_score
from rsg.skills.rollout import SETTLE_STEPS, roll_change, standing, tracking_score
from sim.constants import POLICY_DT_S
from sim.core import SimConfig
from sim.state import roll_pitch
from sim.tasks import Task, get_task
from sim.terrain import EnvParams
from sim.vec_env import BatchedQuadrupedEnv

ROLL_TURNS_CAP = 2.0  # turns an episode counts at most: rolling on and on earns nothing more
# What CMA-ES can maximise (``TuneConfig.fitness``): an ``EpisodeStats`` field
Fitness = Literal["returns", "roll_turns", "standing_s", "jump_travel", "tracking",
                  "standing_at_end", "airborne_s"]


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
    # reward cannot judge, the roll made, the time stood or the jumps' travel
    fitness: Fitness = "returns"


@dataclass(frozen=True)
class EpisodeStats:
    """Per candidate [C], over the instances: mean episode ``returns``, ``falls`` (episodes
    ended by a fall, summed), ``velocity`` [C, 3] (vx, vy, wz in the trunk frame, mean after
    ``SETTLE_STEPS`` while the robot is in its first episode), ``roll_turns``,
    ``standing_s``, ``jump_travel`` (``flight.travel_score`` of the first episode along
    the task's planar command), ``tracking`` (``1 - rollout.tracking_error`` of the first
    episode's mean velocity against the task's command, floored at 0, and 0 for an episode
    that fell), ``standing_at_end`` (1 for an episode that did not fall and was standing,
    ``rollout.standing``, at its last step) and ``airborne_s`` (the longest flight of an
    episode that did not fall and ended upright, else 0; means over instances)."""

    returns: np.ndarray
    falls: np.ndarray
    velocity: np.ndarray
    roll_turns: np.ndarray  # full turns about the long axis, capped at ROLL_TURNS_CAP
    standing_s: np.ndarray  # time at the standing height, upright (``rollout.standing``)
    jump_travel: np.ndarray
    tracking: np.ndarray
    standing_at_end: np.ndarray
    airborne_s: np.ndarray


def task_measure(task: Task) -> Fitness:
    """The ``EpisodeStats`` field that says how well an episode did ``task``, as the skill
    report judges it: a gait's ``tracking``, a directional jump's ``jump_travel``, Jump in
    Place's ``airborne_s``, a roll's turns, a stand-up's standing at the end."""
    if task.kind == "roll":
        return "roll_turns"
    if task.kind == "standup":
        return "standing_at_end"
    if task.kind == "jump":
        return "jump_travel" if any(task.command[:2]) else "airborne_s"
    return "tracking"


def episode_stats(skill: Policy, params01: np.ndarray, instances: list[EnvParams],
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
    own_params = skill.params01
    task = task or get_task(skill.meta.task)
    config = SimConfig(episode_length_s=episode_s, pushes=pushes)
    try:
        skill.set_params(torch.from_numpy(params01))
        rows = [_instance_stats(skill, BatchedQuadrupedEnv(
                    params01.shape[0], env=params, task=task, config=config, seed=seed + k,
                    terrain_seed=seed + k), seed + k, terms, clip_negative, task, command)
                for k, params in enumerate(instances)]
    finally:
        skill.set_params(own_params)  # evaluating does not change the skill
    stacked = {f: np.stack([getattr(r, f) for r in rows])
               for f in EpisodeStats.__dataclass_fields__}
    return EpisodeStats(**{f: v.sum(0) if f == "falls" else v.mean(0)
                           for f, v in stacked.items()})


def _instance_stats(skill: Policy, venv: BatchedQuadrupedEnv, seed: int,
                    terms: tuple[str, ...] | None, clip_negative: bool, task: Task,
                    command: Callable[[float], np.ndarray] | None) -> EpisodeStats:
    """``episode_stats`` of the candidates [C] on one instance (its ``venv``, a robot per
    candidate), each over its first episode."""
    n_cand = venv.num_envs
    obs, _ = venv.reset(seeds=np.full(n_cand, seed))
    skill.reset(n_cand)
    returns, falls, roll_rad, standing_s = (np.zeros(n_cand) for _ in range(4))
    velocity, judged = np.zeros((n_cand, 3)), np.zeros(n_cand)
    alive = np.ones(n_cand, dtype=bool)
    state = venv.sim.state
    roll_before = roll_pitch(state.projected_gravity)[:, 0]
    start = last = state.base_pos[:, :2].copy()
    flights = FlightCounter(n_cand, POLICY_DT_S)
    upright = np.ones(n_cand, dtype=bool)  # at the last live step
    stood = np.zeros(n_cand, dtype=bool)  # at the last live step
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
        returns += reward.numpy() * alive
        ended = (terminated | truncated).numpy()
        falls += terminated.numpy() * alive
        live = alive & ~ended  # the state after the step, before a reset
        roll_now = roll_pitch(state.projected_gravity)[:, 0]
        roll_rad += roll_change(roll_before, roll_now) * live
        roll_before = roll_now
        stands = standing(state)
        standing_s += stands * live * POLICY_DT_S
        flights.update(state.foot_contact, live)
        last = np.where(live[:, None], state.base_pos[:, :2], last)
        upright = np.where(live, state.projected_gravity[:, 2] < UPRIGHT_GRAVITY_Z, upright)
        stood = np.where(live, stands, stood)
        if step >= SETTLE_STEPS:
            velocity[live] += np.c_[state.base_lin_vel[live, :2], state.base_ang_vel[live, 2]]
            judged += live
        alive &= ~ended  # the env resets them: ignored
        if not alive.any():
            break
    along, left = along_and_left(last - start, np.asarray(task.command[:2]))
    velocity /= np.maximum(judged, 1)[:, None]
    vx, vy, _, _, _, wz = task.command
    tracking = tracking_score(velocity, np.array([vx, vy, wz]))
    return EpisodeStats(
        returns=returns, falls=falls, velocity=velocity,
        roll_turns=np.minimum(np.abs(roll_rad) / (2 * np.pi), ROLL_TURNS_CAP),
        standing_s=standing_s,
        jump_travel=travel_score(along, left, flights.jumps, flights.longest_s, falls, upright),
        tracking=np.where(falls > 0, 0.0, tracking),
        standing_at_end=(stood & (falls == 0)).astype(float),
        airborne_s=np.where((falls == 0) & upright, flights.longest_s, 0.0))


def episode_returns(skill: Policy, params01: np.ndarray, instances: list[EnvParams],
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
