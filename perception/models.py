"""The ``TerrainModel`` contract and how models are combined: a fallback when the LLM fails,
and fusion of the LLM's class with the depth-measured slope and roughness (an LLM reads a
class well and a slope badly)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Literal, Protocol

from perception.errors import PerceptionError
from perception.ground import measure_ground
from perception.llm import LLMConfig
from perception.offline import OfflineTerrainModel, query_from_ground
from perception.providers import is_configured, make_client
from rsg.contexts import EnvQuery
from sim.cameras import CameraFrame
from sim.terrain import ENV_CLASSES

ModelKind = Literal["auto", "offline", "gemini", "openai", "fused"]


class TerrainModel(Protocol):
    """Frame(s) in, environment query out; raises ``PerceptionError`` when it has no answer."""

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery: ...


class FallbackTerrainModel:
    """``primary``'s answer, or ``fallback``'s when the primary raises ``PerceptionError``
    (the failure is recorded in the query's corrections)."""

    def __init__(self, primary: TerrainModel, fallback: TerrainModel) -> None:
        self.primary, self.fallback = primary, fallback

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery:
        try:
            return self.primary.perceive(frames)
        except PerceptionError as err:
            query = self.fallback.perceive(frames)
            note = f"{type(self.primary).__name__} failed ({err}); {query.source} estimate used"
            return query.model_copy(update={"corrections": (note, *query.corrections)})


class FusedTerrainModel:
    """The LLM's class and friction with the slope and flatness measured in the depth frames
    (the roughness read with the surface kinds' ``flatness_gains``, those of the offline
    model: ``perception.offline.roughness_gains``), made consistent (a measured slope that
    contradicts the LLM's class changes it, see ``perception.consistency``); the LLM's values
    when no depth can be fitted."""

    def __init__(self, llm: TerrainModel, clamp: bool = True,
                 flatness_gains: Mapping[str, float] | None = None) -> None:
        self.llm, self.clamp = llm, clamp
        self.flatness_gains = (OfflineTerrainModel().flatness_gains if flatness_gains is None
                               else dict(flatness_gains))

    def perceive(self, frames: Sequence[CameraFrame]) -> EnvQuery:
        answer = self.llm.perceive(frames)
        ground = measure_ground(list(frames))
        if ground is None or answer.env_class is None:
            return answer
        return query_from_ground(ENV_CLASSES[answer.env_class], ground, "fused", self.clamp,
                                 friction=answer.friction, corrections=answer.corrections,
                                 flatness_gains=self.flatness_gains)


def make_terrain_model(kind: ModelKind = "auto", config: LLMConfig = LLMConfig()
                       ) -> TerrainModel:
    """``offline``; ``gemini`` or ``openai``: that provider's answer (falling back to offline
    on any failure); ``fused``: ``config.provider``'s class with the measured slope and
    roughness (offline fallback); ``auto``: ``fused`` when the provider is configured (a key,
    or an OpenAI-compatible base URL), else ``offline``. A provider that cannot be asked (no
    key, its package missing) raises ``ModelUnavailable``."""
    offline = OfflineTerrainModel()
    if kind == "auto":
        kind = "fused" if is_configured(config) else "offline"
    if kind == "offline":
        return offline
    if kind in ("gemini", "openai"):
        config = replace(config, provider=kind)
    elif kind != "fused":
        raise ValueError(f"unknown terrain model {kind!r}; use auto, offline, gemini, openai "
                         "or fused")
    from perception.llm_terrain import LLMTerrainModel

    llm: TerrainModel = LLMTerrainModel(make_client(config))
    fused = FusedTerrainModel(llm, flatness_gains=offline.flatness_gains)
    return FallbackTerrainModel(fused if kind == "fused" else llm, offline)
