"""The decision benchmark's episodes (``agent.decisions``): every candidate policy one robot
on one instance with one seed, in shared batches, and the task's measure of each episode.

A robot's episode depends on its policy, the instance, the seed and the task's dynamics
(``dynamics_key``), not on the task's command, which only scores it (``performance``): each
robot has its own model, data and random streams, so the tasks of one dynamics share their
candidates' episodes, and plain skills and composites act in stacked policy calls
(``rsg.adapt.composite.stack_policies``).
"""

from __future__ import annotations

import numpy as np
import torch

from rsg.adapt.composite import stack_policies
from rsg.skills.base import Policy
from rsg.skills.flight import (
    JUMP_TRAVEL_M,
    UPRIGHT_GRAVITY_Z,
    FlightCounter,
    along_and_left,
    per_jump,
)
from rsg.skills.rollout import roll_change, standing, task_sim, tracking_score
from sim.constants import POLICY_DT_S
from sim.core import SimConfig
from sim.state import roll_pitch
from sim.tasks import Task
from sim.terrain import EnvParams


def performance(task: Task, outcome: dict) -> np.ndarray:
    """Per robot [R], the task's measure of one episode (module docstring)."""
    vx, vy, _, _, _, wz = task.command
    if task.kind == "roll":
        return np.minimum(np.abs(outcome["roll_rad"]) / (2 * np.pi), 1.0)
    if task.kind == "standup":
        return outcome["standing_at_end"].astype(float)
    if task.kind == "jump" and (vx or vy):
        along, left = along_and_left(outcome["displacement"], np.array([vx, vy]))
        travel, _ = per_jump(along, left, outcome["jumps"])
        travel = np.where(outcome["jumps"] > 0, travel, 0.0)
        value = np.clip(travel / JUMP_TRAVEL_M, 0.0, 1.0) * outcome["upright_at_end"]
    elif task.kind == "jump":
        value = outcome["airborne_s"] * outcome["upright_at_end"]
    else:
        velocity = np.c_[outcome["mean_velocity"], outcome["mean_yaw_rate"]]
        value = tracking_score(velocity, np.array([vx, vy, wz]))
    return np.where(outcome["fell"], 0.0, value)


MAX_ROBOTS_PER_SIM = 128  # robots of one batched episode (each holds a 3 MB model copy)


def run_policies(policies: list[Policy], params: EnvParams, task: Task, seed: int,
                 episode_s: float) -> dict[str, np.ndarray]:
    """One episode per policy, one robot each, on one instance with one seed (common random
    numbers, pushes off), in batches of at most ``MAX_ROBOTS_PER_SIM``; per robot [R]: fell,
    displacement [R, 2] (m, world x-y), mean_velocity [R, 2] (m/s, trunk x-y) and
    mean_yaw_rate (rad/s), both after the first second, jumps and airborne_s
    (``FlightCounter``), roll_rad, upright_at_end and standing_at_end. A robot's episode
    does not depend on the others of its batch (its own model, data and random streams),
    nor on ``task`` beyond ``dynamics_key``."""
    chunks = [_run_batch(policies[k: k + MAX_ROBOTS_PER_SIM], params, task, seed, episode_s)
              for k in range(0, len(policies), MAX_ROBOTS_PER_SIM)]
    return {key: np.concatenate([chunk[key] for chunk in chunks]) for key in chunks[0]}


def _run_batch(policies: list[Policy], params: EnvParams, task: Task, seed: int,
               episode_s: float) -> dict[str, np.ndarray]:
    """``run_policies`` for one batched episode."""
    n = len(policies)
    sim = task_sim(params, task, n, seed, config=SimConfig(episode_length_s=episode_s,
                                                           pushes=False), common_seed=True)
    groups = [(torch.tensor(rows), policy) for rows, policy in stack_policies(policies)]
    for rows, policy in groups:
        policy.reset(len(rows))
    st = sim.state
    start = st.base_pos[:, :2].copy()
    alive = np.ones(n, dtype=bool)
    fell = np.zeros(n, dtype=bool)
    flights = FlightCounter(n, POLICY_DT_S)
    roll, yaw_sum, velocity_sum = np.zeros(n), np.zeros(n), np.zeros((n, 2))
    judged = 0
    prev_roll = roll_pitch(st.projected_gravity)[:, 0]
    for step in range(sim.config.max_steps):
        obs = torch.from_numpy(sim.obs.astype(np.float32))
        actions = torch.empty(n, 12)
        with torch.no_grad():
            for rows, policy in groups:
                actions[rows] = policy(obs[rows])[0]
        _, _, terminated, _, _ = sim.step(actions.numpy())
        fell |= terminated & alive
        alive &= ~terminated
        flights.update(st.foot_contact, alive)
        now = roll_pitch(st.projected_gravity)[:, 0]
        roll += roll_change(prev_roll, now) * alive
        prev_roll = now
        if step >= round(1.0 / POLICY_DT_S):
            yaw_sum += st.base_ang_vel[:, 2] * alive
            velocity_sum += st.base_lin_vel[:, :2] * alive[:, None]
            judged += 1
    return {"fell": fell, "displacement": st.base_pos[:, :2] - start,
            "mean_velocity": velocity_sum / max(judged, 1),
            "mean_yaw_rate": yaw_sum / max(judged, 1), "jumps": flights.jumps,
            "airborne_s": flights.longest_s,
            "roll_rad": roll, "upright_at_end": st.projected_gravity[:, 2] < UPRIGHT_GRAVITY_Z,
            "standing_at_end": standing(st) & alive}


def dynamics_key(task: Task) -> tuple:
    """What of a task shapes its episodes (the rest, its command and rewards, only scores
    them): tasks with one key share their candidates' episodes on an instance."""
    return (task.kind, task.init_pose, task.noise_scale, task.mass_randomization_kg,
            task.lying_allowed)
