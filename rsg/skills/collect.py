"""Collect the fundamental skill library: one skill per reasonable (task, environment class).

For each pair the skill's parameters are optimised with CMA-ES (``rsg.skills.tune``) on the
task's reward over instances of the class, warm-started from the same task's skill on the
anchor environment (Indoor Floor, built first; where trots fail, from a walk; a few pairs from
a start searched for them, ``PAIR_STARTS``), then its contexts are recorded:
``env_contexts`` [K, 3] instances (friction, flatness, slope) sampled from the class and
``task_contexts`` [K, 11, 7] eq.-(3) vectors of K rollouts on the first
``recording.CONTEXT_WORLDS`` of those instances: what the skill does where it is meant to run
(the paper rolls out on the anchor environment; there a stair walk that stalls at every riser
records a perfect walk, ``docs/design.md``, "Task contexts").

Budgets and objectives: ``rsg.skills.budgets``; the contexts recorded:
``rsg.skills.recording``. The start and CMA-ES's best candidates are then compared on
held-out instances (``held_out_choice``).

Work runs in worker processes or on a Ray cluster (``rsg.cluster``); only the parent writes
the library, one skill at a time and atomically, so a build can stop anywhere and resume.
"""

from __future__ import annotations

import zlib
from concurrent.futures import as_completed

import numpy as np
import torch
from rich.progress import Progress

from rsg.cluster import worker_pool
from rsg.skills.base import Skill, SkillMeta
from rsg.skills.budgets import PAIR_STARTS, BuildConfig, budget
from rsg.skills.gait import (
    DEFAULT_PARAMS,
    WALK_DOWN_PARAMS,
    WALK_UP_PARAMS,
    GaitSkill,
)
from rsg.skills.library import SkillLibrary
from rsg.skills.motion import (
    JUMP_DEFAULT_PARAMS,
    JUMP_STARTS,
    ROLL_DEFAULT_PARAMS,
    STANDUP_DEFAULT_PARAMS,
    JumpSkill,
    RollSkill,
    StandupSkill,
)
from rsg.skills.recording import context_instances, task_contexts
from rsg.skills.rollout import tracking_error
from rsg.skills.tune import TuneConfig, config_stats, episode_returns, tune
from sim.tasks import TASKS, Task, get_task
from sim.terrain import ANCHOR_ENV, ENV_CLASSES, EnvParams, get_env_class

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
HELD_OUT_SEED = 7919  # offset of the held-out instances' episode seeds
TRACKING_TOLERANCE = 0.15  # relative tracking error below which held-out choices ignore it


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
        start = JUMP_STARTS.get(task.name, JUMP_DEFAULT_PARAMS)
        return JumpSkill(SkillMeta(**meta, family="jump", kind="jump",
                                   params=list(params or start)))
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
                  only: list[tuple[str, str]] | None = None, seed: int = 0,
                  ray_address: str | None = None) -> SkillLibrary:
    """Build (or resume) the library in ``root``: anchors first, then every other class,
    each skill a ``build_skill`` job on ``config.workers`` processes or on the Ray cluster at
    ``ray_address`` (``rsg.cluster.worker_pool``)."""
    library = SkillLibrary(root)
    todo = [p for p in (only or pairs()) if skill_id(*p) not in library.ids]
    anchors = [p for p in todo if p[1] == ANCHOR_ENV]
    others = [p for p in todo if p[1] != ANCHOR_ENV]
    with Progress() as bar, worker_pool(config.workers, ray_address) as pool:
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


def contexts_anew(skill: Skill, arrays: dict[str, np.ndarray], seed: int = 0
                  ) -> dict[str, np.ndarray]:
    """A stored skill's arrays (``SkillLibrary.arrays``) for ``skill`` to be saved with: its
    environment contexts kept, its task contexts recorded anew by ``skill`` on them, as many
    as it had, seeded as its build job (the policy's own tensors left for ``add`` to write)."""
    meta = skill.meta
    instances = context_instances(arrays["env_contexts"], meta.env_class)
    task_ctx = task_contexts(skill, instances, len(arrays["task_contexts"]),
                             job_seed(meta.task, meta.env_class, seed))
    extra = {k: v for k, v in arrays.items() if not k.startswith("state/")}
    return {**extra, "task_contexts": task_ctx.astype(np.float32)}


def _rerecorded(root: str, skill_id_: str, seed: int) -> tuple[Skill, dict[str, np.ndarray]]:
    """One skill with its task contexts recorded anew (runs in a worker)."""
    torch.set_num_threads(1)
    library = SkillLibrary(root)
    skill = library.load(skill_id_)
    assert isinstance(skill, Skill), f"{skill_id_} is not a structured skill"
    return skill, contexts_anew(skill, library.arrays(skill_id_), seed)


def record_task_contexts(library: SkillLibrary, ids: list[str] | None = None, workers: int = 2,
                         seed: int = 0, ray_address: str | None = None) -> None:
    """Record the task contexts of the library's skills (or of ``ids``) anew, as a build
    does, keeping their parameters and environment contexts: after a change to how task
    contexts are measured. Composites (their own tasks are not in the table) are skipped."""
    ids = [i for i in (ids or library.ids) if library.record(i).meta.family != "composite"]
    with Progress() as bar, worker_pool(workers, ray_address) as pool:
        job = bar.add_task("task contexts", total=len(ids))
        futures = [pool.submit(_rerecorded, str(library.root), i, seed) for i in ids]
        for future in as_completed(futures):
            skill, extra = future.result()
            library.add(skill, extra)
            bar.update(job, advance=1, description=f"task contexts ({skill.meta.id})")
