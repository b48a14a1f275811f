"""What counts as a fall, as standing up again, and how the agent recovers (the design
card's "monitor and recover"): ``fall_cause`` per control step, ``RECOVERY_PLAN`` the
attempts a recovery makes, ``knock_over`` the push the knock-over bench gives."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from agent.intents import TaskIntent
from agent.run_state import ActiveSkill, RunState
from agent.steering import yaw_rad
from rsg.contexts import EnvQuery
from rsg.skills.base import Policy
from rsg.skills.hold import HoldPose
from rsg.skills.rollout import standing
from sim.env import QuadrupedEnv
from sim.tasks import get_task

FALL_HEIGHT_M = 0.12
FALL_TILT_RAD = 1.05  # 60 deg; climbing stairs the trunk pitches up to about 40 deg
# stood up: the trunk level and this high above the ground under it, for ``STOOD_HOLD_S``
# (a stand-up on 10 cm pebbles stands at 0.21-0.22 m; one still under way passes through)
UPRIGHT_HEIGHT_M = 0.18
STOOD_HOLD_S = 0.5
KNOCK_ROLL_RAD = 1.7  # knocked onto its side
# a recovery's attempts: (task, which class's skill: 0 the perceived class's, 1 the next in
# ``Agent.classes_near``...), each for ``standup_s`` (a roll for ``ROLL_RECOVERY_S``, about half
# a turn: it lands on another side). On Grass and Pebble at friction 0.06 and flatness 15 its
# own stand-up gets 6 of 12 robots up from their backs, Ice Surface's and Grassland's 11.
RECOVERY_PLAN = (("Standup", 0), ("Standup", 1), ("Roll", 0), ("Standup", 2))
ROLL_RECOVERY_S = 1.5


class Recovery:
    """Falls and recovery within a run: a fall is counted once and starts attempt 0 of
    ``RECOVERY_PLAN`` with ``recovery_skill(attempt, perceived env)``, each for
    ``standup_s`` (a roll for ``ROLL_RECOVERY_S``)."""

    def __init__(self, recovery_skill: Callable[[int, EnvQuery], Policy],
                 standup_s: float):
        self.recovery_skill, self.standup_s = recovery_skill, standup_s

    def watch(self, run: RunState, env: QuadrupedEnv, t: float, x: float, here: str) -> None:
        """Count a fall once and start its recovery; end the recovery once upright, or move
        on to the next attempt (``RECOVERY_PLAN``) when one times out, or give up. While the
        intent is a roll or a stand-up, lying is what was asked for: no fall is counted until
        the next intent, which catches a robot still down."""
        cause = fall_cause(env)
        if run.attempt < 0:
            if cause is not None and not lying_allowed(run.intent):
                run.falls += 1
                run.falls_per_class[here] = run.falls_per_class.get(here, 0) + 1
                run.tally.failed(getattr(run.active, "policy", None))  # the skill that fell
                self.start(run, 0, t, {"event": "fall", "cause": cause, "x_m": round(x, 2),
                                       "segment": here,
                                       "y_m": round(float(env.data.qpos[1]), 2)})
            return
        # a recovery is under way: its skill (``start``) acts
        assert run.active is not None and not isinstance(run.active.policy, HoldPose)
        state = env.sim.state
        is_upright = upright(env)
        if not is_upright:
            run.upright_since = None
        elif run.upright_since is None:
            run.upright_since = t
        timed_out = t >= run.recovering_until
        stood = (run.upright_since is not None  # set just above: is_upright
                 and t - run.upright_since >= STOOD_HOLD_S and t > run.attempt_start_t + 2.0)
        on_legs = cause is None and state.base_height[0] > UPRIGHT_HEIGHT_M  # tilted: stairs
        if stood or (timed_out and on_legs and run.active.policy.meta.task != "Roll"):
            run.recoveries += 1
            run.log.append({"t_s": round(t, 2), "x_m": round(x, 2), "event": "recovered",
                            "y_m": round(float(env.data.qpos[1]), 2),
                            "attempts": run.attempt + 1})
            run.active, run.asked_for, run.recovering_until, run.attempt = None, None, t, -1
            run.progress = [(t, x)]
        elif timed_out and run.attempt + 1 < len(RECOVERY_PLAN):
            self.start(run, run.attempt + 1, t, {
                "event": "recovery_retry", "x_m": round(x, 2),
                "y_m": round(float(env.data.qpos[1]), 2)})
        elif timed_out:
            run.recovery_failed += 1
            run.log.append({"t_s": round(t, 2), "x_m": round(x, 2), "event": "recovery_failed",
                            "attempts": len(RECOVERY_PLAN)})

    def start(self, run: RunState, attempt: int, t: float, event: dict) -> None:
        """Recovery attempt ``attempt`` takes control; ``event`` is logged with its skill."""
        skill = self.recovery_skill(attempt, run.env_query)
        skill.reset(1)
        run.active = ActiveSkill(skill, skill.meta.id, "recover", 1.0)
        run.attempt, run.attempt_start_t, run.asked_for = attempt, t, None
        run.upright_since = None
        run.recovering_until = t + (ROLL_RECOVERY_S if skill.meta.task == "Roll"
                                    else self.standup_s)
        run.log.append({"t_s": round(t, 2), **event, "skill": skill.meta.id,
                        "mode": "recover", "attempt": attempt})


def fall_cause(env: QuadrupedEnv) -> str | None:
    """Why the robot counts as fallen, or None: ``"trunk_contact"`` or ``"flipped"``
    (``sim.fallen``), ``"tilted"`` beyond ``FALL_TILT_RAD`` (reared up on its hind legs, a
    robot can balance there with no contact, and no walking skill gets it down), or
    ``"low"``, the trunk below ``FALL_HEIGHT_M``."""
    state = env.sim.state
    gravity_z = state.projected_gravity[0, 2]
    if gravity_z > 0.0:
        return "flipped"
    if env.sim.fallen()[0]:
        return "trunk_contact"
    if gravity_z > -math.cos(FALL_TILT_RAD):
        return "tilted"
    return "low" if state.base_height[0] < FALL_HEIGHT_M else None


def upright(env: QuadrupedEnv) -> bool:
    """On its legs: ``rollout.standing`` with the trunk above ``UPRIGHT_HEIGHT_M``."""
    return bool(standing(env.sim.state, UPRIGHT_HEIGHT_M)[0])


def lying_allowed(intent: TaskIntent) -> bool:
    """Whether the intent's task is one where lying on the ground is not a fall."""
    return intent.task is not None and get_task(intent.task).lying_allowed


def knock_over(env: QuadrupedEnv) -> None:
    """Put the robot on its side (rolled ``KNOCK_ROLL_RAD`` about its heading), a little
    above the ground, at rest: a large push's outcome, the same every time."""
    import mujoco

    half_yaw, half_roll = yaw_rad(env.data.qpos[3:7]) / 2, KNOCK_ROLL_RAD / 2
    q_yaw = np.array([math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw)])
    q_roll = np.array([math.cos(half_roll), math.sin(half_roll), 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, q_yaw, q_roll)
    env.data.qpos[3:7] = quat
    env.data.qpos[2] += 0.05
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.sim.models[0], env.data)
