"""The composite policy of appendix B: ``a* = sum_i w_i a_i + b`` over the top-n skills.

With Gaussian sub-policies ``a_i ~ N(mu_i, sigma_i^2)`` the combination is Gaussian,
``N(sum_i w_i mu_i + b, sum_i (w_i sigma_i)^2)``. The weights lie on the simplex
(``w = softmax(logits)``, so ``sum_i w_i = 1``) and the bias is bounded per joint
(``|b_j| <= BIAS_MAX``). Both are coded as one vector ``x`` in [0, 1]^(n + 12), the search
space of BO and CMA-ES: ``logits = LOGIT_RANGE (2 x_w - 1)``, ``b = BIAS_MAX (2 x_b - 1)``.
``x`` may be one row or one row per robot, so a batched env evaluates many candidates at once.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import cast

import numpy as np
import torch
from torch import nn

from rsg.skills.base import Policy, Skill, SkillMeta, stack_key, stack_skills

BIAS_MAX = 0.5  # action units: 0.125 rad of joint target with the 0.25 action scale
LOGIT_RANGE = 3.0  # weights can differ by up to exp(6) = 403 times
N_JOINTS = 12


def weights_and_bias(x: torch.Tensor, n_skills: int) -> tuple[torch.Tensor, torch.Tensor]:
    """[..., n + 12] in [0, 1] -> (weights [..., n] on the simplex, bias [..., 12])."""
    x = x.clamp(0.0, 1.0)
    logits = LOGIT_RANGE * (2.0 * x[..., :n_skills] - 1.0)
    return torch.softmax(logits, dim=-1), BIAS_MAX * (2.0 * x[..., n_skills:] - 1.0)


def encode(weights: Sequence[float], bias: Sequence[float] | None = None) -> np.ndarray:
    """The ``x`` of given positive weights (normalised; centred log-weights beyond the logit
    range are clipped) and bias (zero by default)."""
    w = np.maximum(np.asarray(weights, dtype=np.float64), 1e-12)
    logits = np.log(w / w.sum())
    logits = np.clip(logits - logits.mean(), -LOGIT_RANGE, LOGIT_RANGE)
    b = np.zeros(N_JOINTS) if bias is None else np.asarray(bias, dtype=np.float64)
    return np.concatenate([(logits / LOGIT_RANGE + 1.0) / 2.0,
                           np.clip((b / BIAS_MAX + 1.0) / 2.0, 0.0, 1.0)])


def mix(means: torch.Tensor, stds: torch.Tensor, weights: torch.Tensor, bias: torch.Tensor
        ) -> tuple[torch.Tensor, torch.Tensor]:
    """Appendix B: sub-policy means and stds [n, N, 12], weights [N, n] (or [n]), bias
    [N, 12] (or [12]) -> (mean, std) [N, 12] of ``sum_i w_i a_i + b``."""
    w = weights.T[..., None] if weights.ndim == 2 else weights[:, None, None]
    mean = (w * means).sum(0) + bias
    return mean, torch.sqrt(((w * stds) ** 2).sum(0))


class CompositePolicy(nn.Module):
    """The combination of ``skills`` (each keeps its own clock); ``x`` as in the module
    docstring, starting from ``initial_weights`` (the inference scores) and zero bias, or
    from ``meta.params`` when a saved composite is rebuilt. It keeps the skills' contract
    (``meta``, ``params01``, ``set_params``, ``reset``, ``forward``), so it is tuned,
    recorded and stored in a library like any skill (family "composite", ``meta.parts``
    naming its skills).

    Parts of one type and kind (three trots, say) act as one skill stacked over their
    robots (``stack_skills``, made at ``reset`` from the parts' parameters then), one policy
    call per step instead of one per part; the action and its gradients are the same."""

    meta: SkillMeta
    _fused: tuple[Skill, int] | None = None  # (the parts stacked, robots), see ``reset``

    def __init__(self, skills: Sequence[Skill | CompositePolicy],
                 initial_weights: Sequence[float] | None = None, meta: SkillMeta | None = None):
        super().__init__()
        if not skills:
            raise ValueError("a composite needs at least one skill")
        self.skills = nn.ModuleList(skills)
        if meta is not None:
            start = np.asarray(meta.params, dtype=np.float64)
        else:
            start = encode(initial_weights if initial_weights is not None
                           else [1.0] * len(skills))
        self.x = nn.Parameter(torch.tensor(start, dtype=torch.float64))
        first = skills[0].meta
        self.meta = meta or SkillMeta(id="composite", task=first.task,
                                      env_class=first.env_class, family="composite",
                                      kind="composite", params=start.tolist(),
                                      parts=[s.meta.id for s in skills])
        if len(self.meta.parts) != len(skills) or self.x.numel() != self.n_params:
            raise ValueError("the composite's metadata does not match its skills")

    def named(self, skill_id: str, task: str, env_class: str,
              train_return: float | None = None) -> CompositePolicy:
        """Name the composite as a new skill, its metadata holding the current ``x``."""
        self.meta = self.meta.model_copy(update={
            "id": skill_id, "task": task, "env_class": env_class,
            "params": self.x.detach().tolist(), "train_return": train_return})
        return self

    @property
    def n_params(self) -> int:
        return len(self.skills) + N_JOINTS

    @property
    def params01(self) -> torch.Tensor:
        """``x`` (the name the skills' tuning contract uses)."""
        return self.x.detach().clone()

    def set_params(self, x: np.ndarray | torch.Tensor) -> None:
        """``x`` as [P] or [N, P] (one candidate per robot)."""
        x = torch.as_tensor(np.asarray(x), dtype=torch.float64)
        if x.shape[-1] != self.n_params:
            raise ValueError(f"x has {x.shape[-1]} values, the composite {self.n_params}")
        self.x = nn.Parameter(x, requires_grad=self.x.requires_grad)

    def weights_and_bias(self) -> tuple[torch.Tensor, torch.Tensor]:
        return weights_and_bias(self.x, len(self.skills))

    def reset(self, n: int, ids: torch.Tensor | None = None) -> None:
        """New episodes for ``n`` robots (or robots ``ids``), the parts fused when they
        can be (class docstring)."""
        parts = list(cast("Iterable[Skill | CompositePolicy]", self.skills))
        for skill in parts:
            skill.reset(n, ids)
        keys = {stack_key(s) if isinstance(s, Skill) else None for s in parts}
        if len(parts) == 1 or None in keys or len(keys) > 1:
            self._fused = None
        elif ids is None or self._fused is None or self._fused[1] != n:
            fused = stack_skills(cast("list[Skill]", parts), robots_each=n)
            fused.reset(len(parts) * n)
            self._fused = (fused, n)
        else:
            self._fused[0].reset(len(parts) * n, torch.cat([ids + j * n
                                                            for j in range(len(parts))]))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) [N, 12] of the combined action."""
        if self._fused is not None:
            fused, n = self._fused
            parts = cast("list[Skill]", list(self.skills))  # fused: skills only
            means = fused(obs.repeat(len(parts), 1))[0].to(torch.float64).view(-1, n, 12)
            stds = torch.stack([s.log_std.exp().expand(n, 12) for s in parts]).to(torch.float64)
        else:
            outputs = [skill(obs) for skill in self.skills]
            means = torch.stack([m.to(torch.float64) for m, _ in outputs])
            stds = torch.stack([s.to(torch.float64) for _, s in outputs])
        w, b = self.weights_and_bias()
        mean, std = mix(means, stds, w, b)
        return mean.to(obs.dtype), std.to(obs.dtype)


def uniform_x(n_skills: int) -> np.ndarray:
    """The start with equal weights and no bias (the paper's warm-boot ablation)."""
    return encode([1.0] * n_skills)


def score_x(scores: Sequence[float]) -> np.ndarray:
    """The start with weights proportional to the inference scores and no bias."""
    return encode([max(s, 1e-6) for s in scores])


def vertex_x(n_skills: int) -> np.ndarray:
    """[n, n + 12] starts with one skill alone each (weight near 1 within the logit range),
    no bias: averaging gaits that step out of phase can be worse than any one of them."""
    return np.stack([encode(np.eye(n_skills)[i]) for i in range(n_skills)])


def stacking_key(policy: Policy) -> tuple | None:
    """What policies must share to act as one batch (``stack_policies``): a plain skill's
    type and kind (``stack_skills``), a composite's parts' keys; None for one that acts
    alone (a residual, parameters already per robot, a composite of composites)."""
    if isinstance(policy, CompositePolicy):
        parts = tuple(stacking_key(s) if isinstance(s, Skill) else None
                      for s in cast("Iterable[Skill | CompositePolicy]", policy.skills))
        return None if None in parts or policy.x.ndim != 1 else ("composite", parts)
    if isinstance(policy, Skill) and policy.params01.ndim == 1:
        return stack_key(policy)
    return None


def _stack(policies: Sequence[Policy]) -> Policy:
    """One policy for ``policies`` of one ``stacking_key``, robot ``i`` as ``policies[i]``."""
    first = policies[0]
    if not isinstance(first, CompositePolicy):
        return stack_skills(cast("list[Skill]", policies))
    composites = cast("list[CompositePolicy]", policies)
    parts = [_stack([cast("Policy", c.skills[j]) for c in composites])
             for j in range(len(first.skills))]
    stacked = CompositePolicy(cast("list[Skill]", parts), meta=first.meta)
    stacked.set_params(torch.stack([c.x.detach() for c in composites]))
    return stacked


def stack_policies(policies: Sequence[Policy]) -> list[tuple[list[int], Policy]]:
    """``policies`` as (robot rows, policy) groups acting for them, one robot each: the
    policies of one ``stacking_key`` stacked into one (parameters [M, P] per robot), the
    others alone, so a batch of M policies costs a policy call per group, not per policy;
    the policies given are left as they were."""
    keyed: dict[tuple, list[int]] = {}
    groups: list[tuple[list[int], Policy]] = []
    for i, policy in enumerate(policies):
        key = stacking_key(policy)
        if key is None:
            groups.append(([i], policy))
        else:
            keyed.setdefault(key, []).append(i)
    groups += [(rows, _stack([policies[i] for i in rows])) for rows in keyed.values()]
    return groups
