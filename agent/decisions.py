"""``rsg eval decisions``: what the agent's skill choices achieve, against the best the library
could have done.

For every class and every task with a skill on it, on held-out instances of the class
(seeds ``DECISION_SEED + k``, apart from every seed a build, a report or perception training
uses), the agent's own decision path runs: the first-person frame rendered on the instance
goes through the offline perception, the named task becomes its query as meant on the
perceived environment, the ranker infers, the mode is chosen (by the ranker's own calibrated
thresholds, ``rsg.graph.calibration``) and the policy realised (``rsg.adapt.realize``: a
composite where the mode composes), and the policy acts in MuJoCo.
Rankers: RSG (the trained graph), SBM (appendix F) and ``lookup`` (the skill of the perceived
class and the named task; where that class has none, of the class nearest the perceived
values that has one). Out-of-range instances (slopes of 0.3-0.45 rad, frictions between the
classes' ranges, steps of 11-14 cm on 0.40-0.45 rad stairs) have no label: each is its own
pair group, with the tasks of the class whose look it has.

Every candidate (every skill of the task, the top ``oracle_top`` of RSG and of SBM among
the skills of the task's kind, whichever task they are of, and the chosen policies) runs
on the same instance with the same seed (common random numbers), one robot each, for
``EPISODE_S`` of the task's kind (``agent.decision_episodes``: the tasks of one dynamics
share their candidates' episodes). The performance of an episode
(``decision_episodes.performance``) is the task's measure: a gait's ``1 - tracking error``
(floored at 0), the skill report's relative error of the mean velocity and yaw rate after
the first second against the command (``rollout.tracking_error``: a walk that turns is
judged on its turn, one faster than asked on its excess); a directional jump's travel per
jump along its
direction as a share of ``flight.JUMP_TRAVEL_M`` (capped at 1), Jump in Place's longest
flight (s), each when the robot lands upright; a roll's share of a full turn; 1 for a stand-up
that ends standing; 0 for any episode that ends in a fall. The oracle of a pair is the library
skill with the best mean performance over the pair's instances; ``regret = 1 - chosen /
oracle`` (0 when the oracle scores 0).
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Set as AbstractSet
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from agent.decision_episodes import dynamics_key, performance, run_policies
from agent.decision_figures import pair_figures, summarise
from rsg.cluster import worker_pool
from rsg.contexts import EnvQuery
from rsg.skills.base import Policy
from sim.course import is_staircase
from sim.tasks import Task, get_task
from sim.terrain import ENV_CLASSES, EnvParams, nearest_class

DECISION_SEED = 20_000
QUICK_TASKS = ("Forward Walking", "Sidestep Left", "Spin Clockwise Slow", "Jump Forward",
               "Standup")


EPISODE_S = {"locomotion": 4.0, "jump": 3.0, "roll": 5.0, "standup": 5.0}  # by task kind
# Judged by the pose reached at the end, a roll or a stand-up keeps its whole time under
# ``episode_scale``: at 0.75 of 5 s, stand-ups that stand in 4 s counted as failures (on
# DownStairs 1 of 3 against 3 of 3 for another class's).
UNSCALED_KINDS = frozenset({"roll", "standup"})


@dataclass(frozen=True)
class DecisionConfig:
    instances_per_class: int = 5
    out_of_range: int = 20
    episode_scale: float = 1.0  # of ``EPISODE_S``, except ``UNSCALED_KINDS``
    oracle_top: int = 10
    tasks: tuple[str, ...] | None = None  # None: every task
    workers: int = 2

    def episode_s(self, kind: str) -> float:
        """The episode of a task of ``kind`` (s)."""
        scale = 1.0 if kind in UNSCALED_KINDS else self.episode_scale
        return EPISODE_S[kind] * scale

    @classmethod
    def quick(cls) -> DecisionConfig:
        return cls(instances_per_class=3, out_of_range=4, episode_scale=0.75, oracle_top=3,
                   tasks=QUICK_TASKS)


@dataclass(frozen=True)
class Instance:
    """A held-out terrain: its values (rendered and simulated), its class label (None out
    of range), the class whose look and tasks it has, and its seed."""

    params: EnvParams
    label: str | None
    group: str  # the pair group: the class, or ``out of range k``
    seed: int


# A stair instance is redrawn until it has two risers within a 0.6 m/s walk's 4 s
# (``sim.course.is_staircase``, as the random courses draw theirs): the table's stair slopes
# reach 0, and a DownStairs draw at -0.0498 rad (6.7 cm risers 1.3 m apart) was level ground
# to the camera, read as Grass and Sand.
STAIRS_REACH_M = 2.4


def in_range_instances(per_class: int) -> list[Instance]:
    """``per_class`` held-out instances of every class (seeds ``DECISION_SEED + k``), stair
    instances staircases within ``STAIRS_REACH_M``."""
    out = []
    for name, cls in ENV_CLASSES.items():
        for k in range(per_class):
            seed = DECISION_SEED + k
            rng = np.random.default_rng([seed, zlib.crc32(name.encode())])
            params = cls.sample(rng)
            while cls.surface == "stairs" and not is_staircase(params, STAIRS_REACH_M):
                params = cls.sample(rng)
            out.append(Instance(params, name, name, seed))
    return out


def out_of_range_instances(count: int) -> list[Instance]:
    """``count`` instances outside every class's ranges, in four kinds taken in turn (instance
    ``k`` of kind ``k % 4``), listed kind by kind."""
    kinds = (("Marble Slope Uphill", {"slope_rad": (0.30, 0.45)}),
             ("Marble Slope Downhill", {"slope_rad": (-0.45, -0.31)}),
             ("Grassland", {"friction": (0.15, 0.28)}),  # between pebbles' 0.1 and sand's 0.3
             ("UpStairs", {"flatness": (11.0, 14.0), "slope_rad": (0.41, 0.45)}))
    out = []
    for k in sorted(range(count), key=lambda k: k % len(kinds)):
        name, ranges = kinds[k % len(kinds)]
        rng = np.random.default_rng([DECISION_SEED + 500 + k, zlib.crc32(name.encode())])
        values = ENV_CLASSES[name].sample(rng).model_dump()
        values.update({key: float(rng.uniform(*r)) for key, r in ranges.items()})
        out.append(Instance(EnvParams(**values), None, f"out of range {k}",
                            DECISION_SEED + 500 + k))
    return out


def lookup_skill(ids: AbstractSet[str], task: str, query: EnvQuery) -> str:
    """The skill of the perceived class and the task, else of the class nearest the
    perceived values among those that have the task."""
    from rsg.skills.collect import skill_id

    own = skill_id(task, query.env_class) if query.env_class else None
    if own is not None and own in ids:
        return own
    having = [c for c in ENV_CLASSES.values() if skill_id(task, c.name) in ids]
    if not having:
        raise ValueError(f"the library has no skill for the task {task!r}")
    return skill_id(task, nearest_class(query, having).name)


class _Worker:
    """What a worker process keeps: the graph, its rankers, the library, perception."""

    def __init__(self, library_root: str, config: DecisionConfig) -> None:
        from perception.offline import OfflineTerrainModel
        from rsg.adapt.realize import PolicyRealizer, RealizeConfig
        from rsg.graph.calibration import calibrated_thresholds
        from rsg.graph.cli import load_graph
        from rsg.graph.inference import Ranker, SimilarityRanker
        from rsg.skills.library import SkillLibrary

        torch.set_num_threads(1)
        self.graph = load_graph(Path(library_root))
        self.library = SkillLibrary(library_root)
        self.ids = frozenset(self.library.ids)
        self.rankers: dict[str, Ranker] = {"rsg": self.graph.ranker(),
                                           "sbm": SimilarityRanker(self.graph.contexts)}
        # each ranker's modes calibrated to its own scores (``rsg.graph.calibration``)
        self.thresholds = {"rsg": self.graph.thresholds,
                           "sbm": calibrated_thresholds(self.rankers["sbm"],
                                                        self.graph.contexts)}
        self.realizer = PolicyRealizer(self.library, RealizeConfig())
        self.perception = OfflineTerrainModel()
        self.config = config

    def evaluate(self, instance: Instance) -> dict:
        """``rows`` (one per task on the instance) of candidates' and choices' figures, and
        the seconds spent rendering and perceiving the frame, deciding (composing included)
        and running the episodes."""
        from perception.evaluate import FRAME_SIZE
        from sim.cameras import render_ego

        perceiving = time.perf_counter()
        frame = render_ego(instance.params, seed=instance.seed, width=FRAME_SIZE[0],
                           height=FRAME_SIZE[1])
        query = self.perception.perceive([frame])
        look = instance.params.env_class
        started = time.perf_counter()
        decisions = [self._decide(get_task(s.task), query)
                     for s in self.graph.contexts.skills if s.env_class == look
                     and (self.config.tasks is None or s.task in self.config.tasks)]
        decided = time.perf_counter()
        by_dynamics: dict[tuple, list[_Decision]] = {}
        for decision in decisions:
            by_dynamics.setdefault(dynamics_key(decision.task), []).append(decision)
        rows = []
        for group in by_dynamics.values():
            rows += self._run(group, instance)
        return {"rows": rows, "perceive_s": started - perceiving,
                "decide_s": decided - started, "episodes_s": time.perf_counter() - decided}

    def _decide(self, task: Task, query: EnvQuery) -> _Decision:
        """Each ranker's choice for ``task`` on the perceived ``query``, and the candidates."""
        from rsg.graph.inference import infer, named_task_query

        chosen: dict[str, tuple[str, str, Policy]] = {}
        ranked: dict[str, list[tuple[str, float]]] = {}
        candidates = {s.id for s in self.graph.contexts.skills if s.task == task.name}
        for name, ranker in self.rankers.items():
            profile = named_task_query(ranker, self.graph.contexts, task.name, query)
            inference = infer(ranker, query, profile, k=self.config.oracle_top,
                              thresholds=self.thresholds[name], kind=task.kind,
                              named=task.name)
            # the oracle's pool holds the kind's best-ranked, not only the named task's
            pool = infer(ranker, query, profile, k=self.config.oracle_top, kind=task.kind)
            candidates |= {r.skill for r in [*inference.ranked, *pool.ranked]}
            ranked[name] = [(r.skill, round(r.score, 4)) for r in inference.ranked]
            realized = self.realizer.realize(inference, query, profile, task.name, task=task,
                                             thresholds=self.thresholds[name])
            chosen[name] = (realized.name, realized.mode, realized.policy)
        pick = lookup_skill(self.ids, task.name, query)
        chosen["lookup"] = (pick, "execute", self.realizer.skill(pick))
        return _Decision(task, sorted(candidates | {pick}), chosen, ranked, query)

    def _run(self, decisions: list[_Decision], instance: Instance) -> list[dict]:
        """The rows of ``decisions`` (tasks of one ``dynamics_key``): every distinct policy
        among their candidates' library skills (``SkillRecord.policy_fingerprint``: adopted
        ones repeat) and every composite chosen, each one episode on the instance, each
        task's figures read off the episodes it needs."""
        skills = sorted({sid for d in decisions for sid in d.candidates})
        first = self.library.first_of_policy(skills)
        acting = list(dict.fromkeys(first.values()))
        robot_of_acting = {sid: k for k, sid in enumerate(acting)}
        robot = {sid: robot_of_acting[first[sid]] for sid in skills}
        composites = list({id(c[2]): c[2] for d in decisions for c in d.chosen.values()
                           if c[0] not in self.ids}.values())
        robot_of_composite = {id(c): len(acting) + k for k, c in enumerate(composites)}
        task = decisions[0].task
        outcome = run_policies([self.realizer.skill(sid) for sid in acting] + composites,
                               instance.params, task, instance.seed,
                               self.config.episode_s(task.kind))
        rows = []
        for d in decisions:
            perf = performance(d.task, outcome)

            def figures(k: int, perf: np.ndarray = perf) -> tuple[float, bool]:
                return float(perf[k]), bool(outcome["fell"][k])

            chosen = {}
            for ranker, (name, mode, policy) in d.chosen.items():
                value, fell = figures(robot[name] if name in robot
                                      else robot_of_composite[id(policy)])
                chosen[ranker] = {"policy": name, "mode": mode, "performance": value,
                                  "fell": fell, "ranked": d.ranked.get(ranker, [])}
            rows.append({"group": instance.group, "label": instance.label, "task": d.task.name,
                         "seed": instance.seed, "perceived": d.query.env_class,
                         "query": d.query.model_dump(),
                         "candidates": {sid: figures(robot[sid]) for sid in d.candidates},
                         "chosen": chosen})
        return rows


@dataclass(frozen=True)
class _Decision:
    """One task's candidates (library skill ids), each ranker's choice: (name, mode,
    policy), the name a skill id or ``composite(...)``, each graph ranker's top skills with
    their S, and the perceived query they answered."""

    task: Task
    candidates: list[str]
    chosen: dict[str, tuple[str, str, Policy]]
    ranked: dict[str, list[tuple[str, float]]]
    query: EnvQuery


_WORKER: _Worker | None = None


def _start_worker(library_root: str, config: DecisionConfig) -> None:
    global _WORKER
    _WORKER = _Worker(library_root, config)


def _evaluate(instances: list[Instance]) -> list[dict]:
    assert _WORKER is not None, "the worker was not started"
    return [_WORKER.evaluate(instance) for instance in instances]


def evaluate_decisions(library_root: Path, config: DecisionConfig = DecisionConfig(),
                       progress: bool = True, ray_address: str | None = None) -> dict:
    """The benchmark's JSON (module docstring): per ranker in range, RSG and lookup out of
    range, the per-pair figures, the rows they come from (one per instance and task, with
    each graph ranker's top skills and the perceived query) and where the time went
    (``worker_seconds``: rendering and perceiving the frames, deciding, composing included,
    and the episodes, summed over the workers; the run's wall time); on ``config.workers``
    processes or the Ray cluster at ``ray_address`` (``rsg.cluster.worker_pool``)."""
    from rich.progress import track

    started = time.perf_counter()
    # A class's instances (out of range: a kind's) go to one worker, whose composites of the
    # class serve all of them (``PolicyRealizer``'s cache); the costliest first, so that the
    # cheapest end the run: out of range every query composes, while Indoor Floor and Ice
    # Surface, first in the table, compose in 1 of their 52 pairs (full run).
    groups: dict[str, list[Instance]] = {}
    for instance in (out_of_range_instances(config.out_of_range)
                     + in_range_instances(config.instances_per_class)[::-1]):
        look = instance.label or f"out of range, {instance.params.env_class}"
        groups.setdefault(look, []).append(instance)
    # spawned, not forked: a fork of a process that has rendered inherits its OpenGL context
    # and hangs in the next one it makes
    with worker_pool(config.workers, ray_address, _start_worker, (str(library_root), config),
                     spawn=True) as pool:
        results = [result for chunk in track(pool.map(_evaluate, list(groups.values())),
                                             total=len(groups), description="decisions",
                                             disable=not progress)
                   for result in chunk]
    rows = [row for result in results for row in result["rows"]]
    seconds = {key: round(sum(r[key] for r in results), 1)
               for key in ("perceive_s", "decide_s", "episodes_s")}
    pairs = pair_figures(rows)
    inside = [p for p in pairs if not p["group"].startswith("out of range")]
    outside = [p for p in pairs if p["group"].startswith("out of range")]
    return {**summarise(inside), "out_of_range": summarise(outside, ("rsg", "sbm", "lookup")),
            "config": asdict(config),
            "worker_seconds": {**seconds, "wall_s": round(time.perf_counter() - started, 1)},
            "pairs": pairs, "rows": rows}
