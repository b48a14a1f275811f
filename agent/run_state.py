"""What one agent run keeps between control steps (``RunState``): the plan and how far it
has got, the perceived terrain and its hand-over, the skill in control (``ActiveSkill``),
recovery and stall bookkeeping, the decision log."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import torch

from agent.intents import TaskIntent
from agent.learning import CompositeTally
from agent.progress import RunStatus, StatusSink
from rsg.adapt.composite import CompositePolicy
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.inference import Inference, Thresholds
from rsg.skills.base import Policy
from rsg.skills.hold import HoldPose
from rsg.skills.rollout import roll_change
from sim.constants import HIP_OFFSET_X_M
from sim.course import Course

if TYPE_CHECKING:  # the graph is the agent's; a run's state only asks it
    from rsg.graph.trained import TrainedGraph

HANDOVER_M = 2 * HIP_OFFSET_X_M + 0.1  # hip spacing and a margin: until the hind feet are past
STALL_PLACE_M = 0.5  # a stall this close to an earlier one is a stall at the same place


@dataclass
class ActiveSkill:
    """The skill in control and the one being blended out."""

    policy: Policy | HoldPose
    name: str
    mode: str
    score: float
    parts: tuple[str, ...] = ()  # the library skills acting (a composite's top k)
    previous: Policy | HoldPose | None = None
    blend: int = 0

    def act(self, obs: np.ndarray, blend_steps: int) -> np.ndarray:
        """The action [12] for one observation [obs]: the policy's, blended linearly with
        the previous skill's over the ``blend`` steps left of ``blend_steps``."""
        with torch.no_grad():
            o = torch.from_numpy(obs[None])
            action = self.policy(o)[0]
            if self.previous is not None and self.blend > 0:
                old = self.previous(o)[0]
                alpha = 1.0 - self.blend / (blend_steps + 1)
                action = alpha * action + (1 - alpha) * old
                self.blend -= 1
        return action[0].numpy().astype(np.float32)

    def weights(self) -> dict:
        """A composite's weights over its parts, for the log (nothing for a single skill)."""
        if not isinstance(self.policy, CompositePolicy):
            return {}
        weights, _ = self.policy.weights_and_bias()
        return {"weights": [round(float(w), 3) for w in weights.detach().reshape(-1)]}


@dataclass
class RunState:
    """What one run keeps between control steps: the plan, the perceived terrain, the skill
    in control, recovery and progress bookkeeping, the decision log."""

    intents: list[TaskIntent]
    until_end: bool
    env_query: EnvQuery
    index: int = 0
    intent_start_t: float = 0.0
    intent_start_x: float = 0.0
    active: ActiveSkill | None = None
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
    tally: CompositeTally = field(default_factory=CompositeTally)  # what the run may learn
    on_status: StatusSink | None = None  # told every control step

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

    def report(self, t: float, x: float, segment: int, course: Course) -> None:
        """Tell ``on_status`` (when given) where the run is and which skill acts."""
        if self.on_status is not None and self.active is not None:
            self.on_status(RunStatus(t, x, course.length_m, segment, len(course.segments),
                                     course.segments[segment].env_class, self.active.mode,
                                     self.active.name, self.falls))

    def track_roll(self, roll_rad: float | None) -> None:
        """Sum the trunk's roll while a roll is the intent (``roll_rad``; None otherwise)."""
        if roll_rad is not None and self.last_roll_rad is not None:
            turned = float(roll_change(self.last_roll_rad, roll_rad))
            self.roll_turned_rad += turned
            self.intent_roll_rad += turned
        self.last_roll_rad = roll_rad

    def ask(self, graph: TrainedGraph, profile: TaskQuery, k: int, thresholds: Thresholds
            ) -> Inference:
        """The graph's ranking for the intent on the perceived terrain: a named task's own
        skills (``infer(named=)``), unless every one of them that answers the query (S at
        least the compose threshold) has stalled here; then its kind's, so a stair climb
        that stalled is retried by another task's skill that climbs, not by walks of classes
        that do not (the same climb policy is Forward Noise's on UpStairs)."""
        ask = (self.env_query, profile, k, thresholds, self.intent.kind)
        inference = graph.infer(*ask, named=self.intent.task)
        if self.skip and not any(r.skill not in self.skip and r.score >= thresholds.compose
                                 for r in inference.ranked):
            return graph.infer(*ask)
        return inference

    def key(self) -> str:
        """What a graph answer depends on: the perceived class, the intent, the skips."""
        return json.dumps([self.env_query.env_class, self.index, sorted(self.skip)])

    def stalled(self, t: float, x: float, stall_s: float, progress_m: float,
                judged: bool) -> bool | None:
        """Track progress; when the active skill has moved less than ``progress_m`` in
        ``stall_s`` (only while ``judged``: a moving intent, no recovery), record the stall,
        skip its parts until ``STALL_PLACE_M`` past here, and return whether it is a second
        stall at the same place; None when there is no stall."""
        self.progress.append((t, x))
        while self.progress and self.progress[0][0] < t - stall_s:
            self.progress.pop(0)
        t0, x0 = self.progress[0]
        if not (judged and t - t0 >= stall_s - 0.1 and abs(x - x0) < progress_m):
            return None
        assert self.active is not None  # judged: a skill has been acting
        again = any(abs(x - place) < STALL_PLACE_M for place in self.stall_places)
        self.stall_places.append(x)
        self.skip.update(self.active.parts)
        self.keep_skips_to_x = max(self.keep_skips_to_x, x + STALL_PLACE_M)
        self.progress = [(t, x)]  # a full window for whatever comes next
        self.log.append({"t_s": round(t, 2), "event": "stall", "skill": self.active.name,
                         "parts": list(self.active.parts), "x_m": round(x, 2),
                         "again": again})
        return again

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
