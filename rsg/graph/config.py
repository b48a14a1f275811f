"""The graph's settings and names, apart from torch: the embedding's sizes, the training's
settings, the two relations. Loading a trained graph and answering queries need only these
and numpy (``rsg.graph.arrays``)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

LAMBDA = 3.0  # the score's lambda, ``S = exp(-lambda ||h_perp + d_r - t_perp||)``
RELATIONS = ("env_to_skill", "task_to_skill")
ENV_TO_SKILL, TASK_TO_SKILL = 0, 1


@dataclass(frozen=True)
class EmbeddingConfig:
    """Sizes of the model; 48-d as the paper's table; ``transh=False`` is TransE, ``normals``
    the directions each relation's projection removes (1: TransH; see ``rsg.graph.scoring``)."""

    dim: int = 48
    env_hidden: tuple[int, ...] = (128, 128, 128)
    task_hidden: tuple[int, ...] = (256, 128)
    transh: bool = True
    # 16 normals: group top-1 0.901 on held-out pairs of the shipped library, against 0.642
    # with one (TransH proper) and 0.869 for SBM; 24 normals did no better.
    normals: int = 16
    lam: float = LAMBDA

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings (the embedding's sizes are ``embedding``)."""

    embedding: EmbeddingConfig = field(default_factory=EmbeddingConfig)
    # Chosen on held-out pairs: lr 1e-2 over 3e-3 and delta_scale_env 15 over 3 (group top-1
    # 0.54 -> 0.64 with one normal, 3000 steps); positive_weight trades the self score for
    # accuracy (340 skills, 8000 steps, env encoder [128, 128]: 5 gave group top-1 0.900 and
    # self median 0.878, 7 0.902 and 0.894, 10 0.887 and 0.905; with [128, 128, 128]: 7 gave
    # 0.913 and 0.899, 9 0.901 and 0.909). Runs vary by a point or two.
    steps: int = 8000
    batch: int = 512  # facts per relation per step
    lr: float = 1e-2
    delta_scale_env: float = 15.0  # delta = min(1, scale * kappa / kappa_max)
    delta_scale_task: float = 1.0
    # Environment soft heads: the nearest of this many other-class contexts (1: uniform, as
    # drawn before): held-out group top-1 0.865 -> 0.871 and 0.889 -> 0.898 on two splits of
    # one library (with delta_scale_env 40 as well, 0.861 and 0.834).
    env_soft_draws: int = 4
    constraint_weight: float = 0.01
    positive_weight: float = 9.0  # of eq. (7)'s positive term
    # Of its soft term per relation (the paper's 1 for both). Held-out group top-1 by (env,
    # task) weight: (1, 1) 0.871, (3, 3) 0.927, (1, 3) 0.895, (1, 5) 0.915, (2, 5) 0.917,
    # (3, 5) 0.938; the sharper the environment factor, the lower the true skill's score
    # and the more queries beyond the classes' ranges compose (docs/design.md, "The soft
    # term weighted per relation"). On the decision benchmark (3, 5) made RSG's choices in
    # range lookup's on all but one pair, a Grass and Pebble composite that fell in 2 of 5
    # (median regret 0.0023 as lookup's, against 0.0026 with (2, 5) and 15 pairs better).
    soft_weight_env: float = 2.0
    soft_weight_task: float = 5.0
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_saved(cls, train: dict, embedding: dict) -> TrainConfig:
        """The settings a graph was saved with: ``to_dict`` without its embedding, and the
        embedding's fields (JSON lists for tuples). A graph saved before the soft term was
        weighted per relation has one ``soft_weight`` for both; settings this version does
        not know are a ValueError naming them."""
        train = dict(train)
        if "soft_weight" in train:
            train["soft_weight_env"] = train["soft_weight_task"] = train.pop("soft_weight")
        unknown = sorted((set(train) - {f.name for f in fields(cls)})
                         | (set(embedding) - {f.name for f in fields(EmbeddingConfig)}))
        if unknown:
            raise ValueError(f"unknown training settings: {', '.join(unknown)}")
        return cls(**{**train, "embedding": EmbeddingConfig(**with_tuples(embedding))})


def with_tuples(fields: dict[str, Any]) -> dict[str, Any]:
    """A manifest's JSON fields with its lists back as the tuples the dataclasses hold."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
