"""The 31 tasks of the paper's appendix table "Definition of tasks", as data.

A task is a command, a dict of reward-term weights (keys are ``sim.rewards.REWARD_TERMS``
names; the table's sign is the weight's sign) and a few targets. Readings of the table:

* Commands are (vx, vy, vz, wx, wy, wz) in the body frame; the jump rows' last entry (0.6) is
  the target trunk height, kept in ``jump_target_m``.
* "Forward Walking" keeps the base-height term that its siblings lack, as the table has it.
* "Standup" reads the table's "+1BH" as -1 BH: every other row penalises the height error,
  and a bonus for being far from the standing height would pay a robot for staying down.
* Typos fixed: "Sidestep Right Slow" is [0, -0.3, ...] (the table prints +0.3, which is
  "Sidestep Left Slow"); "Backward Left" turns with wz = -0.4 (the table gives both backward
  turns +0.4; backing up with wz > 0 drifts to the robot's right, which is "Backward Right");
  "Pace" uses walk-these-ways' pace theta (0, 0, 0.5), the table repeating trot's (0.5, 0, 0).
* AMP style rewards (the table's "Use AMP?" column) are not used: there are no demonstrations.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from sim.constants import NOMINAL_BASE_HEIGHT_M

TaskKind = Literal["locomotion", "jump", "roll", "standup"]
InitPose = Literal["stand", "lie"]


@dataclass(frozen=True)
class Task:
    """One row of the task table."""

    name: str
    command: tuple[float, float, float, float, float, float]
    reward_scales: dict[str, float]
    kind: TaskKind = "locomotion"
    base_height_target_m: float = NOMINAL_BASE_HEIGHT_M
    foot_clearance_target_m: float = 0.26
    jump_target_m: tuple[float, float, float] = (0.0, 0.0, 0.6)
    gait_theta: tuple[float, float, float] = (0.5, 0.0, 0.0)
    swing_height_m: float = 0.08
    gait_frequency_hz: float = 3.0
    mass_randomization_kg: float = 1.0
    noise_scale: float = 1.0
    init_pose: InitPose = "stand"
    uses_amp: bool = False
    notes: str = field(default="", compare=False)

    @property
    def lying_allowed(self) -> bool:
        """Roll and stand-up are the tasks where lying on the ground is not a fall."""
        return self.kind in ("roll", "standup")


def _cmd(vx: float = 0.0, vy: float = 0.0, wz: float = 0.0, vz: float = 0.0):
    return (vx, vy, vz, 0.0, 0.0, wz)


WALK = {"lin_vel_tracking": 5.0, "ang_vel_tracking": 1.5, "torques": -0.01, "action_rate": -1.0}
SPIN = {"lin_vel_tracking": 1.5, "ang_vel_tracking": 5.0, "torques": -0.01, "action_rate": -1.0}
JUMP_UPRIGHT = {
    "foot_full_contact": -10.0, "lie_orientation": 10.0, "lie_orientation_rpy": 10.0,
    "torques": -0.001, "action_rate": -0.1,
}
JUMP = {
    **JUMP_UPRIGHT, "lin_vel_tracking": 5.0, "ang_vel_tracking": 1.5, "jump_body_height": 10.0,
}
GAIT_REGULARISERS = {
    "lin_vel_tracking": 1.0, "ang_vel_tracking": 0.5, "base_height": -1.0,
    "feet_air_time": 1.0, "lin_vel_z": -2.0, "orientation": -0.2, "action_rate": -0.01,
    "action_smoothness": -0.01, "ang_vel_xy": -0.05, "joint_acc": -2.5e-7,
    "joint_power": -2e-5, "joint_power_distribution": -1e-7,
}
SLOW = {**GAIT_REGULARISERS, "feet_clearance": -1.5}
CLOCKED = {**GAIT_REGULARISERS, "swing_height_tracking": -0.6}

_TASKS: tuple[Task, ...] = (
    Task("Forward Walking", _cmd(0.6), {**WALK, "base_height": -10.0}, uses_amp=True),
    Task("Forward Right", _cmd(0.4, wz=-0.4), WALK, uses_amp=True),
    Task("Forward Left", _cmd(0.4, wz=0.4), WALK, uses_amp=True),
    Task("Backward Walking", _cmd(-0.6), WALK, uses_amp=True),
    Task("Backward Right", _cmd(-0.5, wz=0.4), WALK, uses_amp=True),
    Task("Backward Left", _cmd(-0.4, wz=-0.4), WALK, uses_amp=True),
    Task("Sidestep Right", _cmd(vy=-0.6), WALK, uses_amp=True),
    Task("Sidestep Left", _cmd(vy=0.6), WALK, uses_amp=True),
    Task("Spin Clockwise", _cmd(wz=-4.0), SPIN, uses_amp=True),
    Task("Spin Counter-clockwise", _cmd(wz=4.0), SPIN, uses_amp=True),
    Task("Gallop", _cmd(2.0), WALK, uses_amp=True),
    Task("Forward Walking Fast", _cmd(1.0), WALK, uses_amp=True),
    Task("Forward Mass", _cmd(0.6), WALK, mass_randomization_kg=2.0, uses_amp=True,
         notes="base mass randomised over twice the range"),
    Task("Forward Noise", _cmd(0.6), WALK, noise_scale=2.0, uses_amp=True,
         notes="observation noise over twice the range"),
    Task("Jump in Place", _cmd(vz=2.0), {**JUMP_UPRIGHT, "jump_position": 10.0}, kind="jump"),
    Task("Jump Backward", _cmd(-1.0, vz=2.0), JUMP, kind="jump"),
    Task("Jump Forward", _cmd(1.0, vz=2.0), JUMP, kind="jump"),
    Task("Jump Left", _cmd(vy=0.75, vz=2.0), JUMP, kind="jump"),
    Task("Jump Right", _cmd(vy=-0.75, vz=2.0), JUMP, kind="jump"),
    Task("Roll", _cmd(),
         {"lie_position": 3.0, "base_uprightness": 1.0, "foot_full_contact": 1.0,
          "yaw_stillness": 2.0, "joint_acc": -1e-6, "joint_power": -1e-5, "action_rate": -0.05},
         kind="roll", init_pose="lie"),
    Task("Standup", _cmd(),
         {"stand_hip_position": 1.0, "base_uprightness": 1.0, "base_height": -1.0,
          "foot_full_contact": 1.0, "joint_acc": -1e-6, "joint_power": -1e-5,
          "action_rate": -0.05},
         kind="standup", init_pose="lie"),
    Task("Crawl", _cmd(0.3), SLOW, base_height_target_m=0.15, foot_clearance_target_m=0.06),
    Task("Trot", _cmd(0.3), CLOCKED, gait_theta=(0.5, 0.0, 0.0)),
    Task("Pace", _cmd(0.3), CLOCKED, gait_theta=(0.0, 0.0, 0.5)),
    Task("Small Steps", _cmd(0.3), {**SLOW, "feet_distance": -0.5}),
    Task("Backward Walking Slow", _cmd(-0.3), SLOW),
    Task("Forward Walking Slow", _cmd(0.3), SLOW),
    Task("Sidestep Left Slow", _cmd(vy=0.3), SLOW),
    Task("Sidestep Right Slow", _cmd(vy=-0.3), SLOW),
    Task("Spin Clockwise Slow", _cmd(wz=-0.8), SLOW),
    Task("Spin Counter-clockwise Slow", _cmd(wz=0.8), SLOW),
)

TASKS: dict[str, Task] = {t.name: t for t in _TASKS}


def get_task(name: str) -> Task:
    """Look a task up by its table name (case-insensitive); the error lists the known names."""
    for task in _TASKS:
        if task.name.lower() == name.strip().lower():
            return task
    raise ValueError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}")


def task_group(name: str) -> str:
    """The task group of a task: the first task in the table with the same command.

    A CoM-velocity profile cannot tell tasks of one command apart (gait, payload or noise
    differ, not the motion): Forward Walking, Forward Mass and Forward Noise are the group
    "Forward Walking"; the 0.3 m/s forward tasks (Crawl, Trot, Pace, Small Steps, Forward
    Walking Slow) the group "Crawl"; Roll and Standup (no command) the group "Roll".
    """
    command = get_task(name).command
    return next(t.name for t in _TASKS if t.command == command)
