"""A scripted terrain model for tests and demos: returns given answers through the real
parser and records what it was asked."""

from __future__ import annotations

from collections.abc import Sequence

from perception.errors import PerceptionError
from perception.parsing import parse_terrain_answer
from perception.prompting import terrain_prompts
from rsg.contexts import EnvQuery
from sim.cameras import CameraFrame


class ScriptedTerrainModel:
    """Answers with ``answers`` in turn (the last one repeats); an answer that is an
    exception is raised instead. ``calls`` holds (system prompt, user prompt, frame count)."""

    def __init__(self, answers: Sequence[str | PerceptionError]) -> None:
        if not answers:
            raise ValueError("a scripted model needs at least one answer")
        self.answers = list(answers)
        self.calls: list[tuple[str, str, int]] = []

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery:
        self.calls.append((*terrain_prompts(), len(frames)))
        answer = self.answers[min(len(self.calls), len(self.answers)) - 1]
        if isinstance(answer, PerceptionError):
            raise answer
        return parse_terrain_answer(answer, source="llm")
