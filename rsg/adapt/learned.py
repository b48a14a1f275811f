"""Tier three's end (section 3.4): a composite the agent tuned, and that made progress
without a fall, becomes a skill of the user's library, grown into its graph.

``Learned`` is what a run hands over: plain data (the parts, the composite's ``x``, the
task, the queries it answered), so a worker process can return it. ``save_learned`` rebuilds
each composite from the library and adds it with ``add_new_skill`` inside one
``edit_library``: its environment contexts around the environments it answered, its task
contexts its own rollouts, its vector fitted on those contexts and then on the queries it
answered (every other skill's vector, the encoders and the relations untouched, so no other
skill's score moves). Its task is labelled ``learned <task>``: a named task's profile is the
mean of the table skills' contexts (``rsg.graph.data.named_task_profile``), so the next query
of the same kind is the same query, which the new skill now answers with S >= 0.9 (the
execute tier). The id is the task and class with a hash of the parts and ``x``: the same
composite learned twice is one skill.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rsg.adapt.composite import CompositePolicy
from rsg.adapt.new_skill import add_new_skill
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.data import LEARNED_PREFIX
from rsg.graph.edit import edit_library
from rsg.graph.trained import TrainedGraph
from rsg.skills.collect import skill_id
from rsg.skills.library import SkillLibrary

GROW_STEPS = 300  # the vector's fit on its contexts (tests/test_graph: enough for a known class)


@dataclass(frozen=True)
class Learned:
    """A tuned composite worth keeping: its ``parts`` (library ids), parameters ``x``, the
    intent's ``task``, the perceived ``env_class``, the ``answers`` it gave (queries) and
    how far it took the robot (m)."""

    parts: tuple[str, ...]
    x: tuple[float, ...]
    task: str
    env_class: str
    answers: tuple[tuple[EnvQuery, TaskQuery], ...]
    progress_m: float

    @property
    def id(self) -> str:
        digest = hashlib.sha256(json.dumps([self.parts, [round(v, 9) for v in self.x]])
                                .encode()).hexdigest()
        return f"{skill_id(self.task, self.env_class)}--learned-{digest[:8]}"

    def describe(self) -> dict:
        """The summary's line for it."""
        return {"id": self.id, "parts": list(self.parts), "progress_m": round(self.progress_m, 2),
                "answers": len(self.answers)}


def save_learned(root: Path, learned: list[Learned], grow_steps: int = GROW_STEPS,
                 seed: int = 0) -> list[str]:
    """Add the ``learned`` skills the library at ``root`` does not hold yet, and grow them
    into its graph, in one atomic edit; returns the ids added."""
    added: list[str] = []
    if not learned:
        return added
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small tensors: on a busy machine more threads ran 5x slower
    try:
        with edit_library(root) as (library, graph):
            _add(library, graph, learned, added, grow_steps, seed)
    finally:
        torch.set_num_threads(threads)
    return added


def _add(library: SkillLibrary, graph: TrainedGraph, learned: list[Learned], added: list[str],
         grow_steps: int, seed: int) -> None:
    """``save_learned``'s additions, on the staged library and graph."""
    for item in learned:
        if item.id in library.ids or item.id in added:
            continue
        policy = CompositePolicy([library.load(p) for p in item.parts])
        policy.set_params(np.asarray(item.x, dtype=float))
        add_new_skill(graph, library, policy, item.id, LEARNED_PREFIX + item.task,
                      item.answers[0][0], seed=seed, steps=grow_steps, fine_tune_steps=0,
                      answers=item.answers)
        added.append(item.id)
