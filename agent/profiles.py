"""Task queries (11 x 7 CoM profiles of eq. (3)) from intents (sketches: ``rsg.sketches``).

* A named task's profile is the library's task descriptor as meant on the perceived
  environment (its skills' mean task contexts weighted by their environment scores,
  ``rsg.graph.data.named_task_profile``); a free description's is
  the constant body velocity and yaw rate it states (a free jump takes the profile of the
  named jump nearest its direction).
"""

from __future__ import annotations

import math

import numpy as np

from agent.intents import TaskIntent
from rsg.contexts import TaskQuery, constant_profile
from rsg.graph.data import GraphContexts, named_task_profile

JUMPS = {"Jump Forward": (1, 0), "Jump Backward": (-1, 0), "Jump Left": (0, 1),
         "Jump Right": (0, -1), "Jump in Place": (0, 0)}


def intent_profile(intent: TaskIntent, contexts: GraphContexts,
                   s_env: np.ndarray | None = None) -> TaskQuery:
    """The profile of an intent (module docstring); ``s_env`` [N]: the environment scores
    of the perceived terrain for every skill of ``contexts`` (None: the anchor's)."""
    if intent.task is not None:
        return TaskQuery.from_array(named_task_profile(contexts, intent.task, s_env),
                                    intent.task)
    vx, vy, wz = intent.command
    if intent.jump:
        nearest = min(JUMPS, key=lambda n: math.hypot(JUMPS[n][0] - np.sign(vx),
                                                      JUMPS[n][1] - np.sign(vy)))
        return TaskQuery.from_array(named_task_profile(contexts, nearest, s_env), nearest)
    return TaskQuery.from_array(constant_profile(vx, vy, wz), intent.text or "free")
