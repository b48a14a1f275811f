"""Phase-based motion skills: jumps (joint-space keyframes) and stand-up (righting, rising).

A motion is a cycle of keyframes, each a pose of the front and the rear legs (hip, thigh,
calf; left and right mirrored in the hip) reached by smooth interpolation over the
keyframe's duration; a pose past what the soft PD can reach is how a keyframe asks for full
torque. A jump cycles: stand, crouch, push (the legs extend towards the push pose, leaning
for a directed jump), tuck in the air, then ease back into the default pose until the next
crouch. Parameters in [0, 1]
map onto ``JUMP_RANGES``.
"""

from __future__ import annotations

from typing import ClassVar

import torch

from rsg.skills.base import Skill, decode_params, smoothstep
from sim import constants as c

JUMP_RANGES: dict[str, tuple[float, float]] = {
    "crouch_s": (0.1, 0.4),
    "crouch_thigh": (0.9, 1.6),
    "crouch_calf": (-2.6, -1.8),
    "push_s": (0.04, 0.2),
    "push_front_thigh": (-0.4, 1.2),  # rad: the lean of the push (thrust direction)
    "push_rear_thigh": (-0.4, 1.2),
    "push_calf": (-1.4, -0.9),
    "push_hip": (-0.4, 0.4),  # rad, left legs' sign: sideways thrust
    "tuck_s": (0.05, 0.3),
    "tuck_thigh": (0.6, 1.6),
    "tuck_calf": (-2.6, -1.4),
    "land_s": (0.6, 1.6),  # back from the tuck to the default pose, until the next crouch
}
STAND_S = 0.4  # in the default pose before the first crouch
JUMP_DEFAULT_PARAMS = (0.5, 0.5, 0.5, 0.3, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.3)


def leg_pose(hip: torch.Tensor, front: tuple[torch.Tensor, torch.Tensor],
             rear: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
    """[N, 12] joints from a hip angle (left legs; right legs mirrored) and the (thigh, calf)
    of the front and rear legs."""
    side = torch.tensor(c.LEG_SIDE, dtype=hip.dtype)
    rows = []
    for leg in range(4):
        thigh, calf = front if c.LEG_FRONT[leg] > 0 else rear
        rows.append(torch.stack([hip * side[leg], thigh, calf], dim=-1))
    return torch.stack(rows, dim=1).reshape(-1, 12)


class JumpSkill(Skill):
    """Repeated jumps; the task (in place, forward, backward, left, right) is in the params."""

    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {"time_s": ((), 0.0)}

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        n = obs.shape[0]
        p = decode_params(JUMP_RANGES, self.params01.expand(n, -1))
        default = torch.as_tensor(c.DEFAULT_JOINT_POS).expand(n, -1)
        zero = torch.zeros(n, dtype=torch.float64)
        crouch = leg_pose(zero, (p["crouch_thigh"], p["crouch_calf"]),
                          (p["crouch_thigh"], p["crouch_calf"]))
        push = leg_pose(p["push_hip"], (p["push_front_thigh"], p["push_calf"]),
                        (p["push_rear_thigh"], p["push_calf"]))
        tuck = leg_pose(zero, (p["tuck_thigh"], p["tuck_calf"]),
                        (p["tuck_thigh"], p["tuck_calf"]))
        # Keyframes: (pose reached at the end of the segment, segment duration).
        frames = [(crouch, p["crouch_s"]), (push, p["push_s"]), (tuck, p["tuck_s"]),
                  (default, p["land_s"])]
        cycle = sum(d for _, d in frames)
        t = torch.where(self.time_s < STAND_S, torch.zeros_like(self.time_s),
                        torch.remainder(self.time_s - STAND_S, cycle))
        target, start, begin = default.clone(), default, torch.zeros(n, dtype=torch.float64)
        for pose, duration in frames:
            inside = (t >= begin) & (t < begin + duration)
            s = smoothstep(((t - begin) / duration).clamp(0.0, 1.0))[:, None]
            target = torch.where(inside[:, None], start + (pose - start) * s, target)
            start, begin = pose, begin + duration
        self.time_s = self.time_s + c.POLICY_DT_S
        return ((target - default) / c.ACTION_SCALE).to(torch.float32)


STANDUP_RANGES: dict[str, tuple[float, float]] = {
    "fold_s": (0.1, 0.6),  # legs folded (the lying pose) before rising
    "rise_s": (0.3, 1.5),  # from the folded pose to the default pose
    "level_rad": (0.3, 0.9),  # |roll| below which the robot counts as on its belly
    "hip_lower": (-0.8, 0.8),  # righting: the legs on the lower side (+ = outward)
    "thigh_lower": (-0.5, 2.5),
    "calf_lower": (-2.7, -0.9),
    "hip_upper": (-0.8, 0.8),  # righting: the legs on the upper side
    "thigh_upper": (-0.5, 2.5),
    "calf_upper": (-2.7, -0.9),
}
# After 20 CMA-ES generations (popsize 12) on the time spent standing, from lying on the
# belly, a side and the back (2 each): stands in 4 of 6 held-out starts (not from the back).
BACK_RAD = 2.4  # |roll| above this is lying on the back
STANDUP_DEFAULT_PARAMS = (0.0006, 0.0003, 0.9687, 0.1503, 1.0, 0.3261, 0.3845, 0.8875, 0.3151)


class StandupSkill(Skill):
    """Stand up from lying: on the belly, fold the legs and rise into the default pose; on a
    side or the back, first right the body (the legs of the lower and of the upper side take
    the righting poses, mirrored by the side that is down). Feedback from the measured roll
    switches between the two, so a robot knocked back over starts again."""

    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {
        "rise": ((), 0.0),  # seconds spent rising while level
        "down": ((), 1.0),  # sign of the roll when last seen on a side
    }

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.to(torch.float64)
        n = obs.shape[0]
        p = decode_params(STANDUP_RANGES, self.params01.expand(n, -1))
        roll = torch.atan2(-obs[:, 1], -obs[:, 2])
        level = roll.abs() < p["level_rad"]
        self.rise = torch.where(level, self.rise + c.POLICY_DT_S, torch.zeros_like(self.rise))
        lie = torch.as_tensor(c.LIE_JOINT_POS).expand(n, -1)
        default = torch.as_tensor(c.DEFAULT_JOINT_POS).expand(n, -1)
        s = smoothstep(((self.rise - p["fold_s"]) / p["rise_s"]).clamp(0.0, 1.0))[:, None]
        stand = lie + (default - lie) * s
        # Which side is down, kept while on the back (where the roll's sign flips with noise).
        on_side = roll.abs() < BACK_RAD
        self.down = torch.where(on_side, torch.where(roll >= 0, 1.0, -1.0), self.down)
        side = torch.tensor(c.LEG_SIDE, dtype=obs.dtype)
        lower = (side * self.down[:, None]) < 0  # roll > 0 puts the right side down
        right = []
        for leg in range(4):
            hip = torch.where(lower[:, leg], p["hip_lower"], p["hip_upper"]) * side[leg]
            thigh = torch.where(lower[:, leg], p["thigh_lower"], p["thigh_upper"])
            calf = torch.where(lower[:, leg], p["calf_lower"], p["calf_upper"])
            right.append(torch.stack([hip, thigh, calf], dim=-1))
        righting = torch.stack(right, dim=1).reshape(n, 12)
        target = torch.where(level[:, None], stand, righting)
        return ((target - default) / c.ACTION_SCALE).to(torch.float32)
