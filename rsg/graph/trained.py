"""A trained Robot Skill Graph: the structure, the contexts it was trained on, the embedding
and its context scale; saving and loading, inference, and growth (a new skill joining
without retraining from scratch).

On disk (beside the library's manifest, ``<library>/graph/``)::

    graph.json             pydantic-validated: method, configs, scale, skills in vector
                           order, the weights' file name and SHA-256, the calibrated
                           mode thresholds
    weights-<sha>.npz      the embedding's tensors (no pickle), named by their hash

The weights are written first under a new name, then the manifest replaces the old one
atomically, then older weight files are removed: a save killed at any point leaves the
previous graph loadable.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
import time
from collections.abc import Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, field_validator

from rsg.contexts import ContextScale, EnvQuery, TaskQuery
from rsg.graph.arrays import EmbeddingArrays
from rsg.graph.config import TrainConfig, with_tuples
from rsg.graph.data import GraphContexts, SkillInfo
from rsg.graph.inference import (
    EmbeddingRanker,
    Inference,
    Thresholds,
    infer,
    named_task_query,
)
from sim.files import atomic_path
from sim.tasks import TaskKind

if TYPE_CHECKING:  # torch and networkx are imported where a graph is trained or drawn
    from rsg.graph.model import GraphEmbedding
    from rsg.graph.store import SkillGraph

GRAPH_DIR = "graph"
VERSION = 1
Method = Literal["transh", "transe"]


class GraphManifest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    version: int = VERSION
    method: Method
    embedding: dict
    train: dict
    scale: dict
    skills: list[tuple[str, str, str]]  # (id, task, env class) in vector order
    weights_file: str
    weights_sha256: str
    train_seconds: float | None = None
    thresholds: tuple[float, float] | None = None  # (execute, compose); None: calibrate

    @field_validator("weights_file")
    @classmethod
    def _beside_the_manifest(cls, name: str) -> str:
        """The weights are a file beside ``graph.json``: any other path would be read from
        outside the graph's folder."""
        if not re.fullmatch(r"weights-[0-9a-f]+\.npz", name):
            raise ValueError(f"the weights file is weights-<hex>.npz beside graph.json, not "
                             f"{name!r}")
        return name

    @field_validator("thresholds")
    @classmethod
    def _ordered(cls, values: tuple[float, float] | None) -> tuple[float, float] | None:
        if values is not None:
            Thresholds(*values)  # 0 <= compose <= execute <= 1, or a ValueError naming it
        return values


class GraphLoadError(ValueError):
    """A saved graph that cannot be used: names the file and the problem."""


class TrainedGraph:
    """Contexts + embedding; ``infer`` ranks skills, ``grow`` adds one, ``refit`` renews one.

    ``weights``: the embedding as a torch module, or its state as numpy arrays (a loaded
    graph's). Queries are scored from arrays (``EmbeddingArrays``), so a loaded graph answers
    them without torch; the module (``model``: training, growth) and the networkx structure
    (``structure``: counts, export) are built when first asked for."""

    def __init__(self, contexts: GraphContexts, weights: GraphEmbedding | dict[str, np.ndarray],
                 scale: ContextScale, config: TrainConfig,
                 train_seconds: float | None = None, thresholds: Thresholds | None = None
                 ) -> None:
        self.contexts, self.scale, self.config = contexts, scale, config
        self.train_seconds = train_seconds
        self._thresholds = thresholds
        self._model: GraphEmbedding | None = None
        self._state: dict[str, np.ndarray] | None = None
        self._ranker: EmbeddingRanker | None = None
        self._structure: SkillGraph | None = None
        if isinstance(weights, dict):
            self._state = weights
            self._ranker = EmbeddingRanker(
                EmbeddingArrays.from_state(weights, config.embedding, len(contexts.skills)),
                scale, contexts.skills)
        else:
            self._model = weights

    @property
    def model(self) -> GraphEmbedding:
        """The embedding as a torch module (from the loaded arrays on first use); once built,
        it is what the graph scores with: ``grow``, ``refit`` and ``remove`` change it and
        the ranker queries score with is taken from it again (``_changed``)."""
        if self._model is None:
            import torch

            from rsg.graph.model import GraphEmbedding

            assert self._state is not None  # a graph holds a module or its state
            model = GraphEmbedding(self._state["skills"].shape[0], self.config.embedding)
            model.load_state_dict({k: torch.from_numpy(v) for k, v in self._state.items()})
            self._model, self._state = model, None  # the ranker stays: the same weights
        return self._model

    @property
    def structure(self) -> SkillGraph:
        """The networkx graph of the skills and their contexts (built on first use)."""
        if self._structure is None:
            from rsg.graph.store import SkillGraph

            self._structure = SkillGraph.from_contexts(self.contexts)
        return self._structure

    @property
    def method(self) -> Method:
        return "transh" if self.config.embedding.transh else "transe"

    @classmethod
    def train(cls, contexts: GraphContexts, config: TrainConfig = TrainConfig(),
              progress: bool = True) -> TrainedGraph:
        from rsg.graph.training import train_embedding

        start = time.perf_counter()
        model, scale, _ = train_embedding(contexts, config, progress)
        return cls(contexts, model, scale, config, time.perf_counter() - start)

    def ranker(self) -> EmbeddingRanker:
        if self._ranker is None:  # a trained or changed module's, taken once
            self._ranker = EmbeddingRanker(self.model.arrays(), self.scale,
                                           self.contexts.skills)
        return self._ranker

    @property
    def thresholds(self) -> Thresholds:
        """The mode thresholds calibrated to this graph's scores
        (``calibration.calibrated_thresholds``), computed once and saved with it: ``grow``,
        ``refit`` and ``remove`` keep them, so no other query changes mode."""
        if self._thresholds is None:
            from rsg.graph.calibration import calibrated_thresholds

            self._thresholds = calibrated_thresholds(self.ranker(), self.contexts)
        return self._thresholds

    def infer(self, env: EnvQuery, task: TaskQuery, k: int = 5,
              thresholds: Thresholds | None = None, kind: TaskKind | None = None,
              named: str | None = None) -> Inference:
        """``inference.infer`` on this graph, the mode by ``thresholds`` (None: the graph's
        own)."""
        return infer(self.ranker(), env, task, k, thresholds or self.thresholds, kind, named)

    def named_task(self, task: str, env: EnvQuery) -> TaskQuery:
        """A named task's query as meant on ``env`` (``inference.named_task_query``)."""
        return named_task_query(self.ranker(), self.contexts, task, env)

    def grow(self, info: SkillInfo, env: np.ndarray, task: np.ndarray, steps: int = 300,
             fine_tune_steps: int = 0,
             answers: Sequence[tuple[EnvQuery, TaskQuery]] = ()) -> None:
        """Add a skill with its contexts ([M, 3], [M, 11, 7]) without retraining from scratch.

        Its vector starts where its contexts land, ``mean(h_perp) + d`` of both relations
        averaged, and is fitted with the loss of eq. (7) for ``steps`` steps (minibatches half
        made of its own facts) while every other parameter stays fixed; that suffices when
        the encoders already tell its contexts apart (a new task on a known class).
        ``fine_tune_steps`` then trains everything briefly at a third of the learning rate,
        for contexts unlike any seen (a new class). ``answers``: queries the skill is known to
        answer (a learned skill's: the agent's queries it was tuned for); its vector alone is
        then fitted on ``(1 - S)^2`` of them (``growth.anchor_vector``).
        """
        import torch

        from rsg.graph.growth import anchor_vector, fit_vector, start_vector
        from rsg.graph.training import Tensors, optimise

        if any(s.id == info.id for s in self.contexts.skills):
            raise ValueError(f"skill {info.id!r} is already in the graph")
        env, task = self._checked(env, task)
        self.contexts = GraphContexts((*self.contexts.skills, info),
                                      np.concatenate([self.contexts.env, env[None]]),
                                      np.concatenate([self.contexts.task, task[None]]))
        start = start_vector(self.model, self.scale, env, task)
        with torch.no_grad():
            self.model.skills = torch.nn.Parameter(torch.cat([self.model.skills, start[None]]))
        fit_vector(self.model, self.contexts, self.scale, self.config, self.model.n_skills - 1,
                   steps)
        if answers:
            anchor_vector(self.model, self.scale, self.config.lr, answers)
        if fine_tune_steps:
            optimise(self.model, Tensors.of(self.contexts, self.scale),
                     replace(self.config, lr=self.config.lr / 3), np.asarray(self.scale.env_max),
                     progress=False, steps=fine_tune_steps, focus=self.model.n_skills - 1)
        self._changed()

    def refit(self, skill_id: str, env: np.ndarray, task: np.ndarray, steps: int = 300) -> None:
        """Replace a rebuilt skill's contexts ([M, 3], [M, 11, 7]) and refit its vector alone
        (``grow``'s fit): every other skill's scores stay exactly as they were, so a change
        to one skill cannot move another across a mode threshold."""
        import torch

        from rsg.graph.growth import fit_vector, start_vector

        index = next((k for k, s in enumerate(self.contexts.skills) if s.id == skill_id), None)
        if index is None:
            raise ValueError(f"skill {skill_id!r} is not in the graph")
        env, task = self._checked(env, task)
        all_env, all_task = self.contexts.env.copy(), self.contexts.task.copy()
        all_env[index], all_task[index] = env, task
        self.contexts = GraphContexts(self.contexts.skills, all_env, all_task)
        with torch.no_grad():
            self.model.skills[index] = start_vector(self.model, self.scale, env, task)
        fit_vector(self.model, self.contexts, self.scale, self.config, index, steps)
        self._changed()

    def remove(self, skill_id: str) -> None:
        """Drop a skill: its contexts, its nodes and its vector. Nothing else is touched, so
        every other skill scores exactly as before."""
        import torch

        keep = [k for k, s in enumerate(self.contexts.skills) if s.id != skill_id]
        if len(keep) == len(self.contexts.skills):
            raise ValueError(f"skill {skill_id!r} is not in the graph")
        self.contexts = GraphContexts(tuple(self.contexts.skills[k] for k in keep),
                                      self.contexts.env[keep], self.contexts.task[keep])
        with torch.no_grad():
            self.model.skills = torch.nn.Parameter(self.model.skills[keep].clone())
        self._changed()

    def _changed(self) -> None:
        """Forget what is derived from the skills and the module (the structure, the
        ranker and its arrays): ``grow``, ``refit`` and ``remove`` change both."""
        self._structure, self._ranker = None, None

    def _checked(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.contexts.env.shape[1]
        env, task = np.asarray(env, dtype=np.float64), np.asarray(task, dtype=np.float64)
        if env.shape != (m, 3) or task.shape != (m, *self.contexts.task.shape[2:]):
            raise ValueError(f"a skill needs {m} environment and {m} task contexts")
        return env, task

    # ------------------------------------------------------------------ persistence
    def save(self, library_root: Path) -> Path:
        """Write ``<library_root>/graph/`` (module docstring: safe to kill at any point)."""
        folder = Path(library_root) / GRAPH_DIR
        state = self._state if self._model is None else {
            k: v.detach().numpy() for k, v in self._model.state_dict().items()}
        assert state is not None  # the loaded state, or the module's
        buffer = io.BytesIO()
        np.savez(buffer, **state)
        digest = hashlib.sha256(buffer.getvalue()).hexdigest()
        weights = f"weights-{digest[:16]}.npz"
        with atomic_path(folder / weights) as tmp:
            tmp.write_bytes(buffer.getvalue())
        manifest = GraphManifest(
            method=self.method, embedding=self.config.embedding.to_dict(),
            train={k: v for k, v in self.config.to_dict().items() if k != "embedding"},
            scale=asdict(self.scale),
            skills=[(s.id, s.task, s.env_class) for s in self.contexts.skills],
            weights_file=weights, weights_sha256=digest, train_seconds=self.train_seconds,
            thresholds=(self.thresholds.execute, self.thresholds.compose))
        with atomic_path(folder / "graph.json") as tmp:
            tmp.write_text(manifest.model_dump_json(indent=1) + "\n")
        for stale in folder.glob("weights-*.npz"):
            if stale.name != weights:
                stale.unlink(missing_ok=True)
        return folder

    @classmethod
    def load(cls, library_root: Path, contexts: GraphContexts) -> TrainedGraph:
        """The graph saved beside a library, checked against its checksum and against the
        library's skills (``contexts``, in the library's order)."""
        folder = Path(library_root) / GRAPH_DIR
        try:
            manifest = GraphManifest.model_validate(
                json.loads((folder / "graph.json").read_text()))
        except FileNotFoundError as err:
            raise GraphLoadError(f"no trained graph in {folder}; train one with "
                                 "`rsg train graph`") from err
        except ValueError as err:
            raise GraphLoadError(f"{folder / 'graph.json'}: not a valid graph: {err}") from err
        weights = folder / manifest.weights_file
        if not weights.is_file():
            raise GraphLoadError(f"{weights}: missing (named in {folder / 'graph.json'})")
        raw = weights.read_bytes()
        if hashlib.sha256(raw).hexdigest() != manifest.weights_sha256:
            raise GraphLoadError(f"{weights}: checksum mismatch")
        ids = [s[0] for s in manifest.skills]
        if sorted(ids) != sorted(s.id for s in contexts.skills):
            raise GraphLoadError(f"{folder}: trained on other skills than the library holds; "
                                 "retrain with `rsg train graph`")
        contexts = contexts.subset(ids)  # the vectors' order
        try:
            config = TrainConfig.from_saved(manifest.train, manifest.embedding)
        except ValueError as err:
            raise GraphLoadError(f"{folder / 'graph.json'}: not a valid graph: {err}") from err
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as data:
                state = {k: data[k] for k in data.files}
            scale = ContextScale(**with_tuples(manifest.scale))
        except (OSError, ValueError, TypeError) as err:  # unreadable
            raise _unfit(weights, err) from err
        bad = [k for k, v in state.items() if not np.isfinite(v).all()]
        values = [*scale.env_max, scale.speed_max, scale.yaw_rate_max]
        if bad or not all(math.isfinite(v) and v > 0 for v in values):
            raise GraphLoadError(f"{folder}: non-finite or non-positive values in "
                                 f"{', '.join(bad) or 'the context scale'}; retrain with "
                                 "`rsg train graph`")
        try:
            return cls(contexts, state, scale, config, manifest.train_seconds,
                       manifest.thresholds and Thresholds(*manifest.thresholds))
        except ValueError as err:  # misshapen
            raise _unfit(weights, err) from err


def _unfit(weights: Path, err: Exception) -> GraphLoadError:
    return GraphLoadError(f"{weights}: weights that do not fit the graph "
                          f"({' '.join(str(err).split())[:300]})")
