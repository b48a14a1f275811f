"""A1 leg kinematics as pure, batched torch functions (legs FL, FR, RL, RR).

A leg is a hip (abduction, about x) at ``HIP_OFFSETS_M`` in the trunk frame, a thigh joint
(about y) ``THIGH_OFFSET_Y_M`` to the side of it, and two links of 0.2 m: with
``Ry(t)(0, 0, -l) = (-l sin t, 0, -l cos t)``, the foot relative to the hip joint is

    p = Rx(q_hip) (x, s l_1, z),  x = -l_2 sin q_thigh - l_3 sin(q_thigh + q_calf),
                                  z = -l_2 cos q_thigh - l_3 cos(q_thigh + q_calf),

with s = +1 for left legs. Shapes: joints [..., 4, 3], foot positions [..., 4, 3].
"""

from __future__ import annotations

import torch

from sim import constants as c

L1, L2, L3 = c.THIGH_OFFSET_Y_M, c.THIGH_LENGTH_M, c.CALF_LENGTH_M
HIP_OFFSETS_M = torch.tensor(
    [[f * c.HIP_OFFSET_X_M, s * c.HIP_OFFSET_Y_M, 0.0] for f, s in zip(c.LEG_FRONT, c.LEG_SIDE,
                                                                     strict=True)],
    dtype=torch.float64)
SIDE = torch.tensor(c.LEG_SIDE, dtype=torch.float64)


def foot_positions(q: torch.Tensor) -> torch.Tensor:
    """Forward kinematics: joint angles [..., 4, 3] -> feet in the trunk frame [..., 4, 3]."""
    hip, thigh, calf = q.unbind(-1)
    x = -L2 * torch.sin(thigh) - L3 * torch.sin(thigh + calf)
    z = -L2 * torch.cos(thigh) - L3 * torch.cos(thigh + calf)
    y = SIDE.to(q) * L1
    cos, sin = torch.cos(hip), torch.sin(hip)
    p = torch.stack([x, y * cos - z * sin, y * sin + z * cos], dim=-1)
    return p + HIP_OFFSETS_M.to(q)


def leg_angles(feet: torch.Tensor) -> torch.Tensor:
    """Inverse kinematics: feet in the trunk frame [..., 4, 3] -> joint angles [..., 4, 3].

    The solution with the knee behind the foot (calf angle negative) and the foot below the
    hip in the leg's plane, the A1's walking workspace; targets out of reach are pulled onto
    the workspace boundary, so the result is always finite.
    """
    p = feet - HIP_OFFSETS_M.to(feet)
    px, py, pz = p.unbind(-1)
    y_leg = SIDE.to(feet) * L1
    r2 = py * py + pz * pz
    z_leg = -torch.sqrt(torch.clamp(r2 - L1 * L1, min=1e-6))  # leg length in its plane
    hip = torch.atan2(pz, py) - torch.atan2(z_leg, y_leg)
    reach2 = torch.clamp(px * px + z_leg * z_leg, (L2 - L3) ** 2 + 1e-6, (L2 + L3) ** 2 - 1e-6)
    cos_knee = (reach2 - L2 * L2 - L3 * L3) / (2 * L2 * L3)
    calf = -torch.arccos(torch.clamp(cos_knee, -1.0, 1.0))
    thigh = torch.atan2(-px, -z_leg) - torch.atan2(L3 * torch.sin(calf), L2 + L3 * torch.cos(calf))
    hip = torch.remainder(hip + torch.pi, 2 * torch.pi) - torch.pi
    return torch.stack([hip, thigh, calf], dim=-1)


def foot_jacobians(q: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """d foot / d q per leg [..., 4, 3 (xyz), 3 (hip, thigh, calf)], by central differences."""
    cols = []
    for k in range(3):
        dq = torch.zeros_like(q)
        dq[..., k] = eps
        cols.append((foot_positions(q + dq) - foot_positions(q - dq)) / (2 * eps))
    return torch.stack(cols, dim=-1)
