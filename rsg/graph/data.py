"""The graph's facts as arrays: every skill's environment and task contexts from a library,
and the held-out split the evaluation uses."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rsg.contexts import ContextScale
from rsg.graph.triples import ContextArrays
from rsg.skills.library import SkillLibrary
from sim.tasks import TASKS, TaskKind, task_group

LEARNED_PREFIX = "learned "  # of a learned skill's task label (``rsg.adapt.learned``)


@dataclass(frozen=True)
class SkillInfo:
    id: str
    task: str
    env_class: str

    @property
    def group(self) -> tuple[str, str]:
        """(task group, env class): what a task profile and an environment can tell apart
        (a new skill's own task, not in the table, is its own group)."""
        return (task_group(self.task) if self.task in TASKS else self.task), self.env_class

    @property
    def does(self) -> str:
        """The task it does: its own (a learned skill's, the task it learned)."""
        return self.task.removeprefix(LEARNED_PREFIX)

    @property
    def kind(self) -> TaskKind:
        """The kind of motion of the task it ``does``: the table task's, else locomotion (a
        new skill's own task, a CoM path)."""
        return TASKS[self.does].kind if self.does in TASKS else "locomotion"


def kinds_of(skills: tuple[SkillInfo, ...]) -> np.ndarray:
    """[N] the kinds of the skills' tasks (``SkillInfo.kind``), for masks over N skills."""
    return np.array([s.kind for s in skills], dtype=str)


def tasks_of(skills: tuple[SkillInfo, ...]) -> np.ndarray:
    """[N] the task each skill does (``SkillInfo.does``), for masks over N skills."""
    return np.array([s.does for s in skills], dtype=str)


@dataclass(frozen=True)
class GraphContexts:
    """Skills and their contexts: ``env`` [K, Me, 3] and ``task`` [K, Mt, 11, 7] per skill."""

    skills: tuple[SkillInfo, ...]
    env: np.ndarray
    task: np.ndarray

    @classmethod
    def from_library(cls, library: SkillLibrary) -> GraphContexts:
        records = library.manifest.skills
        if not records:
            raise ValueError(f"the library in {library.root} has no skills")
        names = {"env_contexts", "task_contexts"}
        arrays = [library.arrays(r.meta.id, names) for r in records]
        missing = [r.meta.id for r, a in zip(records, arrays, strict=True) if set(a) != names]
        if missing:
            raise ValueError(f"skills without recorded contexts cannot join the graph: "
                             f"{', '.join(missing[:5])}")
        return cls(skills=tuple(SkillInfo(r.meta.id, r.meta.task, r.meta.env_class)
                                for r in records),
                   env=np.stack([a["env_contexts"] for a in arrays]).astype(np.float64),
                   task=np.stack([a["task_contexts"] for a in arrays]).astype(np.float64))

    def split(self, holdout: float = 0.2, seed: int = 0) -> tuple[GraphContexts, GraphContexts]:
        """(training, held-out): the same random ``holdout`` share of each skill's
        environment and task contexts; held-out (env, task) rows of a skill form pairs."""
        rng = np.random.default_rng(seed)
        n = self.env.shape[1]
        n_out = max(1, round(holdout * n))
        perm = np.stack([rng.permutation(n) for _ in self.skills])
        train_rows, held_rows = perm[:, n_out:], perm[:, :n_out]

        def subset(rows: np.ndarray) -> GraphContexts:
            return GraphContexts(self.skills,
                                 np.take_along_axis(self.env, rows[..., None], 1),
                                 np.take_along_axis(self.task, rows[..., None, None], 1))

        train, held = subset(train_rows), subset(held_rows)
        return train, held

    def subset(self, ids: list[str]) -> GraphContexts:
        """The skills ``ids``, in that order."""
        index = {s.id: k for k, s in enumerate(self.skills)}
        rows = [index[i] for i in ids]
        return GraphContexts(tuple(self.skills[k] for k in rows), self.env[rows], self.task[rows])

    def scale(self) -> ContextScale:
        return ContextScale.fit(self.env.reshape(-1, 3), self.task.reshape(-1, 11, 7))

    def env_arrays(self) -> ContextArrays:
        """Environment contexts flattened, labelled by their skill's env class."""
        classes = sorted({s.env_class for s in self.skills})
        label = np.array([classes.index(s.env_class) for s in self.skills])
        return _flatten(self.env, label)

    def task_arrays(self) -> ContextArrays:
        """Task contexts flattened, labelled by their skill's task."""
        tasks = sorted({s.task for s in self.skills})
        label = np.array([tasks.index(s.task) for s in self.skills])
        return _flatten(self.task, label)


def _flatten(values: np.ndarray, skill_label: np.ndarray) -> ContextArrays:
    k, m = values.shape[:2]
    skill = np.repeat(np.arange(k), m)
    return ContextArrays(values.reshape(k * m, *values.shape[2:]), skill, skill_label[skill])


TASK_ENV_TEMPERATURE = 0.05  # of the softmax over S_env that weights a task's skills


def named_task_profile(contexts: GraphContexts, task: str, s_env: np.ndarray | None = None
                       ) -> np.ndarray:
    """The [11, 7] profile of a named task as meant on an environment: the mean task context
    of each of its skills, weighted by ``softmax(S_env / TASK_ENV_TEMPERATURE)`` over those
    skills, with ``s_env`` [N] the environment scores of the query for every skill of
    ``contexts`` (``rsg.graph.inference.env_scores``). Walking forward on stairs then means
    the stair walk's profile, not the floor walk's; between classes the profiles blend.
    Without ``s_env``: the mean task context of its skill on the anchor environment (else
    of all its skills)."""
    from sim.tasks import get_task
    from sim.terrain import ANCHOR_ENV

    name = get_task(task).name
    rows = [k for k, s in enumerate(contexts.skills) if s.task == name]
    if not rows:
        raise ValueError(f"the graph has no skill for the task {name!r}")
    means = contexts.task[rows].mean(axis=1)  # [R, 11, 7]
    if s_env is not None:
        logits = np.asarray(s_env, dtype=np.float64)[rows] / TASK_ENV_TEMPERATURE
        weights = np.exp(logits - logits.max())
        return np.tensordot(weights / weights.sum(), means, axes=1)
    anchor = [i for i, k in enumerate(rows) if contexts.skills[k].env_class == ANCHOR_ENV]
    return means[anchor or list(range(len(rows)))].mean(axis=0)
