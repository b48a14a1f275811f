"""The one interface every skill has: a torch policy with a Gaussian action distribution.

A skill maps the actor observation [N, 44] to the mean and standard deviation [N, 12] of the
joint-position action (docs/design.md, "Specification decisions"), so the composition of
appendix B,
``a* = sum_i w_i a_i + b ~ N(sum_i w_i mu_i + b, sum_i (w_i sigma_i)^2)``, treats all skills
alike. Structured skills (gaits, phase-based motions) keep their clock inside and are reset
per episode; an optional residual MLP, zero at initialisation, lets PPO refine any of them.
"""

from __future__ import annotations

import copy
import functools
import itertools
import math
from collections.abc import Sequence
from typing import ClassVar, Protocol, TypeVar

import numpy as np
import torch
from torch import nn

from rsg.skills.meta import SkillMeta
from sim.core import ACTOR_OBS_DIM

DEFAULT_ACTION_STD = 0.1


class Policy(Protocol):
    """The contract every policy the library stores keeps (a ``Skill``, and a composite of
    skills, ``rsg.adapt.composite.CompositePolicy``): what running, tuning and choosing a
    policy use. A structural type for the checker only: neither class derives from it."""

    meta: SkillMeta

    @property
    def params01(self) -> torch.Tensor:
        """The parameters in [0, 1] being searched: [P], or [N, P] one row per robot."""
        ...

    def set_params(self, params01: torch.Tensor, /) -> None: ...

    def reset(self, n: int, ids: torch.Tensor | None = None) -> None: ...

    def __call__(self, obs: torch.Tensor, /) -> tuple[torch.Tensor, torch.Tensor]:
        """[N, 44] observations -> (mean, std) of the action [N, 12]."""
        ...


class Residual(nn.Module):
    """An MLP whose last layer starts at zero, so it adds nothing until it is trained."""

    def __init__(self, hidden: tuple[int, ...] = (64, 64)):
        super().__init__()
        dims = (ACTOR_OBS_DIM, *hidden)
        layers: list[nn.Module] = []
        for a, b in itertools.pairwise(dims):
            layers += [nn.Linear(a, b), nn.ELU()]
        last = nn.Linear(dims[-1], 12)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
        self.net = nn.Sequential(*layers, last)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


# the skills' maths runs on numpy arrays (gaits) and torch tensors (motions) alike
Array = TypeVar("Array", np.ndarray, torch.Tensor)


def decode_params(ranges: dict[str, tuple[float, float]], params01: Array
                  ) -> dict[str, Array]:
    """[..., P] parameters in [0, 1] -> {name: [...]} mapped linearly onto ``ranges``."""
    lo, span = _bounds(tuple(ranges.values()))
    if isinstance(params01, torch.Tensor):
        x = torch.from_numpy(lo) + params01.clip(0.0, 1.0) * torch.from_numpy(span)
    else:
        x = lo + params01.clip(0.0, 1.0) * span
    return {name: x[..., i] for i, name in enumerate(ranges)}


@functools.cache
def _bounds(ranges: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """The lower bounds [P] and spans [P] of ``ranges``, made once per skill type (a policy
    step decodes its parameters)."""
    lo = np.array([a for a, _ in ranges])
    return lo, np.array([b for _, b in ranges]) - lo


def smoothstep(s: Array) -> Array:
    """3 s^2 - 2 s^3: from 0 to 1 on [0, 1] with zero slope at both ends."""
    return s * s * (3.0 - 2.0 * s)


class Skill(nn.Module):
    """Base class: subclasses implement ``structured(obs)``, name their parameters in
    ``param_ranges`` and declare the per-robot state they keep in ``episode_state`` ({name:
    (shape per robot, value at reset)}), which ``reset`` allocates and clears."""

    episode_state: ClassVar[dict[str, tuple[tuple[int, ...], float]]] = {}
    # A skill type whose actions its type, ``meta.kind``, ``params01`` and the buffers named
    # in ``per_robot_buffers`` determine sets ``stackable``, and ``stack_skills`` may batch it
    stackable: ClassVar[bool] = False
    per_robot_buffers: ClassVar[tuple[str, ...]] = ()
    param_ranges: ClassVar[dict[str, tuple[float, float]]] = {}  # what ``meta.params`` map to
    params01: torch.Tensor  # a buffer: [P], or [N, P] one row per robot (``set_params``)

    def __init__(self, meta: SkillMeta, action_std: float = DEFAULT_ACTION_STD,
                 residual: bool = False):
        super().__init__()
        if len(meta.params) != len(self.param_ranges):
            raise ValueError(
                f"skill {meta.id}: {len(meta.params)} parameters, a {type(self).__name__} has "
                f"{len(self.param_ranges)} ({', '.join(self.param_ranges)})")
        self.meta = meta
        self.log_std = nn.Parameter(torch.full((12,), math.log(action_std)))
        self.residual = Residual() if residual else None
        self.register_buffer("params01", torch.tensor(meta.params, dtype=torch.float64))
        for name, (shape, _) in self.episode_state.items():
            setattr(self, name, torch.zeros((0, *shape), dtype=torch.float64))

    def set_params(self, params01: torch.Tensor) -> None:
        """Structured parameters in [0, 1]: [P] for every robot or [N, P] one row per robot."""
        self.params01 = params01.to(torch.float64)

    def reset(self, n: int, ids: torch.Tensor | None = None) -> None:
        """Start new episodes for ``n`` robots (or only for robots ``ids``)."""
        for name, (shape, value) in self.episode_state.items():
            state = getattr(self, name)
            if ids is None or state.shape[0] != n:
                setattr(self, name, torch.full((n, *shape), value, dtype=torch.float64))
            else:
                state[ids] = value

    def structured(self, obs: torch.Tensor) -> torch.Tensor:
        """[N, 44] -> [N, 12] the structured policy's action; advances its clock one step."""
        raise NotImplementedError

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) of the action [N, 12]."""
        mean = self.structured(obs)
        if self.residual is not None:
            mean = mean + self.residual(obs)
        return mean, self.log_std.exp().expand_as(mean)


def stack_key(skill: Skill) -> tuple | None:
    """What skills must share to stack (``stack_skills``): their type and ``meta.kind`` (a
    gait's phase offsets and duty factor); None for one that cannot (not ``stackable``, or
    with a residual)."""
    if not skill.stackable or skill.residual is not None:
        return None
    return (type(skill), skill.meta.kind)


def stack_skills(skills: Sequence[Skill], robots_each: int = 1) -> Skill:
    """One skill acting for all ``skills`` at once, the ``j``-th block of ``robots_each``
    robots as ``skills[j]``: skills of one ``stack_key``, their parameters ([P], or
    [robots_each, P]) and ``per_robot_buffers`` stacked by rows, so M skills cost one
    batched step instead of M (the same action means up to rounding; the standard deviation
    is the first skill's)."""
    keys = {stack_key(s) for s in skills}
    if None in keys or len(keys) > 1:
        raise ValueError("only stackable skills of one type and kind, without a residual, "
                         "stack")
    first = skills[0]

    def rows(values: torch.Tensor) -> torch.Tensor:
        return values.expand(robots_each, -1)

    stacked = copy.deepcopy(first)
    stacked.set_params(torch.cat([rows(s.params01) for s in skills]))
    for name in first.per_robot_buffers:
        setattr(stacked, name, torch.cat([rows(getattr(s, name)) for s in skills]))
    return stacked
