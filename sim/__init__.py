"""The MuJoCo world of the Unitree A1: robot, 12 terrain classes, 31 tasks and their rewards,
the gymnasium env (registered as ``RSG/A1-v0``) and its batched form, cameras and parkour
courses."""

from sim.core import SimConfig
from sim.env import GYM_ID, QuadrupedEnv
from sim.tasks import TASKS, Task, get_task
from sim.terrain import ENV_CLASSES, EnvParams, get_env_class
from sim.vec_env import BatchedQuadrupedEnv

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
