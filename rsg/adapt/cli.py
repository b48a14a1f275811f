"""``rsg bench adapt jfc|slope|sketch``: the adaptation experiments on the shipped graph;
figures to stdout and ``<out>/<experiment>.json``, plots beside them."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def bench(args: argparse.Namespace) -> int:
    from rsg.adapt import experiments, jfc, sketch
    from rsg.graph.cli import load_graph
    from rsg.skills.library import SkillLibrary
    from sim.files import write_json

    if args.experiment is None:
        raise ValueError("name the experiment: rsg bench adapt jfc|slope|sketch")
    graph, library = load_graph(args.path), SkillLibrary(args.path)
    out, seeds = Path(args.out or "out/adapt"), args.seeds or 5
    out.mkdir(parents=True, exist_ok=True)
    if args.experiment == "jfc":
        figures = jfc.bench_jfc(graph, library, out, seeds=seeds, evaluations=args.evaluations,
                                workers=args.workers, progress=not args.json,
                                ray_address=args.ray)
    elif args.experiment == "slope":
        figures = experiments.bench_slope(graph, library, out, evaluations=args.evaluations,
                                          seeds=seeds, progress=not args.json)
    else:
        figures = sketch.bench_sketch(graph, library, out, seeds=seeds,
                                      scratch_steps=args.scratch_steps,
                                      finetune_steps=args.finetune_steps, workers=args.workers,
                                      progress=not args.json, ray_address=args.ray)
    write_json(out / f"{args.experiment}.json", figures)
    summary = {k: v for k, v in figures.items() if not k.startswith("curves")}
    print(json.dumps(summary, indent=None if args.json else 2))
    return 0
