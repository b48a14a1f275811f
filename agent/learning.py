"""What a run learns (``rsg run|parkour --learn``): the composites it tuned (compose and
fine-tune modes), each with the queries it answered, how far it moved the robot while in
control, and whether it failed there (a fall, a stall, the robot off the course). Those
that moved at least ``LEARN_MIN_PROGRESS_M`` and never failed are ``Learned``
(``rsg.adapt.learned``), to be saved as skills once the run is over."""

from __future__ import annotations

from dataclasses import dataclass, field

from rsg.adapt.composite import CompositePolicy
from rsg.adapt.learned import Learned
from rsg.contexts import EnvQuery, TaskQuery

LEARN_MIN_PROGRESS_M = 0.5  # a composite that moved the robot less taught nothing
LEARNED_MODES = ("compose", "finetune")


@dataclass
class _Tally:
    policy: CompositePolicy
    task: str
    env_class: str
    answers: list[tuple[EnvQuery, TaskQuery]] = field(default_factory=list)
    progress_m: float = 0.0
    failed: bool = False


class CompositeTally:
    """The run's tuned composites, keyed by the policy object (one per realizer key)."""

    def __init__(self) -> None:
        self._tallies: dict[int, _Tally] = {}

    def answered(self, policy: object, mode: str, task: str | None, env: EnvQuery,
                 profile: TaskQuery) -> None:
        """A query answered by ``policy`` in ``mode``; only tuned composites of a named
        task on a known class are tallied."""
        if (mode not in LEARNED_MODES or task is None or env.env_class is None
                or not isinstance(policy, CompositePolicy)):
            return
        tally = self._tallies.setdefault(id(policy), _Tally(policy, task, env.env_class))
        if (env, profile) not in tally.answers:
            tally.answers.append((env, profile))

    def moved(self, policy: object, dx_m: float) -> None:
        """One control step of ``policy`` moved the trunk ``dx_m`` along the course."""
        tally = self._tallies.get(id(policy))
        if tally is not None:
            tally.progress_m += dx_m

    def failed(self, policy: object) -> None:
        """``policy`` was in control at a fall, a stall or the robot leaving the course."""
        tally = self._tallies.get(id(policy))
        if tally is not None:
            tally.failed = True

    def learned(self) -> list[Learned]:
        """The composites worth keeping (module docstring), in the order first used."""
        return [Learned(tuple(t.policy.meta.parts),
                        tuple(float(v) for v in t.policy.params01.reshape(-1)), t.task,
                        t.env_class, tuple(t.answers), round(t.progress_m, 3))
                for t in self._tallies.values()
                if not t.failed and t.progress_m >= LEARN_MIN_PROGRESS_M]
