"""Cross-class selection: each skill is the best policy the build found for its task and class,
among its own tuning, the same task's skills of the other classes and its class's skills of
the other tasks of its command.

A skill is tuned on a few instances of its class from one warm start, so on new instances
another class's skill of the same task can do clearly better: on the decision benchmark's
held-out instances Ice Surface's Sidestep Left walked 0.83 of its command on DownStairs where
DownStairs' own walked 0.33, and DownStairs' stand-up stood the robot up in 3 of 3 episodes on
the classes whose own did in 2. No ranker of contexts can find that: a skill's environment
contexts are its own class's.

For every skill the candidates are its own policy, every other class's skill of its task
(their gait too: a walk may replace a trot) and its own class's skills of the tasks of its
command (``sim.tasks.task_group``: Forward Walking, Mass and Noise; the 0.3 m/s forward
tasks), which differ from it in disturbances or style, not in motion: on the decision
benchmark's Grass and Pebble instances Forward Walking Slow tracked 0.91 of the slow
command where the class's Crawl, Pace and Small Steps each fell in 1 of 5, and Forward
Walking walked under Forward Mass's payloads where Forward Mass fell in 3 of 5. Each runs
one seeded episode (``TransferConfig.episode_on``: 6 s, at most the skill's tuning episode,
a directional jump's whole tuning episode) on each of
``TransferConfig.instances`` instances of the skill's class, seeds ``TRANSFER_SEED + k`` (apart
from the build's, the reports' and the decision benchmark's), pushes as in its tuning, and is
judged as the build's held-out choice judges (``collect.held_out_choice``): falls, tracking
error, the tuning objective (for a motion its measure, ``tune.task_measure``: a stand-up by
standing at the end, which on the decision benchmark six classes' own stand-ups did in 1 to
4 of 5 held-out episodes where other classes' did in 5), all under the skill's own task (its
command, disturbances and reward). A candidate replaces the skill only when it is clearly
better (``clearly_better``; one of another task must also score at least the skill's own
objective, which holds its task's style: Crawl's low trunk, Small Steps' feet distance),
except the pairs that keep a start
searched for them (``budgets.PAIR_STARTS``: the stair climbs, which no episode objective of
the build judges).
The skill then keeps its id, task, class and environment contexts,
takes the candidate's gait and parameters (``SkillMeta.adopted_from`` names it) and records its
task contexts anew; then its graph vector is refit, or the graph retrained when many changed.

The verdicts are kept in ``transfer.json`` in the library, written after every skill, so
an interrupted run resumes where it stopped; adoption starts once every skill is judged.
Each candidate's figures carry its policy's fingerprint
(``SkillRecord.policy_fingerprint``): a verdict whose candidates' policies are no longer those
it judged (one of them adopted another since) is stale and judged again by the next run, and
a skill adopts a policy only as it was judged (not from a candidate that adopts another in the
same run). Skills named explicitly (a rebuilt one) are judged again.
"""

from __future__ import annotations

import json
import zlib
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel
from rich.progress import Progress

from rsg.cluster import worker_pool
from rsg.skills.base import Skill
from rsg.skills.budgets import PAIR_STARTS, BuildConfig, budget
from rsg.skills.collect import TRACKING_TOLERANCE, contexts_anew, held_out_choice
from rsg.skills.library import SkillLibrary, SkillRecord
from rsg.skills.meta import SkillMeta
from rsg.skills.motion import MIRRORED_JUMPS, mirrored_jump
from rsg.skills.rollout import tracking_error
from rsg.skills.tune import TuneConfig, episode_stats, task_measure
from sim.files import write_json
from sim.tasks import TASKS, get_task, task_group
from sim.terrain import get_env_class

TRANSFER_SEED = 30_000
TRANSFER_FILE = "transfer.json"
MIRROR = "mirror:"  # a candidate id: the skill after it, mirrored left-right
FALLS_MARGIN = 1  # fewer falls, summed over the instances, that make a candidate better
ERROR_MARGIN = 0.05  # lower relative tracking error that makes a gait better
FITNESS_MARGIN = 0.10  # higher objective, a share of the skill's, that makes a motion better


@dataclass(frozen=True)
class TransferConfig:
    instances: int = 5
    # The build's hard classes (stairs, pebbles, sand, the downhill slopes): their instances
    # differ more than 5 episodes sample (DownStairs' Sidestep Left took a policy that fell in
    # none of 5 and then in 1 of 3 held-out decision episodes), and 10 more than chance lets
    # pass: on Marble Slope Downhill's 0.27-0.29 rad slopes a spin falls in 0 to 4 of 5
    # episodes with the seed alone
    hard_instances: int = 20
    # A jump passes the report on 16 of 20 episodes: chosen on 20, Jump Right on Marble Slope
    # Downhill kept its own policy (no fall, 0.756), which on 40 fell in 3 and scored 0.511
    jump_instances: int = 40
    episode_s: float = 6.0
    workers: int = 2

    def episode_on(self, tune: TuneConfig) -> float:
        """The episode (s) a skill tuned under ``tune`` is judged on: ``episode_s``, or its
        whole tuning episode when shorter or when its objective is a jump's travel, which
        a turn of 20 degrees a jump spoils only after several jumps (judged on 6 s, Jump Left
        on Grassland took a policy that travelled in 10 of 20 report episodes, its own in 20)."""
        return (tune.episode_s if tune.fitness == "jump_travel"
                else min(self.episode_s, tune.episode_s))

    def instances_on(self, env_class: str, tune: TuneConfig) -> int:
        """The instances a skill of ``env_class`` tuned under ``tune`` is judged on:
        ``jump_instances`` for a jump's travel, whose drift off its line of a few cm a jump
        sits near the criterion's 0.10 m (judged on 5, Jump Right on Grassland took a policy
        that travelled in 7 of 20 report episodes, its own in 20), ``hard_instances`` on the
        hard classes, else ``instances``."""
        if tune.fitness == "jump_travel":
            return self.jump_instances
        return self.hard_instances if env_class in BuildConfig().hard_classes else self.instances


class Judged(BaseModel):
    """One candidate's figures on a skill's transfer instances."""

    source: str  # the skill whose policy it is
    task: str = ""  # the source's task ("": the skill's own)
    policy: str = ""  # its ``SkillRecord.policy_fingerprint`` when judged ("": stale)
    falls: int
    error: float  # relative tracking error (0 for motions)
    fitness: float  # a gait's tuning objective (``TuneConfig.fitness``), a motion's measure


class Verdict(BaseModel):
    """A skill's candidates, its own first, and the one it adopts (None: it keeps its own)."""

    skill: str
    candidates: list[Judged]
    adopt: str | None


def clearly_better(own: Judged, other: Judged, locomotion: bool,
                   falls_charged: bool = False) -> bool:
    """Whether ``other`` beats ``own`` by more than the noise of a few episodes: at least
    ``FALLS_MARGIN`` fewer falls with a tracking error no worse than ``own``'s (or within
    ``TRACKING_TOLERANCE``; a motion: an objective no lower); else as many falls and, for a
    gait, a tracking error lower by ``ERROR_MARGIN``, for a motion an objective higher by
    ``FITNESS_MARGIN`` of ``own``'s. A motion whose objective charges a fall itself
    (``falls_charged``: a jump's ``flight.travel_score``, -2 an episode) is judged by it,
    higher by ``FITNESS_MARGIN``, with falls within ``FALLS_MARGIN`` of ``own``'s (falls
    first kept a jump that travels in half its episodes against one that falls once in 20
    and travels in all). A candidate of another task (``Judged.task``) must also score at
    least ``own``'s objective, its task's reward with its style terms."""
    if other.task and other.task != own.task and other.fitness < own.fitness:
        return False
    if falls_charged:
        return (other.falls <= own.falls + FALLS_MARGIN
                and other.fitness > own.fitness + FITNESS_MARGIN * abs(own.fitness))
    if own.falls - other.falls >= FALLS_MARGIN:
        return (other.error <= max(own.error, TRACKING_TOLERANCE) if locomotion
                else other.fitness >= own.fitness)
    if other.falls > own.falls:
        return False
    if locomotion:
        return other.error < own.error - ERROR_MARGIN
    return other.fitness > own.fitness + FITNESS_MARGIN * abs(own.fitness)


def choose(candidates: list[Judged], locomotion: bool, falls_charged: bool = False
           ) -> str | None:
    """The candidate a skill adopts: of those ``clearly_better`` than its own (the first),
    the ``held_out_choice``; None when none is."""
    own, better = candidates[0], [c for c in candidates[1:]
                                  if clearly_better(candidates[0], c, locomotion, falls_charged)]
    if not better:
        return None
    best = held_out_choice(np.array([c.falls for c in better]),
                           np.array([c.error for c in better]),
                           np.array([c.fitness for c in better]))
    return better[best].source if better[best].source != own.source else None


def is_stale(verdict: Verdict, library: SkillLibrary) -> bool:
    """Whether ``verdict`` judged other candidates or other policies than ``library``'s
    (``candidate_ids`` and their ``SkillRecord.policy_fingerprint``)."""
    now = candidate_ids(library, verdict.skill)
    return ([c.source for c in verdict.candidates] != now
            or any(c.policy != candidate_record(library, c.source).policy_fingerprint()
                   for c in verdict.candidates))


def keeps_its_start(meta: SkillMeta) -> bool:
    """Whether a skill keeps the start searched for its pair (``budgets.PAIR_STARTS``)."""
    return (meta.task, meta.env_class) in PAIR_STARTS


def candidate_ids(library: SkillLibrary, skill_id: str) -> list[str]:
    """The skill itself, then every other class's skill of its task and its class's skills
    of the other tasks of its ``task_group`` (composites and learned skills have no
    candidates but themselves), then for a sideways jump every skill of the other way,
    mirrored (``MIRROR`` + its id, ``motion.mirrored_jump``)."""
    meta = library.record(skill_id).meta
    group = task_group(meta.task) if meta.task in TASKS else None

    def candidate(other: SkillMeta) -> bool:
        return other.id != skill_id and other.family == meta.family and (
            other.task == meta.task or (other.env_class == meta.env_class
                                        and other.task in TASKS
                                        and task_group(other.task) == group))

    metas = [r.meta for r in library.manifest.skills]
    mirrors = [MIRROR + m.id for m in metas
               if m.task == MIRRORED_JUMPS.get(meta.task) and m.family == meta.family]
    return [skill_id, *sorted(m.id for m in metas if candidate(m)), *sorted(mirrors)]


def candidate_record(library: SkillLibrary, candidate: str) -> SkillRecord:
    """A candidate's record: a library skill's, or for ``MIRROR`` + id that skill's with its
    parameters mirrored and the task of the other way (its fingerprint is the mirror's)."""
    record = library.record(candidate.removeprefix(MIRROR))
    if not candidate.startswith(MIRROR):
        return record
    meta = record.meta.model_copy(update={"task": MIRRORED_JUMPS[record.meta.task],
                                          "params": mirrored_jump(record.meta.params)})
    return record.model_copy(update={"meta": meta})


def candidate_skill(library: SkillLibrary, candidate: str) -> Skill:
    """A candidate's structured policy, its meta and parameters ``candidate_record``'s."""
    skill = library.load(candidate.removeprefix(MIRROR))
    assert isinstance(skill, Skill), f"{candidate} is not a structured skill"
    skill.meta = candidate_record(library, candidate).meta
    skill.set_params(torch.tensor(skill.meta.params, dtype=torch.float64))
    return skill


def judge(root: str, skill_id: str, config: TransferConfig) -> Verdict:
    """Every candidate of one skill on its transfer instances (runs in a worker)."""
    torch.set_num_threads(1)
    library = SkillLibrary(root)
    meta = library.record(skill_id).meta
    task = get_task(meta.task)
    tune = budget(meta.task, meta.env_class, True, BuildConfig()).tune
    rng = np.random.default_rng([TRANSFER_SEED, zlib.crc32(skill_id.encode())])
    cls = get_env_class(meta.env_class)
    instances = [cls.sample(rng) for _ in range(config.instances_on(meta.env_class, tune))]
    ids = candidate_ids(library, skill_id)
    records = {sid: candidate_record(library, sid) for sid in ids}
    skills = {sid: candidate_skill(library, sid) for sid in ids}
    # candidates that step as one batch; one robot per distinct policy (adopted ones repeat)
    fingerprints = {sid: record.policy_fingerprint() for sid, record in records.items()}
    by_policy: dict[tuple, dict[str, list[str]]] = {}
    for sid, skill in skills.items():
        group = by_policy.setdefault((type(skill), skill.meta.kind, records[sid].command), {})
        group.setdefault(fingerprints[sid], []).append(sid)
    command = np.asarray(task.command)[[0, 1, 5]]
    judged: dict[str, Judged] = {}
    for group in by_policy.values():
        same = list(group.values())  # [robot] -> the candidates it stands for
        skill = skills[same[0][0]]
        params = np.stack([skills[sids[0]].params01.numpy() for sids in same])
        stats = episode_stats(skill, params, instances, config.episode_on(tune),
                              TRANSFER_SEED, tune.terms, tune.clip_negative, tune.pushes,
                              task=task)
        error = (tracking_error(stats.velocity, command) if meta.family == "locomotion"
                 else np.zeros(len(same)))
        fitness = getattr(stats, tune.fitness if task.kind == "locomotion"
                          else task_measure(task))
        judged |= {sid: Judged(source=sid, task=records[sid].meta.task, policy=fingerprints[sid],
                               falls=int(stats.falls[i]), error=float(error[i]),
                               fitness=float(fitness[i]))
                   for i, sids in enumerate(same) for sid in sids}
    return verdict(meta, [judged[sid] for sid in ids])


def verdict(meta: SkillMeta, candidates: list[Judged]) -> Verdict:
    """The ``Verdict`` on a skill's ``candidates`` (its own first): ``choose``, unless it
    keeps its start."""
    charged = meta.task in TASKS and task_measure(get_task(meta.task)) == "jump_travel"
    return Verdict(skill=meta.id, candidates=candidates,
                   adopt=None if keeps_its_start(meta)
                   else choose(candidates, meta.family == "locomotion", charged))


def adopted(root: str, skill_id: str, source_id: str) -> tuple[Skill, dict[str, np.ndarray]]:
    """``skill_id`` with ``source_id``'s gait and parameters, its task contexts recorded
    anew on its own class (runs in a worker)."""
    torch.set_num_threads(1)
    library = SkillLibrary(root)
    own = library.record(skill_id).meta
    skill = candidate_skill(library, source_id)
    skill.meta = skill.meta.model_copy(update={
        "id": own.id, "task": own.task, "env_class": own.env_class, "train_return": None,
        "adopted_from": source_id})
    return skill, contexts_anew(skill, library.arrays(skill_id))


def read_verdicts(root: Path) -> dict[str, Verdict]:
    """The verdicts of ``transfer.json`` by skill id (none when there is no file)."""
    path = root / TRANSFER_FILE
    if not path.is_file():
        return {}
    return {v["skill"]: Verdict.model_validate(v) for v in json.loads(path.read_text())}


def _judged_skill(meta: SkillMeta) -> bool:
    """A skill of the table's tasks, structured (its own policy or an adopted one)."""
    return meta.task in TASKS and meta.family != "composite"


def transfer(library: SkillLibrary, config: TransferConfig = TransferConfig(),
             ids: list[str] | None = None, ray_address: str | None = None
             ) -> dict[str, Verdict]:
    """Judge every skill not judged yet or judged on policies since changed (``is_stale``),
    or ``ids`` again (after a rebuild, or an adopted policy against the others on more
    instances), against its candidates; then let those with a clearly better candidate
    adopt its policy as judged, unless they hold it already or the candidate adopts another
    in the same run (that verdict is stale then, and the next run judges it again); the
    verdicts (``transfer.json``) by skill id. The jobs run on ``config.workers`` local
    processes or the Ray cluster at ``ray_address`` (``rsg.cluster.worker_pool``)."""
    root = Path(library.root)
    present = set(library.ids)
    verdicts = {sid: verdict(library.record(sid).meta, v.candidates)  # under today's rules
                for sid, v in read_verdicts(root).items() if sid in present}
    metas = {sid: library.record(sid).meta for sid in library.ids}
    todo = ([sid for sid in ids if _judged_skill(metas[sid])] if ids
            else [sid for sid, meta in metas.items() if _judged_skill(meta) and (
                is_stale(verdicts[sid], library) if sid in verdicts
                else meta.adopted_from is None)])
    with Progress() as bar, worker_pool(config.workers, ray_address) as pool:
        job = bar.add_task("transfer", total=len(todo))
        futures = [pool.submit(judge, str(root), sid, config) for sid in todo]
        for future in as_completed(futures):
            done = future.result()
            verdicts[done.skill] = done
            write_json(root / TRANSFER_FILE, [v.model_dump() for v in verdicts.values()])
            bar.update(job, advance=1, description=f"transfer ({done.skill})")
        write_json(root / TRANSFER_FILE, [v.model_dump() for v in verdicts.values()])
        changes = adoptions_due(verdicts, library)
        job = bar.add_task("adopt", total=len(changes))
        adoptions = [pool.submit(adopted, str(root), sid, source) for sid, source in changes]
        for adoption in as_completed(adoptions):
            skill, extra = adoption.result()
            library.add(skill, extra)
            bar.update(job, advance=1, description=f"adopt ({skill.meta.id})")
    return verdicts


def adoptions_due(verdicts: dict[str, Verdict], library: SkillLibrary) -> list[tuple[str, str]]:
    """(skill, source) for each fresh verdict (not ``is_stale``) that adopts a policy the
    skill does not hold, unless the source itself adopts another in the same run."""
    def policy(sid: str) -> str:
        return candidate_record(library, sid).policy_fingerprint()

    due = {v.skill: v.adopt for v in verdicts.values()
           if v.adopt is not None and _judged_skill(library.record(v.skill).meta)
           and policy(v.skill) != policy(v.adopt) and not is_stale(v, library)}
    return sorted((sid, source) for sid, source in due.items()
                  if source.removeprefix(MIRROR) not in due)
