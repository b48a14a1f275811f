"""The mode -> policy step of skill inference (appendix algorithm 2): an inference result
becomes the policy that acts.

* execute (top score >= alpha_high, or an intent of ``inference.EXECUTED_KINDS``): the top
  skill;
* compose (>= alpha_low): the top ``k`` skills of distinct policies (adopted policies
  repeat across skills) combined (appendix B), weights and bias found
  by BO on the composition target (``rsg.adapt.target``) on the queried instance, started
  from the scores' weights and from each skill alone, and kept only when it beats each of
  its skills alone on episodes BO did not see (``best_alone``; else the best of them acts
  alone), judged on the
  intent's task's own measure where it names one (``tune.task_measure``: R_target pays
  for height and contact terms a jump composite of jumps in place earns without travelling,
  and on the decision benchmark 38 of the 50 pairs that composed on it were above 0.10
  regret; checked against its first skill only, a composite of two jumps in place and
  Jump Left beat the jump in place ranked first and acted where Jump Left alone did better)
  and on R_target for a free description;
* fine-tune (below): PPO is minutes of work and is not run inside this step: the policy is
  the composite, labelled "finetune" when ``allow_finetune`` is set and "compose" otherwise
  (``rsg bench adapt sketch`` runs the fine-tuning itself).

``PolicyRealizer`` keeps the loaded skills and the composites it built, keyed by the
perceived class, the purpose and the parts: a composite tuned on one instance of a class
serves the next segment or instance of that class that infers the same parts, so the same
question never stops the robot for a second optimisation (keyed by the query's values, the
default course composed at almost every perception answer on its stairs). The agent and the
decision benchmark use it; its composition step, ``tune_composite``, is also what ``rsg bench
adapt`` runs.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from rsg.adapt.compose import ComposeConfig, ComposeResult, compose
from rsg.adapt.composite import CompositePolicy, score_x, vertex_x
from rsg.adapt.target import target_objective
from rsg.contexts import EnvQuery, TaskQuery
from rsg.graph.inference import Inference, Mode, Thresholds
from rsg.skills.base import Policy
from rsg.skills.library import SkillLibrary
from rsg.skills.tune import episode_stats, task_measure
from sim.tasks import Task, TaskKind
from sim.terrain import EnvParams

# A tuned composite is checked on ``RealizeConfig.check_episodes`` episodes seeded
# VALIDATION_SEED + k (BO tunes on seed 0): checked on one, composites that beat their first
# skill there lost to it on the decision benchmark's held-out instances in 5 of 56 pairs.
VALIDATION_SEED = 1


@dataclass(frozen=True)
class RealizeConfig:
    k: int = 3  # skills a composite combines
    compose_evaluations: int = 12
    compose_batch: int = 4  # BO picks per batched episode: 4 starts, then 2 rounds of 4
    compose_episode_s: float = 2.0
    check_episodes: int = 3  # 0: BO's best acts unchecked, as in the paper
    allow_finetune: bool = False
    thresholds: Thresholds = field(default_factory=Thresholds)


@dataclass(frozen=True)
class Realized:
    """The policy for one inference: ``name`` (a skill id, or ``composite(a+b+c)``), the
    ``mode`` used (compose with a skill id: the composite lost to that skill of its
    parts, which acts alone), the top ``score`` and the library skills acting (``parts``)."""

    policy: Policy
    name: str
    mode: Mode
    score: float
    parts: tuple[str, ...]


class PolicyRealizer:
    """Inference -> policy (module docstring), with its caches."""

    def __init__(self, library: SkillLibrary, config: RealizeConfig = RealizeConfig()) -> None:
        self.library, self.config = library, config
        self._skills: dict[str, Policy] = {}
        self._composed: dict[str, CompositePolicy | str] = {}  # str: the part that won
        self.compose_wall_s = 0.0  # wall time spent composing so far

    @property
    def n_composed(self) -> int:
        """Composites built so far (each one BO run)."""
        return len(self._composed)

    @property
    def composed(self) -> list[tuple[str | None, str, tuple[str, ...]]]:
        """What each composite built so far was for, in order: (class, purpose, parts)."""
        return [(c, purpose, tuple(parts)) for c, purpose, parts in map(json.loads,
                                                                        self._composed)]

    def skill(self, skill_id: str) -> Policy:
        """The library's skill, loaded once."""
        if skill_id not in self._skills:
            self._skills[skill_id] = self.library.load(skill_id)
        return self._skills[skill_id]

    def mode(self, score: float, kind: TaskKind | None = None,
             thresholds: Thresholds | None = None) -> Mode:
        """The mode a top score selects for an intent of ``kind`` by ``thresholds`` (None:
        the config's), fine-tuning replaced by composition unless allowed."""
        mode = (thresholds or self.config.thresholds).mode(score, kind)
        return "compose" if mode == "finetune" and not self.config.allow_finetune else mode

    def realize(self, inference: Inference, env: EnvQuery, profile: TaskQuery,
                purpose: str = "", skip: frozenset[str] | set[str] = frozenset(),
                task: Task | None = None, thresholds: Thresholds | None = None) -> Realized:
        """The policy for ``inference`` on ``env`` doing ``profile`` (``purpose`` names the
        intent in the composite cache; ``task``, the table task it names, if any, judges a
        composite against its parts), skipping the skills in ``skip`` while any is
        left; the mode by ``thresholds`` (None: the config's)."""
        ranked = [r for r in inference.ranked if r.skill not in skip] or inference.ranked
        # the best-ranked skill of each policy: a composite of a skill and one that adopted
        # its policy would spend a part on a copy
        first = self.library.first_of_policy(r.skill for r in ranked)
        ranked = [r for r in ranked if first[r.skill] == r.skill]
        top = ranked[0]
        mode = self.mode(top.score, inference.kind, thresholds)
        if mode == "execute" or len(ranked) == 1:
            return Realized(self.skill(top.skill), top.skill, "execute", top.score,
                            (top.skill,))
        top_k = ranked[: self.config.k]
        parts = tuple(r.skill for r in top_k)
        key = json.dumps([env.env_class, purpose, parts])
        if key not in self._composed:
            started = time.perf_counter()
            self._composed[key] = self._compose(parts, [r.score for r in top_k], env, profile,
                                                task)
            self.compose_wall_s += time.perf_counter() - started
        composite = self._composed[key]
        if isinstance(composite, str):
            return Realized(self.skill(composite), composite, mode, top.score, (composite,))
        name = "+".join(sid.split("--")[0] for sid in parts)
        return Realized(composite, f"composite({name})", mode, top.score, parts)

    def _compose(self, parts: tuple[str, ...], scores: list[float], env: EnvQuery,
                 profile: TaskQuery, task: Task | None) -> CompositePolicy | str:
        """BO from the scores' weights and each skill alone, then ``best_alone`` on
        ``task``'s measure (R_target without one): the composite, or the id of the part that
        acts alone instead."""
        policy = CompositePolicy([self.library.load(sid) for sid in parts], scores)
        vertices = vertex_x(len(parts))
        result = tune_composite(policy, env, profile.array(),
                                np.vstack([score_x(scores), vertices]),
                                ComposeConfig(evaluations=self.config.compose_evaluations,
                                              batch=self.config.compose_batch),
                                self.config.compose_episode_s)
        if not self.config.check_episodes:
            return policy  # it keeps BO's best
        unseen = [env.instance()] * self.config.check_episodes
        check = (target_objective(policy, unseen, profile.array(),
                                  self.config.compose_episode_s, seed=VALIDATION_SEED)
                 if task is None else
                 task_objective(policy, unseen, task, self.config.compose_episode_s,
                                seed=VALIDATION_SEED))
        alone = best_alone(check, result.best_x, vertices)
        return policy if alone is None else parts[alone]


def best_alone(objective: Callable[[np.ndarray], np.ndarray], tuned_x: np.ndarray,
               parts_x: np.ndarray) -> int | None:
    """Which of the parts ``parts_x`` [K, P] (each skill alone, the first-ranked first) acts
    instead of the tuned composite ``tuned_x`` [P]: None when ``objective`` (the mean over
    episodes BO did not see, all candidates in one batch) scores the composite above every
    part, else the best-scoring part (ties to the higher-ranked). Twelve 2 s evaluations on
    one seed can tune a composite to that seed's episode; it must beat every skill it is
    made of on other ones to act. A composite that is one part alone is that part,
    unchecked."""
    same = [k for k, x in enumerate(parts_x) if np.array_equal(tuned_x, x)]
    if same:
        return same[0]
    tuned, *alone = objective(np.vstack([tuned_x, parts_x]))
    best = int(np.argmax(alone))
    return None if tuned > alone[best] else best


def task_objective(policy: Policy, instances: list[EnvParams], task: Task, episode_s: float,
                   seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """Candidates ``x`` [C, P] of ``policy`` -> their mean ``tune.task_measure`` of ``task``
    [C] over one episode per instance (seeded ``seed + k``) under the task's own command."""

    def objective(xs: np.ndarray) -> np.ndarray:
        stats = episode_stats(policy, np.atleast_2d(xs), instances, episode_s, seed, task=task)
        return getattr(stats, task_measure(task))

    return objective


def tune_composite(policy: CompositePolicy, env: EnvQuery, profile: np.ndarray,
                   starts: np.ndarray, config: ComposeConfig, episode_s: float,
                   seed: int = 0) -> ComposeResult:
    """Appendix B's composition, the one adaptation step the agent and ``rsg bench adapt``
    share: BO over the composite's weights and bias (``starts`` [S, P] first) on the
    composition target R_target under the periodic command of ``profile`` [11, 7], on the
    queried instance ``env`` (episodes of ``episode_s`` seeded ``seed``); the policy keeps
    the best parameters."""
    objective = target_objective(policy, [env.instance()], profile, episode_s, seed)
    result = compose(objective, starts, "bo", config)
    policy.set_params(result.best_x)
    return result
