"""PPO fine-tuning of a composite, and PPO from scratch, with rsl-rl-lib (5.x, the PPO of
legged_gym) through its ``OnPolicyRunner``, on the target reward of appendix C.

The structured skills keep a clock, so their actions are not a function of the observation
alone, while PPO re-evaluates its actor on stored observations. So the environment adapter
(``SkillVecEnv``) steps each sub-skill's structured policy once per env step and hands its
action to PPO as an observation group (``base_actions``); the actor (``CompositeActor``)
computes ``mean = sum_i w_i (base_i + residual_i(obs)) + b`` from it, a pure function of what
is stored, with ``w``, ``b`` and the zero-initialised residual MLPs trainable. The critic is
an MLP on the actor and privileged observations (asymmetric); the learning rate is
KL-adaptive.

PPO from scratch is the fair baseline: neither the actor's 44-d observation nor the critic's
privileged one holds the command or the time, so a blind MLP could only learn the profile's
mean. The env therefore also hands out the group ``command`` (``profile_observation``: the
commanded vx, vy, yaw rate at each robot's episode time and the phase in the 2.2 s period,
5 values), which the scratch actor and critic get; the composite's groups stay as they were
(its residuals are the skills' own 44-input nets and its skills keep their own clocks), so
fine-tuning is what it was.

Hyperparameters follow the appendix table (Adam, 5 epochs, clipped value loss, gamma 0.99,
lambda 0.95, gradient norm 1), the minibatch scaled to a CPU batch. The runner writes
TensorBoard events and checkpoints into a run's log folder when it is given one.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import torch
from rich.console import Console
from rich.progress import Progress
from tensordict import TensorDict
from torch import nn

from rsg.adapt.composite import CompositePolicy, mix, weights_and_bias
from rsg.adapt.target import profile_command, profile_observation, target_task
from rsg.skills.base import Residual, Skill
from sim.constants import POLICY_DT_S
from sim.core import SimConfig
from sim.rsl_env import RslVecEnv
from sim.terrain import EnvParams
from sim.vec_env import BatchedQuadrupedEnv


@dataclass(frozen=True)
class PPOConfig:
    num_envs: int = 64
    steps_per_env: int = 24
    iterations: int = 100
    learning_rate: float = 1e-3
    desired_kl: float = 0.01
    clip_param: float = 0.2
    entropy_coef: float = 0.005
    num_learning_epochs: int = 5
    num_mini_batches: int = 4  # 64 x 24 / 4 = 384 transitions per minibatch
    gamma: float = 0.99
    lam: float = 0.95
    max_grad_norm: float = 1.0
    init_std: float = 0.5  # action std of the fresh policy (from scratch)
    finetune_std: float = 0.1  # of the composite (the skills' own noise level)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    scratch_hidden: tuple[int, ...] = (512, 256, 128)
    episode_s: float = 10.0
    pushes: bool = False
    seed: int = 0
    save_interval: int = 500  # iterations between checkpoints (with a log folder)

    @property
    def steps_per_iteration(self) -> int:
        return self.num_envs * self.steps_per_env


class SkillVecEnv(RslVecEnv):
    """The PPO env: ``RslVecEnv`` on the target reward with the profile's periodic command
    (each robot at its own episode time), what a policy is told of it as the observation
    group ``command`` (``profile_observation`` at the time the next action is applied: the
    command the sim is given then) and, for a composite, the sub-skills' structured actions as
    the observation group ``base_actions``. It keeps the learning curve: after
    every ``steps_per_env`` steps (one iteration's rollout) the mean return of the last
    ``num_envs`` episodes completed, passed to ``on_iteration`` too when given."""

    def __init__(self, env: EnvParams, profile: np.ndarray, config: PPOConfig,
                 skills: Sequence = (),
                 on_iteration: Callable[[float], None] | None = None) -> None:
        sim_config = SimConfig(episode_length_s=config.episode_s, pushes=config.pushes)
        super().__init__(BatchedQuadrupedEnv(config.num_envs, env=env, task=target_task(),
                                             config=sim_config, seed=config.seed,
                                             terrain_seed=config.seed),
                         seeds=np.arange(config.num_envs) + config.seed)
        self.profile, self.skills = np.asarray(profile), list(skills)
        self.steps_per_env, self.on_iteration = config.steps_per_env, on_iteration
        self.returns: list[float] = []  # completed episodes' returns, in order
        self.mean_return: list[float] = []  # the learning curve, one value per iteration
        self._episode_return = np.zeros(self.num_envs)
        self._steps = 0
        for skill in self.skills:
            skill.reset(self.num_envs)
        self._add_groups()

    def _time_s(self) -> np.ndarray:
        """Each robot's episode time [N] (its policy steps since its reset)."""
        return self.venv.sim.state.step_count * POLICY_DT_S

    def _add_groups(self) -> None:
        """The groups this env adds to ``RslVecEnv``'s: ``command`` and ``base_actions``."""
        self.obs["command"] = torch.from_numpy(
            profile_observation(self.profile, self._time_s()).astype(np.float32))
        if self.skills:
            with torch.no_grad():
                self.obs["base_actions"] = torch.cat(
                    [s.structured(self.obs["policy"]).to(torch.float32) for s in self.skills], -1)

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        self.venv.sim.set_command(np.arange(self.num_envs),
                                  profile_command(self.profile, self._time_s()))
        obs, reward, dones, extras = super().step(actions)
        done = dones.numpy()
        self._episode_return += reward.numpy()
        self.returns += self._episode_return[done].tolist()
        self._episode_return[done] = 0.0
        ids = torch.from_numpy(np.flatnonzero(done))
        for skill in self.skills:  # the env reset these robots: restart their clocks
            if len(ids):
                skill.reset(self.num_envs, ids)
        self._add_groups()
        self._steps += 1
        if self._steps % self.steps_per_env == 0:
            recent = self.returns[-self.num_envs:]  # the last num_envs episodes completed
            self.mean_return.append(float(np.mean(recent)) if recent else float("nan"))
            if self.on_iteration is not None:
                self.on_iteration(self.mean_return[-1])
        return obs, reward, dones, extras


class CompositeMean(nn.Module):
    """[N, 44 + 12 n] (observation, the skills' structured actions) -> mean [N, 12]."""

    def __init__(self, composite: CompositePolicy) -> None:
        super().__init__()
        self.n = len(composite.skills)
        self.x = nn.Parameter(composite.x.detach().clone().to(torch.float32))
        self.residuals = nn.ModuleList(
            s.residual if s.residual is not None else Residual()
            for s in cast("Iterable[Skill]", composite.skills))

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        obs, base = latent[..., :44], latent[..., 44:]
        means = torch.stack([base[..., 12 * i: 12 * (i + 1)] + r(obs)
                             for i, r in enumerate(self.residuals)])
        w, b = weights_and_bias(self.x, self.n)
        return mix(means, torch.zeros_like(means), w, b)[0]


def _actor_class():
    from rsl_rl.models import MLPModel

    class CompositeActor(MLPModel):
        """rsl-rl's MLP model with our composite mean in place of its MLP (Gaussian output
        with a learned state-independent std)."""

        def __init__(self, obs, obs_groups, obs_set, output_dim, composite, init_std):
            super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims=[8],
                             distribution_cfg={"class_name": "GaussianDistribution",
                                               "init_std": init_std})
            self.mlp = CompositeMean(composite)

    return CompositeActor


@dataclass
class PPOResult:
    steps: list[int]  # env steps at the end of each iteration
    mean_return: list[float]  # mean return of the last num_envs episodes completed by then
    actor: nn.Module
    critic: nn.Module


FINETUNE_OBS_GROUPS = {"actor": ["policy", "base_actions"], "critic": ["policy", "privileged"]}
# the fair baseline: from scratch, actor and critic are told the command and the phase
SCRATCH_OBS_GROUPS = {"actor": ["policy", "command"],
                      "critic": ["policy", "privileged", "command"]}


def runner_config(config: PPOConfig, composite: CompositePolicy | None) -> dict:
    """The ``OnPolicyRunner``'s configuration: rsl-rl's PPO with ``config``'s settings, the
    composite's actor (or an MLP from scratch, ``scratch_hidden``) and the critic, on their
    observation groups (``FINETUNE_OBS_GROUPS``, ``SCRATCH_OBS_GROUPS``)."""
    if composite is not None:
        groups = {k: list(v) for k, v in FINETUNE_OBS_GROUPS.items()}
        actor = {"class_name": _actor_class(), "composite": composite,
                 "init_std": config.finetune_std}
    else:
        groups = {k: list(v) for k, v in SCRATCH_OBS_GROUPS.items()}
        actor = {"class_name": "MLPModel", "hidden_dims": list(config.scratch_hidden),
                 "distribution_cfg": {"class_name": "GaussianDistribution",
                                      "init_std": config.init_std}}
    return {
        "num_steps_per_env": config.steps_per_env, "save_interval": config.save_interval,
        "obs_groups": groups, "actor": actor, "logger": "tensorboard",
        "critic": {"class_name": "MLPModel", "hidden_dims": list(config.critic_hidden)},
        "algorithm": {
            "class_name": "PPO", "learning_rate": config.learning_rate, "schedule": "adaptive",
            "desired_kl": config.desired_kl, "clip_param": config.clip_param,
            "entropy_coef": config.entropy_coef,
            "num_learning_epochs": config.num_learning_epochs,
            "num_mini_batches": config.num_mini_batches, "gamma": config.gamma,
            "lam": config.lam, "max_grad_norm": config.max_grad_norm,
            "use_clipped_value_loss": True},
    }


def train_ppo(env: EnvParams, profile: np.ndarray, config: PPOConfig = PPOConfig(),
              composite: CompositePolicy | None = None, progress: bool = True,
              critic_state: dict | None = None, label: str = "PPO",
              log_dir: Path | None = None) -> PPOResult:
    """PPO on the target reward through rsl-rl's ``OnPolicyRunner``: fine-tuning a copy of
    ``composite`` or, without one, from scratch with an MLP actor (``scratch_hidden``) that
    also observes the command and the phase (``SCRATCH_OBS_GROUPS``); the
    critic starts from ``critic_state`` when given (the top skill's value net, when it has
    one); returns the learning curve and the trained models. With ``log_dir`` the runner
    writes its TensorBoard events (losses, returns, the reward terms), checkpoints
    (``model_<iteration>.pt``, every ``save_interval`` iterations and the last) and the
    checkout's git state there; its console report is not printed. ``label`` names the run
    on the progress bar."""
    from rsl_rl.runners import OnPolicyRunner

    torch.manual_seed(config.seed)
    console = Console(file=sys.stdout)  # the bar stays on stdout while the runner's is muted
    with Progress(console=console, disable=not progress) as bar, \
            open(os.devnull, "w") as muted, contextlib.redirect_stdout(muted):
        job = bar.add_task(label, total=config.iterations)

        def advance(mean_return: float) -> None:
            bar.update(job, advance=1, description=f"{label} (return {mean_return:.1f})")

        skills = list(composite.skills) if composite is not None else []
        venv = SkillVecEnv(env, profile, config, skills, on_iteration=advance)
        runner = OnPolicyRunner(venv, runner_config(config, composite),
                                log_dir=None if log_dir is None else str(log_dir))
        # the run's code state (git/ in the log folder): this project's checkout, not the
        # repository that happens to hold the installed rsl_rl
        runner.logger.git_status_repos = [__file__]
        if critic_state is not None:
            runner.alg.critic.load_state_dict(critic_state)
        runner.learn(config.iterations)
    steps = [(it + 1) * config.steps_per_iteration for it in range(len(venv.mean_return))]
    return PPOResult(steps, venv.mean_return, runner.alg.get_policy(), runner.alg.critic)
