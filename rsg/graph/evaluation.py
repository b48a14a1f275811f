"""``rsg eval graph``: RSG, its one-normal TransH form, TransE and SBM on the held-out
contexts of every skill.

A held-out pair is an environment instance and a task instance of the same skill (20 % of
each skill's contexts, never trained on). Figures per method: exact top-1 and top-5 accuracy
of recovering the skill's (task, env class), top-1 at the (task group, env class) level (a CoM
profile cannot tell Forward Walking from Forward Mass), the median score of the true skill
(self) and of skills of other task groups or env classes (other). Plots: the scores of one
skill across task classes and env classes per method (the paper's figure 4 j-o), and t-SNE
maps of the raw and learned representations.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rsg.graph.data import GraphContexts
from rsg.graph.inference import Ranker, SimilarityRanker
from rsg.graph.trained import TrainedGraph
from rsg.graph.training import TrainConfig
from rsg.plots import pyplot, save_figure

BOX_SKILL = "forward_walking--grassland"  # the skill of the box plots when the library has it
TSNE_POINTS_PER_CLASS = 60


def score_matrix(ranker: Ranker, held: GraphContexts) -> tuple[np.ndarray, np.ndarray]:
    """S [P, N] of every held-out pair against every skill, and the true skill [P]."""
    k, m = held.env.shape[:2]
    s_env, s_task = ranker.scores(held.env.reshape(k * m, 3),
                                  held.task.reshape(k * m, *held.task.shape[2:]))
    return s_env * s_task, np.repeat(np.arange(k), m)


def metrics(scores: np.ndarray, truth: np.ndarray, groups: list[tuple[str, str]]) -> dict:
    """The figures of the module docstring from a score matrix [P, N]."""
    order = np.argsort(-scores, axis=1, kind="stable")
    group_ids = {g: i for i, g in enumerate(sorted(set(groups)))}
    group = np.array([group_ids[g] for g in groups])
    other = group[None, :] != group[truth][:, None]
    return {"top1": float(np.mean(order[:, 0] == truth)),
            "top5": float(np.mean((order[:, :5] == truth[:, None]).any(axis=1))),
            "group_top1": float(np.mean(group[order[:, 0]] == group[truth])),
            "self_median": float(np.median(scores[np.arange(len(truth)), truth])),
            "other_median": float(np.median(scores[other]))}


def evaluate_graph(contexts: GraphContexts, config: TrainConfig = TrainConfig(),
                   out: Path | None = None, seed: int = 0, progress: bool = True) -> dict:
    """Train RSG, its one-normal TransH form and TransE on 80 % of the contexts, fit SBM on
    the same, measure all four on the rest; with ``out``, write the box plots and t-SNE maps
    there."""
    train, held = contexts.split(0.2, seed)
    variants = {"rsg": config.embedding,
                "transh_1": replace(config.embedding, normals=1),
                "transe": replace(config.embedding, transh=False)}
    graphs = {name: TrainedGraph.train(train, replace(config, embedding=embedding), progress)
              for name, embedding in variants.items()}
    rankers: dict[str, Ranker] = {name: g.ranker() for name, g in graphs.items()}
    rankers["sbm"] = SimilarityRanker(train)
    groups = [s.group for s in contexts.skills]
    result: dict[str, Any] = {name: metrics(*score_matrix(r, held), groups)
                              for name, r in rankers.items()}
    for name, graph in graphs.items():
        result[name]["train_seconds"] = graph.train_seconds
    result["held_out_pairs"] = int(held.env.shape[0] * held.env.shape[1])
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        ids = [s.id for s in contexts.skills]
        box_skill = BOX_SKILL if BOX_SKILL in ids else ids[0]
        plot_score_boxes(rankers, held, box_skill, out / "score_boxes.png")
        plot_tsne(graphs["rsg"], held, out / "tsne.png", seed)
    return result


def plot_score_boxes(rankers: dict[str, Ranker], held: GraphContexts, skill_id: str,
                     path: Path) -> None:
    """Per method, the scores of one skill for the held-out task contexts of every task
    (S_task) and the environment contexts of every env class (S_env)."""
    plt = pyplot()
    ids = [s.id for s in held.skills]
    col = ids.index(skill_id)
    k, m = held.env.shape[:2]
    tasks = [s.task for s in held.skills]
    envs = [s.env_class for s in held.skills]
    fig, axes = plt.subplots(2, len(rankers), figsize=(6 * len(rankers), 9), squeeze=False)
    for j, (name, ranker) in enumerate(rankers.items()):
        s_env, s_task = ranker.scores(held.env.reshape(k * m, 3),
                                      held.task.reshape(k * m, *held.task.shape[2:]))
        owner = np.repeat(np.arange(k), m)
        for row, (scores, labels, title) in enumerate(
                [(s_task[:, col], tasks, "task classes"), (s_env[:, col], envs, "env classes")]):
            names = sorted(set(labels))
            data = [scores[[labels[o] == n for o in owner]] for n in names]
            ax = axes[row, j]
            ax.boxplot(data, vert=False, showfliers=False)
            ax.set_yticks(range(1, len(names) + 1), names, fontsize=6)
            ax.set_xlim(-0.02, 1.02)
            ax.set_title(f"{name}: {skill_id} across {title}", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def plot_tsne(graph: TrainedGraph, held: GraphContexts, path: Path, seed: int = 0) -> None:
    """t-SNE (scikit-learn) of environment and task contexts, raw and encoded, and of the
    learned skill vectors, coloured by class."""
    from sklearn.manifold import TSNE

    plt = pyplot()
    rng = np.random.default_rng(seed)
    k, m = held.env.shape[:2]
    owner = np.repeat(np.arange(k), m)
    env_label = np.array([held.skills[o].env_class for o in owner])
    task_label = np.array([held.skills[o].task for o in owner])

    def sample(labels: np.ndarray) -> np.ndarray:
        return np.concatenate([rng.permutation(np.flatnonzero(labels == c))
                               [:TSNE_POINTS_PER_CLASS] for c in np.unique(labels)])

    env_rows, task_rows = sample(env_label), sample(task_label)
    env_raw = graph.scale.env(held.env.reshape(k * m, 3))[env_rows]
    task_raw = graph.scale.task(held.task.reshape(k * m, *held.task.shape[2:]))[task_rows]
    with torch.no_grad():
        env_learned = graph.model.encode_env(torch.as_tensor(env_raw, dtype=torch.float32))
        task_learned = graph.model.encode_task(torch.as_tensor(task_raw, dtype=torch.float32))
    skills = graph.model.skills.detach().numpy()
    skill_envs = np.array([s.env_class for s in graph.contexts.skills])
    skill_tasks = np.array([s.task for s in graph.contexts.skills])
    panels = [("environments, raw", env_raw, env_label[env_rows]),
              ("environments, encoded", env_learned.numpy(), env_label[env_rows]),
              ("tasks, raw", task_raw, task_label[task_rows]),
              ("tasks, encoded", task_learned.numpy(), task_label[task_rows]),
              ("skills by env class", skills, skill_envs), ("skills by task", skills, skill_tasks)]
    fig, axes = plt.subplots(2, 3, figsize=(16, 10))
    for ax, (title, x, labels) in zip(axes.T.ravel(), panels, strict=True):
        xy = TSNE(perplexity=min(30, len(x) - 1), random_state=seed).fit_transform(x)
        classes = sorted(set(labels))
        colours = plt.get_cmap("tab20" if len(classes) <= 20 else "gist_ncar")
        for c, name in enumerate(classes):
            sel = labels == name
            ax.scatter(*xy[sel].T, s=4, color=colours(c / max(1, len(classes) - 1)),
                       label=name)
        ax.set_title(title)
        ax.set_xticks([])
        ax.set_yticks([])
        if len(classes) <= 12:
            ax.legend(fontsize=5, markerscale=2, loc="best")
    fig.tight_layout()
    save_figure(fig, path)
