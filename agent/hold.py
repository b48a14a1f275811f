"""Holding still: the default joint pose under the joints' PD controller.

An action is an offset from the default pose (target = default + ``ACTION_SCALE`` x action),
so the zero action holds the pose the A1 stands in (trunk at about 0.27 m on flat ground). It
is honest about what it is: no learned skill, no balance beyond what the PD gains give (a
push it does not correct). The agent runs it for "stand still", "stop", "wait" and for a
stand-up asked of a robot already standing, which a stand-up skill would fold down.
"""

from __future__ import annotations

import torch

from sim.constants import NUM_JOINTS


class HoldPose(torch.nn.Module):
    """A policy with a skill's call signature: obs [N, O] -> (action [N, 12], std [N, 12]),
    both zero."""

    name = "hold"

    def reset(self, n: int, ids: torch.Tensor | None = None) -> None:
        """Nothing to reset: it has no state."""

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        zeros = torch.zeros(obs.shape[0], NUM_JOINTS, dtype=obs.dtype)
        return zeros, zeros
