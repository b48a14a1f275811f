"""``rsg run "COMMAND"`` (or ``--sketch FILE``) and ``rsg parkour``: the agent on a course;
the summary to stdout, the video, decision log and summary to ``--out``."""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from rsg.cli_types import LEARN_HELP, LIBRARY_HELP, add_llm_arguments, seed


def _agent(args: argparse.Namespace):
    from agent.loop import Agent, AgentConfig
    from perception.cli import llm_config
    from perception.models import make_terrain_model
    from perception.offline import OfflineTerrainModel
    from rsg.graph.cli import load_graph
    from rsg.skills.library import SkillLibrary

    terrain = (make_terrain_model("offline") if args.llm == "offline"
               else make_terrain_model("fused", llm_config(args, args.llm)))
    # offline answers come in milliseconds: scheduled, a seed gives one run; an LLM's take
    # seconds, so they are used when they arrive
    config = AgentConfig(video=not args.no_video, pushes=not args.no_pushes,
                         allow_finetune=args.allow_finetune,
                         perception_latency_s=AgentConfig.perception_latency_s
                         if args.llm == "offline" else None)
    return Agent(load_graph(args.path), SkillLibrary(args.path), terrain, config,
                 fallback=OfflineTerrainModel())


def _report(summary: dict, args: argparse.Namespace) -> int:
    """The summary: one line of JSON with ``--json``, else readable lines."""
    from agent.progress import summary_text

    if args.json:
        print(json.dumps(summary))
        return 0
    out = Path(args.out)
    files = [str(out / name) for name in ("run.mp4", "decisions.jsonl", "summary.json")
             if name != "run.mp4" or not args.no_video]
    print(summary_text(summary, files))
    return 0


def _run_with_status(agent, intents: list, course, args: argparse.Namespace,
                     **options) -> dict:
    """``agent.run`` with a status line on stderr while it runs (none with ``--json``)."""
    from agent.progress import StatusLine

    status = None if args.json else StatusLine()
    try:
        return agent.run(intents, course, args.seed, Path(args.out), progress=status,
                         **options)
    finally:
        if status is not None:
            status.close()


def run(args: argparse.Namespace) -> int:
    """Run a command or a sketch. The offline parser refuses a command before anything
    heavy loads; with an LLM the graph loads while the model reads the command.
    ``startup_wall_s``: from here to the agent's start (``first_action_wall_s`` counts from
    there)."""
    started = time.perf_counter()
    parsed, agent = _sketch(args) if args.sketch is not None else _parse(args)
    if args.plan_only:
        from agent.progress import plan_text

        shown = plan(parsed)
        print(json.dumps(shown) if args.json else plan_text(shown))
        return 0
    course = _course(args)
    agent = agent or _agent(args)
    startup_wall_s = time.perf_counter() - started
    summary = _run_with_status(agent, parsed.intents, course, args)
    _learn(agent, summary, args)
    summary["startup_wall_s"] = round(startup_wall_s, 2)
    summary["unknown_words"], summary["intents_source"] = parsed.unknown_words, parsed.source
    summary["ignored_words"] = parsed.ignored_words
    return _report(summary, args)


def _parse(args: argparse.Namespace):
    """(the parsed command, the agent when it was loaded meanwhile, else None)."""
    from agent.llm_intents import parse_intents
    from perception.cli import llm_config

    if args.text is None:
        raise ValueError("give a COMMAND to run, or --sketch FILE")
    agent = None
    with ThreadPoolExecutor(1) as pool:
        config = None if args.llm == "offline" else llm_config(args, args.llm)
        parsing = pool.submit(parse_intents, args.text, args.llm, config)
        if args.llm != "offline" and not args.plan_only:
            agent = _agent(args)
        return parsing.result(), agent  # IntentError -> exit 2, nothing run


def _sketch(args: argparse.Namespace):
    """(a parsed command of the one intent of walking the ``--sketch`` file at ``--speed``,
    None: no agent loaded yet)."""
    from agent.intents import ParsedCommand
    from agent.profiles import sketch_intent
    from rsg.sketches import load_sketch

    if args.text is not None:
        raise ValueError("give a COMMAND or --sketch FILE, not both")
    path = Path(args.sketch)
    intent = sketch_intent(load_sketch(path, args.metres_per_pixel), args.speed,
                           name=f"sketch {path.name}")
    return ParsedCommand(intents=[intent], source="sketch"), None


def _course(args: argparse.Namespace):
    """``--env CLASS``: a course of that class's midpoint instance; else ``--course``."""
    from sim.course import course_by_name, single_env_course
    from sim.terrain import get_env_class

    if args.env is not None:
        return single_env_course(get_env_class(args.env).midpoint())
    return course_by_name(args.course, args.seed)


def plan(parsed) -> dict:
    """What a parsed command would run, intent by intent: the task (or the free command), the
    body-frame command (vx m/s, vy m/s, yaw rate rad/s), and how long (s, m or a terrain)."""
    free = ("vx_mps", "vy_mps", "yaw_rate_radps")  # a free description's; ``command`` for all
    return {"intents": [{**i.model_dump(exclude=set(free)),
                         "command": dict(zip(free, i.command, strict=True)),
                         "seconds": round(i.seconds(), 3)} for i in parsed.intents],
            "unknown_words": parsed.unknown_words, "ignored_words": parsed.ignored_words,
            "source": parsed.source}


def parkour(args: argparse.Namespace) -> int:
    from agent.intents import parkour_intents
    from sim.course import course_by_name

    course = course_by_name(args.course, args.seed)
    agent = _agent(args)
    summary = _run_with_status(agent, parkour_intents(), course, args,
                               knock_at_s=args.knock_at, until_end=True)
    _learn(agent, summary, args)
    return _report(summary, args)


def _learn(agent, summary: dict, args: argparse.Namespace) -> None:
    """``--learn``: the run's learned composites saved as skills of the library it read
    (the user's, never the shipped one: ``rsg.cli``) and grown into its graph."""
    if args.learn:
        from rsg.adapt.learned import save_learned

        summary["learned"] = [item.describe() for item in agent.learned]
        summary["grown"] = save_learned(Path(args.path), agent.learned)


def add_arguments(parser: argparse.ArgumentParser, default_out: str,
                  default_course: str) -> None:
    """The options ``rsg run`` and ``rsg parkour`` share."""
    parser.add_argument("--course", default=default_course,
                        help="flat, default (the parkour course), random (generated from "
                             "--seed) or a course JSON file")
    parser.add_argument("--llm", choices=["offline", "gemini", "openai"], default="offline",
                        help="the provider that reads the command and the terrain (with "
                             "the measured slope and roughness), offline on any failure")
    add_llm_arguments(parser)
    parser.add_argument("--seed", type=seed, default=0,
                        help="the run's seed (pushes, randomisation, a random course)")
    parser.add_argument("--out", default=default_out,
                        help="folder for run.mp4, decisions.jsonl and summary.json")
    parser.add_argument("--path", type=Path, help=LIBRARY_HELP)
    parser.add_argument("--no-video", action="store_true", help="write no run.mp4 (faster)")
    parser.add_argument("--no-pushes", action="store_true", help="random pushes off")
    parser.add_argument("--allow-finetune", action="store_true",
                        help="fine-tune with PPO when S < 0.7 (minutes; else compose)")
    parser.add_argument("--learn", action="store_true", help=LEARN_HELP)
    parser.add_argument("--json", action="store_true",
                        help="print the summary as one line of JSON, and no status line")


def bench(args: argparse.Namespace) -> int:
    """The control loop's speed (simulated over wall time) on the flat course, perception
    off (the first frame only) and at 2 Hz with the offline estimator, no video."""
    from dataclasses import replace

    from agent.intents import TaskIntent
    from agent.loop import Agent, AgentConfig
    from perception.offline import OfflineTerrainModel
    from rsg.graph.cli import load_graph
    from rsg.skills.library import SkillLibrary
    from sim.course import course_by_name

    graph, library = load_graph(args.path), SkillLibrary(args.path)
    base = AgentConfig(video=False, pushes=False, max_sim_s=args.seconds)
    intent = TaskIntent(task="Forward Walking", duration_s=args.seconds)
    figures = {}
    for name, hz in (("perception_off", 0.0), ("perception_2hz", 2.0)):
        agent = Agent(graph, library, OfflineTerrainModel(), replace(base, perception_hz=hz))
        summary = agent.run([intent], course_by_name("flat"), seed=0)
        figures[name] = {"sim_s": summary["sim_s"], "wall_s": summary["wall_s"],
                         "real_time_factor": round(summary["sim_s"] / summary["wall_s"], 2)}
    print(json.dumps(figures) if args.json else json.dumps(figures, indent=2))
    return 0


def bench_parkour(args: argparse.Namespace) -> int:
    """``rsg bench parkour``: the agent over seeds (``agent.parkour_bench``); JSON and plot
    to ``--out``."""
    from agent.parkour_bench import ParkourBenchConfig, plot_parkour, run_parkour_bench
    from sim.course import course_by_name
    from sim.files import write_json

    seeds = ParkourBenchConfig.seeds if args.seeds is None else args.seeds
    if seeds < 1 or args.workers < 1:
        raise ValueError("--seeds and --workers must be at least 1")
    config = ParkourBenchConfig(seeds=seeds, first_seed=args.first_seed,
                                course=args.course or "default", knock_at_s=args.knock_at,
                                pushes=not args.no_pushes, workers=args.workers,
                                learn=args.learn)
    course_by_name(config.course, config.first_seed)  # a bad course: exit 2 now
    result = run_parkour_bench(Path(args.path), config, progress=not args.json,
                               ray_address=args.ray)
    out = Path(args.out or "out/bench_parkour")
    write_json(out / "parkour_bench.json", result)
    plot_parkour(result, out / "parkour_bench.png")
    figures = {k: v for k, v in result.items() if k != "per_run"}
    print(json.dumps(result) if args.json else json.dumps(figures, indent=2))
    return 0


def decisions(args: argparse.Namespace) -> int:
    """``rsg eval decisions``: regret of the agent's choices per ranker (``agent.decisions``)."""
    from dataclasses import replace

    from agent.decision_figures import plot_regret
    from agent.decisions import DecisionConfig, evaluate_decisions
    from sim.files import write_json

    config = DecisionConfig.quick() if args.quick else DecisionConfig()
    config = replace(config, workers=args.workers)
    result = evaluate_decisions(Path(args.path), config, progress=not args.json,
                                ray_address=args.ray)
    out = Path(args.out)
    write_json(out / "decisions.json", result)
    plot_regret(result, out / "decisions.png")
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"{'ranker':8s} {'median regret':>13s} {'within 0.10':>11s} {'worse falls':>11s}")
    for name, figures in (*((r, result[r]) for r in ("rsg", "sbm", "lookup")),
                          *((f"{r} (out)", result["out_of_range"][r]) for r in
                            ("rsg", "lookup"))):
        print(f"{name:14s} {figures['median_regret']:7.3f} {figures['within_0_10']:11.2f} "
              f"{figures['worse_falls']:11d}  ({figures['pairs']} pairs)")
    print(f"pairs and plot in {out}")
    return 0
