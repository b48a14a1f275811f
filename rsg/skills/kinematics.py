"""A1 leg kinematics as pure, batched numpy functions (legs FL, FR, RL, RR).

A leg is a hip (abduction, about x) at ``HIP_OFFSETS_M`` in the trunk frame, a thigh joint
(about y) ``THIGH_OFFSET_Y_M`` to the side of it, and two links of 0.2 m: with
``Ry(t)(0, 0, -l) = (-l sin t, 0, -l cos t)``, the foot relative to the hip joint is

    p = Rx(q_hip) (x, s l_1, z),  x = -l_2 sin q_thigh - l_3 sin(q_thigh + q_calf),
                                  z = -l_2 cos q_thigh - l_3 cos(q_thigh + q_calf),

with s = +1 for left legs. Shapes: joints [..., 4, 3], foot positions [..., 4, 3]. numpy,
not torch: a policy step evaluates them on a few robots, where torch's per-operation
overhead is several times numpy's.
"""

from __future__ import annotations

import numpy as np

from sim import constants as c

L1, L2, L3 = c.THIGH_OFFSET_Y_M, c.THIGH_LENGTH_M, c.CALF_LENGTH_M
HIP_OFFSETS_M = np.array(
    [[f * c.HIP_OFFSET_X_M, s * c.HIP_OFFSET_Y_M, 0.0] for f, s in zip(c.LEG_FRONT, c.LEG_SIDE,
                                                                     strict=True)])
SIDE = np.asarray(c.LEG_SIDE, dtype=np.float64)  # [4] +1 left legs, -1 right


def foot_positions(q: np.ndarray) -> np.ndarray:
    """Forward kinematics: joint angles [..., 4, 3] -> feet in the trunk frame [..., 4, 3]."""
    hip, thigh, calf = np.moveaxis(q, -1, 0)
    x = -L2 * np.sin(thigh) - L3 * np.sin(thigh + calf)
    z = -L2 * np.cos(thigh) - L3 * np.cos(thigh + calf)
    y = SIDE * L1
    cos, sin = np.cos(hip), np.sin(hip)
    return np.stack([x, y * cos - z * sin, y * sin + z * cos], axis=-1) + HIP_OFFSETS_M


def leg_angles(feet: np.ndarray) -> np.ndarray:
    """Inverse kinematics: feet in the trunk frame [..., 4, 3] -> joint angles [..., 4, 3].

    The solution with the knee behind the foot (calf angle negative) and the foot below the
    hip in the leg's plane, the A1's walking workspace; targets out of reach are pulled onto
    the workspace boundary, so the result is always finite.
    """
    px, py, pz = np.moveaxis(feet - HIP_OFFSETS_M, -1, 0)
    y_leg = SIDE * L1
    r2 = py * py + pz * pz
    z_leg = -np.sqrt(np.maximum(r2 - L1 * L1, 1e-6))  # leg length in its plane
    hip = np.arctan2(pz, py) - np.arctan2(z_leg, y_leg)
    reach2 = np.clip(px * px + z_leg * z_leg, (L2 - L3) ** 2 + 1e-6, (L2 + L3) ** 2 - 1e-6)
    cos_knee = (reach2 - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    calf = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
    thigh = np.arctan2(-px, -z_leg) - np.arctan2(L3 * np.sin(calf), L2 + L3 * np.cos(calf))
    hip = np.remainder(hip + np.pi, 2 * np.pi) - np.pi
    return np.stack([hip, thigh, calf], axis=-1)


def foot_jacobians(q: np.ndarray) -> np.ndarray:
    """d foot / d q per leg [..., 4, 3 (xyz), 3 (hip, thigh, calf)], in closed form: with
    (x, y, z) the foot in the hip's frame before the abduction turn (module docstring),
    ``x_c = -l_3 sin(q_thigh + q_calf)``, ``z_c = -l_3 cos(q_thigh + q_calf)`` and
    ``dx/dq_thigh = z``, ``dz/dq_thigh = -x`` (``x_c``, ``z_c`` likewise for the calf),

        dp/dq_hip = (0, -y sin q_hip - z cos q_hip, y cos q_hip - z sin q_hip),
        dp/dq_thigh = (z, x sin q_hip, -x cos q_hip),
        dp/dq_calf = (z_c, x_c sin q_hip, -x_c cos q_hip)."""
    hip, thigh, calf = np.moveaxis(q, -1, 0)
    x_c, z_c = -L3 * np.sin(thigh + calf), -L3 * np.cos(thigh + calf)
    x, z = -L2 * np.sin(thigh) + x_c, -L2 * np.cos(thigh) + z_c
    y = SIDE * L1
    cos, sin = np.cos(hip), np.sin(hip)
    d_hip = np.stack([np.zeros_like(x), -y * sin - z * cos, y * cos - z * sin], axis=-1)
    d_thigh = np.stack([z, x * sin, -x * cos], axis=-1)
    d_calf = np.stack([z_c, x_c * sin, -x_c * cos], axis=-1)
    return np.stack([d_hip, d_thigh, d_calf], axis=-1)
