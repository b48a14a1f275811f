"""Contexts of skills and queries (pure functions and their pydantic models).

* the task vector of the paper's eq. (3) and ``TaskQuery``, an 11 x 7 CoM profile;
* ``EnvQuery``: an ``sim.terrain.EnvParams`` (friction, flatness, slope) with where it came from;
* normalisation ``norm(x) = x / x_max`` over the data (``ContextScale``), as section 3.3 says;
* the context similarities kappa of eqs. (5) and (6) that set the soft triples' margins.

A task instance is a rollout's CoM (trunk) velocity reduced to ``PROFILE_POINTS`` x 7: at
each time of ``PROFILE_TIMES_S``, ``[vx/|v|, vy/|v|, vz/|v|, |v|, 1(w >= 0), 1(w < 0), |w|]``
with v the body-frame linear velocity (m/s) and w the yaw rate (rad/s), each averaged over
the ``PROFILE_WINDOW_S`` before that time. Read at one instant, they carry the gait cycle's
sway instead of the motion: a stair walk that goes straight reads as turning at 1.1 rad/s
(``docs/design.md``, "Task contexts").
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Literal, cast

import numpy as np
from pydantic import BaseModel, ConfigDict, field_validator

from sim.constants import POLICY_DT_S
from sim.terrain import EnvParams

PROFILE_TIMES_S = tuple(1.0 + 0.2 * k for k in range(11))  # after the first second: 1 to 3 s
PROFILE_POINTS = len(PROFILE_TIMES_S)
TASK_FEATURES = 7
PROFILE_STEPS = tuple(round(t / POLICY_DT_S) for t in PROFILE_TIMES_S)
PROFILE_WINDOW_S = 0.4  # a gait cycle at 2.5 Hz; the 11 windows overlap by half
PROFILE_WINDOW_STEPS = round(PROFILE_WINDOW_S / POLICY_DT_S)
ENV_FEATURES = 3  # friction, flatness, slope (rad)
MAX_SPEED_MPS = 10.0  # bounds of a profile's speed and yaw rate: 3 x the A1's top speed,
MAX_YAW_RATE_RADPS = 20.0  # 5 x the fastest spin of the task table
MAX_PROFILE_JSON_CHARS = 100_000  # an 11 x 7 profile as JSON is about 1 kB
PROFILE_TOLERANCE = 0.1  # a profile averaged from noisy or float32 rows may pass a bound a little


def profile_rows(lin_vel: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """[..., P, 3] velocities and [..., P] yaw rates -> [..., P, 7] rows of eq. (3)."""
    v, w = np.asarray(lin_vel, dtype=np.float64), np.asarray(yaw_rate, dtype=np.float64)
    speed = np.linalg.norm(v, axis=-1)
    direction = np.divide(v, speed[..., None], out=np.zeros_like(v),
                          where=speed[..., None] > 1e-9)
    return np.concatenate([direction, speed[..., None], (w >= 0)[..., None], (w < 0)[..., None],
                           np.abs(w)[..., None]], axis=-1)


def task_vector(lin_vel: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """Eq. (3): [..., T, 3] body-frame velocities and [..., T] yaw rates sampled at every
    policy step from reset -> [..., 11, 7], each profile row from the mean velocity and yaw
    rate of the ``PROFILE_WINDOW_STEPS`` steps up to and including its profile step (T must
    reach the last profile step)."""
    window = np.asarray(PROFILE_STEPS)[:, None] - np.arange(PROFILE_WINDOW_STEPS)[None]
    return profile_rows(np.asarray(lin_vel)[..., window, :].mean(axis=-2),
                        np.asarray(yaw_rate)[..., window].mean(axis=-1))


QuerySource = Literal["user", "llm", "offline", "fused"]


class EnvQuery(EnvParams):
    """An environment query for the graph: an instance (friction, flatness, slope, the class
    when known) plus its provenance: ``source`` and the ``corrections`` made to get it into
    range (a clamped value, a misspelt class name matched), one readable line each."""

    source: QuerySource = "user"
    corrections: tuple[str, ...] = ()

    def instance(self) -> EnvParams:
        """The environment instance the query describes (without its provenance)."""
        return EnvParams(env_class=self.env_class, friction=self.friction,
                         flatness=self.flatness, slope_rad=self.slope_rad)


class TaskQuery(BaseModel):
    """A task query: the 11 x 7 CoM profile of eq. (3) (rows at ``PROFILE_TIMES_S``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    profile: tuple[tuple[float, ...], ...]
    name: str | None = None  # what it was made from (a task, an intent, a sketch)

    @field_validator("profile")
    @classmethod
    def _shape_and_values(cls, rows: tuple[tuple[float, ...], ...]):
        if len(rows) != PROFILE_POINTS or any(len(r) != TASK_FEATURES for r in rows):
            raise ValueError(f"a task profile is {PROFILE_POINTS} rows of {TASK_FEATURES} values")
        if not all(math.isfinite(v) for r in rows for v in r):
            raise ValueError("a task profile holds finite numbers only")
        bounds = {"direction": ((0, 1, 2), -1.0, 1.0), "speed (m/s)": ((3,), 0.0, MAX_SPEED_MPS),
                  "yaw sign": ((4, 5), 0.0, 1.0), "yaw rate (rad/s)": ((6,), 0.0,
                                                                       MAX_YAW_RATE_RADPS)}
        for what, (columns, low, high) in bounds.items():
            low_, high_ = low - PROFILE_TOLERANCE, high + PROFILE_TOLERANCE
            bad = [r[c] for r in rows for c in columns if not low_ <= r[c] <= high_]
            if bad:
                raise ValueError(f"a task profile's {what} lies in [{low:g}, {high:g}], "
                                 f"not {bad[0]:g}")
        return rows

    @classmethod
    def from_array(cls, profile: np.ndarray, name: str | None = None) -> TaskQuery:
        return cls(profile=tuple(tuple(float(v) for v in row) for row in profile), name=name)

    @classmethod
    def from_json(cls, text: str, name: str | None = None) -> TaskQuery:
        """A ``TaskQuery`` object, or the bare 11 x 7 list of numbers, from JSON text."""
        if len(text) > MAX_PROFILE_JSON_CHARS:
            raise ValueError(f"a task profile file is at most {MAX_PROFILE_JSON_CHARS} "
                             f"characters, not {len(text)}")
        if text.lstrip().startswith("{"):
            return cls.model_validate_json(text)
        try:
            rows = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as err:
            raise ValueError(f"a task profile is JSON: {err}") from None
        if not (isinstance(rows, list) and all(isinstance(r, list) for r in rows)):
            raise ValueError(f"a task profile is a list of {PROFILE_POINTS} rows of "
                             f"{TASK_FEATURES} numbers (or a TaskQuery object), not "
                             f"{type(rows).__name__}")
        return cls(profile=rows, name=name)

    def array(self) -> np.ndarray:
        return np.asarray(self.profile, dtype=np.float64)


def constant_profile(vx: float, vy: float, wz: float, vz: float = 0.0) -> np.ndarray:
    """The [11, 7] profile of a constant body velocity (m/s) and yaw rate (rad/s)."""
    v = np.tile([vx, vy, vz], (PROFILE_POINTS, 1))
    return profile_rows(v, np.full(PROFILE_POINTS, float(wz)))


@dataclass(frozen=True)
class ContextScale:
    """``norm(x) = x / x_max`` with the maxima over the data (section 3.3): per environment
    property (friction, flatness, |slope|), and the largest speed and yaw rate of the task
    profiles (the direction and sign features are already in [-1, 1])."""

    env_max: tuple[float, float, float]
    speed_max: float
    yaw_rate_max: float

    @classmethod
    def fit(cls, env: np.ndarray, task: np.ndarray) -> ContextScale:
        """From [M, 3] environment and [K, 11, 7] task contexts."""
        env_max = np.maximum(np.abs(np.asarray(env)).max(axis=0), 1e-6)
        task = np.asarray(task)
        return cls(env_max=cast(tuple[float, float, float], tuple(float(v) for v in env_max)),
                   speed_max=max(float(task[..., 3].max()), 1e-6),
                   yaw_rate_max=max(float(task[..., 6].max()), 1e-6))

    def env(self, x: np.ndarray) -> np.ndarray:
        """[..., 3] -> normalised [..., 3]."""
        return np.asarray(x) / np.asarray(self.env_max)

    def task(self, x: np.ndarray) -> np.ndarray:
        """[..., 11, 7] -> normalised and flattened [..., 77]."""
        x = np.array(x, dtype=np.float64)
        x[..., 3] /= self.speed_max
        x[..., 6] /= self.yaw_rate_max
        return x.reshape(*x.shape[:-2], PROFILE_POINTS * TASK_FEATURES)


def kappa_env(original: np.ndarray, new: np.ndarray, env_max: np.ndarray) -> np.ndarray:
    """Eq. (5): ``max(|theta_o - theta_n| / 2, norm(||f_o - f_n, mu_o - mu_n||))`` for
    [..., 3] rows of (friction mu, flatness f, slope theta); the friction and flatness
    differences are normalised by their maxima and their norm by sqrt(2), so it is in [0, 1]."""
    o, n, scale = np.asarray(original), np.asarray(new), np.asarray(env_max)
    diff = (o[..., :2] - n[..., :2]) / scale[:2]
    return np.maximum(np.abs(o[..., 2] - n[..., 2]) / 2,
                      np.linalg.norm(diff, axis=-1) / math.sqrt(2))


def kappa_task(original: np.ndarray, new: np.ndarray) -> np.ndarray:
    """Eq. (6): ``max(sum_t |sign(w_n) - sign(w_o)|, sum_t [1 - cos(v_n, v_o)])`` over the 11
    profile points of [..., 11, 7] task vectors (sign from the one-hot pair, directions from
    the first three features; a standing point has no direction, cos 0). Range [0, 22]."""
    o, n = np.asarray(original), np.asarray(new)
    sign_o, sign_n = o[..., 4] - o[..., 5], n[..., 4] - n[..., 5]
    turn = np.abs(sign_n - sign_o).sum(axis=-1)
    heading = (1.0 - (o[..., :3] * n[..., :3]).sum(axis=-1)).sum(axis=-1)
    return np.maximum(turn, heading)
