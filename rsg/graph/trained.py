"""A trained Robot Skill Graph: the structure, the contexts it was trained on, the embedding
and its context scale; saving and loading, inference, and growth (a new skill joining
without retraining from scratch).

On disk (beside the library's manifest, ``<library>/graph/``)::

    graph.json             pydantic-validated: method, configs, scale, skills in vector
                           order, the weights' file name and SHA-256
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
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, field_validator

from rsg.contexts import ContextScale, EnvQuery, TaskQuery
from rsg.graph.data import GraphContexts, SkillInfo
from rsg.graph.inference import (
    EmbeddingRanker,
    Inference,
    Thresholds,
    infer,
    named_task_query,
)
from rsg.graph.model import ENV_TO_SKILL, TASK_TO_SKILL, EmbeddingConfig, GraphEmbedding
from rsg.graph.scoring import project
from rsg.graph.store import SkillGraph
from rsg.graph.training import Tensors, TrainConfig, optimise, train_embedding
from sim.files import atomic_path
from sim.tasks import TaskKind

GRAPH_DIR = "graph"
VERSION = 1
Method = Literal["transh", "transe"]
ANCHOR_STEPS = 200  # Adam steps fitting a learned skill's vector on the queries it answers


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

    @field_validator("weights_file")
    @classmethod
    def _beside_the_manifest(cls, name: str) -> str:
        """The weights are a file beside ``graph.json``: any other path would be read from
        outside the graph's folder."""
        if not re.fullmatch(r"weights-[0-9a-f]+\.npz", name):
            raise ValueError(f"the weights file is weights-<hex>.npz beside graph.json, not "
                             f"{name!r}")
        return name


class GraphLoadError(ValueError):
    """A saved graph that cannot be used: names the file and the problem."""


class TrainedGraph:
    """Structure + embedding; ``infer`` ranks skills, ``grow`` adds one, ``refit`` renews one."""

    def __init__(self, contexts: GraphContexts, model: GraphEmbedding, scale: ContextScale,
                 config: TrainConfig, train_seconds: float | None = None) -> None:
        self.contexts, self.model, self.scale, self.config = contexts, model, scale, config
        self.structure = SkillGraph.from_contexts(contexts)
        self.train_seconds = train_seconds

    @property
    def method(self) -> Method:
        return "transh" if self.config.embedding.transh else "transe"

    @classmethod
    def train(cls, contexts: GraphContexts, config: TrainConfig = TrainConfig(),
              progress: bool = True) -> TrainedGraph:
        start = time.perf_counter()
        model, scale, _ = train_embedding(contexts, config, progress)
        return cls(contexts, model, scale, config, time.perf_counter() - start)

    def ranker(self) -> EmbeddingRanker:
        return EmbeddingRanker(self.model, self.scale, self.contexts.skills)

    def infer(self, env: EnvQuery, task: TaskQuery, k: int = 5,
              thresholds: Thresholds = Thresholds(), kind: TaskKind | None = None
              ) -> Inference:
        return infer(self.ranker(), env, task, k, thresholds, kind)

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
        then fitted on ``(1 - S)^2`` of them (``_anchor_vector``).
        """
        if any(s.id == info.id for s in self.contexts.skills):
            raise ValueError(f"skill {info.id!r} is already in the graph")
        env, task = self._checked(env, task)
        self.contexts = GraphContexts((*self.contexts.skills, info),
                                      np.concatenate([self.contexts.env, env[None]]),
                                      np.concatenate([self.contexts.task, task[None]]))
        self.structure.add_skill(info, env, task)
        with torch.no_grad():
            self.model.skills = torch.nn.Parameter(
                torch.cat([self.model.skills, self._start_vector(env, task)[None]]))
        self._fit_vector(self.model.n_skills - 1, steps)
        if answers:
            self._anchor_vector(self.model.n_skills - 1, answers)
        if fine_tune_steps:
            optimise(self.model, Tensors.of(self.contexts, self.scale),
                     replace(self.config, lr=self.config.lr / 3), np.asarray(self.scale.env_max),
                     progress=False, steps=fine_tune_steps, focus=self.model.n_skills - 1)

    def refit(self, skill_id: str, env: np.ndarray, task: np.ndarray, steps: int = 300) -> None:
        """Replace a rebuilt skill's contexts ([M, 3], [M, 11, 7]) and refit its vector alone
        (``grow``'s fit): every other skill's scores stay exactly as they were, so a change
        to one skill cannot move another across a mode threshold."""
        index = next((k for k, s in enumerate(self.contexts.skills) if s.id == skill_id), None)
        if index is None:
            raise ValueError(f"skill {skill_id!r} is not in the graph")
        env, task = self._checked(env, task)
        all_env, all_task = self.contexts.env.copy(), self.contexts.task.copy()
        all_env[index], all_task[index] = env, task
        self.contexts = GraphContexts(self.contexts.skills, all_env, all_task)
        info = self.contexts.skills[index]
        self.structure.remove_skill(skill_id)
        self.structure.add_skill(info, env, task)
        with torch.no_grad():
            self.model.skills[index] = self._start_vector(env, task)
        self._fit_vector(index, steps)

    def remove(self, skill_id: str) -> None:
        """Drop a skill: its contexts, its nodes and its vector. Nothing else is touched, so
        every other skill scores exactly as before."""
        keep = [k for k, s in enumerate(self.contexts.skills) if s.id != skill_id]
        if len(keep) == len(self.contexts.skills):
            raise ValueError(f"skill {skill_id!r} is not in the graph")
        self.contexts = GraphContexts(tuple(self.contexts.skills[k] for k in keep),
                                      self.contexts.env[keep], self.contexts.task[keep])
        self.structure.remove_skill(skill_id)
        with torch.no_grad():
            self.model.skills = torch.nn.Parameter(self.model.skills[keep].clone())

    def _checked(self, env: np.ndarray, task: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self.contexts.env.shape[1]
        env, task = np.asarray(env, dtype=np.float64), np.asarray(task, dtype=np.float64)
        if env.shape != (m, 3) or task.shape != (m, *self.contexts.task.shape[2:]):
            raise ValueError(f"a skill needs {m} environment and {m} task contexts")
        return env, task

    def _start_vector(self, env: np.ndarray, task: np.ndarray) -> torch.Tensor:
        """Where a skill's contexts land, both relations' ``mean(h_perp) + d`` averaged [D]."""
        with torch.no_grad():
            e = self.model.encode_env(torch.as_tensor(self.scale.env(env), dtype=torch.float32))
            t = self.model.encode_task(torch.as_tensor(self.scale.task(task),
                                                       dtype=torch.float32))
            return torch.stack([_landing(self.model, e, 0), _landing(self.model, t, 1)]).mean(0)

    def _fit_vector(self, index: int, steps: int) -> None:
        """Fit skill ``index``'s vector with the loss of eq. (7), all else fixed."""
        data = Tensors.of(self.contexts, self.scale)
        free = torch.zeros(self.model.n_skills, 1)
        free[index] = 1.0
        handle = self.model.skills.register_hook(lambda g: g * free)
        try:
            optimise(self.model, data, self.config, np.asarray(self.scale.env_max),
                     progress=False, parameters=[self.model.skills], steps=steps, focus=index)
        finally:
            handle.remove()

    def _anchor_vector(self, index: int, answers: Sequence[tuple[EnvQuery, TaskQuery]],
                       steps: int = ANCHOR_STEPS) -> None:
        """Fit skill ``index``'s vector alone on the mean ``(1 - S)^2``, S = S_env S_task of
        section 3.4, over the queries it answers (Adam at the graph's learning rate)."""
        env = np.array([[e.friction, e.flatness, e.slope_rad] for e, _ in answers])
        task = np.stack([t.array() for _, t in answers])
        with torch.no_grad():
            heads = (self.model.encode_env(torch.as_tensor(self.scale.env(env),
                                                           dtype=torch.float32)),
                     self.model.encode_task(torch.as_tensor(self.scale.task(task),
                                                            dtype=torch.float32)))
        vector = self.model.skills[index].detach().clone().requires_grad_(True)
        opt = torch.optim.Adam([vector], lr=self.config.lr)
        for _ in range(steps):
            tails = vector.expand(len(answers), -1)
            score = (self.model.score(heads[0], ENV_TO_SKILL, tails)
                     * self.model.score(heads[1], TASK_TO_SKILL, tails))
            loss = ((1.0 - score) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        with torch.no_grad():
            self.model.skills[index] = vector.detach()

    # ------------------------------------------------------------------ persistence
    def save(self, library_root: Path) -> Path:
        """Write ``<library_root>/graph/`` (module docstring: safe to kill at any point)."""
        folder = Path(library_root) / GRAPH_DIR
        buffer = io.BytesIO()
        np.savez(buffer, **{k: v.detach().numpy() for k, v in self.model.state_dict().items()})
        digest = hashlib.sha256(buffer.getvalue()).hexdigest()
        weights = f"weights-{digest[:16]}.npz"
        with atomic_path(folder / weights) as tmp:
            tmp.write_bytes(buffer.getvalue())
        manifest = GraphManifest(
            method=self.method, embedding=self.config.embedding.to_dict(),
            train={k: v for k, v in self.config.to_dict().items() if k != "embedding"},
            scale=asdict(self.scale),
            skills=[(s.id, s.task, s.env_class) for s in self.contexts.skills],
            weights_file=weights, weights_sha256=digest, train_seconds=self.train_seconds)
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
        embedding = EmbeddingConfig(**_with_tuples(manifest.embedding))
        config = TrainConfig(embedding=embedding, **manifest.train)
        model = GraphEmbedding(len(ids), embedding)
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as data:
                state = {k: torch.from_numpy(data[k]) for k in data.files}
            model.load_state_dict(state)
            scale = ContextScale(**_with_tuples(manifest.scale))
        except (OSError, ValueError, TypeError, RuntimeError) as err:  # unreadable, misshapen
            raise GraphLoadError(f"{weights}: weights that do not fit the graph "
                                 f"({' '.join(str(err).split())[:300]})") from err
        bad = [k for k, v in state.items() if not torch.isfinite(v).all()]
        values = [*scale.env_max, scale.speed_max, scale.yaw_rate_max]
        if bad or not all(math.isfinite(v) and v > 0 for v in values):
            raise GraphLoadError(f"{folder}: non-finite or non-positive values in "
                                 f"{', '.join(bad) or 'the context scale'}; retrain with "
                                 "`rsg train graph`")
        return cls(contexts, model, scale, config, manifest.train_seconds)


def _landing(model: GraphEmbedding, heads: torch.Tensor, r: int) -> torch.Tensor:
    """Where a relation carries its heads on average: ``mean(h_perp) + d_r`` [D]."""
    w, d = model.relation(r)
    return (heads if w is None else project(heads, w)).mean(0) + d


def _with_tuples(fields: dict[str, Any]) -> dict[str, Any]:
    """A manifest's JSON fields with its lists back as the tuples the dataclasses hold."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
