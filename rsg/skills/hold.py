"""Holding still: the default joint pose under the joints' PD controller.

An action is an offset from the default pose (target = default + ``ACTION_SCALE`` x action),
so the zero action holds the pose the A1 stands in (trunk at about 0.27 m on flat ground). It
is honest about what it is: no learned skill, no balance beyond what the PD gains give (a
push it does not correct). The agent runs it for "stand still", "stop", "wait" and for a
stand-up asked of a robot already standing, which a stand-up skill would fold down, and
``rsg bench adapt slope`` composes it with the inferred skills as the standing skill, whose
weight there is the share of the default pose in the composite's action.
"""

from __future__ import annotations

import torch

from rsg.skills.meta import SkillMeta
from sim.constants import NUM_JOINTS


class HoldPose(torch.nn.Module):
    """A policy with a skill's call signature: obs [N, O] -> (action [N, 12], std [N, 12]),
    both zero. Its ``meta`` names it where a composite lists its parts; it is no library
    skill (no contexts, no graph vector)."""

    name = "hold"
    meta = SkillMeta(id=name, task="Stand Still", env_class="any", family="locomotion",
                     kind=name, params=[])

    def reset(self, n: int, ids: torch.Tensor | None = None) -> None:
        """Nothing to reset: it has no state."""

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        zeros = torch.zeros(obs.shape[0], NUM_JOINTS, dtype=obs.dtype)
        return zeros, zeros
