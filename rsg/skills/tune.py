"""Optimise a skill's structured parameters with CMA-ES (``cma``) on its task's reward.

A generation is evaluated in one batch: every candidate runs on every environment instance
(sampled from the skill's class, domain randomisation on) in a ``BatchedQuadrupedEnv``, one
robot per (candidate, instance) pair, for whole episodes; a candidate's fitness is its mean
episode return (the sum of the task's reward terms until the episode ends). The instances
and their seeds stay the same across generations, so the objective is deterministic and
CMA-ES's ranking is not noise; generalisation is for a held-out evaluation to show.
"""

from __future__ import annotations

from dataclasses import dataclass

import cma
import numpy as np
import torch
from rich.progress import Progress

from rsg.skills.base import Skill
from sim.core import SimConfig
from sim.terrain import EnvParams
from sim.vec_env import BatchedQuadrupedEnv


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


def episode_returns(skill: Skill, params01: np.ndarray, instances: list[EnvParams],
                    episode_s: float, seed: int, terms: tuple[str, ...] | None = None,
                    clip_negative: bool = False, pushes: bool = False
                    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Mean return per candidate [C] over ``instances`` (of the reward terms ``terms`` only,
    when given; each step's reward floored at zero with ``clip_negative``, legged_gym's
    ``only_positive_rewards``, so that ending an episode early never pays), and per-candidate
    episode figures averaged over the instances: ``fell``
    (fraction), ``velocity`` (mean body-frame (vx, vy, wz) after the first second),
    ``airborne_s`` (longest time with no foot on the ground)."""
    n_cand = params01.shape[0]
    own_params = skill.params01  # restored at the end: evaluating does not change the skill
    config = SimConfig(episode_length_s=episode_s, pushes=pushes)
    returns = np.zeros((len(instances), n_cand))
    fell = np.zeros((len(instances), n_cand))
    velocity = np.zeros((len(instances), n_cand, 3))
    airborne = np.zeros((len(instances), n_cand))
    for k, params in enumerate(instances):
        venv = BatchedQuadrupedEnv(n_cand, env=params, task=skill.meta.task, config=config,
                                   seed=seed + k, terrain_seed=seed + k)
        obs, _ = venv.reset(seeds=np.full(n_cand, seed + k))  # common random numbers
        skill.set_params(torch.from_numpy(params01))
        skill.reset(n_cand)
        alive = np.ones(n_cand, dtype=bool)
        settle = round(1.0 / 0.02)
        flight = np.zeros(n_cand)
        for step in range(venv.max_episode_length):
            with torch.no_grad():
                action, _ = skill(obs)
            obs, reward, terminated, truncated, info = venv.step(action)
            if terms is not None:
                reward = sum(info["reward_terms"][t] for t in terms)
            if clip_negative:
                reward = reward.clamp(min=0.0)
            returns[k] += reward.numpy() * alive
            if step >= settle:
                st = venv.sim.state
                velocity[k] += np.c_[st.base_lin_vel[:, :2], st.base_ang_vel[:, 2]] * alive[:, None]
            flight = np.where(venv.sim.state.foot_contact.any(1), 0.0, flight + 0.02) * alive
            airborne[k] = np.maximum(airborne[k], flight)
            fell[k] += (terminated.numpy() & alive)
            alive &= ~(terminated | truncated).numpy()
            if not alive.any():
                break
        velocity[k] /= max(venv.max_episode_length - settle, 1)
    skill.set_params(own_params)
    return returns.mean(0), {"fell": fell.mean(0), "velocity": velocity.mean(0),
                             "airborne_s": airborne.mean(0)}


def tune(skill: Skill, instances: list[EnvParams], config: TuneConfig = TuneConfig(),
         progress: bool = True) -> tuple[np.ndarray, float, list[float]]:
    """CMA-ES from the skill's parameters; returns (best parameters, best return, history of
    the best return per generation). The skill keeps the best parameters."""
    start = skill.params01.numpy().copy()
    es = cma.CMAEvolutionStrategy(start, config.sigma0, {
        "popsize": config.popsize, "bounds": [0.0, 1.0], "seed": config.seed + 1,
        "verbose": -9})
    # The start is a candidate too, so tuning never returns worse than it began.
    start_return, _ = episode_returns(skill, start[None], instances, config.episode_s,
                                      config.seed, config.terms, config.clip_negative,
                                      config.pushes)
    best_x, best_f, history = start, float(start_return[0]), []
    with Progress(disable=not progress) as bar:
        job = bar.add_task(f"CMA-ES {skill.meta.id}", total=config.generations)
        for _ in range(config.generations):
            xs = np.array(es.ask())
            returns, _ = episode_returns(skill, xs, instances, config.episode_s, config.seed,
                                         config.terms, config.clip_negative, config.pushes)
            es.tell(list(xs), list(-returns))
            if returns.max() > best_f:
                best_f, best_x = float(returns.max()), xs[returns.argmax()]
            history.append(best_f)
            bar.update(job, advance=1, description=f"CMA-ES {skill.meta.id} best {best_f:.2f}")
    skill.set_params(torch.from_numpy(best_x))
    return best_x, best_f, history
