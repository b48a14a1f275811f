"""The sketch pad's JSON API: its pydantic models and the query it answers, a stroke walked
at a speed on a terrain to the ranked skills, asked exactly as the agent asks for a
sketch (``agent.profiles.sketch_intent``, ``Agent._ask``)."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from agent.profiles import MAX_SKETCH_POINTS, sketch_intent
from rsg.contexts import PROFILE_TIMES_S, EnvQuery
from rsg.graph.inference import Mode, RankedSkill
from rsg.graph.trained import TrainedGraph
from sim.terrain import ENV_CLASSES, EnvParams

MAX_COORDINATE_M = 100.0  # a drawn path lies within 100 m of its origin
MAX_SPEED_MPS = 2.5  # a free command's (``TaskIntent``)
MAX_WALK_S = 600.0  # an intent's longest duration (``TaskIntent``)
MAX_RUN_S = 120.0  # a run from the page simulates at most two minutes

Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M,
                                    allow_inf_nan=False)]


class Sketch(BaseModel):
    """A drawn CoM path (x, y metres, seen from above) walked at ``speed_mps`` on ``env``."""

    model_config = ConfigDict(extra="forbid")

    points: list[tuple[Coordinate, Coordinate]] = Field(min_length=2,
                                                        max_length=MAX_SKETCH_POINTS)
    speed_mps: float = Field(gt=0.0, le=MAX_SPEED_MPS, allow_inf_nan=False)
    env: EnvParams

    @field_validator("points")
    @classmethod
    def _a_path(cls, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
        if not (np.linalg.norm(np.diff(np.asarray(points), axis=0), axis=1) > 1e-9).any():
            raise ValueError("a sketch needs at least two distinct points")
        return points

    @model_validator(mode="after")
    def _walkable(self) -> Sketch:
        if self.walk_s() > MAX_WALK_S:
            raise ValueError(f"points, speed_mps: the path takes {self.walk_s():.0f} s at "
                             f"this speed; at most {MAX_WALK_S:g} s")
        return self

    def path(self) -> np.ndarray:
        return np.asarray(self.points, dtype=np.float64)

    def walk_s(self) -> float:
        """How long walking the path takes at the speed."""
        return float(np.linalg.norm(np.diff(self.path(), axis=0), axis=1).sum()
                     / self.speed_mps)


class SketchQuery(Sketch):
    """``POST /api/query``: a sketch and how many skills to list."""

    k: int = Field(5, ge=1, le=20)


class QueryAnswer(BaseModel):
    """The ranked skills with S, S_task and S_env, the mode the top score selects, and the
    profile the sketch became (rows of eq. (3) at ``profile_times_s``)."""

    ranked: list[RankedSkill]
    mode: Mode
    profile: tuple[tuple[float, ...], ...]
    profile_times_s: tuple[float, ...] = PROFILE_TIMES_S
    walk_s: float


class RunRequest(Sketch):
    """``POST /api/run``: a sketch run by the agent on a course of its terrain for
    ``seconds`` (None: the path's time, at most ``MAX_RUN_S``)."""

    seconds: float | None = Field(None, gt=0.0, le=MAX_RUN_S, allow_inf_nan=False)
    seed: int = Field(0, ge=0, le=2**32 - 1)
    pushes: bool = False

    def run_s(self) -> float:
        return self.seconds if self.seconds is not None else min(self.walk_s(), MAX_RUN_S)


def answer_query(graph: TrainedGraph, query: SketchQuery) -> QueryAnswer:
    """Rank the skills for a sketch on its terrain, as the agent does at a query."""
    intent = sketch_intent(query.path(), query.speed_mps)
    inference = graph.infer(EnvQuery(**query.env.model_dump()), intent.profile, k=query.k,
                            kind=intent.kind)
    return QueryAnswer(ranked=inference.ranked, mode=inference.mode,
                       profile=intent.profile.profile, walk_s=round(query.walk_s(), 2))


def terrain_classes() -> list[dict]:
    """Every class with its (low, high) ranges: the page's terrain picker."""
    return [{"name": c.name, "friction": c.friction, "flatness": c.flatness,
             "slope_rad": c.slope_rad} for c in ENV_CLASSES.values()]
