"""The batched simulator state that observations and reward terms read.

Every array has the batch (number of envs) first. Body-frame quantities use the trunk frame
(x forward, y left, z up), as the paper's reward table defines them.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from sim.constants import NUM_JOINTS, NUM_LEGS, POLICY_DT_S


@dataclass
class SimState:
    """State of N robots after a policy step (shapes in brackets, N first)."""

    base_pos: np.ndarray  # [N, 3] world position of the trunk (m)
    base_height: np.ndarray  # [N] trunk height above the terrain under it (m)
    base_lin_vel: np.ndarray  # [N, 3] body-frame linear velocity (m/s)
    base_ang_vel: np.ndarray  # [N, 3] body-frame angular velocity (rad/s)
    projected_gravity: np.ndarray  # [N, 3] unit gravity in the body frame; upright = (0, 0, -1)
    joint_pos: np.ndarray  # [N, 12] (rad)
    joint_vel: np.ndarray  # [N, 12] (rad/s)
    prev_joint_vel: np.ndarray  # [N, 12] joint velocity one policy step earlier (rad/s)
    torque: np.ndarray  # [N, 12] actuator torque (N m)
    action: np.ndarray  # [N, 12] a_t
    last_action: np.ndarray  # [N, 12] a_{t-1}
    last_last_action: np.ndarray  # [N, 12] a_{t-2}
    foot_height: np.ndarray  # [N, 4] foot centre above the terrain under it (m)
    foot_pos_body: np.ndarray  # [N, 4, 3] foot centre in the body frame (m)
    foot_vel: np.ndarray  # [N, 4, 3] world foot velocity (m/s)
    foot_contact: np.ndarray  # [N, 4] bool, foot geom touches something
    foot_first_contact: np.ndarray  # [N, 4] bool, touched down during this step
    foot_air_time: np.ndarray  # [N, 4] time since lift-off, kept at touchdown for this step (s)
    command: np.ndarray  # [N, 6] (vx, vy, vz, wx, wy, wz) in the body frame
    start_pos: np.ndarray  # [N, 3] trunk position at reset
    step_count: np.ndarray  # [N] policy steps since reset (int)

    def joint_acc(self) -> np.ndarray:
        """[N, 12] joint acceleration, the finite difference over one policy step (rad/s^2)."""
        return (self.joint_vel - self.prev_joint_vel) / POLICY_DT_S

    def time_s(self) -> np.ndarray:
        """[N] time since reset (s)."""
        return self.step_count * POLICY_DT_S

    @classmethod
    def zeros(cls, n: int) -> SimState:
        """An all-zero state of batch size ``n`` with an upright trunk (for tests and buffers)."""
        shapes = {
            "base_pos": (n, 3), "base_height": (n,), "base_lin_vel": (n, 3),
            "base_ang_vel": (n, 3), "projected_gravity": (n, 3),
            "joint_pos": (n, NUM_JOINTS), "joint_vel": (n, NUM_JOINTS),
            "prev_joint_vel": (n, NUM_JOINTS), "torque": (n, NUM_JOINTS), "action": (n, NUM_JOINTS),
            "last_action": (n, NUM_JOINTS), "last_last_action": (n, NUM_JOINTS),
            "foot_height": (n, NUM_LEGS), "foot_pos_body": (n, NUM_LEGS, 3),
            "foot_vel": (n, NUM_LEGS, 3), "foot_contact": (n, NUM_LEGS),
            "foot_first_contact": (n, NUM_LEGS), "foot_air_time": (n, NUM_LEGS),
            "command": (n, 6), "start_pos": (n, 3), "step_count": (n,),
        }
        dtypes = {"foot_contact": bool, "foot_first_contact": bool, "step_count": np.int64}
        state = cls(**{
            f.name: np.zeros(shapes[f.name], dtype=dtypes.get(f.name, np.float64))
            for f in fields(cls)
        })
        state.projected_gravity[:, 2] = -1.0
        return state


def roll_pitch(projected_gravity: np.ndarray) -> np.ndarray:
    """Roll and pitch [N, 2] (rad, ZYX Euler angles) from projected gravity [N, 3].

    With R = Rz(yaw) Ry(pitch) Rx(roll), g = -R[2, :] = (sin p, -cos p sin r, -cos p cos r).
    """
    g = projected_gravity
    roll = np.arctan2(-g[:, 1], -g[:, 2])
    pitch = np.arcsin(np.minimum(np.maximum(g[:, 0], -1.0), 1.0))
    return np.stack([roll, pitch], axis=1)
