"""Task queries (11 x 7 CoM profiles of eq. (3)) from intents.

* A sketch's profile is the drawn path's, walked at its speed (``rsg.sketches``; a
  ``SketchIntent``).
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
from rsg.sketches import sketch_profile, turning

JUMPS = {"Jump Forward": (1, 0), "Jump Backward": (-1, 0), "Jump Left": (0, 1),
         "Jump Right": (0, -1), "Jump in Place": (0, 0)}


def intent_profile(intent: TaskIntent, contexts: GraphContexts,
                   s_env: np.ndarray | None = None) -> TaskQuery:
    """The profile of an intent (module docstring); ``s_env`` [N]: the environment scores
    of the perceived terrain for every skill of ``contexts`` (None: the anchor's)."""
    if isinstance(intent, SketchIntent):
        return intent.profile
    if intent.task is not None:
        return TaskQuery.from_array(named_task_profile(contexts, intent.task, s_env),
                                    intent.task)
    vx, vy, wz = intent.command
    if intent.jump:
        nearest = min(JUMPS, key=lambda n: math.hypot(JUMPS[n][0] - np.sign(vx),
                                                      JUMPS[n][1] - np.sign(vy)))
        return TaskQuery.from_array(named_task_profile(contexts, nearest, s_env), nearest)
    return TaskQuery.from_array(constant_profile(vx, vy, wz), intent.text or "free")


STRAIGHT_RADPS = 0.05  # a sketch turning less on the whole walks straight (a hand's wobble)
MAX_TURN_RADPS = 5.0  # a free command's largest yaw rate (``TaskIntent``)
MAX_SKETCH_POINTS = 5000  # a stroke drawn on a page at a point a pixel


class SketchIntent(TaskIntent):
    """A drawn CoM path walked at a speed: its task query is the sketch's profile, its
    command the speed ahead with the path's net turn over the time it takes (none under
    ``STRAIGHT_RADPS``, so the agent holds the course heading), for that time."""

    profile: TaskQuery


def sketch_intent(path_m: np.ndarray, speed_mps: float, seconds: float | None = None,
                  name: str = "sketch") -> SketchIntent:
    """The intent of walking ``path_m`` [P, 2] (metres) at ``speed_mps``, for ``seconds``
    (None: the path's length at that speed)."""
    path_m = np.asarray(path_m, dtype=np.float64)
    if len(path_m) > MAX_SKETCH_POINTS:
        raise ValueError(f"a sketch has at most {MAX_SKETCH_POINTS} points, not {len(path_m)}")
    profile = sketch_profile(path_m, speed_mps, name=name)
    heading, _ = turning(path_m)
    length_m = float(np.linalg.norm(np.diff(path_m, axis=0), axis=1).sum())
    yaw_rate = float(np.clip(speed_mps * (heading[-1] - heading[0]) / length_m,
                             -MAX_TURN_RADPS, MAX_TURN_RADPS))
    return SketchIntent(vx_mps=speed_mps, profile=profile, text=name,
                        yaw_rate_radps=0.0 if abs(yaw_rate) < STRAIGHT_RADPS else yaw_rate,
                        duration_s=seconds if seconds is not None else length_m / speed_mps)
