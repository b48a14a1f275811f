"""The agent loop: perceive -> query the skill graph -> execute / compose / fine-tune ->
monitor and recover (the design card), on a course, one robot, real MuJoCo physics.

Every control step (50 Hz) the robot acts with the active skill. The first-person camera is
sent to the perception thread at ``perception_hz`` and whenever the robot enters a new
segment (while it is level and faces along the course: a tipped camera sees the sky, a
turned one the course's side or behind); the last answer is the environment query, a change
of class believed once two answers in a row agree. Each answer is used
``perception_latency_s`` of simulated time after its frame (so a seed gives one run), or as
soon as it is ready when that is None (for slow models). When the query's class or the
active intent changes the graph is asked, and its top score picks the mode: execute the top
skill, compose the top skills with BO (started from the scores' weights and from each skill
alone; cached per query), fine-tune (only when allowed; otherwise composition). A new skill
is blended in over ``blend_steps``. Skills that make no progress for ``stall_s`` (a
composite's parts together) are skipped for the next in the ranking until the terrain
changes past the place; a second stall at the same place backs off before the next skills
re-approach. A fall (``fall_cause``: trunk contact, flipped, tilted past ``FALL_TILT_RAD``, or
the trunk below ``FALL_HEIGHT_M``) is counted once and starts a recovery: the perceived
class's stand-up; when that has not stood the robot up (level for ``STOOD_HOLD_S``) in
``standup_s``, the stand-up of the class nearest the perceived terrain (``classes_near``),
then a roll onto another side, then a third class's stand-up (``RECOVERY_PLAN``); once all
have failed the recovery gives up (``recovery_failed``) and the run ends. While the intent
is a roll or a stand-up, lying is not a fall; "roll over" ends after one full turn. A hold
("stand still", or a stand-up asked of a standing robot) holds the default pose
(``agent.hold``) without asking the graph. Walking
skills hold the course heading (while the intent goes straight, their yaw command is the
heading controller's, towards the centre line, and their sideways speed the intent's).
Decisions go to ``decisions.jsonl``; the chase camera, with the active skill, mode and score
drawn on it, to ``run.mp4``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from agent.hold import HoldPose
from agent.intents import TaskIntent
from agent.perception_worker import PerceptionWorker
from agent.profiles import intent_profile
from perception.models import TerrainModel
from rsg.adapt.composite import CompositePolicy
from rsg.adapt.realize import PolicyRealizer, RealizeConfig
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.inference import Inference, Thresholds, env_scores
from rsg.graph.trained import TrainedGraph
from rsg.skills.collect import skill_id
from rsg.skills.library import SkillLibrary
from rsg.skills.rollout import roll_change, standing
from sim.cameras import camera_frame
from sim.constants import HIP_OFFSET_X_M, POLICY_DT_S
from sim.core import SimConfig
from sim.course import Course
from sim.env import QuadrupedEnv
from sim.files import atomic_path, write_json
from sim.state import roll_pitch
from sim.tasks import get_task
from sim.terrain import ANCHOR_ENV, ENV_CLASSES
from sim.video import VideoWriter, overlay

FALL_HEIGHT_M = 0.12
FALL_TILT_RAD = 1.05  # 60 deg; climbing stairs the trunk pitches up to about 40 deg
# stood up: the trunk level and this high above the ground under it, for ``STOOD_HOLD_S``
# (a stand-up on 10 cm pebbles stands at 0.21-0.22 m; one still under way passes through)
UPRIGHT_HEIGHT_M = 0.18
STOOD_HOLD_S = 0.5
GOAL_MARGIN_M = 0.5
HEADING_GAIN, LATERAL_GAIN, MAX_HEADING_RAD, MAX_YAW_CORRECTION = 1.5, 0.6, 0.4, 0.8
HANDOVER_M = 2 * HIP_OFFSET_X_M + 0.1  # hip spacing and a margin: until the hind feet are past
KNOCK_ROLL_RAD = 1.7  # knocked onto its side
PERCEIVE_MAX_YAW_RAD = 0.6  # turned further, the camera sees the course's side or behind
# a recovery's attempts: (task, which class's skill: 0 the perceived class's, 1 the next in
# ``Agent.classes_near``...), each for ``standup_s`` (a roll for ``ROLL_RECOVERY_S``, about half
# a turn: it lands on another side). On Grass and Pebble at friction 0.06 and flatness 15 its
# own stand-up gets 6 of 12 robots up from their backs, Ice Surface's and Grassland's 11.
RECOVERY_PLAN = (("Standup", 0), ("Standup", 1), ("Roll", 0), ("Standup", 2))
ROLL_RECOVERY_S = 1.5
STALL_PLACE_M = 0.5  # a stall this close to an earlier one is a stall at the same place
BACK_OFF_S = 1.5  # a repeated stall backs off this long before it re-approaches


@dataclass(frozen=True)
class AgentConfig:
    perception_hz: float = 2.0
    perception_latency_s: float | None = 0.2  # None: answers used when ready (wall time)
    blend_steps: int = 10
    k: int = 3
    compose_evaluations: int = 12
    compose_episode_s: float = 2.0
    allow_finetune: bool = False
    stall_s: float = 4.0
    stall_progress_m: float = 0.15
    standup_s: float = 5.0
    max_sim_s: float = 180.0  # three simulated minutes, about 100 s of wall time here
    pushes: bool = True
    video: bool = True
    video_fps: float = 12.5  # a frame every 4 control steps
    video_shadows: bool = False  # a CPU renders the chase camera 3 times faster without
    video_size: tuple[int, int] = (480, 270)
    thresholds: Thresholds = field(default_factory=Thresholds)


@dataclass
class _Active:
    """The skill in control and the one being blended out."""

    policy: torch.nn.Module
    name: str
    mode: str
    score: float
    parts: tuple[str, ...] = ()  # the library skills acting (a composite's top k)
    previous: torch.nn.Module | None = None
    blend: int = 0


@dataclass
class _Run:
    """What one run keeps between control steps: the plan, the perceived terrain, the skill
    in control, recovery and progress bookkeeping, the decision log."""

    intents: list[TaskIntent]
    until_end: bool
    env_query: EnvQuery
    index: int = 0
    intent_start_t: float = 0.0
    intent_start_x: float = 0.0
    active: _Active | None = None
    asked_for: str | None = None
    skip: set[str] = field(default_factory=set)  # skills that stalled (this intent, this terrain)
    progress: list[tuple[float, float]] = field(default_factory=list)  # (t, x) recent
    stall_places: list[float] = field(default_factory=list)  # x of each stall
    keep_skips_to_x: float = -math.inf  # stalled skills stay skipped until past this x
    backing_until: float = -1.0
    recovering_until: float = -1.0
    attempt: int = -1  # the recovery attempt under way (``RECOVERY_PLAN``), -1: none
    attempt_start_t: float = 0.0
    upright_since: float | None = None  # since when the robot has been level and standing
    roll_turned_rad: float = 0.0  # the trunk's roll summed over the steps of roll intents
    intent_roll_rad: float = 0.0  # ... of the active intent: a roll is done after a full turn
    last_roll_rad: float | None = None  # the last step's, while a roll is the intent
    falls: int = 0
    falls_per_class: dict[str, int] = field(default_factory=dict)  # by the segment fallen on
    recoveries: int = 0
    recovery_failed: int = 0
    skills_used: list[str] = field(default_factory=list)
    modes_used: list[str] = field(default_factory=list)
    log: list[dict] = field(default_factory=list)

    candidate: EnvQuery | None = None  # a new class seen once, waiting for a second look
    handover: tuple[EnvQuery, float] | None = None  # a believed class and the x it takes over
    answers_seen: int = 0

    @property
    def intent(self) -> TaskIntent:
        return self.intents[self.index]

    def perceived(self, answer: EnvQuery | None, count: int, x: float) -> None:
        """Take a new perception answer at trunk position ``x``; a change of class is believed
        only when two answers in a row agree on it (one odd frame, e.g. of the course's edge,
        is ignored). A change to less steep ground (smaller ``|slope_rad|``: the top of
        stairs or a slope) is handed over only ``HANDOVER_M`` further on, once the hind legs
        have left the steep part too; a change to steeper ground at once, so the front legs
        meet it with its skill. On new terrain, skills that stalled on the last one get
        another chance."""
        if answer is not None and count != self.answers_seen:
            self.answers_seen = count
            if answer.env_class == self.env_query.env_class:
                self.env_query, self.candidate, self.handover = answer, None, None
            elif self.candidate is not None and self.candidate.env_class == answer.env_class:
                steeper = abs(answer.slope_rad) >= abs(self.env_query.slope_rad) - 1e-9
                at = x if steeper else (self.handover[1] if self.handover else x + HANDOVER_M)
                self.handover = (answer, at)
            else:
                self.candidate = answer
        if self.handover is not None and x >= self.handover[1]:
            self.env_query, self.candidate, self.handover = self.handover[0], None, None
            if x >= self.keep_skips_to_x:
                self.skip = set()

    def track_roll(self, roll_rad: float | None) -> None:
        """Sum the trunk's roll while a roll is the intent (``roll_rad``; None otherwise)."""
        if roll_rad is not None and self.last_roll_rad is not None:
            turned = float(roll_change(self.last_roll_rad, roll_rad))
            self.roll_turned_rad += turned
            self.intent_roll_rad += turned
        self.last_roll_rad = roll_rad

    def key(self) -> str:
        """What a graph answer depends on: the perceived class, the intent, the skips."""
        return json.dumps([self.env_query.env_class, self.index, sorted(self.skip)])

    def advance(self, t: float, x: float) -> bool:
        """Move to the next intent when this one is done (a roll without a duration after one
        full turn, within its default duration); True when the plan is finished."""
        if self.until_end and self.index == len(self.intents) - 1:
            return False
        intent = self.intent
        if intent.task == "Roll" and intent.duration_s is None:  # "roll over": one full turn
            done = (abs(self.intent_roll_rad) >= 2 * math.pi
                    or t - self.intent_start_t >= intent.seconds())
        elif intent.distance_m is None and intent.until_env is None:
            done = t - self.intent_start_t >= intent.seconds()
        else:
            done = (abs(x - self.intent_start_x) >= (intent.distance_m or math.inf)
                    or self.env_query.env_class == intent.until_env)
        if not done:
            return False
        if self.index == len(self.intents) - 1:
            return True
        self.index, self.intent_start_t, self.intent_start_x = self.index + 1, t, x
        self.intent_roll_rad = 0.0
        self.skip = set()
        return False


def _knock_over(env: QuadrupedEnv) -> None:
    """Put the robot on its side (rolled ``KNOCK_ROLL_RAD`` about its heading), a little
    above the ground, at rest: a large push's outcome, the same every time."""
    import mujoco

    yaw = _yaw(env.data.qpos[3:7])
    half_yaw, half_roll = yaw / 2, KNOCK_ROLL_RAD / 2
    q_yaw = np.array([math.cos(half_yaw), 0.0, 0.0, math.sin(half_yaw)])
    q_roll = np.array([math.cos(half_roll), math.sin(half_roll), 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, q_yaw, q_roll)
    env.data.qpos[3:7] = quat
    env.data.qpos[2] += 0.05
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.sim.models[0], env.data)


def steered_command(base: torch.Tensor, intent_command: tuple[float, float, float],
                    heading_error_rad: float) -> torch.Tensor:
    """A walking skill's command [..., 3] (vx, vy, yaw rate) under the agent's steering.

    While the intent walks straight ahead (vx > 0, no turn), a skill that walks forward
    takes the intent's sideways speed, the yaw rate ``HEADING_GAIN * error`` (clipped to
    ``MAX_YAW_CORRECTION``) and its own forward speed times ``max(cos(error), 0)``: a
    Forward Right skill inferred for a straight walk walks straight, and a robot that stood
    up facing away turns on the spot before it walks on. Otherwise the skill's own command
    is kept.
    """
    vx, vy, yaw_rate = intent_command
    command = base.clone()
    if vx > 0.0 and abs(yaw_rate) < 1e-6 and float(base[..., 0].min()) > 0.0:
        command[..., 0] = base[..., 0] * max(math.cos(heading_error_rad), 0.0)
        command[..., 1] = vy
        command[..., 2] = float(np.clip(HEADING_GAIN * heading_error_rad,
                                        -MAX_YAW_CORRECTION, MAX_YAW_CORRECTION))
    return command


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


def _upright(env: QuadrupedEnv) -> bool:
    """On its legs: ``rollout.standing`` with the trunk above ``UPRIGHT_HEIGHT_M``."""
    return bool(standing(env.sim.state, UPRIGHT_HEIGHT_M)[0])


def _lying_allowed(intent: TaskIntent) -> bool:
    """Whether the intent's task is one where lying on the ground is not a fall."""
    return intent.task is not None and get_task(intent.task).lying_allowed


def _yaw(quat: np.ndarray) -> float:
    w, x, y, z = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class Agent:
    """Runs intents on a course (see the module docstring)."""

    def __init__(self, graph: TrainedGraph, library: SkillLibrary, terrain: TerrainModel,
                 config: AgentConfig = AgentConfig(), fallback: TerrainModel | None = None):
        self.graph, self.library, self.terrain = graph, library, terrain
        self.config, self.fallback = config, fallback
        self.realizer = PolicyRealizer(library, RealizeConfig(
            k=config.k, compose_evaluations=config.compose_evaluations,
            compose_episode_s=config.compose_episode_s, allow_finetune=config.allow_finetune,
            thresholds=config.thresholds))
        self._base_commands: dict[int, torch.Tensor] = {}  # gait skills' own commands
        self._hold = HoldPose()

    def classes_near(self, env: EnvQuery) -> list[str]:
        """Every class, the perceived one first, then by how well the graph's skills of each
        match ``env`` (the largest S_env among them); classes the graph has no skill of come
        last, the anchor first among them."""
        s_env = env_scores(self.graph.ranker(), env)
        best: dict[str, float] = {}
        for info, score in zip(self.graph.ranker().skills, s_env, strict=True):
            best[info.env_class] = max(best.get(info.env_class, -math.inf), float(score))
        order = sorted(dict.fromkeys((ANCHOR_ENV, *ENV_CLASSES)),
                       key=lambda c: -best.get(c, -math.inf))  # stable: ties keep the table's
        return [env.env_class, *(c for c in order if c != env.env_class)]

    def _class_skill(self, task: str, env: EnvQuery, rank: int = 0) -> torch.nn.Module | None:
        """The library's skill of ``task`` of the ``rank``-th class of ``classes_near(env)``
        that has one (counting round when fewer have), or None when none has."""
        ids = set(self.library.ids)
        have = [skill_id(task, c) for c in self.classes_near(env) if skill_id(task, c) in ids]
        return self.realizer.skill(have[rank % len(have)]) if have else None

    def _recovery_skill(self, attempt: int, env: EnvQuery) -> torch.nn.Module:
        """The skill of recovery attempt ``attempt`` (``RECOVERY_PLAN``) on the perceived
        ``env``; a library without rolls rolls with a stand-up."""
        task, rank = RECOVERY_PLAN[attempt]
        skill = self._class_skill(task, env, rank) or self._class_skill("Standup", env, rank)
        if skill is None:
            raise ValueError("the library has no stand-up skill to recover with")
        return skill

    def _choose(self, inference: Inference, env: EnvQuery, intent: TaskIntent,
                profile: TaskQuery, skip: set[str]) -> _Active:
        """The skill (or composite) to act for an inference, skipping stalled skills."""
        purpose = json.dumps([intent.task, intent.command])
        chosen = self.realizer.realize(inference, env, profile, purpose, skip)
        return _Active(chosen.policy, chosen.name, chosen.mode, chosen.score, chosen.parts)

    def run(self, intents: list[TaskIntent], course: Course, seed: int = 0,
            out: Path | None = None, knock_at_s: float | None = None,
            until_end: bool = False) -> dict:
        """Run ``intents`` in order on ``course`` (``until_end``: the last one repeats until
        the course's end is reached); returns the summary, writing the log and video to
        ``out``. ``knock_at_s``: at that time the robot is knocked over, to see it recover."""
        if not intents:
            raise ValueError("nothing to run: no intents")
        cfg = self.config
        start_wall = time.perf_counter()
        width, height = cfg.video_size
        env = QuadrupedEnv(config=SimConfig(pushes=cfg.pushes, episode_length_s=cfg.max_sim_s
                                            + 10.0), width=width, height=height)
        env.reset(seed=seed, options={"course": course})
        latency = cfg.perception_latency_s
        worker = PerceptionWorker(self.terrain, self.fallback, None if latency is None
                                  else round(latency / POLICY_DT_S))
        frame_every = max(1, round(1.0 / (cfg.video_fps * POLICY_DT_S)))
        video = (VideoWriter(out / "run.mp4", 1.0 / (frame_every * POLICY_DT_S))  # real time
                 if out and cfg.video else None)
        perceive_every = (max(1, round(1.0 / (cfg.perception_hz * POLICY_DT_S)))
                          if cfg.perception_hz > 0 else None)  # None: the first frame only
        try:
            worker.submit([camera_frame(env)])
            first = worker.wait_first()
            if first is None:
                raise RuntimeError("perception gave no first answer")
            first_action_wall_s = time.perf_counter() - start_wall
            run = _Run(intents, until_end, first, intent_start_x=float(env.data.qpos[0]))
            last_segment = -1
            obs = env.sim.obs[0].astype(np.float32)
            for step in range(round(cfg.max_sim_s / POLICY_DT_S)):
                t, x, y = step * POLICY_DT_S, float(env.data.qpos[0]), float(env.data.qpos[1])
                segment = int(env.world.terrain.segment_index(x))
                # the camera shows the course ahead only while level and facing along it
                sees_ahead = (env.sim.state.projected_gravity[0, 2] < -0.9
                              and abs(_yaw(env.data.qpos[3:7])) < PERCEIVE_MAX_YAW_RAD)
                due = perceive_every is not None and (step % perceive_every == 0
                                                      or segment != last_segment)
                if sees_ahead and due:
                    worker.submit([camera_frame(env)], step)
                last_segment = segment
                run.perceived(worker.latest(step), worker.answers, x)
                if x >= course.length_m - GOAL_MARGIN_M or run.advance(t, x):
                    break
                if abs(y) > course.width_m / 2:  # off the side: it falls, with no ground
                    run.log.append({"t_s": round(t, 2), "event": "off_course", "x_m": round(x, 2),
                                    "y_m": round(y, 2)})
                    break
                here = course.segments[segment].env_class
                self._watch_falls(run, env, t, x, here)
                run.track_roll(float(roll_pitch(env.sim.state.projected_gravity)[0, 0])
                               if run.intent.task == "Roll" else None)
                if run.recovery_failed:
                    break
                if run.active is not None and run.active.mode == "back_off" and (
                        t >= run.backing_until):  # backed off: the next skills re-approach
                    run.active, run.asked_for, run.progress = None, None, [(t, x)]
                if run.active is None or (run.active.mode not in ("recover", "back_off")
                                          and run.asked_for != run.key()):
                    self._ask(run, t, x, here, standing=_upright(env))
                self._watch_stall(run, t, x)
                self._hold_heading(run.active.policy, env, y, run.intent)
                obs, *_ = env.step(self._act(run.active, obs))
                if knock_at_s is not None and abs(t - knock_at_s) < POLICY_DT_S / 2:
                    _knock_over(env)
                    run.log.append({"t_s": round(t, 2), "event": "knock", "x_m": round(x, 2)})
                if video is not None and step % frame_every == 0:
                    video.write(overlay(env.render_camera(shadows=cfg.video_shadows), [
                        f"t {t:5.1f} s  x {x:5.1f}/{course.length_m:.1f} m  {here}",
                        f"{run.active.mode}: {run.active.name}  S {run.active.score:.2f}",
                        f"perceived {run.env_query.env_class} ({run.env_query.source})"]))
            end_height_m = float(env.sim.state.base_height[0])
        finally:
            worker.close()
            if video is not None:
                video.close()
            env.close()
        x_end = float(env.data.qpos[0])
        summary = {"completed": x_end >= course.length_m - GOAL_MARGIN_M,
                   "distance_m": round(x_end - course.spawn_x_m, 2),
                   "course_length_m": course.length_m, "falls": run.falls,
                   "falls_per_class": run.falls_per_class, "recoveries": run.recoveries,
                   "recovery_failed": run.recovery_failed, "stalls": len(run.stall_places),
                   "wall_s": round(time.perf_counter() - start_wall, 1),
                   "first_action_wall_s": round(first_action_wall_s, 2),
                   "sim_s": round(step * POLICY_DT_S, 2), "skills_used": run.skills_used,
                   "modes_used": sorted(set(run.modes_used)),
                   "perception_answers": worker.answers,
                   "perception_failures": len(worker.failures),
                   "end_height_m": round(end_height_m, 3),
                   "roll_turned_rad": round(run.roll_turned_rad, 2)}
        if out is not None:
            with atomic_path(out / "decisions.jsonl") as tmp:
                tmp.write_text("".join(json.dumps(r) + "\n" for r in run.log))
            write_json(out / "summary.json", summary)
        return summary

    def _watch_falls(self, run: _Run, env: QuadrupedEnv, t: float, x: float,
                     here: str) -> None:
        """Count a fall once and start its recovery; end the recovery once upright, or move
        on to the next attempt (``RECOVERY_PLAN``) when one times out, or give up. While the
        intent is a roll or a stand-up, lying is what was asked for: no fall is counted until
        the next intent, which catches a robot still down."""
        cause = fall_cause(env)
        if run.attempt < 0:
            if cause is not None and not _lying_allowed(run.intent):
                run.falls += 1
                run.falls_per_class[here] = run.falls_per_class.get(here, 0) + 1
                self._start_recovery(run, 0, t, {"event": "fall", "cause": cause,
                                                 "x_m": round(x, 2), "segment": here,
                                                 "y_m": round(float(env.data.qpos[1]), 2)})
            return
        state = env.sim.state
        upright = _upright(env)
        if not upright:
            run.upright_since = None
        elif run.upright_since is None:
            run.upright_since = t
        timed_out = t >= run.recovering_until
        stood = (upright and t - run.upright_since >= STOOD_HOLD_S
                 and t > run.attempt_start_t + 2.0)
        on_legs = cause is None and state.base_height[0] > UPRIGHT_HEIGHT_M  # tilted: stairs
        if stood or (timed_out and on_legs and run.active.policy.meta.task != "Roll"):
            run.recoveries += 1
            run.log.append({"t_s": round(t, 2), "x_m": round(x, 2), "event": "recovered",
                            "y_m": round(float(env.data.qpos[1]), 2),
                            "attempts": run.attempt + 1})
            run.active, run.asked_for, run.recovering_until, run.attempt = None, None, t, -1
            run.progress = [(t, x)]
        elif timed_out and run.attempt + 1 < len(RECOVERY_PLAN):
            self._start_recovery(run, run.attempt + 1, t, {
                "event": "recovery_retry", "x_m": round(x, 2),
                "y_m": round(float(env.data.qpos[1]), 2)})
        elif timed_out:
            run.recovery_failed += 1
            run.log.append({"t_s": round(t, 2), "x_m": round(x, 2), "event": "recovery_failed",
                            "attempts": len(RECOVERY_PLAN)})

    def _start_recovery(self, run: _Run, attempt: int, t: float, event: dict) -> None:
        """Recovery attempt ``attempt`` takes control; ``event`` is logged with its skill."""
        skill = self._recovery_skill(attempt, run.env_query)
        skill.reset(1)
        run.active = _Active(skill, skill.meta.id, "recover", 1.0)
        run.attempt, run.attempt_start_t, run.asked_for = attempt, t, None
        run.upright_since = None
        run.recovering_until = t + (ROLL_RECOVERY_S if skill.meta.task == "Roll"
                                    else self.config.standup_s)
        run.log.append({"t_s": round(t, 2), **event, "skill": skill.meta.id,
                        "mode": "recover", "attempt": attempt})

    def _ask(self, run: _Run, t: float, x: float, here: str, standing: bool) -> None:
        """Query the graph for the active intent and the perceived terrain; switch skills. A
        hold (or a stand-up asked of a robot ``standing`` already) holds the pose instead."""
        cfg = self.config
        if run.intent.hold or (run.intent.task == "Standup" and standing):
            self._switch(run, _Active(self._hold, HoldPose.name, "hold", 1.0), t, x)
            run.asked_for = run.key()
            run.log.append({"t_s": round(t, 2), "event": "hold", "x_m": round(x, 2),
                            "intent": run.intent.task or run.intent.text})
            return
        profile = intent_profile(run.intent, self.graph.contexts,
                                 env_scores(self.graph.ranker(), run.env_query))
        inference = self.graph.infer(run.env_query, profile, k=max(cfg.k, 5),
                                     thresholds=cfg.thresholds)
        chosen = self._choose(inference, run.env_query, run.intent, profile, run.skip)
        run.asked_for = run.key()
        self._switch(run, chosen, t, x)
        run.log.append({"t_s": round(t, 2), "event": "query", "x_m": round(x, 2),
                        "segment": here, "query": run.env_query.model_dump(mode="json"),
                        "intent": run.intent.task or run.intent.text,
                        "top3": [r.model_dump() for r in inference.ranked[:3]],
                        "skill": chosen.name, "parts": list(chosen.parts), "mode": chosen.mode,
                        **self._weights(chosen)})

    def _switch(self, run: _Run, chosen: _Active, t: float, x: float) -> None:
        """``chosen`` takes control (blended in) unless it is already in control."""
        if run.active is None or chosen.name != run.active.name:
            chosen.policy.reset(1)
            if run.active is not None:
                chosen.previous, chosen.blend = run.active.policy, self.config.blend_steps
            run.active = chosen
            run.skills_used.append(chosen.name)
            run.modes_used.append(chosen.mode)
            run.progress = [(t, x)]

    @staticmethod
    def _weights(active: _Active) -> dict:
        """A composite's weights over its parts, for the log (nothing for a single skill)."""
        if not isinstance(active.policy, CompositePolicy):
            return {}
        weights, _ = active.policy.weights_and_bias()
        return {"weights": [round(float(w), 3) for w in weights.detach().reshape(-1)]}

    def _watch_stall(self, run: _Run, t: float, x: float) -> None:
        """Skills that move less than ``stall_progress_m`` in ``stall_s`` while a moving
        intent is active (a composite's parts with it) are skipped from then on: the next
        query takes the next-ranked ones. They stay skipped, whatever perception says, until
        the robot is ``STALL_PLACE_M`` past the place (new terrain seen from a stall is often
        the same obstacle read another way). A stall within ``STALL_PLACE_M`` of an earlier
        one backs off first: the perceived class's Backward Walking for ``BACK_OFF_S``, then
        the next-ranked skills re-approach."""
        cfg = self.config
        if run.active.mode == "back_off":
            return
        run.progress.append((t, x))
        while run.progress and run.progress[0][0] < t - cfg.stall_s:
            run.progress.pop(0)
        moving = abs(run.intent.command[0]) + abs(run.intent.command[1]) > 0.05
        t0, x0 = run.progress[0]
        if (moving and run.active.mode != "recover" and t - t0 >= cfg.stall_s - 0.1
                and abs(x - x0) < cfg.stall_progress_m):
            again = any(abs(x - place) < STALL_PLACE_M for place in run.stall_places)
            run.stall_places.append(x)
            run.skip.update(run.active.parts)
            run.keep_skips_to_x = max(run.keep_skips_to_x, x + STALL_PLACE_M)
            run.progress = [(t, x)]  # a full window for whatever comes next
            run.log.append({"t_s": round(t, 2), "event": "stall", "skill": run.active.name,
                            "parts": list(run.active.parts), "x_m": round(x, 2),
                            "again": again})
            run.asked_for = None
            back = self._class_skill("Backward Walking", run.env_query)
            if again and back is not None and run.intent.command[0] > 0:
                back.reset(1)
                run.active = _Active(back, back.meta.id, "back_off", 1.0,
                                     previous=run.active.policy, blend=cfg.blend_steps)
                run.backing_until = t + BACK_OFF_S
                run.log.append({"t_s": round(t, 2), "event": "back_off", "skill": back.meta.id,
                                "x_m": round(x, 2)})

    def _hold_heading(self, policy: torch.nn.Module, env: QuadrupedEnv, y: float,
                      intent: TaskIntent) -> None:
        """Steer walking skills (a composite's parts too) back to the course's heading and
        centre line with ``steered_command``."""
        target = float(np.clip(-LATERAL_GAIN * y, -MAX_HEADING_RAD, MAX_HEADING_RAD))
        error = math.remainder(target - _yaw(env.data.qpos[3:7]), 2 * math.pi)
        for part in getattr(policy, "skills", [policy]):
            command = getattr(part, "command", None)
            if command is None:
                continue
            base = self._base_commands.setdefault(id(part), command.clone())
            command.copy_(steered_command(base, intent.command, error))

    def _act(self, active: _Active, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            o = torch.from_numpy(obs[None])
            action = active.policy(o)[0]
            if active.previous is not None and active.blend > 0:
                old = active.previous(o)[0]
                alpha = 1.0 - active.blend / (self.config.blend_steps + 1)
                action = alpha * action + (1 - alpha) * old
                active.blend -= 1
        return action[0].numpy().astype(np.float32)
