"""Motion skills: jumps (joint-space keyframes), roll and stand-up (poses by the measured roll).

A jump is a cycle of keyframes, each a pose of the front and the rear legs (thigh, calf)
and a sideways lean of all four hips, reached by smooth interpolation over the keyframe's
duration; a pose past what the soft PD can reach is how a keyframe asks for full
torque. A jump cycles: stand, crouch, push (the legs extend towards the push pose, leaning
for a directed jump), tuck in the air, then ease back into the default pose until the next
crouch. The crouch and push poses are corrected by the measured tilt (``tilt_feedback``), so
that a push is aimed along the ground on a slope, and twisted (front and rear hips leant
apart) against the heading turned, so that a sideways jump keeps its line. The roll is state
feedback throughout: joint targets blended from a pose per quarter turn by the measured roll
(``roll_targets``); stand-up rolls on until level, then rises.
Parameters in [0, 1] map onto ``JUMP_RANGES``, ``ROLL_RANGES`` and ``STANDUP_RANGES``.
"""

from __future__ import annotations

from typing import ClassVar

import torch

from rsg.skills.base import Skill, decode_params, smoothstep
from rsg.skills.rollout import roll_change
from sim import constants as c

JUMP_RANGES: dict[str, tuple[float, float]] = {
    "crouch_s": (0.1, 0.4),
    "crouch_thigh": (0.9, 1.6),
    "crouch_calf": (-2.6, -1.8),
    "push_s": (0.04, 0.2),
    # rad: the lean of the push (thrust direction); up to 1.2, Jump Forward on Marble Slope
    # Uphill was tuned to the bound
    "push_front_thigh": (-0.4, 1.6),
    "push_rear_thigh": (-0.4, 1.6),
    "push_calf": (-1.4, -0.9),
    "push_hip": (-0.8, 0.8),  # rad, every hip (+: feet to the left) in crouch and push
    "tuck_s": (0.05, 0.3),
    "tuck_thigh": (0.6, 1.6),
    "tuck_calf": (-2.6, -1.4),
    "land_s": (0.6, 1.6),  # back from the tuck to the default pose, until the next crouch
    # Tilt feedback (``tilt_feedback``): per rad of measured pitch, added to the push thighs;
    # per rad of measured roll, added to the lean
    "pitch_gain": (-3.0, 3.0),
    "roll_gain": (-3.0, 3.0),
    # Heading (``twist``): rad added to the front hips' lean and taken from the rear's, a
    # constant plus a gain per rad of heading turned since the skill started
    "twist": (-0.3, 0.3),
    "yaw_gain": (-1.0, 1.0),
}
STAND_S = 0.4  # in the default pose before the first crouch
YAW_RATE_OBS = 41  # the body-frame yaw rate (rad/s) in the actor observation
JUMP_DEFAULT_PARAMS = (0.5, 0.5, 0.5, 0.3, 0.4, 0.4, 0.5, 0.5, 0.5, 0.5, 0.5, 0.3, 0.5, 0.5,
                       0.5, 0.5)
# Starts of the sideways jumps' anchors (the feet leant 0.6 rad against the jump): 16 CMA-ES
# generations of 10 from the defaults on the travel (``flight.travel_score``, 4 Indoor Floor
# instances), 0.24 and 0.23 m a jump within 0.02 m of the line in 20 and 18 of 20 report
# episodes; from the defaults with the build's seeds the same budget reached 0.15 and 0.11.
JUMP_STARTS: dict[str, tuple[float, ...]] = {
    "Jump Left": (0.71, 0.32, 0.83, 0.24, 0.384, 0.784, 0.99, 0.125, 0.65, 0.23, 0.05, 0.2,
                  0.5, 0.5, 0.5, 0.5),
    "Jump Right": (0.23, 0.67, 0.29, 0.47, 0.528, 0.648, 0.92, 0.875, 0.46, 0.04, 0.29, 0.22,
                   0.5, 0.5, 0.5, 0.5),
}
# Jump in Place on Marble Slope Uphill, kept as it is (``budgets.PAIR_STARTS``): the transfer
# of its anchor before the feedback (which the start leaves at zero) landed upright in 20 of
# 20 report episodes; from the anchor with tilt gains, which flat floor leaves free, it fell
# in 9 of 20 (transfer budget) or tipped in 7 (20 generations of 12).
JUMP_IN_PLACE_UPHILL_PARAMS = (0.074617, 0.712785, 0.257364, 0.161508, 0.003009, 0.278473,
                               0.825684, 0.377145, 0.154304, 0.909636, 0.017342, 0.010001,
                               0.5, 0.5, 0.5, 0.5)
# Jump Backward on Marble Slope Downhill, kept as it is (``budgets.PAIR_STARTS``; the
# budgets it was tried on are recorded there): jumping back up the fall line, the trunk slid
# down the slope through each landing (10 of 20 report episodes travelled). CMA-ES
# generations of 10 without pushes, from that policy, on instances spread over the slopes
# (seeds apart from the build's and the reports'): 30 on 12 on the travel score (20 more on
# 20 others kept it), then 25 on 16 (10 of them 0.24-0.30 rad with friction 0.7-0.9) on the
# score capped at 0.25 m a jump: travelled in 129 of 150 held-out episodes, upright in 147.
JUMP_BACKWARD_DOWNHILL_PARAMS = (0.316211, 0.761309, 0.001421, 0.48366, 0.024736, 0.296212,
                                 0.136942, 0.537475, 0.586357, 0.588504, 0.044818, 0.595901,
                                 0.28422, 0.740991, 0.488525, 0.65311)

# The trunk and legs are left-right symmetric, so a sideways jump mirrored is the jump the
# other way: every hip angle changes sign (the lean, the twist), and so do the measured
# roll and heading, so the gains keep theirs (d_lean = k_roll roll, twist = k_yaw yaw)
MIRRORED_JUMPS = {"Jump Left": "Jump Right", "Jump Right": "Jump Left"}
MIRRORED_PARAMS = ("push_hip", "twist")


def mirrored_jump(params01: list[float]) -> list[float]:
    """A jump's parameters [P] in [0, 1] (``JUMP_RANGES`` order) mirrored left-right:
    ``MIRRORED_PARAMS`` negated, x -> 1 - x on their ranges symmetric about 0."""
    names = list(JUMP_RANGES)
    flip = {names.index(k) for k in MIRRORED_PARAMS}
    return [1.0 - x if i in flip else x for i, x in enumerate(params01)]


def leg_pose(lean: torch.Tensor, front: tuple[torch.Tensor, torch.Tensor],
             rear: tuple[torch.Tensor, torch.Tensor], twist: torch.Tensor | None = None
             ) -> torch.Tensor:
    """[N, 12] joints from a lean [N] (rad, the same hip angle on every leg: the hips turn
    about the trunk's forward axis, so a + lean puts every foot to the left of its hip and
    a push from it drives the trunk to the right), the (thigh, calf) of the front and rear
    legs and a ``twist`` [N] (rad, added to the front hips and taken from the rear: a push
    from feet leant apart turns the trunk about its vertical axis)."""
    twist = torch.zeros_like(lean) if twist is None else twist
    rows = []
    for leg in range(4):
        front_leg = c.LEG_FRONT[leg] > 0
        thigh, calf = front if front_leg else rear
        hip = lean + twist if front_leg else lean - twist
        rows.append(torch.stack([hip, thigh, calf], dim=-1))
    return torch.stack(rows, dim=1).reshape(-1, 12)


def roll_angle(obs: torch.Tensor) -> torch.Tensor:
    """Roll about the trunk's long axis (rad, (-pi, pi], 0 upright, + right side down) from the
    projected gravity (the first three observations)."""
    return torch.atan2(-obs[:, 1], -obs[:, 2])


def tilt_feedback(obs: torch.Tensor, pitch_gain: torch.Tensor, roll_gain: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """The corrections [N] (rad) of the push thighs and of the lean from the trunk's tilt:

        d_thigh = k_pitch * asin(g_x),    d_lean = k_roll * atan2(-g_y, -g_z),

    with g the projected gravity (the first three observations; pitch + nose down, roll +
    right side down, ``sim.state.roll_pitch``). On a slope the trunk tilts with the ground,
    and a push whose thrust is fixed to the trunk is tilted with it: uphill it drives the
    robot back down; feedback on the measured tilt lets one skill push along the ground
    over a class's range of slopes and catch a jump that lands leaning."""
    obs = obs.to(torch.float64)
    pitch = torch.asin(obs[:, 0].clamp(-1.0, 1.0))
    return pitch_gain * pitch, roll_gain * roll_angle(obs)


class JumpSkill(Skill):
    """Repeated jumps; the task (in place, forward, backward, left, right) is in the params."""

    stackable = True
    param_ranges = JUMP_RANGES
    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {
        "time_s": ((), 0.0), "yaw_rad": ((), 0.0)}
    # [N] each, allocated by ``reset``: the time since the start and the heading turned (the
    # measured yaw rate integrated)
    time_s: torch.Tensor
    yaw_rad: torch.Tensor

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        n = obs.shape[0]
        p = decode_params(JUMP_RANGES, self.params01.expand(n, -1))
        default = torch.as_tensor(c.DEFAULT_JOINT_POS).expand(n, -1)
        zero = torch.zeros(n, dtype=torch.float64)
        d_thigh, d_lean = tilt_feedback(obs, p["pitch_gain"], p["roll_gain"])
        self.yaw_rad = self.yaw_rad + obs[:, YAW_RATE_OBS].to(torch.float64) * c.POLICY_DT_S
        lean, twist = p["push_hip"] + d_lean, p["twist"] + p["yaw_gain"] * self.yaw_rad
        crouch = leg_pose(lean, (p["crouch_thigh"], p["crouch_calf"]),
                          (p["crouch_thigh"], p["crouch_calf"]), twist)
        push = leg_pose(lean, (p["push_front_thigh"] + d_thigh, p["push_calf"]),
                        (p["push_rear_thigh"] + d_thigh, p["push_calf"]), twist)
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


ROLL_QUARTERS = ("belly", "lead_down", "back", "trail_down")
ROLL_RANGES: dict[str, tuple[float, float]] = {
    f"{quarter}_{legs}_{joint}": c.JOINT_RANGE_RAD[joint]  # hip: + is outward
    for quarter in ROLL_QUARTERS for legs in ("lead", "trail") for joint in c.LEG_JOINTS}
# From hand-set poses (belly: the trailing legs push out; back: the leading legs reach over
# the trunk to lever it off the ground), 12 CMA-ES generations (popsize 8) on the roll made in
# 5 s from lying on the belly, a side or the back (6 robots each): 4 turns in 5 s.
ROLL_DEFAULT_PARAMS = (  # per quarter: lead hip, thigh, calf; trail hip, thigh, calf
    0.0159, 0.9808, 0.1433, 0.4743, 0.1857, 0.9954,
    0.4485, 0.0463, 0.1116, 0.7167, 0.7952, 0.9600,
    0.9665, 0.8909, 0.9965, 0.5303, 0.4603, 0.0381,
    0.4804, 0.9925, 0.6611, 0.4977, 0.8357, 0.1289,
)


def roll_targets(params01: torch.Tensor, roll: torch.Tensor, direction: torch.Tensor
                 ) -> torch.Tensor:
    """[N, 12] joint targets of the roll controller: a pose per quarter turn (on the belly,
    the leading side down, on the back, the trailing side down) for the leading and the
    trailing legs, blended linearly by the progress ``direction * roll`` of each robot
    (``direction`` -1: the left side goes down first and leads).

    ``params01`` [N, 24] in ``ROLL_RANGES`` order."""
    n = roll.shape[0]
    p = decode_params(ROLL_RANGES, params01)
    poses = torch.stack(list(p.values()), dim=-1).reshape(n, 4, 2, len(c.LEG_JOINTS))
    quarter = torch.remainder(direction * roll, 2 * torch.pi) / (torch.pi / 2)
    i0 = quarter.floor().long().clamp(0, 3)
    w = (quarter - i0)[:, None, None]
    rows = torch.arange(n)
    pose = poses[rows, i0] * (1 - w) + poses[rows, (i0 + 1) % 4] * w  # [N, 2 (lead, trail), 3]
    side = torch.as_tensor(c.LEG_SIDE, dtype=pose.dtype)
    legs = []
    for leg in range(4):
        lead = side[leg] == -direction  # [N]
        q = torch.where(lead[:, None], pose[:, 0], pose[:, 1])
        legs.append(torch.cat([q[:, :1] * side[leg], q[:, 1:]], dim=-1))
    return torch.stack(legs, dim=1).reshape(n, 12)


def _roll_direction(direction: torch.Tensor, roll: torch.Tensor) -> torch.Tensor:
    """The roll's direction, chosen at the first step (0: not yet) so that a robot lying on a
    side rolls over that side: the side that is down leads."""
    first = torch.where(roll >= 0, 1.0, -1.0).to(direction.dtype)
    return torch.where(direction == 0, first, direction)


class RollSkill(Skill):
    """Roll over and over about the long axis (see ``roll_targets``)."""

    stackable = True
    param_ranges = ROLL_RANGES
    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {
        "direction": ((), 0.0)}
    direction: torch.Tensor  # [N], allocated by ``reset``

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.to(torch.float64)
        roll = roll_angle(obs)
        self.direction = _roll_direction(self.direction, roll)
        target = roll_targets(self.params01.expand(obs.shape[0], -1).to(torch.float64), roll,
                              self.direction)
        return ((target - torch.as_tensor(c.DEFAULT_JOINT_POS)) / c.ACTION_SCALE).to(
            torch.float32)


STANDUP_RANGES: dict[str, tuple[float, float]] = {
    "fold_s": (0.1, 0.6),  # legs folded (the lying pose) before rising
    "rise_s": (0.3, 1.5),  # from the folded pose to the default pose
    "level_rad": (0.3, 0.9),  # |roll| below which the robot counts as on its belly
    **ROLL_RANGES,  # righting: rolling on until on the belly
}
STANDUP_DEFAULT_PARAMS = (0.0006, 0.0003, 0.9687, *ROLL_DEFAULT_PARAMS)
# A righting roll that has turned less than STALL_RAD for STALL_S reverses: lying on a side
# across steps of 0.25 rad or more, the roll on over the back stuck (on UpStairs 13 of 20
# stood; 18 with the reversal).
STALL_RAD = 0.3
STALL_S = 1.0


def stall_reversal(direction: torch.Tensor, roll: torch.Tensor, anchor: torch.Tensor,
                   stalled_s: torch.Tensor, dt_s: float
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One step of the stall watch (all [N]): ``anchor`` is the roll (rad) when it last
    moved ``STALL_RAD`` or more, ``stalled_s`` the time since; past ``STALL_S`` the
    ``direction`` flips and the watch starts over. Returns (direction, anchor, stalled_s)."""
    moved = roll_change(anchor, roll).abs() >= STALL_RAD
    anchor = torch.where(moved, roll, anchor)
    stalled_s = torch.where(moved, torch.zeros_like(stalled_s), stalled_s + dt_s)
    stuck = stalled_s > STALL_S
    return (torch.where(stuck, -direction, direction), anchor,
            torch.where(stuck, torch.zeros_like(stalled_s), stalled_s))


class StandupSkill(Skill):
    """Stand up from lying: on the belly, fold the legs and rise into the default pose; on a
    side or the back, roll on (``roll_targets``) until on the belly, the other way round when
    the roll stalls (``stall_reversal``). Feedback from the measured roll switches between
    rising and righting, so a robot knocked back over starts again."""

    stackable = True
    param_ranges = STANDUP_RANGES
    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {
        "rise": ((), 0.0),  # seconds spent rising while level
        "direction": ((), 0.0),  # of the righting roll
        "anchor_rad": ((), 0.0),  # the stall watch's last roll
        "stalled_s": ((), 0.0),
    }
    # [N] each, allocated by ``reset``
    rise: torch.Tensor
    direction: torch.Tensor
    anchor_rad: torch.Tensor
    stalled_s: torch.Tensor

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.to(torch.float64)
        n = obs.shape[0]
        params = self.params01.expand(n, -1).to(torch.float64)
        p = decode_params(STANDUP_RANGES, params)
        roll = roll_angle(obs)
        level = roll.abs() < p["level_rad"]
        self.rise = torch.where(level, self.rise + c.POLICY_DT_S, torch.zeros_like(self.rise))
        lie = torch.as_tensor(c.LIE_JOINT_POS).expand(n, -1)
        default = torch.as_tensor(c.DEFAULT_JOINT_POS).expand(n, -1)
        s = smoothstep(((self.rise - p["fold_s"]) / p["rise_s"]).clamp(0.0, 1.0))[:, None]
        stand = lie + (default - lie) * s
        first = self.direction == 0
        self.direction = _roll_direction(self.direction, roll)
        self.anchor_rad = torch.where(first, roll, self.anchor_rad)
        self.direction, self.anchor_rad, stalled_s = stall_reversal(
            self.direction, roll, self.anchor_rad, self.stalled_s, c.POLICY_DT_S)
        self.stalled_s = torch.where(level, torch.zeros_like(stalled_s), stalled_s)
        righting = roll_targets(params[:, 3:], roll, self.direction)
        target = torch.where(level[:, None], stand, righting)
        return ((target - default) / c.ACTION_SCALE).to(torch.float32)
