"""Steering walking skills along the course: the heading controller the agent puts on a
walking skill's command while the intent goes straight."""

from __future__ import annotations

import math

import numpy as np
import torch

HEADING_GAIN, LATERAL_GAIN, MAX_HEADING_RAD, MAX_YAW_CORRECTION = 1.5, 0.6, 0.4, 0.8


def yaw_rad(quat: np.ndarray) -> float:
    """Heading (rad) of a (w, x, y, z) quaternion."""
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def heading_error_rad(y_m: float, quat: np.ndarray) -> float:
    """How far to turn (rad, wrapped to [-pi, pi]) to head back to the course's centre line
    from ``y_m`` off it: the target heading is ``-LATERAL_GAIN * y_m``, clipped to
    ``MAX_HEADING_RAD``."""
    target = float(np.clip(-LATERAL_GAIN * y_m, -MAX_HEADING_RAD, MAX_HEADING_RAD))
    return math.remainder(target - yaw_rad(quat), 2 * math.pi)


def steered_command(base: torch.Tensor, intent_command: tuple[float, float, float],
                    heading_error: float) -> torch.Tensor:
    """A walking skill's command [..., 3] (vx, vy, yaw rate) under the agent's steering.

    While the intent walks straight ahead (vx > 0, no turn), a skill that walks forward
    takes the intent's sideways speed, the yaw rate ``HEADING_GAIN * error`` (clipped to
    ``MAX_YAW_CORRECTION``) and its own forward speed times ``max(cos(error), 0)``: a
    Forward Right skill inferred for a straight walk walks straight, and a robot that stood
    up facing away turns on the spot before it walks on. Otherwise the skill's own command
    is kept.
    """
    vx, vy, yaw_rate = intent_command
    command = base.clone()
    if vx > 0.0 and abs(yaw_rate) < 1e-6 and float(base[..., 0].min()) > 0.0:
        command[..., 0] = base[..., 0] * max(math.cos(heading_error), 0.0)
        command[..., 1] = vy
        command[..., 2] = float(np.clip(HEADING_GAIN * heading_error,
                                        -MAX_YAW_CORRECTION, MAX_YAW_CORRECTION))
    return command
