"""``RslVecEnv``: ``BatchedQuadrupedEnv`` under rsl-rl's ``VecEnv`` contract (rsl-rl-lib 5),
the env its ``OnPolicyRunner`` steps.

Observations are a TensorDict of groups, which the runner's ``obs_groups`` assign to the
actor and the critic: ``policy`` (the actor's [N, 44]) and ``privileged`` (the critic's
[N, 169]). ``step`` returns (observations, reward [N], dones [N], extras): ``time_outs``
(truncations, which PPO bootstraps) and, at a step where episodes ended, ``log``: per ended
episode each reward term's sum (``Episode_Reward/<term>``, the terms of a return) and
whether it ended by a fall (``Episode_Termination/fell``); the runner's logger averages
them over an iteration and writes them to TensorBoard. The batched env's own
``info["episode"]`` (ids, return, length) stays out of the extras: the logger reads the key
``episode`` before ``log`` and would average robot ids as a metric.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from sim.vec_env import BatchedQuadrupedEnv


class RslVecEnv(VecEnv):
    """rsl-rl's view of a batched env; ``seeds`` seed the first reset (one per robot)."""

    def __init__(self, venv: BatchedQuadrupedEnv, seeds: np.ndarray | None = None) -> None:
        self.venv = venv
        self.num_envs, self.num_actions = venv.num_envs, venv.num_actions
        self.max_episode_length = venv.max_episode_length
        self.device = "cpu"
        self.cfg = asdict(venv.sim.config)
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self._term_sums = {k: np.zeros(self.num_envs) for k in venv.task.reward_scales}
        self.obs = self._groups(*venv.reset(seeds))

    def _groups(self, obs: torch.Tensor, privileged: torch.Tensor) -> TensorDict:
        return TensorDict({"policy": obs, "privileged": privileged},
                          batch_size=[self.num_envs])

    def get_observations(self) -> TensorDict:
        return self.obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        obs, reward, terminated, truncated, info = self.venv.step(actions.detach())
        extras: dict = {"time_outs": truncated}
        for name, value in info["reward_terms"].items():
            self._term_sums[name] += value.numpy()
        if "episode" in info:
            ids = info["episode"]["ids"].numpy()
            log = {f"Episode_Reward/{k}": torch.from_numpy(v[ids].astype(np.float32))
                   for k, v in self._term_sums.items()}
            log["Episode_Termination/fell"] = terminated[ids].float()
            extras["log"] = log
            for sums in self._term_sums.values():
                sums[ids] = 0.0
        self.episode_length_buf = torch.from_numpy(self.venv.sim.steps.copy())
        self.obs = self._groups(obs, info["privileged_obs"])
        return self.obs, reward, terminated | truncated, extras
