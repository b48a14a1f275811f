"""The embedding model: environment and task encoders (MLPs) into a shared space, a learned
vector per skill, and a TransH hyperplane per relation (orthonormal normals W_r [K, D], K = 1
in TransH, and a translation d_r)."""

from __future__ import annotations

import itertools

import torch
from torch import nn

from rsg.contexts import ENV_FEATURES, PROFILE_POINTS, TASK_FEATURES
from rsg.graph.arrays import EmbeddingArrays
from rsg.graph.config import ENV_TO_SKILL, TASK_TO_SKILL, EmbeddingConfig
from rsg.graph.scoring import all_pairs_score, triple_score


def mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers of ``sizes`` with ELU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ELU())
    return nn.Sequential(*layers)


def orthonormal(w: torch.Tensor) -> torch.Tensor:
    """[..., K, D] rows made orthonormal, in Gram-Schmidt order (one row: normalised)."""
    q, r = torch.linalg.qr(w.transpose(-1, -2))
    signs = torch.sign(torch.diagonal(r, dim1=-2, dim2=-1)).unsqueeze(-2)
    return (q * signs).transpose(-1, -2)


class GraphEmbedding(nn.Module):
    """Encoders, skill vectors [N, D] and relations; inputs are normalised contexts
    (``rsg.contexts.ContextScale``): environments [B, 3], task profiles [B, 77]."""

    def __init__(self, n_skills: int, config: EmbeddingConfig = EmbeddingConfig(),
                 seed: int = 0) -> None:
        super().__init__()
        generator = torch.Generator().manual_seed(seed)
        self.config = config
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            self.env_encoder = mlp([ENV_FEATURES, *config.env_hidden, config.dim])
            self.task_encoder = mlp([PROFILE_POINTS * TASK_FEATURES, *config.task_hidden,
                                     config.dim])
        self.skills = nn.Parameter(0.1 * torch.randn(n_skills, config.dim, generator=generator))
        self.normals = nn.Parameter(torch.randn(2, config.normals, config.dim,
                                                generator=generator))
        self.normalise_()
        self.translations = nn.Parameter(0.1 * torch.randn(2, config.dim, generator=generator))

    @property
    def n_skills(self) -> int:
        return self.skills.shape[0]

    def relation(self, r: int) -> tuple[torch.Tensor | None, torch.Tensor]:
        """(W_r [K, D], d_r [D]) of a relation; W_r is None for TransE."""
        return (orthonormal(self.normals[r]) if self.config.transh else None,
                self.translations[r])

    @torch.no_grad()
    def normalise_(self) -> None:
        """Make each relation's normals orthonormal again (after each optimiser step)."""
        self.normals.copy_(orthonormal(self.normals))

    def arrays(self) -> EmbeddingArrays:
        """The tensors as numpy arrays, what inference scores with (``rsg.graph.arrays``)."""
        return EmbeddingArrays.from_state(
            {k: v.detach().numpy() for k, v in self.state_dict().items()}, self.config,
            self.n_skills)

    def encode_env(self, env: torch.Tensor) -> torch.Tensor:
        return self.env_encoder(env)

    def encode_task(self, task: torch.Tensor) -> torch.Tensor:
        return self.task_encoder(task)

    def score(self, head: torch.Tensor, r: int, tail: torch.Tensor) -> torch.Tensor:
        """Scores [B] of triples (head [B, D], r, tail [B, D])."""
        w, d = self.relation(r)
        return triple_score(head, tail, w, d, self.config.lam)

    @torch.no_grad()
    def scores(self, env: torch.Tensor, task: torch.Tensor, skills: torch.Tensor | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """(S_env, S_task) [B, N]: every query against every skill (or the given vectors)."""
        skills = self.skills if skills is None else skills
        w_e, d_e = self.relation(ENV_TO_SKILL)
        w_t, d_t = self.relation(TASK_TO_SKILL)
        return (all_pairs_score(self.encode_env(env), skills, w_e, d_e, self.config.lam),
                all_pairs_score(self.encode_task(task), skills, w_t, d_t, self.config.lam))
