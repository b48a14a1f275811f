"""``rsg library ACTION``: build, inspect, verify, report on and edit a skill library."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rsg.skills.library import MANIFEST, SkillLibrary

REFIT_AT_MOST = 20  # changed skills refit alone (10 s each); more: retrain (14 minutes)


def library(args: argparse.Namespace) -> int:
    """``rsg library build|info|verify|report|contexts|transfer|forget``."""
    if args.action == "build":
        return _library_build(args)
    if args.action == "forget":
        return _library_forget(args)
    if not (Path(args.path) / MANIFEST).is_file():
        raise FileNotFoundError(f"no skill library in {args.path} (build one with "
                                f"`rsg library build`)")
    library = SkillLibrary(args.path)
    if args.action == "contexts":
        from rsg.skills.collect import record_task_contexts

        record_task_contexts(library, args.skill or None, args.workers, ray_address=args.ray)
        print(f"task contexts recorded anew for {len(args.skill or library.ids)} skills in "
              f"{args.path}; retrain the graph with `rsg train graph`")
        return 0
    if args.action == "transfer":
        return _library_transfer(library, args)
    if args.action == "verify":
        problems = library.verify()
        for line in problems:
            print(line)
        print(f"{len(library) - len(problems)} of {len(library)} skill files good in {args.path}")
        return 2 if problems else 0
    if args.action == "info":
        return _library_info(library, args)
    return _library_report(library, args)


def _library_build(args: argparse.Namespace) -> int:
    """Build (or resume) a library, the ``--rebuild`` skills dropped first."""
    from rsg.skills.budgets import BuildConfig
    from rsg.skills.collect import build_library
    from sim.tasks import TASKS, get_task
    from sim.terrain import get_env_class

    config = BuildConfig.quick() if args.quick else BuildConfig(workers=args.workers)
    only = None
    if args.quick:
        only = [("Forward Walking", "Indoor Floor"), ("Jump in Place", "Indoor Floor"),
                ("Forward Walking", "Grassland")]
    if args.rebuild:
        stale = SkillLibrary(args.path)
        tasks = {t.lower() for t in TASKS}
        ids = {n for n in args.rebuild if n in stale.ids}
        names = {get_task(n).name if n.strip().lower() in tasks else get_env_class(n).name
                 for n in args.rebuild if n not in ids}
        stale.remove([r.meta.id for r in stale.manifest.skills
                      if r.meta.id in ids or {r.meta.env_class, r.meta.task} & names])
    library = build_library(str(args.path), config, only=only, ray_address=args.ray)
    print(f"{len(library)} skills in {args.path}")
    return 0


def _library_transfer(library: SkillLibrary, args: argparse.Namespace) -> int:
    """Judge skills against their candidates (``transfer.candidate_ids``); adopt the clearly
    better."""
    from rsg.skills.transfer import TransferConfig, transfer

    verdicts = transfer(library, TransferConfig(workers=args.workers), args.skill or None,
                        ray_address=args.ray)
    changed = sorted(v.skill for v in verdicts.values() if v.adopt is not None)
    for v in verdicts.values():
        if v.adopt is not None:
            print(f"  {v.skill} adopts {v.adopt}")
    print(f"{len(changed)} of {len(verdicts)} skills judged adopted another skill's policy "
          f"in {args.path}")
    if len(changed) > REFIT_AT_MOST:
        print(f"retrain the graph: rsg train graph --path {args.path}")
    elif changed:
        print("refit their graph vectors: rsg train graph --path "
              f"{args.path} " + " ".join(f"--refit {sid}" for sid in changed))
    return 0


def _library_forget(args: argparse.Namespace) -> int:
    """``rsg library forget ID``: one grown skill out of the library and its graph."""
    from rsg.graph.edit import forget

    if not args.skill_id:
        raise ValueError("name the skill to forget: rsg library forget ID")
    forget(Path(args.path), args.skill_id)
    print(f"forgot {args.skill_id} (library and graph) in {args.path}")
    return 0


def _library_info(library: SkillLibrary, args: argparse.Namespace) -> int:
    records = library.manifest.skills
    info: dict[str, Any] = {
        "n_skills": len(records), "tasks": sorted({r.meta.task for r in records}),
        "envs": sorted({r.meta.env_class for r in records}), "path": str(args.path),
        "skills": [{"id": r.meta.id, "task": r.meta.task, "env": r.meta.env_class,
                    "family": r.meta.family} for r in records]}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"{info['n_skills']} skills, {len(info['tasks'])} tasks, "
              f"{len(info['envs'])} environment classes in {args.path}")
        for r in records:
            print(f"  {r.meta.id:55s} {r.meta.family:11s} return {r.meta.train_return}")
    return 0


def _library_report(library: SkillLibrary, args: argparse.Namespace) -> int:
    from rsg.skills.report import heatmap, report

    rows = report(library, args.skill or None, args.episodes, args.pushes, args.workers,
                  progress=not args.json, ray_address=args.ray)
    if args.json:
        print(json.dumps(rows))
    else:
        for row in rows:
            print("  ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                            for k, v in row.items()))
    if args.plot:
        heatmap(rows, Path(args.plot))
    return 0
