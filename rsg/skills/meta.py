"""What a skill is, as the library's manifest records it: plain data, apart from torch and
the simulator, so that reading a library's manifest loads neither."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Family = Literal["locomotion", "jump", "roll", "standup", "composite"]


class SkillMeta(BaseModel):
    """What a skill is for and how it was made (stored in the library's manifest)."""

    model_config = ConfigDict(extra="forbid")

    id: str
    task: str
    env_class: str
    family: Family
    kind: str = Field(description="the structured policy: a gait name or a motion name")
    params: list[float] = Field(description="the structured policy's parameters, in [0, 1]")
    train_return: float | None = None
    parts: list[str] = Field(default_factory=list, description="a composite's skill ids")
    adopted_from: str | None = Field(
        None, description="the skill of another class (or task of its command) whose gait "
        "and parameters this one took, 'mirror:' + the id for a sideways jump mirrored "
        "(``rsg.skills.transfer``)")
