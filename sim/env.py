"""``QuadrupedEnv``: one simulated A1 as a gymnasium environment.

    env = QuadrupedEnv()
    obs, info = env.reset(seed=0, options={"env": "Grassland", "task": "Forward Walking"})
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Importing ``sim`` registers it with gymnasium as ``RSG/A1-v0`` (``sim.GYM_ID``), its keyword
arguments those of :class:`QuadrupedEnv` (``env``: a class name, an ``EnvParams`` or a dict;
``task``: a task name; ``config``, ``privileged``, ``render_mode``, ...), all with defaults:
``gymnasium.make("RSG/A1-v0", env="Grassland", task="Trot")``. The env ends its episodes
itself (``SimConfig.episode_length_s``), so the registration sets no step limit.

``reset`` options (all optional; the terrain and the task are kept from the previous reset
when not given, the start pose and point are the defaults):

* ``env``: an :class:`EnvParams`, a dict of its fields, or a class name (its midpoint);
* ``course``: a :class:`Course` or a shipped course name (replaces ``env``);
* ``terrain_seed``: seed of the roughness pattern (default 0);
* ``task``: a :class:`Task` or a task name;
* ``init_pose``: "stand", "lie" or one of ``sim.core.LIE_POSES``;
* ``spawn_x_m``: where along the course to start (default: the course's spawn point).

The world is rebuilt only when the terrain changes. ``info`` carries the per-term rewards,
the trunk's body-frame linear and angular velocity (the paper's CoM velocity), the foot
contacts and, when the env is made
with ``privileged=True``, the critic's privileged observation (computing it costs about as
much as the rest of the observation, so a plain rollout skips it).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from sim import constants as c
from sim.core import ACTOR_OBS_DIM, QuadrupedSim, SimConfig
from sim.course import Course, load_course, single_env_course
from sim.tasks import Task, get_task
from sim.terrain import ANCHOR_ENV, EnvParams, get_env_class
from sim.world import CHASE_CAMERA, World, build_world

DEFAULT_TASK = "Forward Walking"


def as_env_params(env: EnvParams | dict | str) -> EnvParams:
    """An EnvParams from an instance, a dict of its fields or a class name (its midpoint)."""
    if isinstance(env, EnvParams):
        return env
    if isinstance(env, str):
        return get_env_class(env).midpoint()
    return EnvParams.model_validate(env)


def as_task(task: Task | str) -> Task:
    return task if isinstance(task, Task) else get_task(task)


class QuadrupedEnv(gym.Env):
    """One A1 doing one of the 31 tasks on a terrain instance or a course."""

    # declared as gymnasium's Env declares it (mypy rejects a ClassVar over its attribute)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(self, env: EnvParams | dict | str = ANCHOR_ENV, task: Task | str = DEFAULT_TASK,
                 config: SimConfig = SimConfig(), privileged: bool = False,
                 render_mode: str | None = None, camera: str = CHASE_CAMERA,
                 width: int = 640, height: int = 360):
        self.config, self.privileged, self.render_mode = config, privileged, render_mode
        self.camera, self.width, self.height = camera, width, height
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (ACTOR_OBS_DIM,), np.float32)
        # Actions past these bounds would command targets past the joint limits.
        self.action_space = gym.spaces.Box(c.ACTION_LOW.astype(np.float32),
                                           c.ACTION_HIGH.astype(np.float32), dtype=np.float32)
        self._course: Course = single_env_course(as_env_params(env))
        self._terrain_seed = 0
        self._task = as_task(task)
        self._world: World | None = None
        self._sim: QuadrupedSim | None = None
        self._renderer: mujoco.Renderer | None = None

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"env", "course", "terrain_seed", "task", "init_pose",
                                 "spawn_x_m"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}")
        if "course" in options:
            course = options["course"]
            self._course = course if isinstance(course, Course) else load_course(course)
        elif "env" in options:
            self._course = single_env_course(as_env_params(options["env"]))
        self._terrain_seed = int(options.get("terrain_seed", self._terrain_seed))
        task = as_task(options.get("task", self._task))
        world_changed = self._world is None or (self._world.course, self._world.seed) != (
            self._course, self._terrain_seed)
        if world_changed:
            self._world = build_world(self._course, seed=self._terrain_seed)
            self._close_renderer()
        if world_changed or task != self._task or self._sim is None:
            self._task = task
            self._sim = QuadrupedSim(self.world, task, 1, self.config)
        self.sim.reset(np.zeros(1, dtype=np.int64), self.np_random, options.get("init_pose"),
                       options.get("spawn_x_m"))
        return self.sim.obs[0].astype(np.float32), self._info({})

    def step(self, action):
        obs, reward, terminated, truncated, terms = self.sim.step(action)
        return (obs[0].astype(np.float32), float(reward[0]), bool(terminated[0]),
                bool(truncated[0]), self._info(terms))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.render_camera(self.camera)

    def close(self) -> None:
        self._close_renderer()

    # ------------------------------------------------------------------ extras
    @property
    def world(self) -> World:
        """The compiled course and robot (built by ``reset``)."""
        if self._world is None:
            raise RuntimeError("reset() the env first")
        return self._world

    @property
    def sim(self) -> QuadrupedSim:
        """The one-robot simulator (built by ``reset``)."""
        if self._sim is None:
            raise RuntimeError("reset() the env first")
        return self._sim

    @property
    def task(self) -> Task:
        return self._task

    @property
    def data(self) -> mujoco.MjData:
        """The robot's MuJoCo data (positions, velocities, contacts)."""
        return self.sim.datas[0]

    def render_camera(self, camera: str = CHASE_CAMERA, depth: bool = False,
                      shadows: bool = True) -> np.ndarray:
        """An RGB frame [H, W, 3] uint8 (or a depth map [H, W] in metres) from a named camera;
        ``shadows=False`` renders about 3 times faster on a CPU (for long videos)."""
        if self._renderer is None:
                self._renderer = mujoco.Renderer(self.sim.models[0], self.height, self.width)
        r = self._renderer
        if depth:
            r.enable_depth_rendering()
        r.update_scene(self.data, camera=camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        frame = r.render()
        if depth:
            r.disable_depth_rendering()
        return frame

    def _info(self, terms: dict[str, np.ndarray]) -> dict[str, Any]:
        st = self.sim.state
        info = {
            "reward_terms": {k: float(v[0]) for k, v in terms.items()},
            "base_lin_vel": st.base_lin_vel[0].copy(),
            "base_ang_vel": st.base_ang_vel[0].copy(),
            "foot_contact": st.foot_contact[0].copy(),
        }
        if self.privileged:
            info["privileged_obs"] = self.sim.privileged_obs()[0].astype(np.float32)
        return info

    def _close_renderer(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

