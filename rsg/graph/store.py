"""The graph's structure in networkx: skill, environment and task nodes with class labels,
and the facts env -> skill and task -> skill (section 3.2); the skill-level view (skills,
their classes and tasks, the scores on the edges, the contexts as arrays beside); export to
GraphML and node-link JSON."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import networkx as nx
import numpy as np

from rsg.graph.config import RELATIONS
from rsg.graph.data import GraphContexts, SkillInfo
from sim.files import atomic_path


class SkillGraph:
    """A directed graph: nodes ``skill:<id>``, ``env:<id>:<i>``, ``task:<id>:<j>``; every
    context node has one edge to its skill, labelled with its relation."""

    def __init__(self) -> None:
        self.graph = nx.DiGraph()

    @classmethod
    def from_contexts(cls, contexts: GraphContexts) -> SkillGraph:
        graph = cls()
        for k, info in enumerate(contexts.skills):
            graph.add_skill(info, contexts.env[k], contexts.task[k])
        return graph

    def add_skill(self, info: SkillInfo, env: np.ndarray, task: np.ndarray) -> None:
        """A skill node, its environment instances [M, 3] and task instances [M, 11, 7]."""
        node = f"skill:{info.id}"
        if node in self.graph:
            raise ValueError(f"skill {info.id!r} is already in the graph")
        self.graph.add_node(node, kind="skill", task=info.task, env_class=info.env_class)
        for i, values in enumerate(np.asarray(env)):
            self.graph.add_node(f"env:{info.id}:{i}", kind="env", label=info.env_class,
                                values=[float(v) for v in values])
            self.graph.add_edge(f"env:{info.id}:{i}", node, relation=RELATIONS[0])
        for j, values in enumerate(np.asarray(task)):
            self.graph.add_node(f"task:{info.id}:{j}", kind="task", label=info.task,
                                values=[float(v) for v in np.ravel(values)])
            self.graph.add_edge(f"task:{info.id}:{j}", node, relation=RELATIONS[1])

    @property
    def skills(self) -> list[SkillInfo]:
        return [SkillInfo(n.removeprefix("skill:"), a["task"], a["env_class"])
                for n, a in self.graph.nodes(data=True) if a["kind"] == "skill"]

    def counts(self) -> dict[str, dict[str, int]]:
        """Nodes per kind and class: skills per env class and per task, context nodes per
        class, facts per relation."""
        nodes = self.graph.nodes(data=True)
        return {
            "skills_per_env_class": dict(Counter(a["env_class"] for _, a in nodes
                                                 if a["kind"] == "skill")),
            "skills_per_task": dict(Counter(a["task"] for _, a in nodes if a["kind"] == "skill")),
            "env_nodes_per_class": dict(Counter(a["label"] for _, a in nodes
                                                if a["kind"] == "env")),
            "task_nodes_per_class": dict(Counter(a["label"] for _, a in nodes
                                                 if a["kind"] == "task")),
            "facts_per_relation": dict(Counter(r for *_, r in self.graph.edges(data="relation"))),
        }

    def export(self, path: Path) -> None:
        """``write_graph`` of every context node; context values become a JSON string
        attribute in GraphML (it holds scalars only)."""
        graph = self.graph
        if Path(path).suffix == ".graphml":
            graph = graph.copy()
            for _, attrs in graph.nodes(data=True):
                if "values" in attrs:
                    attrs["values"] = json.dumps(attrs["values"])
        write_graph(graph, path)


def skill_level(contexts: GraphContexts, s_env: np.ndarray, s_task: np.ndarray) -> nx.DiGraph:
    """Skills, their classes and tasks: nodes ``skill:<id>`` (task, env_class, motion: the
    task's kind), ``class:<name>`` (its ranges) and ``task:<name>`` (the table's command);
    edges skill -> class (``in_environment``, ``score``: S_env of the skill for the class's
    midpoint) and skill -> task (``performs``, ``score``: S_task for the task's named query).
    ``s_env`` and ``s_task`` [K]: those scores of each skill, in the contexts' order. Every
    attribute is a number or a string, so GraphML keeps its type."""
    from sim.tasks import TASKS
    from sim.terrain import ENV_CLASSES

    graph = nx.DiGraph()
    for name in sorted({s.env_class for s in contexts.skills}):
        cls = ENV_CLASSES.get(name)  # None: a user's own class, no ranges known
        ranges = {} if cls is None else {
            f"{field}_{end}": float(v) for field in ("friction", "flatness", "slope_rad")
            for end, v in zip(("min", "max"), getattr(cls, field), strict=True)}
        graph.add_node(f"class:{name}", kind="class", **ranges)
    for name in sorted({s.task for s in contexts.skills}):
        table = TASKS.get(name)
        command = table.command if table else (float("nan"),) * 6
        graph.add_node(f"task:{name}", kind="task",
                       **{f"command_{c}": float(v) for c, v in
                          zip(("vx", "vy", "vz", "wx", "wy", "wz"), command, strict=True)})
    for k, info in enumerate(contexts.skills):
        node = f"skill:{info.id}"
        graph.add_node(node, kind="skill", task=info.task, env_class=info.env_class,
                       motion=info.kind)
        graph.add_edge(node, f"class:{info.env_class}", relation="in_environment",
                       score=float(s_env[k]))
        graph.add_edge(node, f"task:{info.task}", relation="performs", score=float(s_task[k]))
    return graph


def write_graph(graph: nx.DiGraph, path: Path) -> None:
    """GraphML (``.graphml``) or node-link JSON (``.json``), written atomically."""
    path = Path(path)
    if path.suffix == ".graphml":
        with atomic_path(path) as tmp:
            nx.write_graphml(graph, tmp)
    elif path.suffix == ".json":
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(nx.node_link_data(graph, edges="edges")))
    else:
        raise ValueError(f"export to .graphml or .json, not {path.suffix!r}")


def write_contexts(contexts: GraphContexts, path: Path) -> None:
    """The contexts as arrays (``.npz``, no object arrays: it loads with
    ``allow_pickle=False``): ``skill`` [K] ids, ``env`` [K, Me, 3], ``task`` [K, Mt, 11, 7]."""
    with atomic_path(Path(path)) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, skill=np.array([s.id for s in contexts.skills]),
                            env=contexts.env, task=contexts.task)
