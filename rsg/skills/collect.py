"""Collect the fundamental skill library: one skill per reasonable (task, environment class).

For each pair the skill's parameters are optimised with CMA-ES (``rsg.skills.tune``) on the
task's reward over instances of the class, warm-started from the same task's skill on the
anchor environment (Indoor Floor, built first; where trots fail, from a walk; a few pairs from
a start searched for them, ``PAIR_STARTS``), then its
contexts are recorded:
``env_contexts`` [K, 3] instances (friction, flatness, slope) sampled from the class and
``task_contexts`` [K, 11, 7] eq.-(3) vectors of K rollouts on the first ``CONTEXT_WORLDS`` of
those instances: what the skill does where it is meant to run (the paper rolls out on the
anchor environment; there a stair walk that stalls at every riser records a perfect walk,
``docs/design.md``, "Task contexts").

Objective. CMA-ES maximises the task's goal terms with each step's reward floored at zero
(legged_gym's ``only_positive_rewards``); the regularisers (``REGULARISERS``: torques, action
rate and smoothness, joint acceleration and power) are left out of the objective but kept in
the reported return. With the table's weights a standing A1 out-scores any gait under the
soft PD (torques squared at -0.01: a tuned 0.6 m/s trot returns -33 per 10 s episode, standing
+4.6), so optimising them would optimise the gait away. Roll and stand-up skills are tuned
on the roll made and the time stood instead (``MOTION_FITNESS``): Standup's terms score lying
folded on the belly almost as high as standing. The start and CMA-ES's best candidates are
then compared on held-out instances (``held_out_best``).

Work runs in worker processes; only the parent writes the library, one skill at a time and
atomically, so a build can stop anywhere and resume.
"""

from __future__ import annotations

import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
import torch
from rich.progress import Progress

from rsg.contexts import PROFILE_STEPS, task_vector
from rsg.skills.base import Skill, SkillMeta
from rsg.skills.gait import (
    CLIMB_PARAMS,
    DEFAULT_PARAMS,
    WALK_DOWN_PARAMS,
    WALK_UP_PARAMS,
    GaitSkill,
)
from rsg.skills.library import SkillLibrary
from rsg.skills.motion import (
    JUMP_DEFAULT_PARAMS,
    ROLL_DEFAULT_PARAMS,
    STANDUP_DEFAULT_PARAMS,
    JumpSkill,
    RollSkill,
    StandupSkill,
)
from rsg.skills.rollout import act, skill_sim, tracking_error
from rsg.skills.tune import TuneConfig, config_stats, episode_returns, tune
from sim.tasks import TASKS, Task, get_task
from sim.terrain import ANCHOR_ENV, ENV_CLASSES, EnvParams, get_env_class

REGULARISERS = frozenset({"torques", "action_rate", "action_smoothness", "joint_acc",
                          "joint_power", "joint_power_distribution"})
STAIRS = ("UpStairs", "DownStairs")
SLIPPERY = ("Ice Surface", "Grass and Pebble")  # friction at most 0.1
# Others trot. Gallop too: tuned for 2 m/s on Indoor Floor, the bound reached 1.25 m/s and fell
# in 2 of 6 held-out episodes, a fast trot (4 Hz) 1.96 m/s with no fall.
GAIT_OF_TASK = {"Pace": "pace", "Crawl": "walk"}
# Where the anchor's trot does not carry over, every gait skill walks (three feet down at any
# time), warm-started from the walk for its direction rather than from its anchor: no trot
# tuned on the task reward climbed a step, and on Marble Slope Uphill Forward Walking's
# anchor travelled 0.16 of its command, the up walk 1.02 (4 instances x 2, no fall).
WALK_CLASSES = {"UpStairs": WALK_UP_PARAMS, "Marble Slope Uphill": WALK_UP_PARAMS,
                "DownStairs": WALK_DOWN_PARAMS}
MOTION_FITNESS = {"roll": "roll_turns", "standup": "standing_s"}  # what tunes them
HELD_OUT_SEED = 7919  # offset of the held-out instances' episode seeds
TRACKING_TOLERANCE = 0.15  # relative tracking error below which held-out choices ignore it
CONTEXT_WORLDS = 5  # instances of its class a skill's task contexts are rolled out on


def excluded(task: Task, env_class: str) -> str | None:
    """Why a (task, class) pair has no skill, or None when it is reasonable."""
    if task.kind in ("jump", "roll") and env_class in STAIRS:
        return "no jumping or rolling on stairs"
    if task.kind in ("jump", "roll") and env_class in SLIPPERY:
        return "no jumping or rolling where friction is at most 0.1"
    if task.name == "Gallop" and (env_class in STAIRS + SLIPPERY + ("Uneven Terrains",)):
        return "no gallop on stairs, rough blocks or friction at most 0.1"
    if env_class == "Ice Surface" and task.name in ("Forward Walking Fast", "Spin Clockwise",
                                                    "Spin Counter-clockwise"):
        return "no fast gaits on ice"
    return None


def pairs() -> list[tuple[str, str]]:
    """Every reasonable (task, class), anchor class first."""
    classes = [ANCHOR_ENV] + [c for c in ENV_CLASSES if c != ANCHOR_ENV]
    return [(t, e) for e in classes for t in TASKS if excluded(TASKS[t], e) is None]


def skill_id(task: str, env_class: str) -> str:
    return f"{task}--{env_class}".lower().replace(" ", "_")


def make_skill(task_name: str, env_class: str, params: list[float] | None = None) -> Skill:
    """The structured skill for a task on a class (default or given parameters)."""
    task = get_task(task_name)
    meta = dict(id=skill_id(task_name, env_class), task=task.name, env_class=env_class)
    if task.kind == "jump":
        return JumpSkill(SkillMeta(**meta, family="jump", kind="jump",
                                   params=list(params or JUMP_DEFAULT_PARAMS)))
    if task.kind == "roll":
        return RollSkill(SkillMeta(**meta, family="roll", kind="roll",
                                   params=list(params or ROLL_DEFAULT_PARAMS)))
    if task.kind == "standup":
        return StandupSkill(SkillMeta(**meta, family="standup", kind="standup",
                                      params=list(params or STANDUP_DEFAULT_PARAMS)))
    vx, vy, _, _, _, wz = task.command
    if env_class in WALK_CLASSES:
        gait, default = "walk", WALK_CLASSES[env_class]
    else:
        gait, default = GAIT_OF_TASK.get(task.name, "trot"), DEFAULT_PARAMS
    return GaitSkill(SkillMeta(**meta, family="locomotion", kind=gait,
                               params=list(params or default)), (vx, vy, wz))


def warm_start(task_name: str, env_class: str, library: SkillLibrary) -> list[float] | None:
    """The parameters a skill's tuning starts from: its own of ``PAIR_STARTS``, the walk of
    ``WALK_CLASSES`` or its task's anchor skill; None for an anchor skill (tuned from the
    family's defaults)."""
    if env_class == ANCHOR_ENV:
        return None
    task = get_task(task_name)
    if (task.name, env_class) in PAIR_STARTS:
        return list(PAIR_STARTS[task.name, env_class])
    if env_class in WALK_CLASSES and task.kind == "locomotion":
        return list(WALK_CLASSES[env_class])
    anchor_id = skill_id(task_name, ANCHOR_ENV)
    return library.record(anchor_id).meta.params if anchor_id in library.ids else None


class Budget(NamedTuple):
    """How one skill is tuned: the CMA-ES ``tune`` config, the gait's tuning ``instances``
    (jumps, roll and stand-up are tuned on ``BuildConfig.motion_instances`` of their own) and
    the ``held_out`` instances the finalists are compared on."""

    tune: TuneConfig
    instances: int
    held_out: int


# With the hard budget and 4 held-out instances, Forward Walking on Grass and Pebble kept its
# start, which fell in 6 of 20 report episodes; tuned on three instances for 20 generations of
# 12 and chosen on 16 held-out ones it falls in 1 and travels 0.77 of its command (0.70).
# Jump Backward on Marble Slope Uphill (downhill) landed upright in 14 of 20, then 20.
# Given to Forward Walking on all six hard classes, it made DownStairs fall in 6 (none) and
# UpStairs stop climbing (0.26 of its command, 0.68): what 16 held-out episodes with pushes
# choose does not carry over there.
FOCUS = Budget(TuneConfig(generations=20, popsize=12, sigma0=0.25, pushes=True), 3, 16)
# A start searched for one pair offline, kept as it is: no budget of the build judges a climb
# (the hard budget's candidates never beat WALK_UP_PARAMS, which fell in 13 of 30 episodes on
# unseen instances; CLIMB_PARAMS falls in 2 of 90).
KEEP = Budget(TuneConfig(generations=0), 1, 4)
# The graph cannot tell the three walks of the Forward Walking group apart by their profiles
# (one command), so on UpStairs all three climb: tuned from WALK_UP_PARAMS, Forward Noise fell
# in 7 of 20 report episodes and climbed five steps in 11, and was ranked first for Forward
# Walking; from CLIMB_PARAMS Forward Noise falls in 1 and climbs in 17, Forward Mass in 0
# and 16.
CLIMB_TASKS = ("Forward Walking", "Forward Noise", "Forward Mass")
PAIR_STARTS = {(task, "UpStairs"): CLIMB_PARAMS for task in CLIMB_TASKS}
PAIR_BUDGETS = {("Forward Walking", "Grass and Pebble"): FOCUS,
                ("Jump Backward", "Marble Slope Uphill"): FOCUS,
                **{(task, "UpStairs"): KEEP for task in CLIMB_TASKS}}


@dataclass(frozen=True)
class BuildConfig:
    """Budgets of a build; ``quick()`` is the tiny one the tests use."""

    # Budgets sized for a full build of about 1 hour on 2 cores (82 minutes measured): physics
    # dominates (a 10 s episode of one robot costs about 0.3 s of a core on a height field), so
    # a transferred skill gets about 30 episodes. Pushes on while tuning: tuned without them,
    # Forward Walking fell in 4 of 20 pushed episodes; re-tuned with them, in none.
    anchor: TuneConfig = field(
        default_factory=lambda: TuneConfig(generations=16, popsize=10, pushes=True))
    transfer: TuneConfig = field(
        default_factory=lambda: TuneConfig(generations=4, popsize=6, sigma0=0.1, pushes=True))
    # Classes far from the anchor get a longer, wider search: Forward Walking on Grass and
    # Pebble went from 0.40 of its command (4 falls in 6) with a transfer budget to 0.62 (1 in
    # 4) with 20 generations of 12.
    hard: TuneConfig = field(
        default_factory=lambda: TuneConfig(generations=6, popsize=8, sigma0=0.25, pushes=True))
    hard_classes: tuple[str, ...] = ("Grass and Pebble", "UpStairs", "DownStairs",
                                     "Grassland Slope Downhill", "Marble Slope Downhill",
                                     "Grass and Sand")
    # Pairs the hard budget leaves short get a ``Budget`` of their own (``PAIR_BUDGETS``).
    pair_budgets: dict[tuple[str, str], Budget] = field(
        default_factory=lambda: dict(PAIR_BUDGETS))
    instances: int = 1  # environment instances per CMA-ES evaluation of a gait
    # Held-out instances on which the start and CMA-ES's ``finalists`` best candidates are
    # compared (``held_out_best``): tuned on one instance, Forward Walking on Grassland
    # travelled 0.31 of its command on new instances (3 falls in 6), its anchor 0.60 (none).
    held_out: int = 4
    finalists: int = 3
    # Roll and stand-up: CMA-ES on the roll made or the time stood in 5 s (their rewards
    # cannot tell lying still from rolling or rising), over instances whose seeds also draw
    # the lying pose (belly, side or back). Untuned, the Indoor Floor roll turned fully in
    # 9 of 20 episodes on Marble Slope Uphill, stuck on its back across the slope.
    motion: TuneConfig = field(
        default_factory=lambda: TuneConfig(generations=8, popsize=8, sigma0=0.1,
                                           episode_s=5.0))
    # Instances per CMA-ES evaluation of jumps, roll and stand-up (open-loop keyframes and
    # poses do not carry from one slope to the next): tuned on one instance, Jump Left on
    # Marble Slope Uphill flipped backwards in 7 of 20 episodes, on slopes of 0.21 rad or more.
    motion_instances: int = 4
    contexts: int = 100
    workers: int = 2

    @classmethod
    def quick(cls) -> BuildConfig:
        small = TuneConfig(generations=2, popsize=4, episode_s=2.0)
        pairs = {pair: Budget(small, 1, 1) for pair in PAIR_BUDGETS}
        return cls(anchor=small, transfer=small, hard=small, motion=small, pair_budgets=pairs,
                   held_out=1, finalists=2, motion_instances=1, contexts=8, workers=1)


def objective(task: Task) -> tuple[str, ...]:
    return tuple(k for k in task.reward_scales if k not in REGULARISERS)


def context_instances(env_contexts: np.ndarray, env_class: str | None,
                      worlds: int = CONTEXT_WORLDS) -> list[EnvParams]:
    """The instances task contexts are rolled out on: the first ``worlds`` rows of a skill's
    environment contexts [K, 3] (friction, flatness, slope)."""
    return [EnvParams(env_class=env_class, friction=float(f), flatness=float(fl),
                      slope_rad=float(sl)) for f, fl, sl in np.asarray(env_contexts)[:worlds]]


def task_contexts(skill: Skill, instances: list[EnvParams], count: int, seed: int,
                  task: Task | None = None) -> np.ndarray:
    """[count, 11, 7] eq.-(3) vectors of ``count`` rollouts, split evenly over ``instances``
    in order (the sim stepped directly, so a robot that falls is recorded falling, not
    reset); ``task`` for a skill whose own task is not in the table (a composite)."""
    shares = np.diff(np.linspace(0, count, len(instances) + 1).round().astype(int))
    vectors = []
    for k, (params, n) in enumerate(zip(instances, shares, strict=True)):
        if n == 0:
            continue
        sim = skill_sim(skill, params, int(n), seed + k, task=task)
        lin, yaw = [], []
        for step in range(PROFILE_STEPS[-1] + 1):
            lin.append(sim.state.base_lin_vel.copy())
            yaw.append(sim.state.base_ang_vel[:, 2].copy())
            if step < PROFILE_STEPS[-1]:
                act(skill, sim)
        vectors.append(task_vector(np.stack(lin, axis=1), np.stack(yaw, axis=1)))
    return np.concatenate(vectors)


def held_out_choice(falls: np.ndarray, error: np.ndarray, returns: np.ndarray) -> int:
    """Index of the best of C candidates given their held-out ``falls``, relative tracking
    ``error`` and ``returns`` (each [C]): fewest falls, then a tracking error within
    ``TRACKING_TOLERANCE`` (or the smallest), then the highest return."""
    return min(range(len(falls)), key=lambda i: (
        falls[i], max(error[i], TRACKING_TOLERANCE), -returns[i]))


def held_out_best(skill: Skill, candidates: np.ndarray, held_out: list[EnvParams],
                  config: TuneConfig) -> np.ndarray:
    """The ``held_out_choice`` [P] of ``candidates`` [C, P] on the ``held_out`` instances
    (seeded apart from the tuning's, pushes as in tuning); the skill is set to it.

    Falls and tracking come before the tuning objective: the table's tracking kernel
    exp(-e^2 / 0.25) is flat at slow commands (a third too slow at 0.3 m/s costs 4 %), so
    CMA-ES trades tracking for the other goal terms, and a Backward Left tuned on one Indoor
    Floor instance fell in 17 of 20 episodes where its start fell in none."""
    stats = config_stats(skill, candidates, held_out, config, HELD_OUT_SEED)
    command = np.asarray(get_task(skill.meta.task).command)[[0, 1, 5]]
    error = (tracking_error(stats.velocity, command) if skill.meta.family == "locomotion"
             else np.zeros(len(candidates)))
    best = candidates[held_out_choice(stats.falls, error, getattr(stats, config.fitness))]
    skill.set_params(torch.from_numpy(best))
    return best


def budget(task_name: str, env_class: str, warm_started: bool, config: BuildConfig,
           seed: int = 0) -> Budget:
    """The ``Budget`` of a (task, class) skill, tuned from a warm start or the defaults."""
    task = get_task(task_name)
    if task.kind in MOTION_FITNESS:
        return Budget(replace(config.motion, fitness=MOTION_FITNESS[task.kind], seed=seed),
                      config.instances, config.held_out)
    own = config.pair_budgets.get((task.name, env_class)) if warm_started else None
    if own is not None:
        return own._replace(tune=replace(own.tune, terms=objective(task), seed=seed))
    tune_config = (config.anchor if not warm_started
                   else config.hard if env_class in config.hard_classes else config.transfer)
    return Budget(replace(tune_config, terms=objective(task), seed=seed), config.instances,
                  config.held_out)


def build_skill(task_name: str, env_class: str, start: list[float] | None, config: BuildConfig,
                seed: int) -> tuple[Skill, dict[str, np.ndarray]]:
    """Tune one skill from ``start`` and record its contexts (runs in a worker)."""
    torch.set_num_threads(1)
    skill = make_skill(task_name, env_class, start)
    cls = get_env_class(env_class)
    rng = np.random.default_rng(seed)
    plan = budget(task_name, env_class, start is not None, config, seed)
    instances = [cls.sample(rng) for _ in range(plan.instances)]
    tuned_on = (instances if skill.meta.family == "locomotion"
                else [cls.sample(rng) for _ in range(config.motion_instances)])
    first = skill.params01.numpy().copy()
    result = tune(skill, tuned_on, plan.tune, progress=False, keep=config.finalists)
    history = result.history
    best = held_out_best(skill, np.concatenate([first[None], result.ranked]),
                         [cls.sample(rng) for _ in range(plan.held_out)], plan.tune)
    full_return = episode_returns(skill, best[None], instances, config.anchor.episode_s, seed)
    skill.meta = skill.meta.model_copy(update={"params": best.tolist(),
                                               "train_return": float(full_return[0])})
    env_contexts = np.array([[p.friction, p.flatness, p.slope_rad]
                             for p in (cls.sample(rng) for _ in range(config.contexts))])
    task_ctx = task_contexts(skill, context_instances(env_contexts, cls.name), config.contexts,
                             seed)
    extra = {"env_contexts": env_contexts.astype(np.float32),
             "task_contexts": task_ctx.astype(np.float32),
             "objective_history": np.asarray(history, dtype=np.float32)}
    return skill, extra


def build_library(root: str, config: BuildConfig = BuildConfig(),
                  only: list[tuple[str, str]] | None = None, seed: int = 0) -> SkillLibrary:
    """Build (or resume) the library in ``root``: anchors first, then every other class."""
    library = SkillLibrary(root)
    todo = [p for p in (only or pairs()) if skill_id(*p) not in library.ids]
    anchors = [p for p in todo if p[1] == ANCHOR_ENV]
    others = [p for p in todo if p[1] != ANCHOR_ENV]
    with Progress() as bar, ProcessPoolExecutor(config.workers) as pool:
        job = bar.add_task("skills", total=len(todo))
        for stage in (anchors, others):
            futures = {}
            for task, env in stage:
                start = warm_start(task, env, library)
                futures[pool.submit(build_skill, task, env, start, config,
                                    job_seed(task, env, seed))] = task
            for future in as_completed(futures):
                skill, extra = future.result()
                library.add(skill, extra)
                bar.update(job, advance=1, description=f"skills ({skill.meta.id})")
    return library


def job_seed(task_name: str, env_class: str, seed: int = 0) -> int:
    """The seed of one skill's build job (its tuning, instances and contexts)."""
    return (seed + zlib.crc32(skill_id(task_name, env_class).encode())) % 2**31


def _rerecorded(root: str, skill_id_: str, seed: int) -> tuple[str, np.ndarray]:
    """One skill's task contexts recorded anew, as many as it had (runs in a worker)."""
    torch.set_num_threads(1)
    library = SkillLibrary(root)
    skill = library.load(skill_id_)
    arrays = library.arrays(skill_id_)
    meta = skill.meta
    instances = context_instances(arrays["env_contexts"], meta.env_class)
    return skill_id_, task_contexts(skill, instances, len(arrays["task_contexts"]),
                                    job_seed(meta.task, meta.env_class, seed))


def record_task_contexts(library: SkillLibrary, ids: list[str] | None = None, workers: int = 2,
                         seed: int = 0) -> None:
    """Record the task contexts of the library's skills (or of ``ids``) anew, as a build
    does, keeping their parameters and environment contexts: after a change to how task
    contexts are measured. Composites (their own tasks are not in the table) are skipped."""
    ids = [i for i in (ids or library.ids) if library.record(i).meta.family != "composite"]
    with Progress() as bar, ProcessPoolExecutor(workers) as pool:
        job = bar.add_task("task contexts", total=len(ids))
        futures = [pool.submit(_rerecorded, str(library.root), i, seed) for i in ids]
        for future in as_completed(futures):
            sid, task_ctx = future.result()
            arrays = library.arrays(sid)
            extra = {k: v for k, v in arrays.items() if not k.startswith("state/")}
            library.add(library.load(sid), {**extra, "task_contexts": task_ctx.astype(np.float32)})
            bar.update(job, advance=1, description=f"task contexts ({sid})")
