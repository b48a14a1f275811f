"""Locomotion skills: a gait generator with feedback, through analytic leg IK.

Each leg follows a clock ``phi_j = phi + offset_j`` (gait pattern) at ``freq_hz``: stance
for ``phi_j < duty``, swing after. The commanded body velocity ``(vx, vy)`` and yaw rate
``wz`` set each foot's stance displacement (Raibert-style stepping)

    D_j = stride_gain * T_stance * (vx - wz y_j, vy + wz x_j),   T_stance = duty / freq,

the foot sliding back by ``D_j`` in stance and swinging forward to ``+D_j / 2``, lifting
``swing_height_m`` on a sine (the forward move can wait ``lift_first`` of the swing, so a
foot rises before it meets a step). Feedback: the stride is planned for the commanded
velocity plus ``k_vel (v_cmd - v) + k_int lost`` (``planned_velocity``; v low-passed, ``lost``
the travel and heading lost so far, the integral of ``v_cmd - v`` bounded by ``MAX_LOST``),
which moves where the feet land when the robot is too slow or too fast (with the soft PD a
stance foot lags its target, so this is what makes the robot go at the commanded speed); the
integral removes what rate feedback alone leaves: a steady drift, or a steady yaw torque (as
on a slope) that turns the robot off its course;
attitude feedback lengthens or shortens legs by ``k_pitch pitch s_x + k_roll roll s_y`` (s_x,
s_y the +-1 of front/rear and left/right), plus ``k_roll_sway`` times the trunk's roll away
from the ground's (from the low-passed gravity below), so a cross slope is followed while a
sway about it is met; and
on a slope the feet move by ``gravity_align h (g_x, g_y) / -g_z`` (g the projected gravity,
h the body height) towards the point straight below the trunk, so the support stays under
the centre of mass when the trunk tilts with the ground.
Two reflexes meet step edges a blind walk cannot see: a swing foot that lags where it was sent
the step before by more than ``STUMBLE_LAG_M`` (stopped by a riser) is lifted
``stumble_lift_m`` more until it lands (on the swing's arc, at least half of it to the end:
aimed at the step above; the stumble-correction reflex), and while the travel
lost exceeds ``STALL_START`` of ``MAX_LOST`` (the robot held at a step) every swing rises up to
``stall_lift_m`` higher. At their neutral values (``REFLEXES_OFF``) they and the sway
feedback change nothing.
Feet are placed in the trunk frame and turned into joint targets by ``leg_angles``.

The PD loop is soft (Kp 28): a stance leg holding its share of the weight ``W`` sags by
``tau / Kp``, several centimetres. Stance targets therefore carry the load feedforward
``dq = J^T (load_comp W g_s) / Kp`` (statics: the joint torques that push the foot against
gravity with ``W``, with J the foot Jacobian), ``W = m g / (legs in stance)`` and ``g_s``
the projected gravity low-passed over about 0.4 s: on a slope the feet must push downhill as
well as down, and the low-pass keeps a pitching trunk from feeding its own pitch (on stairs,
an unfiltered ``g`` tips the robot onto its hind legs). And a moving joint is
held back by the PD's damping and the joint's own, ``(Kd + b) qd``: targets lead by
``lead (Kd + b) qd* / Kp``, qd* the planned joint velocity. Last, a virtual stiffness
sends ``q + stiffness (q* - q)`` (q measured) for a stiffer PD than the actuators have.

Parameters live in [0, 1] (what CMA-ES searches) and map linearly onto ``PARAM_RANGES``;
they are a tensor [N, P], one row per robot, so a population is evaluated in one batch.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import torch

from rsg.skills.base import Skill, SkillMeta, decode_params, smoothstep
from rsg.skills.kinematics import (
    HIP_OFFSETS_M,
    SIDE,
    foot_jacobians,
    foot_positions,
    leg_angles,
)
from sim import constants as c
from sim.rewards import leg_phase_offsets

GAITS: dict[str, tuple[tuple[float, float, float, float], float]] = {
    # name: (phase offset per leg FL, FR, RL, RR; duty factor)
    "trot": (tuple(leg_phase_offsets((0.5, 0.0, 0.0))), 0.5),
    "pace": (tuple(leg_phase_offsets((0.0, 0.0, 0.5))), 0.5),
    "bound": (tuple(leg_phase_offsets((0.0, 0.5, 0.0))), 0.4),
    "walk": ((0.0, 0.5, 0.75, 0.25), 0.75),  # four-beat walk, swings in the order RL FR RR FL
}

PARAM_RANGES: dict[str, tuple[float, float]] = {
    "freq_hz": (1.5, 4.0),
    "swing_height_m": (0.04, 0.16),
    "stride_gain": (0.8, 3.0),
    "body_height_m": (0.14, 0.30),
    "foot_x_m": (-0.06, 0.06),  # nominal feet fore/aft of the hips (shifts the support)
    "foot_width_m": (-0.03, 0.06),  # nominal feet wider than the hips
    "k_vel_x": (0.0, 3.0),  # stride velocity added per m/s of velocity error
    "k_vel_y": (0.0, 3.0),
    "k_yaw": (0.0, 1.5),
    "k_pitch": (-0.3, 0.3),  # m/rad, front legs + and rear legs -
    "k_roll": (-0.3, 0.3),
    "load_comp": (0.0, 1.5),  # share of the weight fed forward into stance targets
    "lead": (0.0, 1.5),  # share of the damping torque fed forward
    "stiffness": (1.0, 4.0),  # targets q + stiffness (q* - q): a stiffer virtual PD
    "lift_first": (0.0, 0.6),  # share of the swing spent lifting before moving forward
    "gravity_align": (0.0, 1.5),  # feet shifted towards the point below the trunk on slopes
    "k_heading": (0.0, 3.0),  # stride turn (rad/s) per rad of heading lost
    "k_position": (0.0, 3.0),  # stride velocity (m/s) per m of travel lost
    "stumble_lift_m": (0.0, 0.1),  # extra lift of a swing foot held back by a step edge
    "stall_lift_m": (0.0, 0.1),  # extra swing height while the robot is held at a step
    "k_roll_sway": (-0.3, 0.3),  # m/rad of roll away from the ground's
}
PARAM_NAMES = tuple(PARAM_RANGES)
# k_heading and k_position of the warm starts (1 rad/s per rad, 1 m/s per m). Added to skills
# tuned without them (10 episodes each): Forward Walking on Marble Slope Uphill went from 0.17
# to 0.93 of its commanded distance (the walk had turned 2 rad off its heading in 10 s),
# Sidestep Right Slow on Indoor Floor from 27 % to 5 % tracking error (it drifted backwards at
# 0.07 m/s), Forward Walking pushed on Indoor Floor from 0.89 to 0.97, no fall either way.
INTEGRAL_START = (0.33, 0.33)
REFLEXES_OFF = (0.0, 0.0, 0.5)  # no stumble or stall lift, no sway feedback
# Forward Walking on Indoor Floor after 30 CMA-ES generations on the tracking terms, then 15
# with random pushes (a 3.7 Hz trot with 4-5 cm steps; 0 falls in 20 pushed episodes): the
# warm start of every gait skill.
DEFAULT_PARAMS = (0.8674, 0.0393, 0.0766, 0.4665, 0.1586, 0.3715, 0.639, 0.0864, 0.892,
                  0.5557, 0.5087, 0.7152, 0.5959, 0.0, 0.0008, 0.0915,
                  *INTEGRAL_START, *REFLEXES_OFF)
# Four-beat walks for climbing and descending (stairs, steep marble), found by CMA-ES (16 per
# generation, about 50 generations from DEFAULT_PARAMS with a taller body and higher swing) on
# the distance walked in 10 s over floor-then-stairs worlds of 8-13 cm steps, a fall costing
# 1-2 m. As rounded here (the climb is sensitive to the fourth decimal), the up walk climbs
# 8-17 steps of 8 cm in 10 s in 5 of 6 seeds, and the down walk descends 15-18 of 10 cm in
# 9 of 10. The warm starts of gait skills on those classes.
WALK_UP_PARAMS = (0.309, 0.306, 0.0036, 0.3172, 0.1607, 0.9392, 0.0517, 0.0097, 0.5474,
                  0.5656, 0.577, 0.6381, 0.873, 0.1808, 0.0242, 0.1738,
                  *INTEGRAL_START, *REFLEXES_OFF)
WALK_DOWN_PARAMS = (0.4635, 0.5704, 0.2574, 0.6126, 0.0099, 0.996, 0.0456, 0.1662, 0.2121,
                    0.2364, 0.3865, 0.7247, 0.7356, 0.0117, 0.0268, 0.3824,
                    *INTEGRAL_START, *REFLEXES_OFF)
# Forward Walking on UpStairs, with the reflexes: CMA-ES (30 generations of 12, sigma 0.15)
# from the walk a climb budget had tuned out of WALK_UP_PARAMS (25 generations on 10 class
# instances and 4 floor-then-stairs worlds), on the distance walked over the command (at most
# 1) less 1 per fall, over 12 class instances and 4 such worlds. On unseen instances (seeds
# 100-189) it falls in 2 of 90 episodes and walks 0.88 of its command; WALK_UP_PARAMS fell in
# 13 of 30. Kept at full precision: a blind climb is chaotic in the parameters.
CLIMB_PARAMS = (0.6974434680362633, 0.013859716202585243, 0.11026143112807847, 0.14445018261152076,
                0.6192873465062216, 0.9679082278227721, 0.13638324559704304, 0.012090535285843728,
                0.1232451866578888, 0.581315506091069, 0.7133678878203734, 0.9871889419333291,
                0.579114286949383, 0.21482468489428358, 0.07848337685051915, 0.09226946134457914,
                0.43818702402535487, 0.026901694326473373,
                0.42209335138728843, 0.2954032030254835, 0.4060960027191348)
WEIGHT_N = c.TOTAL_MASS_KG * 9.81
NOMINAL_FOOT_Y_M = c.HIP_OFFSET_Y_M + c.THIGH_OFFSET_Y_M
VELOCITY_FILTER = 0.2  # weight of a new velocity reading in the low-pass (about 0.1 s)
SLOPE_FILTER = 0.05  # weight of a new gravity reading in the slope's low-pass (about 0.4 s)
# bounds of the travel and heading lost (no wind-up while pushed or fallen): m, m, rad
MAX_LOST = np.array([0.3, 0.3, 0.5])
STUMBLE_LAG_M = 0.05  # a swing foot this far from its last target (x-z) is held back
STALL_START = 0.5  # share of MAX_LOST's travel at which the stall lift begins
MAX_PLANNED = np.array([2.5, 2.5, 6.0])  # m/s, m/s, rad/s


def decode(params01: np.ndarray) -> dict[str, np.ndarray]:
    """[N, P] parameters in [0, 1] -> {name: [N]} in physical units (``PARAM_RANGES``)."""
    return decode_params(PARAM_RANGES, params01)


def planned_velocity(command: np.ndarray, velocity: np.ndarray, lost: np.ndarray,
                     p: dict[str, np.ndarray]) -> np.ndarray:
    """The (vx, vy, wz) [N, 3] the stride is planned for, within ``MAX_PLANNED``:

        v_plan = v_cmd + k_vel (v_cmd - v) + k_int lost,

    ``k_vel = (k_vel_x, k_vel_y, k_yaw)``, ``k_int = (k_position, k_position, k_heading)``;
    command [N, 3], velocity [N, 3] low-passed, lost [N, 3] the integral of v_cmd - v."""
    gains = np.stack([p["k_vel_x"], p["k_vel_y"], p["k_yaw"]], axis=1)
    integral = np.stack([p["k_position"], p["k_position"], p["k_heading"]], axis=1)
    planned = command + gains * (command - velocity) + integral * lost
    return np.clip(planned, -MAX_PLANNED, MAX_PLANNED)


def _roll(gravity: np.ndarray) -> np.ndarray:
    """Roll [N] (rad) of the trunk from the projected gravity [N, 3]."""
    return np.arctan2(-gravity[:, 1], -gravity[:, 2])


def stance_forces(load_comp: np.ndarray, in_stance: np.ndarray,
                  gravity: np.ndarray) -> np.ndarray:
    """Force [N, 4, 3] (trunk frame, N) each stance foot pushes the ground with: its share of
    the weight along gravity, ``load_comp m g / (legs in stance) g_body``; 0 in swing.

    load_comp [N], in_stance [N, 4] bool, gravity [N, 3] the unit gravity in the trunk frame.
    """
    n_stance = np.maximum(in_stance.sum(-1, keepdims=True), 1)
    share = load_comp[:, None] * WEIGHT_N / n_stance * in_stance
    return share[..., None] * gravity[:, None, :]


class GaitSkill(Skill):
    """A locomotion skill: one gait, one command, parameters [N, P] (or [P] for all)."""

    param_ranges = PARAM_RANGES
    stackable = True
    per_robot_buffers = ("command",)
    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {
        "phase": ((), 0.0),  # gait clock in [0, 1)
        "velocity": ((3,), 0.0),  # low-passed (vx, vy, wz)
        "last_q": ((4, 3), float("nan")),  # last planned joint angles (none yet)
        "slope_gravity": ((3,), float("nan")),  # low-passed projected gravity (none yet)
        "last_feet": ((4, 3), float("nan")),  # last planned feet, trunk frame (none yet)
        "stumbled": ((4,), 0.0),  # 1 for a swing foot held back by an edge, until it lands
        "lost": ((3,), 0.0),  # integral of the velocity error (m, m, rad), v_cmd - v
    }
    # the episode state, allocated by ``reset`` (each [N, *shape]), and the buffers
    phase: torch.Tensor
    velocity: torch.Tensor
    last_q: torch.Tensor
    slope_gravity: torch.Tensor
    last_feet: torch.Tensor
    stumbled: torch.Tensor
    lost: torch.Tensor
    offsets: torch.Tensor  # [4] phase offset per leg
    command: torch.Tensor  # [3] vx vy wz, or [N, 3] when stacked

    def __init__(self, meta: SkillMeta, command: tuple[float, float, float], **kwargs):
        super().__init__(meta, **kwargs)
        offsets, duty = GAITS[meta.kind]
        self.duty = duty
        self.register_buffer("offsets", torch.tensor(offsets, dtype=torch.float64))
        self.register_buffer("command", torch.tensor(command, dtype=torch.float64))  # vx vy wz

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        o = obs.detach().numpy().astype(np.float64)
        n = o.shape[0]
        p = decode(np.broadcast_to(self.params01.numpy(), (n, len(PARAM_RANGES))))
        gravity, ang_vel, lin_vel = o[:, 0:3], o[:, 39:42], o[:, 42:44]
        roll, pitch = _roll(gravity), np.arcsin(np.clip(gravity[:, 0], -1.0, 1.0))
        cmd = np.broadcast_to(self.command.numpy(), (n, 3))
        measured = np.concatenate([lin_vel, ang_vel[:, 2:3]], axis=1)
        velocity = self.velocity.numpy()
        velocity = velocity + VELOCITY_FILTER * (measured - velocity)
        slope_gravity = self.slope_gravity.numpy()
        slope_gravity = np.where(np.isnan(slope_gravity), gravity,
                                 slope_gravity + SLOPE_FILTER * (gravity - slope_gravity))
        lost = np.clip(self.lost.numpy() + (cmd - measured) * c.POLICY_DT_S, -MAX_LOST,
                       MAX_LOST)
        planned = planned_velocity(cmd, velocity, lost, p)
        wz = planned[:, 2]

        nominal = np.zeros((n, 4, 3))
        lean = (p["gravity_align"] * p["body_height_m"])[:, None] / np.maximum(
            -gravity[:, 2:3], 0.5) * gravity[:, :2]  # [N, 2]
        nominal[..., 0] = HIP_OFFSETS_M[:, 0] + p["foot_x_m"][:, None] + lean[:, 0:1]
        nominal[..., 1] = SIDE * (NOMINAL_FOOT_Y_M + p["foot_width_m"][:, None]) + lean[:, 1:2]
        stance_s = self.duty / p["freq_hz"]
        ground_vel = np.stack([planned[:, 0:1] - wz[:, None] * nominal[..., 1],
                               planned[:, 1:2] + wz[:, None] * nominal[..., 0]], axis=-1)
        stride = (p["stride_gain"] * stance_s)[:, None, None] * ground_vel  # [N, 4, 2]

        leg_phase = np.remainder(self.phase.numpy()[:, None] + self.offsets.numpy(), 1.0)
        in_stance = leg_phase < self.duty
        s_stance = np.clip(leg_phase / self.duty, 0.0, 1.0)
        s_swing = np.clip((leg_phase - self.duty) / (1.0 - self.duty), 0.0, 1.0)
        stance_xy = stride * (0.5 - s_stance)[..., None]
        delay = p["lift_first"][:, None]  # the foot clears a step edge before it moves on
        s_move = np.clip((s_swing - delay) / (1.0 - delay), 0.0, 1.0)
        swing_xy = stride * (smoothstep(s_move) - 0.5)[..., None]
        xy = np.where(in_stance[..., None], stance_xy, swing_xy)
        q_meas = (o[:, 3:15] + c.DEFAULT_JOINT_POS).reshape(n, 4, 3)
        lift = self._swing_lift(p, lost, in_stance, s_swing, q_meas)
        ground_roll = _roll(slope_gravity)
        attitude = (p["k_pitch"][:, None] * pitch[:, None] * c.LEG_FRONT
                    + (p["k_roll"] * roll + p["k_roll_sway"] * (roll - ground_roll))[:, None]
                    * SIDE)
        feet = nominal.copy()
        feet[..., :2] = nominal[..., :2] + xy
        feet[..., 2] = -p["body_height_m"][:, None] + lift + attitude
        q = leg_angles(feet)
        planned_qd = np.nan_to_num((q - self.last_q.numpy()) / c.POLICY_DT_S)  # 0 at the start
        push = stance_forces(p["load_comp"], in_stance, slope_gravity)
        torque = (np.swapaxes(foot_jacobians(q), -1, -2) @ push[..., None])[..., 0]
        damping = (c.KD + c.JOINT_DAMPING) * planned_qd * p["lead"][:, None, None]
        target = q_meas + p["stiffness"][:, None, None] * (q - q_meas)
        target = (target + (torque + damping) / c.KP).reshape(n, 12)
        self.velocity, self.slope_gravity, self.lost, self.last_feet, self.last_q = map(
            torch.from_numpy, (velocity, slope_gravity, lost, feet, q))
        self.phase = torch.from_numpy(np.remainder(
            self.phase.numpy() + p["freq_hz"] * c.POLICY_DT_S, 1.0))
        return torch.from_numpy((target - c.DEFAULT_JOINT_POS) / c.ACTION_SCALE).to(torch.float32)

    def _swing_lift(self, p: dict[str, np.ndarray], lost: np.ndarray, in_stance: np.ndarray,
                    s_swing: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
        """[N, 4] swing heights (m): a sine arc of ``swing_height_m``, raised by
        ``stall_lift_m`` as the travel ``lost`` grows (held at a step) and by
        ``stumble_lift_m`` once a swing foot lags its target by ``STUMBLE_LAG_M`` (stopped by
        a riser); 0 in stance."""
        held = np.clip((np.linalg.norm(lost[:, :2], axis=1) / MAX_LOST[0] - STALL_START)
                       / (1.0 - STALL_START), 0.0, 1.0)
        arc = np.sin(np.pi * s_swing)
        height = (p["swing_height_m"] + p["stall_lift_m"] * held)[:, None]
        lift = np.where(in_stance, 0.0, height * arc)
        if p["stumble_lift_m"].any():  # its forward kinematics cost 15 % of a step: only if on
            lag = np.nan_to_num(np.linalg.norm(
                (self.last_feet.numpy() - foot_positions(q_meas))[..., [0, 2]], axis=-1))
            stumbled = np.where(in_stance, 0.0, np.maximum(
                self.stumbled.numpy(), (lag > STUMBLE_LAG_M).astype(np.float64)))
            self.stumbled = torch.from_numpy(stumbled)
            lift = lift + np.where(in_stance, 0.0, p["stumble_lift_m"][:, None]
                                   * stumbled * np.maximum(arc, 0.5))
        return lift
