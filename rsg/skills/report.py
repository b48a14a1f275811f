"""How well each skill does its task: seeded episodes on instances of its own class.

Per skill, ``episodes`` 10 s episodes, one robot each (episode k uses seed k and an instance
drawn with seed k), domain randomisation on, pushes off unless asked. Figures:

* ``falls``: episodes ended by a fall;
* ``tracking_error`` (locomotion): the relative error of the mean velocity after the first
  second, the larger of planar ``|v - v_cmd| / |v_cmd|`` and yaw ``|w - w_cmd| / |w_cmd|``
  over the parts of the command that are not zero;
* ``distance_ratio`` (locomotion with a planar command): distance travelled along the command
  over the commanded distance, mean over episodes;
* ``airborne_s`` (jumps): longest time with no foot on the ground, mean over episodes;
  ``landed_upright``: episodes that end upright; for the directional jumps ``travel_m`` and
  ``off_axis_m``: the trunk's displacement along the commanded direction and to its left per
  jump (``rsg.skills.flight``), mean over episodes, ``jumps``, the flights per
  episode, and ``travelled``: episodes whose jumps travel ``flight.JUMP_TRAVEL_M`` each in
  their direction within ``flight.JUMP_OFF_AXIS_M`` of it;
* ``full_turns`` (roll): episodes in which the trunk turns at least once all the way round its
  long axis;
* ``reached_stand`` (stand-up): episodes in which the trunk reaches ``rollout.STAND_HEIGHT_M``,
  upright;
* ``steps_10cm`` (forward gait skills of the stair classes): steps of 10 cm climbed (or
  descended) in an episode that starts on floor 1 m before a staircase of slope
  ``STAIR_TEST_SLOPE_RAD``, mean over episodes; ``stairs_5_steps``: episodes with at least 5;
* ``distance_m`` (locomotion with a planar command): metres travelled along the command's
  direction, mean over episodes;
* ``return``: the mean episode return of the task's full reward.

``evaluate`` can also run a skill on another class's instances and under another task's
command direction and reward (``env_class``, ``task``): how ``rsg eval choice`` compares the
skills a graph might choose for one intent on one class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.progress import track

from rsg.cluster import worker_pool
from rsg.skills.base import Policy
from rsg.skills.flight import (
    UPRIGHT_GRAVITY_Z,
    FlightCounter,
    along_and_left,
    per_jump,
    travelled,
)
from rsg.skills.library import SkillLibrary
from rsg.skills.rollout import (
    SETTLE_STEPS,
    act,
    course_sim,
    roll_change,
    skill_sim,
    standing,
    tracking_error,
)
from sim.constants import POLICY_DT_S
from sim.course import Segment, approach_course
from sim.state import roll_pitch
from sim.tasks import get_task
from sim.terrain import FLATNESS_M_PER_UNIT, get_env_class

STAIR_TEST_STEP_M = 0.10
STAIR_TEST_SLOPE_RAD = {"UpStairs": 0.3, "DownStairs": -0.25}  # treads of 33 and 39 cm


def evaluate(skill: Policy, episodes: int = 20, pushes: bool = False,
             env_class: str | None = None, task_name: str | None = None) -> dict:
    """The figures of one skill (see the module docstring) on instances of its own class
    doing its own task, or of ``env_class`` under ``task_name``."""
    task = get_task(task_name or skill.meta.task)
    cls = get_env_class(env_class or skill.meta.env_class)
    figures = {"id": skill.meta.id, "task": task.name, "env": cls.name, "episodes": episodes}
    per_episode = [_episode(skill, cls.sample(np.random.default_rng(k)), k, pushes, task.name)
                   for k in range(episodes)]
    falls = np.array([e["fell"] for e in per_episode])
    figures["falls"] = int(falls.sum())
    figures["return"] = float(np.mean([e["return"] for e in per_episode]))
    cmd = np.array([task.command[0], task.command[1], task.command[5]])
    if skill.meta.family == "locomotion":
        velocity = np.mean([e["velocity"] for e in per_episode], axis=0)
        if np.linalg.norm(cmd[:2]) > 0:
            figures["distance_ratio"] = float(np.mean([e["distance_ratio"] for e in per_episode]))
            figures["distance_m"] = float(np.mean([e["distance_m"] for e in per_episode]))
        figures["tracking_error"] = float(tracking_error(velocity, cmd))
    if (skill.meta.family == "locomotion" and cls.name in STAIR_TEST_SLOPE_RAD
            and cmd[0] > 0 and cmd[1] == 0 and cmd[2] == 0):
        steps = [stair_steps(skill, k, cls.name, task.name) for k in range(episodes)]
        figures["steps_10cm"] = float(np.mean(steps))
        figures["stairs_5_steps"] = int(sum(s >= 5 for s in steps))
    if skill.meta.family == "jump":
        figures["airborne_s"] = float(np.mean([e["airborne_s"] for e in per_episode]))
        figures["landed_upright"] = int(sum(e["upright"] and not e["fell"] for e in per_episode))
        if np.linalg.norm(cmd[:2]) > 0:
            jumps, along, left = (np.array([e[k] for e in per_episode])
                                  for k in ("jumps", "distance_m", "left_m"))
            travel, off_axis = per_jump(along, left, jumps)
            figures["jumps"] = float(jumps.mean())
            figures["travel_m"] = float(travel.mean())
            figures["off_axis_m"] = float(off_axis.mean())
            figures["travelled"] = int(travelled(along, left, jumps).sum())
    if skill.meta.family == "roll":
        figures["full_turns"] = int(sum(abs(e["roll_rad"]) >= 2 * np.pi for e in per_episode))
    if skill.meta.family == "standup":
        figures["reached_stand"] = int(sum(e["stood"] for e in per_episode))
    return figures


def _episode(skill: Policy, params, seed: int, pushes: bool, task_name: str) -> dict:
    """One seeded episode on one instance (the sim stepped directly: no auto-reset)."""
    task = get_task(task_name)
    sim = skill_sim(skill, params, 1, seed, pushes, task=task)
    st = sim.state
    start = st.base_pos[0].copy()
    total, fell, stood, velocity = 0.0, False, False, np.zeros(3)
    flights, steps = FlightCounter(1, POLICY_DT_S), 0
    roll = prev_roll = start_roll = float(roll_pitch(st.projected_gravity)[0, 0])
    for step in range(sim.config.max_steps):
        _, reward, terminated, truncated, _ = act(skill, sim)
        total += float(reward[0])
        if step >= SETTLE_STEPS:
            velocity += np.r_[st.base_lin_vel[0, :2], st.base_ang_vel[0, 2]]
            steps += 1
        flights.update(st.foot_contact)
        now = float(roll_pitch(st.projected_gravity)[0, 0])
        roll += roll_change(prev_roll, now)  # unwrapped
        prev_roll = now
        stood |= bool(standing(st)[0])
        if terminated[0] or truncated[0]:
            fell = bool(terminated[0])
            break
    cmd = np.array(task.command[:2])
    commanded = np.linalg.norm(cmd) * sim.config.max_steps * POLICY_DT_S
    along, left = (float(x) for x in along_and_left((st.base_pos[0] - start)[:2], cmd))
    return {"return": total, "fell": fell, "velocity": velocity / max(steps, 1),
            "distance_ratio": along / commanded if commanded > 0 else 0.0, "distance_m": along,
            "left_m": left, "jumps": int(flights.jumps[0]),
            "airborne_s": float(flights.longest_s[0]),
            "upright": bool(st.projected_gravity[0, 2] < UPRIGHT_GRAVITY_Z), "stood": stood,
            "roll_rad": roll - start_roll}


def stair_steps(skill: Policy, seed: int, env_class: str | None = None,
                task_name: str | None = None) -> float:
    """Steps of ``STAIR_TEST_STEP_M`` the skill climbs (or descends) in one 10 s episode from
    floor 1 m before a staircase of its class (or ``env_class``; until the end or a fall),
    doing its task (or ``task_name``)."""
    env_class = env_class or skill.meta.env_class
    course = approach_course(Segment(
        env_class=env_class, length_m=10.0, flatness=STAIR_TEST_STEP_M
        / FLATNESS_M_PER_UNIT["stairs"], slope_rad=STAIR_TEST_SLOPE_RAD[env_class]))
    sim = course_sim(course, get_task(task_name or skill.meta.task), 1, seed)
    skill.reset(1)
    z0 = float(sim.state.base_pos[0, 2])
    for _ in range(sim.config.max_steps):
        _, _, terminated, truncated, _ = act(skill, sim)
        if terminated[0] or truncated[0]:
            break
    return abs(float(sim.state.base_pos[0, 2]) - z0) / STAIR_TEST_STEP_M


def evaluate_in_worker(root: str, skill_id: str, episodes: int, pushes: bool = False,
                       env_class: str | None = None, task_name: str | None = None) -> dict:
    """``evaluate`` of a library's skill in a worker process (one torch thread)."""
    import torch

    torch.set_num_threads(1)
    return evaluate(SkillLibrary(root).load(skill_id), episodes, pushes, env_class, task_name)


def report(library: SkillLibrary, ids: list[str] | None = None, episodes: int = 20,
           pushes: bool = False, workers: int = 1, progress: bool = True,
           ray_address: str | None = None) -> list[dict]:
    """Figures of every skill (or of ``ids``), in order, over ``workers`` processes or on
    the Ray cluster at ``ray_address`` (``rsg.cluster.worker_pool``)."""
    ids = ids or library.ids
    if workers <= 1 and ray_address is None:
        return [evaluate(library.load(i), episodes, pushes) for i in track(
            ids, description="evaluating skills", transient=True, disable=not progress)]
    with worker_pool(workers, ray_address) as pool:
        jobs = [pool.submit(evaluate_in_worker, str(library.root), i, episodes, pushes)
                for i in ids]
        return [job.result() for job in track(jobs, description="evaluating skills",
                                              transient=True, disable=not progress)]


def heatmap(rows: list[dict], path: Path) -> None:
    """Return per task x environment class as an image."""
    from rsg.plots import pyplot, save_figure

    plt = pyplot()

    tasks = sorted({r["task"] for r in rows})
    envs = sorted({r["env"] for r in rows})
    grid = np.full((len(tasks), len(envs)), np.nan)
    for r in rows:
        grid[tasks.index(r["task"]), envs.index(r["env"])] = r["return"]
    fig, ax = plt.subplots(figsize=(1.0 + 0.7 * len(envs), 1.0 + 0.3 * len(tasks)))
    image = ax.imshow(grid, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(envs)), envs, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(tasks)), tasks, fontsize=7)
    fig.colorbar(image, ax=ax, label="episode return")
    ax.set_title("skill return per task and environment")
    fig.tight_layout()
    save_figure(fig, Path(path), dpi=120)
