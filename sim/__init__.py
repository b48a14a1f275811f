"""The MuJoCo world of the Unitree A1: robot, 12 terrain classes, 31 tasks and their rewards,
the gymnasium env (registered here as ``RSG/A1-v0``, ``GYM_ID``) and its batched form, cameras
and parkour courses.

The names below are imported on first use: ``import sim.terrain`` (the table of classes,
what the command line needs first) loads neither MuJoCo nor torch; the registration names
the env's module as a string, so it loads neither either."""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

import gymnasium

if TYPE_CHECKING:
    from sim.core import SimConfig
    from sim.env import QuadrupedEnv
    from sim.tasks import TASKS, Task, get_task
    from sim.terrain import ENV_CLASSES, EnvParams, get_env_class
    from sim.vec_env import BatchedQuadrupedEnv

GYM_ID = "RSG/A1-v0"  # gymnasium.make(GYM_ID, env=..., task=...)
# the env ends its episodes itself (``SimConfig.episode_length_s``): no step limit
gymnasium.register(GYM_ID, entry_point="sim.env:QuadrupedEnv")

_HOMES = {"SimConfig": "sim.core", "QuadrupedEnv": "sim.env", "TASKS": "sim.tasks",
          "Task": "sim.tasks", "get_task": "sim.tasks", "ENV_CLASSES": "sim.terrain",
          "EnvParams": "sim.terrain", "get_env_class": "sim.terrain",
          "BatchedQuadrupedEnv": "sim.vec_env"}

__all__ = [
           "ENV_CLASSES",
           "GYM_ID",
           "TASKS",
           "BatchedQuadrupedEnv",
           "EnvParams",
           "QuadrupedEnv",
           "SimConfig",
           "Task",
           "get_env_class",
           "get_task",
]


def __getattr__(name: str) -> Any:
    """``sim.QuadrupedEnv`` and the other exports, imported from their module when asked."""
    if name not in _HOMES:
        raise AttributeError(f"module 'sim' has no attribute {name!r}")
    value = getattr(import_module(_HOMES[name]), name)
    globals()[name] = value
    return value
