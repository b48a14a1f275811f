"""``BatchedQuadrupedEnv``: N copies of the A1 on one world, stepped together for training.

Actions come in and observations go out as torch tensors [N, ...] (float32). Robots whose
episode ended are reset at once (each with its own domain randomisation), so the observation
returned for them is the first of their next episode; ``info["time_outs"]`` tells
truncations from terminations, as PPO's bootstrapping needs. ``info["privileged_obs"]`` is the
critic's observation [N, PRIVILEGED_OBS_DIM].
"""

from __future__ import annotations

import numpy as np
import torch

from sim.core import ACTOR_OBS_DIM, PRIVILEGED_OBS_DIM, QuadrupedSim, SimConfig
from sim.course import Course, single_env_course
from sim.env import DEFAULT_TASK, as_env_params, as_task
from sim.tasks import Task
from sim.terrain import ANCHOR_ENV, EnvParams
from sim.world import shared_world


class BatchedQuadrupedEnv:
    """N robots, one task, one terrain instance (or course); their physics steps on
    ``threads`` threads (``sim.core.QuadrupedSim``). ``world`` is the process's shared one
    for the course and terrain seed (``sim.world.shared_world``): read it, do not change it."""

    num_obs = ACTOR_OBS_DIM
    num_privileged_obs = PRIVILEGED_OBS_DIM
    num_actions = 12

    def __init__(self, num_envs: int, env: EnvParams | dict | str = ANCHOR_ENV,
                 task: Task | str = DEFAULT_TASK, course: Course | None = None,
                 config: SimConfig = SimConfig(), seed: int = 0, terrain_seed: int = 0,
                 threads: int | None = None):
        course = course or single_env_course(as_env_params(env))
        self.world = shared_world(course, seed=terrain_seed)
        self.task = as_task(task)
        self.num_envs = num_envs
        self.sim = QuadrupedSim(self.world, self.task, num_envs, config, threads)
        self.max_episode_length = config.max_steps
        self.rng = np.random.default_rng(seed)
        self.episode_return = np.zeros(num_envs)

    def reset(self, seeds: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every robot (each with its seed from ``seeds``, or drawn); returns (actor obs,
        privileged obs). Robots given one seed meet the same randomisation and noise."""
        self.sim.reset(np.arange(self.num_envs), self.rng, seeds=seeds)
        self.episode_return[:] = 0.0
        return _tensor(self.sim.obs), _tensor(self.sim.privileged_obs())

    def step(self, actions: torch.Tensor):
        """One policy step of every robot.

        Returns (obs [N, 44], reward [N], terminated [N], truncated [N], info) with info holding
        ``privileged_obs``, ``time_outs`` (= truncated), ``reward_terms`` ({name: [N]}) and,
        for robots that just finished, ``episode`` ({"ids", "return", "length"}).
        """
        a = actions.detach().to(torch.float64).cpu().numpy()
        obs, reward, terminated, truncated, terms = self.sim.step(a)
        self.episode_return += reward
        info = {"reward_terms": {k: _tensor(v) for k, v in terms.items()},
                "time_outs": torch.from_numpy(truncated.copy())}
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            info["episode"] = {"ids": torch.from_numpy(done),
                               "return": _tensor(self.episode_return[done]),
                               "length": torch.from_numpy(self.sim.steps[done].copy())}
            self.episode_return[done] = 0.0
            self.sim.reset(done, self.rng)
        info["privileged_obs"] = _tensor(self.sim.privileged_obs())
        return (_tensor(obs), _tensor(reward), torch.from_numpy(terminated.copy()),
                torch.from_numpy(truncated.copy()), info)


def _tensor(x: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(x, dtype=np.float32))
