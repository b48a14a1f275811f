"""Terrain queries from a multimodal LLM, whichever the provider: appendix G's prompts, the
frames, structured output whose schema is ``TerrainAnswer`` (the class one of the table's
names), and the answer read by the one parser (which still accepts the paper's ``[Class,
friction, flatness, slope]`` text)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, Field

from perception.llm import LLMClient
from perception.parsing import parse_terrain_answer
from perception.prompting import terrain_prompts
from rsg.contexts import EnvQuery
from sim.cameras import CameraFrame
from sim.terrain import ENV_CLASSES

if TYPE_CHECKING:  # a Literal built at run time from the table's names: a str to mypy
    TerrainClassName = str
else:
    TerrainClassName = Literal[tuple(ENV_CLASSES)]


class TerrainAnswer(BaseModel):
    """The answer's schema for structured output (appendix G's four values)."""

    env_class: TerrainClassName
    friction: float = Field(description="friction coefficient")
    flatness: float = Field(description="flatness (the larger, the rougher)")
    slope_rad: float = Field(description="slope in radians, uphill positive")


class LLMTerrainModel:
    """Frames -> ``EnvQuery`` by asking ``client``; ``structured=False`` asks for the paper's
    text format instead of JSON. An answer that cannot be read raises ``TerrainParseError``
    (the caller falls back)."""

    def __init__(self, client: LLMClient, structured: bool = True) -> None:
        self.client, self.structured = client, structured

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery:
        if not frames:
            raise ValueError("no frames to perceive")
        system, user = terrain_prompts()
        answer = self.client.generate(system, user, [f.rgb for f in frames],
                                      TerrainAnswer if self.structured else None)
        return parse_terrain_answer(answer, source="llm")
