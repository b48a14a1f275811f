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
re-approach (``RunState.stalled``). A fall (``agent.falls``: trunk contact, flipped, tilted
past ``FALL_TILT_RAD``, or the trunk below ``FALL_HEIGHT_M``) is counted once and starts a
recovery: the perceived class's stand-up; when that has not stood the robot up (level for
``STOOD_HOLD_S``) in ``standup_s``, the stand-up of the class nearest the perceived terrain
(``classes_near``), then a roll onto another side, then a third class's stand-up
(``RECOVERY_PLAN``); once all have failed the recovery gives up (``recovery_failed``) and
the run ends. While the intent is a roll or a stand-up, lying is not a fall; "roll over"
ends after one full turn. A hold ("stand still", or a stand-up asked of a standing robot)
holds the default pose (``rsg.skills.hold``) without asking the graph. Walking skills hold the
course heading (while the intent goes straight, their yaw command is the heading
controller's, towards the centre line, and their sideways speed the intent's:
``agent.steering``). The composites a run tuned and that moved the robot without failing
are its ``learned`` (``agent.learning``), for the caller to save. Decisions go to
``decisions.jsonl``; the chase camera, with the active skill, mode and score, to ``run.mp4``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from agent.falls import RECOVERY_PLAN, Recovery, knock_over, upright
from agent.intents import TaskIntent
from agent.perception_worker import PerceptionWorker
from agent.profiles import intent_profile
from agent.progress import StatusSink
from agent.run_state import ActiveSkill, RunState
from agent.steering import heading_error_rad, steered_command, yaw_rad
from perception.models import TerrainModel
from rsg.adapt.learned import Learned
from rsg.adapt.realize import PolicyRealizer, RealizeConfig
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.inference import Inference, Thresholds, env_scores
from rsg.graph.trained import TrainedGraph
from rsg.skills.base import Policy
from rsg.skills.collect import skill_id
from rsg.skills.hold import HoldPose
from rsg.skills.library import SkillLibrary
from sim.cameras import camera_frame
from sim.constants import POLICY_DT_S
from sim.core import SimConfig
from sim.course import Course
from sim.env import QuadrupedEnv
from sim.files import atomic_path, write_json
from sim.state import roll_pitch
from sim.terrain import ANCHOR_ENV, ENV_CLASSES
from sim.video import VideoWriter, overlay

GOAL_MARGIN_M = 0.5
PERCEIVE_MAX_YAW_RAD = 0.6  # turned further, the camera sees the course's side or behind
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
    thresholds: Thresholds | None = None  # None: the graph's calibrated ones


class Agent:
    """Runs intents on a course (see the module docstring)."""

    def __init__(self, graph: TrainedGraph, library: SkillLibrary, terrain: TerrainModel,
                 config: AgentConfig = AgentConfig(), fallback: TerrainModel | None = None):
        self.graph, self.library, self.terrain = graph, library, terrain
        self.config, self.fallback = config, fallback
        self.realizer = PolicyRealizer(library, RealizeConfig(
            k=config.k, compose_evaluations=config.compose_evaluations,
            compose_episode_s=config.compose_episode_s, allow_finetune=config.allow_finetune,
            thresholds=config.thresholds or graph.thresholds))
        self._base_commands: dict[int, torch.Tensor] = {}  # gait skills' own commands
        self._hold = HoldPose()
        self.recovery = Recovery(self._recovery_skill, config.standup_s)
        self.learned: list[Learned] = []  # the last run's composites worth keeping
        self.frame_every = max(1, round(1.0 / (config.video_fps * POLICY_DT_S)))  # steps/frame

    def classes_near(self, env: EnvQuery) -> list[str]:
        """Every class, the perceived one first (when ``env`` names one), then by how well the
        graph's skills of each match ``env`` (the largest S_env among them); classes the graph
        has no skill of come last, the anchor first among them."""
        s_env = env_scores(self.graph.ranker(), env)
        best: dict[str, float] = {}
        for info, score in zip(self.graph.ranker().skills, s_env, strict=True):
            best[info.env_class] = max(best.get(info.env_class, -math.inf), float(score))
        order = sorted(dict.fromkeys((ANCHOR_ENV, *ENV_CLASSES)),
                       key=lambda c: -best.get(c, -math.inf))  # stable: ties keep the table's
        first = [] if env.env_class is None else [env.env_class]
        return [*first, *(c for c in order if c != env.env_class)]

    def _class_skill(self, task: str, env: EnvQuery, rank: int = 0) -> Policy | None:
        """The library's skill of ``task`` of the ``rank``-th class of ``classes_near(env)``
        that has one (counting round when fewer have), or None when none has."""
        ids = set(self.library.ids)
        have = [skill_id(task, c) for c in self.classes_near(env) if skill_id(task, c) in ids]
        return self.realizer.skill(have[rank % len(have)]) if have else None

    def _recovery_skill(self, attempt: int, env: EnvQuery) -> Policy:
        """The skill of recovery attempt ``attempt`` (``RECOVERY_PLAN``) on the perceived
        ``env``; a library without rolls rolls with a stand-up."""
        task, rank = RECOVERY_PLAN[attempt]
        skill = self._class_skill(task, env, rank) or self._class_skill("Standup", env, rank)
        if skill is None:
            raise ValueError("the library has no stand-up skill to recover with")
        return skill

    def _choose(self, inference: Inference, env: EnvQuery, intent: TaskIntent,
                profile: TaskQuery, skip: set[str]) -> ActiveSkill:
        """The skill (or composite) to act for an inference, skipping stalled skills."""
        purpose = json.dumps([intent.task, intent.command])
        chosen = self.realizer.realize(inference, env, profile, purpose, skip, intent.table_task)
        return ActiveSkill(chosen.policy, chosen.name, chosen.mode, chosen.score, chosen.parts)

    def run(self, intents: list[TaskIntent], course: Course, seed: int = 0,
            out: Path | None = None, knock_at_s: float | None = None, until_end: bool = False,
            progress: StatusSink | None = None) -> dict:
        """Run ``intents`` in order on ``course`` (``until_end``: the last one repeats until
        the course's end is reached); returns the summary, writing the log and video to
        ``out``. ``knock_at_s``: at that time the robot is knocked over, to see it recover.
        ``progress`` is told every control step's ``RunStatus`` (the command line's status)."""
        if not intents:
            raise ValueError("nothing to run: no intents")
        cfg = self.config
        start_wall = time.perf_counter()
        composed_before, compose_s = self.realizer.n_composed, self.realizer.compose_wall_s
        width, height = cfg.video_size
        env = QuadrupedEnv(config=SimConfig(pushes=cfg.pushes, episode_length_s=cfg.max_sim_s
                                            + 10.0), width=width, height=height)
        env.reset(seed=seed, options={"course": course})
        latency = cfg.perception_latency_s
        worker = PerceptionWorker(self.terrain, self.fallback, None if latency is None
                                  else round(latency / POLICY_DT_S))
        video = (VideoWriter(out / "run.mp4", 1.0 / (self.frame_every * POLICY_DT_S))
                 if out and cfg.video else None)  # real time
        try:
            worker.submit([camera_frame(env)])
            first = worker.wait_first()
            if first is None:
                raise RuntimeError("perception gave no first answer")
            first_action_wall_s = time.perf_counter() - start_wall
            run = RunState(intents, until_end, first, intent_start_x=float(env.data.qpos[0]),
                           on_status=progress)
            step = self._drive(run, env, course, worker, video, knock_at_s)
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
                   "roll_turned_rad": round(run.roll_turned_rad, 2),
                   "composed": [list(c) for c in self.realizer.composed[composed_before:]],
                   "compose_wall_s": round(self.realizer.compose_wall_s - compose_s, 1)}
        self.learned = run.tally.learned()
        if out is not None:
            with atomic_path(out / "decisions.jsonl") as tmp:
                tmp.write_text("".join(json.dumps(r) + "\n" for r in run.log))
            write_json(out / "summary.json", summary)
        return summary

    def _drive(self, run: RunState, env: QuadrupedEnv, course: Course,
               worker: PerceptionWorker, video: VideoWriter | None,
               knock_at_s: float | None) -> int:
        """Control steps until the course's or the plan's end, the robot leaving the course
        or a recovery failing, or ``max_sim_s``; returns the last step."""
        cfg = self.config
        perceive_every = (max(1, round(1.0 / (cfg.perception_hz * POLICY_DT_S)))
                          if cfg.perception_hz > 0 else None)  # None: the first frame only
        last_segment = -1
        obs = env.sim.obs[0].astype(np.float32)
        for step in range(round(cfg.max_sim_s / POLICY_DT_S)):
            t, x, y = step * POLICY_DT_S, float(env.data.qpos[0]), float(env.data.qpos[1])
            segment = int(env.world.terrain.segment_index(x))
            # the camera shows the course ahead only while level and facing along it
            sees_ahead = (env.sim.state.projected_gravity[0, 2] < -0.9
                          and abs(yaw_rad(env.data.qpos[3:7])) < PERCEIVE_MAX_YAW_RAD)
            due = perceive_every is not None and (step % perceive_every == 0
                                                  or segment != last_segment)
            if sees_ahead and due:
                worker.submit([camera_frame(env)], step)
            last_segment = segment
            run.perceived(worker.latest(step), worker.answers, x)
            if x >= course.length_m - GOAL_MARGIN_M or run.advance(t, x):
                break
            if abs(y) > course.width_m / 2:  # off the side: it falls, with no ground
                run.tally.failed(getattr(run.active, "policy", None))
                run.log.append({"t_s": round(t, 2), "event": "off_course", "x_m": round(x, 2),
                                "y_m": round(y, 2)})
                break
            here = course.segments[segment].env_class
            if not self._control(run, env, t, x, y, here):
                break
            run.report(t, x, segment, course)
            assert run.active is not None  # ``_control`` has chosen one
            obs, *_ = env.step(run.active.act(obs, cfg.blend_steps))
            run.tally.moved(run.active.policy, float(env.data.qpos[0]) - x)
            if knock_at_s is not None and abs(t - knock_at_s) < POLICY_DT_S / 2:
                knock_over(env)
                run.log.append({"t_s": round(t, 2), "event": "knock", "x_m": round(x, 2)})
            if video is not None and step % self.frame_every == 0:
                video.write(overlay(env.render_camera(shadows=cfg.video_shadows), [
                    f"t {t:5.1f} s  x {x:5.1f}/{course.length_m:.1f} m  {here}",
                    f"{run.active.mode}: {run.active.name}  S {run.active.score:.2f}",
                    f"perceived {run.env_query.env_class} ({run.env_query.source})"]))
        return step

    def _control(self, run: RunState, env: QuadrupedEnv, t: float, x: float, y: float,
                 here: str) -> bool:
        """One step's decisions before acting: falls and recovery, the roll made, a new
        query when the terrain or the intent changed, stalls, steering. False when a
        recovery has failed and the run ends."""
        self.recovery.watch(run, env, t, x, here)
        run.track_roll(float(roll_pitch(env.sim.state.projected_gravity)[0, 0])
                       if run.intent.task == "Roll" else None)
        if run.recovery_failed:
            return False
        if run.active is not None and run.active.mode == "back_off" and (
                t >= run.backing_until):  # backed off: the next skills re-approach
            run.active, run.asked_for, run.progress = None, None, [(t, x)]
        if run.active is None or (run.active.mode not in ("recover", "back_off")
                                  and run.asked_for != run.key()):
            self._ask(run, t, x, here, standing=upright(env))
        self._watch_stall(run, t, x)
        assert run.active is not None  # asked for just above when there was none
        self._hold_heading(run.active.policy, env, y, run.intent)
        return True

    def _ask(self, run: RunState, t: float, x: float, here: str, standing: bool) -> None:
        """Query the graph for the active intent and the perceived terrain; switch skills. A
        hold (or a stand-up asked of a robot ``standing`` already) holds the pose instead."""
        cfg = self.config
        if run.intent.hold or (run.intent.task == "Standup" and standing):
            self._switch(run, ActiveSkill(self._hold, HoldPose.name, "hold", 1.0), t, x)
            run.asked_for = run.key()
            run.log.append({"t_s": round(t, 2), "event": "hold", "x_m": round(x, 2),
                            "intent": run.intent.task or run.intent.text})
            return
        profile = intent_profile(run.intent, self.graph.contexts,
                                 env_scores(self.graph.ranker(), run.env_query))
        inference = run.ask(self.graph, profile, max(cfg.k, 5), self.realizer.config.thresholds)
        chosen = self._choose(inference, run.env_query, run.intent, profile, run.skip)
        run.tally.answered(chosen.policy, chosen.mode, run.intent.task, run.env_query, profile)
        run.asked_for = run.key()
        self._switch(run, chosen, t, x)
        run.log.append({"t_s": round(t, 2), "event": "query", "x_m": round(x, 2),
                        "segment": here, "query": run.env_query.model_dump(mode="json"),
                        "intent": run.intent.task or run.intent.text,
                        "top3": [r.model_dump() for r in inference.ranked[:3]],
                        "skill": chosen.name, "parts": list(chosen.parts), "mode": chosen.mode,
                        **chosen.weights()})

    def _switch(self, run: RunState, chosen: ActiveSkill, t: float, x: float) -> None:
        """``chosen`` takes control (blended in) unless it is already in control."""
        if run.active is None or chosen.name != run.active.name:
            chosen.policy.reset(1)
            if run.active is not None:
                chosen.previous, chosen.blend = run.active.policy, self.config.blend_steps
            run.active = chosen
            run.skills_used.append(chosen.name)
            run.modes_used.append(chosen.mode)
            run.progress = [(t, x)]

    def _watch_stall(self, run: RunState, t: float, x: float) -> None:
        """Skills that move less than ``stall_progress_m`` in ``stall_s`` while a moving
        intent is active (a composite's parts with it) are skipped from then on: the next
        query takes the next-ranked ones. They stay skipped, whatever perception says, until
        the robot is ``STALL_PLACE_M`` past the place (new terrain seen from a stall is often
        the same obstacle read another way). A stall within ``STALL_PLACE_M`` of an earlier
        one backs off first: the perceived class's Backward Walking for ``BACK_OFF_S``, then
        the next-ranked skills re-approach."""
        cfg = self.config
        assert run.active is not None  # ``_control`` asks for one first
        if run.active.mode == "back_off":
            return
        moving = abs(run.intent.command[0]) + abs(run.intent.command[1]) > 0.05
        again = run.stalled(t, x, cfg.stall_s, cfg.stall_progress_m,
                            judged=moving and run.active.mode != "recover")
        if again is not None:
            run.tally.failed(run.active.policy)
            run.asked_for = None
            back = self._class_skill("Backward Walking", run.env_query)
            if again and back is not None and run.intent.command[0] > 0:
                back.reset(1)
                run.active = ActiveSkill(back, back.meta.id, "back_off", 1.0,
                                         previous=run.active.policy, blend=cfg.blend_steps)
                run.backing_until = t + BACK_OFF_S
                run.log.append({"t_s": round(t, 2), "event": "back_off", "skill": back.meta.id,
                                "x_m": round(x, 2)})

    def _hold_heading(self, policy: Policy | HoldPose, env: QuadrupedEnv, y: float,
                      intent: TaskIntent) -> None:
        """Steer walking skills (a composite's parts too) back to the course's heading and
        centre line with ``steered_command``."""
        error = heading_error_rad(y, env.data.qpos[3:7])
        for part in getattr(policy, "skills", [policy]):
            command = getattr(part, "command", None)
            if command is None:
                continue
            base = self._base_commands.setdefault(id(part), command.clone())
            command.copy_(steered_command(base, intent.command, error))
