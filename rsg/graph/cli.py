"""The graph's subcommands (``rsg graph``, ``rsg query``, ``rsg train graph``, ``rsg eval
graph``, ``rsg bench graph``); ``rsg.cli`` builds the parser and calls these."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rsg.graph.data import GraphContexts
from rsg.graph.trained import TrainedGraph


def load_contexts(library: Path) -> GraphContexts:
    from rsg.skills.library import SkillLibrary

    return GraphContexts.from_library(SkillLibrary(library))


def load_graph(library: Path) -> TrainedGraph:
    """The trained graph saved with the library at ``library``."""
    return TrainedGraph.load(library, load_contexts(library))


def graph_info(args: argparse.Namespace) -> int:
    from rsg.graph.store import SkillGraph

    if args.action == "export":
        if not args.out or Path(args.out).suffix not in (".graphml", ".json"):
            print("rsg graph export: give --out FILE.graphml or FILE.json", file=sys.stderr)
            return 2
        out = Path(args.out)
        if args.contexts_as_nodes:
            SkillGraph.from_contexts(load_contexts(args.path)).export(out)
            print(f"wrote {out}")
            return 0
        return _export_skill_level(load_graph(args.path), out)
    counts = SkillGraph.from_contexts(load_contexts(args.path)).counts()
    if args.json:
        print(json.dumps(counts))
        return 0
    for title, table in counts.items():
        print(f"{title.replace('_', ' ')}:")
        for name, n in sorted(table.items()):
            print(f"  {name:32s} {n}")
    return 0


def _export_skill_level(graph: TrainedGraph, out: Path) -> int:
    """``store.skill_level`` with each skill's scores for its own class's midpoint and its
    own task's query (a table task's named query on its anchor class, a new task's mean
    context), and the contexts beside as ``.contexts.npz``."""
    import numpy as np

    from rsg.graph.data import named_task_profile
    from rsg.graph.store import skill_level, write_contexts, write_graph
    from sim.tasks import TASKS
    from sim.terrain import ENV_CLASSES

    contexts, ranker = graph.contexts, graph.ranker()
    tasks = sorted({s.task for s in contexts.skills})
    # a class of the table (a user's own class has no midpoint: its skills score NaN)
    known = sorted({s.env_class for s in contexts.skills if s.env_class in ENV_CLASSES})
    envs = np.array([[m.friction, m.flatness, m.slope_rad]
                     for m in (ENV_CLASSES[c].midpoint() for c in known)]).reshape(-1, 3)
    profiles = np.array([named_task_profile(contexts, t) if t in TASKS else
                         contexts.task[[k for k, s in enumerate(contexts.skills)
                                        if s.task == t]].mean(axis=(0, 1)) for t in tasks])
    s_env_all = ranker.scores(envs, np.zeros((len(envs), *profiles.shape[1:])))[0]
    s_task_all = ranker.scores(np.zeros((len(tasks), 3)), profiles)[1]
    s_env = np.array([s_env_all[known.index(s.env_class), k] if s.env_class in known
                      else np.nan for k, s in enumerate(contexts.skills)])
    s_task = np.array([s_task_all[tasks.index(s.task), k]
                       for k, s in enumerate(contexts.skills)])
    write_graph(skill_level(contexts, s_env, s_task), out)
    arrays = out.with_suffix(".contexts.npz")
    write_contexts(contexts, arrays)
    print(f"wrote {out} and {arrays}")
    return 0


def query(args: argparse.Namespace) -> int:
    from rsg.contexts import EnvQuery, TaskQuery
    from rsg.graph.inference import Thresholds
    from sim.tasks import get_task
    from sim.terrain import get_env_class

    if (args.execute is None) != (args.compose is None):
        raise ValueError("give both --execute and --compose, or neither (the graph's own)")
    if args.env:
        mid = get_env_class(args.env).midpoint()
        env = EnvQuery(**mid.model_dump())
    elif None not in (args.friction, args.flatness, args.slope):
        env = EnvQuery(friction=args.friction, flatness=args.flatness, slope_rad=args.slope)
    else:
        raise ValueError("give --env CLASS, or --friction, --flatness and --slope")
    kind, named = None, None
    if args.task:  # an unknown name is refused before the graph loads
        spec = get_task(args.task)
        kind, named = spec.kind, spec.name
    elif args.task_profile:
        task = TaskQuery.from_json(Path(args.task_profile).read_text())
    else:
        raise ValueError("give --task NAME or --task-profile FILE")
    graph = load_graph(args.path)
    thresholds = (graph.thresholds if args.execute is None
                  else Thresholds(args.execute, args.compose))
    if args.task:
        task = graph.named_task(args.task, env)
    result = graph.infer(env, task, args.k, thresholds, kind, named)  # as the agent asks it
    if args.json:
        print(result.model_dump_json())
        return 0
    among = (f"the skills of {result.task}" if result.task else
             f"the skills of kind {result.kind}" if result.kind else "every skill")
    print(f"ranked among {among}\n{'skill':50s} {'S':>6s} {'S_task':>7s} {'S_env':>6s}")
    for r in result.ranked:
        print(f"{r.skill:50s} {r.score:6.3f} {r.score_task:7.3f} {r.score_env:6.3f}")
    print(f"mode: {result.mode} (execute at S >= {thresholds.execute:.3f}, compose at >= "
          f"{thresholds.compose:.3f})")
    return 0


def train(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from rsg.graph.model import EmbeddingConfig
    from rsg.graph.training import TrainConfig

    if args.refit:
        graph = load_graph(args.path)  # with the library's contexts, the rebuilt skills' too
        unknown = sorted(set(args.refit) - {s.id for s in graph.contexts.skills})
        if unknown:
            print(f"rsg train graph: no skill {', '.join(unknown)} in {args.path}",
                  file=sys.stderr)
            return 2
        for skill_id in args.refit:
            renewed = graph.contexts.subset([skill_id])
            graph.refit(skill_id, renewed.env[0], renewed.task[0])
        folder = graph.save(args.path)
        print(f"refit {', '.join(args.refit)}, the other skills kept; saved to {folder}")
        return 0
    config = replace(TrainConfig(), embedding=EmbeddingConfig(transh=args.method == "transh"))
    if args.steps:
        config = replace(config, steps=args.steps)
    graph = TrainedGraph.train(load_contexts(args.path), config)
    folder = graph.save(args.path)
    print(f"trained {args.method} on {len(graph.contexts.skills)} skills in "
          f"{graph.train_seconds:.0f} s; saved to {folder}")
    return 0


def evaluate(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from rsg.graph.evaluation import evaluate_graph
    from rsg.graph.training import TrainConfig
    from sim.files import write_json

    config = replace(TrainConfig(), steps=args.steps) if args.steps else TrainConfig()
    out = Path(args.out)
    result = evaluate_graph(load_contexts(args.path), config, out, progress=not args.json)
    write_json(out / "graph.json", result)
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{'method':8s} {'top1':>6s} {'top5':>6s} {'group_top1':>10s} {'self_median':>11s} "
          f"{'other_median':>12s}")
    for name in ("rsg", "transh_1", "transe", "sbm"):
        m = result[name]
        print(f"{name:8s} {m['top1']:6.3f} {m['top5']:6.3f} {m['group_top1']:10.3f} "
              f"{m['self_median']:11.3f} {m['other_median']:12.3f}")
    print(f"{result['held_out_pairs']} held-out pairs; plots in {out}")
    return 0


def choice(args: argparse.Namespace) -> int:
    from rsg.graph.choice import evaluate_choice, plot_choice
    from sim.files import write_json

    graph = load_graph(args.path)
    result = evaluate_choice(graph.ranker(), graph.contexts, args.path, args.task,
                             args.episodes, workers=args.workers, progress=not args.json,
                             ray_address=args.ray)
    out = Path(args.out)
    write_json(out / "choice.json", result)
    plot_choice(result, out / "choice.png")
    if args.json:
        print(json.dumps(result))
        return 0
    for r in result["classes"]:
        first, best = r["candidates"][r["first"]], r["candidates"][r["best"]]
        print(f"{r['env']:26s} first {r['first']:40s} {first['distance_m']:5.2f} m "
              f"{first['falls']:2d} falls | best {r['best']:40s} {best['distance_m']:5.2f} m "
              f"{best['falls']:2d} falls | {'ok' if r['passed'] else 'MISS'}")
    print(f"{result['passed']} of {result['n_classes']} classes pass; plot in {out}")
    return 0


def bench(args: argparse.Namespace) -> int:
    from rsg.graph.latency import run

    shipped = None
    try:
        shipped = load_graph(args.path).ranker()
    except (ValueError, OSError) as err:
        print(f"rsg bench graph: no shipped graph ({err}); synthetic sizes only",
              file=sys.stderr)
    figures = run(shipped)
    if args.json:
        print(json.dumps(figures))
        return 0
    for n, single, batched in zip(figures["n_skills"], figures["ms_per_query"],
                                  figures["ms_per_query_batched"], strict=True):
        print(f"{n:>7d} skills: {single:8.3f} ms per query, {batched:8.4f} ms batched")
    return 0
