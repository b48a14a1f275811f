"""Courses: terrain segments laid end to end along +x, and the height map they make.

A course is data (a JSON file validated by :class:`Course`); a segment names a terrain class,
its length and optionally its instance values (missing ones are drawn from the class with
the course seed). A single-class training world is a one-segment course
(:func:`single_env_course`); a world that starts on flat floor before a class's terrain is
:func:`approach_course`; a course of random segments named by its seed is
:func:`random_course`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from scipy.ndimage import map_coordinates

from sim.terrain import (
    ANCHOR_ENV,
    ENV_CLASSES,
    LEVEL_SLOPE_RAD,
    MIN_STEP_HEIGHT_M,
    EnvParams,
    get_env_class,
    height_map,
    step_height_m,
)

GRID_RESOLUTION_M = 0.04
MAX_SEGMENTS = 100  # each segment is a material; mujoco's limit is reached near 1000
MAX_COURSE_M = 500.0  # a 500 x 50 m course is a 16-million-cell height map (125 MB)
MIN_RUN_M = 1.0  # a course reaches at least this far past its spawn point
MAX_COURSE_FILE_BYTES = 1_000_000  # 100 segments with every value given are about 15 kB
APPROACH_SPAWN_X_M = 2.0  # floor behind the robot on an approach course
RANDOM_SEGMENTS = (6, 10)  # a random course draws this many segments, then its run-out
RANDOM_LENGTH_M = (1.5, 4.0)  # drawn in steps of 0.1 m
RANDOM_AHEAD_OF_SPAWN_M = 1.0  # the first segment reaches this far past the spawn point
RUN_OUT_M = 4.0
MIN_TREAD_M = 2 * GRID_RESOLUTION_M  # shorter treads the height map cannot draw
MIN_RISERS = 2


class Segment(BaseModel):
    """One stretch of a course."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    env_class: str
    length_m: float = Field(gt=0.5, le=200.0)
    friction: float | None = None
    flatness: float | None = None
    slope_rad: float | None = None

    @field_validator("env_class")
    @classmethod
    def _known_class(cls, name: str) -> str:
        return get_env_class(name).name

    @classmethod
    def of(cls, params: EnvParams, length_m: float) -> Segment:
        """A segment of one given instance."""
        return cls(env_class=params.resolved_class.name, length_m=length_m,
                   friction=params.friction, flatness=params.flatness,
                   slope_rad=params.slope_rad)

    def instance(self, rng: np.random.Generator) -> EnvParams:
        """The segment's EnvParams: given values kept, missing ones drawn from the class."""
        drawn = get_env_class(self.env_class).sample(rng)
        return EnvParams(
            env_class=self.env_class,
            friction=drawn.friction if self.friction is None else self.friction,
            flatness=drawn.flatness if self.flatness is None else self.flatness,
            slope_rad=drawn.slope_rad if self.slope_rad is None else self.slope_rad,
        )


class Course(BaseModel):
    """A list of segments along +x, ``width_m`` wide, the robot spawning at ``spawn_x_m``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str = "course"
    width_m: float = Field(default=4.0, gt=0.5, le=50.0)
    spawn_x_m: float = Field(default=1.0, ge=0.0)
    segments: list[Segment] = Field(min_length=1, max_length=MAX_SEGMENTS)

    @model_validator(mode="after")
    def _a_course_to_run(self) -> Course:
        if self.length_m > MAX_COURSE_M:
            raise ValueError(f"a course is at most {MAX_COURSE_M:g} m long, not "
                             f"{self.length_m:g} m")
        if self.spawn_x_m > self.length_m - MIN_RUN_M:
            raise ValueError(f"the spawn point must be at least {MIN_RUN_M:g} m before the "
                             f"course's end ({self.length_m:g} m), not at {self.spawn_x_m:g} m")
        return self

    @property
    def length_m(self) -> float:
        return sum(s.length_m for s in self.segments)

    def instances(self, seed: int) -> list[EnvParams]:
        """One EnvParams per segment, deterministic in ``seed``."""
        rng = np.random.default_rng(seed)
        return [s.instance(rng) for s in self.segments]


def single_env_course(params: EnvParams, back_m: float = 8.0, ahead_m: float = 24.0,
                      width_m: float = 16.0) -> Course:
    """A one-segment world for training or evaluating a skill on one instance."""
    seg = Segment.of(params, back_m + ahead_m)
    return Course(name=seg.env_class, width_m=width_m, spawn_x_m=back_m, segments=[seg])


def approach_course(segment: Segment, floor_m: float = 1.0) -> Course:
    """A world on which the robot spawns on the anchor's floor ``floor_m`` before ``segment``:
    how a skill meets its terrain from flat ground, as at the foot of a staircase."""
    floor = Segment(env_class=ANCHOR_ENV, length_m=APPROACH_SPAWN_X_M + floor_m)
    return Course(name=f"approach to {segment.env_class}", width_m=8.0,
                  spawn_x_m=APPROACH_SPAWN_X_M, segments=[floor, segment])


def random_course(seed: int) -> Course:
    """A course of random segments, deterministic in ``seed`` and named ``random-<seed>``.

    The default course's width and spawn point; 6 to 10 drawn segments, then a flat run-out
    (4 m of Indoor Floor at friction 0.75, the default's last segment). Each drawn segment's
    class is uniform over the 12 classes, its length uniform over 1.5 to 4 m in steps of
    0.1 m, and its friction, flatness and slope uniform in the class's ranges (rounded to
    3 decimals, which keeps them inside); every value is written into the course. A draw
    is rejected, and drawn again, when:

    * its class is the previous segment's (the run-out's, for the last): every segment
      boundary is a change of class;
    * it is the segment under the spawn point and is a staircase (the robot would start on
      risers, or at the top of a descending flight with no floor before it), or is shorter
      than the spawn point plus 1 m: the robot starts with at least 1 m of its first
      segment ahead, as on an ``approach_course``;
    * it is a staircase that is no staircase: risers below ``MIN_STEP_HEIGHT_M`` (built as
      a ramp), a mean slope under 0.05 rad either way (level ground with a few low steps),
      treads shorter than two grid cells (0.08 m: the 4 cm height map cannot draw them) or
      fewer than two risers within the segment. Only the values are drawn again.

    Stairs back to back (UpStairs then DownStairs, or the reverse) are kept: each segment
    starts at the height where the previous one ended, so a flight joins the next one at a
    landing as wide as the last tread.
    """
    default = load_course("default")
    rng = np.random.default_rng(seed)
    n = int(rng.integers(RANDOM_SEGMENTS[0], RANDOM_SEGMENTS[1] + 1))
    lo_dm, hi_dm = (round(v * 10) for v in RANDOM_LENGTH_M)
    first_dm = max(lo_dm, round((default.spawn_x_m + RANDOM_AHEAD_OF_SPAWN_M) * 10))
    segments: list[Segment] = []
    previous = None
    for k in range(n):
        banned = {previous} | ({ANCHOR_ENV} if k == n - 1 else set())
        names = [name for name, cls in ENV_CLASSES.items() if name not in banned
                 and not (k == 0 and cls.surface == "stairs")]
        cls = ENV_CLASSES[names[int(rng.integers(len(names)))]]
        length = int(rng.integers(first_dm if k == 0 else lo_dm, hi_dm + 1)) / 10
        while True:
            drawn = cls.sample(rng)
            params = EnvParams(env_class=cls.name, friction=round(drawn.friction, 3),
                               flatness=round(drawn.flatness, 3),
                               slope_rad=round(drawn.slope_rad, 3))
            if cls.surface != "stairs" or is_staircase(params, length):
                break
        segments.append(Segment.of(params, length))
        previous = cls.name
    run_out = Segment(env_class=ANCHOR_ENV, length_m=RUN_OUT_M, friction=0.75, flatness=0.0,
                      slope_rad=0.0)
    return Course(name=f"random-{seed}", width_m=default.width_m,
                  spawn_x_m=default.spawn_x_m, segments=[*segments, run_out])


def is_staircase(params: EnvParams, length_m: float) -> bool:
    """Whether a stair-class instance over ``length_m`` is built as stairs worth the name:
    risers of at least ``MIN_STEP_HEIGHT_M``, a mean slope of at least 0.05 rad either way,
    treads of at least two grid cells and at least two risers in the segment."""
    step = step_height_m(params)
    grad = abs(math.tan(params.slope_rad))
    if step < MIN_STEP_HEIGHT_M or abs(params.slope_rad) < LEVEL_SLOPE_RAD:
        return False
    tread = step / grad
    return tread >= MIN_TREAD_M and length_m / tread >= MIN_RISERS


FLAT_COURSE_M = 30.0


def course_by_name(name: str, seed: int = 0) -> Course:
    """``flat`` (30 m of Indoor Floor), ``random`` (``random_course(seed)``), a shipped
    course's name or a course JSON file (``load_course``)."""
    if name == "flat":
        return Course(name="flat", width_m=6.0, spawn_x_m=1.5,
                      segments=[Segment(env_class="Indoor Floor", length_m=FLAT_COURSE_M)])
    if name == "random":
        return random_course(seed)
    return load_course(name)


def load_course(name_or_path: str | Path) -> Course:
    """A shipped course by name (``default``) or a course JSON file; errors name the problem."""
    shipped = resources.files("sim") / "courses" / f"{name_or_path}.json"
    path = Path(str(shipped)) if shipped.is_file() else Path(name_or_path)
    if not path.is_file():
        raise FileNotFoundError(f"no course named {name_or_path!r} and no such file")
    if path.stat().st_size > MAX_COURSE_FILE_BYTES:
        raise ValueError(f"invalid course file {path}: over {MAX_COURSE_FILE_BYTES} bytes")
    try:
        return Course.model_validate(json.loads(path.read_text()))
    except (json.JSONDecodeError, RecursionError, UnicodeDecodeError, ValidationError) as err:
        raise ValueError(f"invalid course file {path}: {err}") from err


@dataclass(frozen=True, eq=False)
class TerrainMap:
    """The course's heights on a regular grid and where each segment starts.

    ``heights[iy, ix]`` is the ground at ``(x0 + ix * res, y0 + iy * res)``.
    """

    heights: np.ndarray  # [ny, nx] (m)
    x0_m: float
    y0_m: float
    res_m: float
    segment_x_m: np.ndarray  # [n_segments + 1] segment edges along x
    segment_cols: tuple[tuple[int, int], ...]  # inclusive column range of each segment

    def height_at(self, xy: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Bilinear ground height at world points ``xy`` [2, ...] (x then y), shaped ``xy[0]``
        (written into ``out`` when given, a contiguous array of that shape); points off the
        map get the height of the nearest edge; a level map (one height everywhere) answers
        without interpolating."""
        xy = np.asarray(xy, dtype=np.float64)
        out = np.empty(xy.shape[1:]) if out is None else out
        if self._level is not None:
            out.fill(self._level)
            return out
        rows_cols = (xy.reshape(2, -1)[::-1] - self._origin_yx) * (1.0 / self.res_m)
        map_coordinates(self.heights, rows_cols, output=out.reshape(-1), order=1,
                        mode="nearest")
        return out

    @cached_property
    def _level(self) -> float | None:
        """The map's one height when it is level, else None."""
        first = float(self.heights.flat[0])
        return first if bool((self.heights == first).all()) else None

    @cached_property
    def _origin_yx(self) -> np.ndarray:
        return np.array([[self.y0_m], [self.x0_m]])

    def segment_index(self, x: np.ndarray | float) -> np.ndarray:
        """Index of the segment under world x (before the first: 0; past the last: the last)."""
        return np.searchsorted(self.segment_x_m[1:-1], x, side="right")

    def bounds(self, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Centre (x, y) of the map and its half extents less ``margin_m`` (m)."""
        ny, nx = self.heights.shape
        half = np.array([nx - 1, ny - 1]) * self.res_m / 2
        return np.array([self.x0_m, self.y0_m]) + half, half - margin_m


def build_terrain_map(course: Course, instances: list[EnvParams], seed: int,
                      res_m: float = GRID_RESOLUTION_M) -> TerrainMap:
    """Heights of every segment on one grid; each segment starts at the height where the
    previous one ended (its median height on the shared column)."""
    edges = np.concatenate([[0.0], np.cumsum([s.length_m for s in course.segments])])
    nx = round(edges[-1] / res_m) + 1
    ny = round(course.width_m / res_m) + 1
    xs = np.arange(nx) * res_m
    ys = -course.width_m / 2 + np.arange(ny) * res_m
    heights = np.zeros((ny, nx))
    cols: list[tuple[int, int]] = []
    z0 = 0.0
    for k, params in enumerate(instances):
        i0 = round(edges[k] / res_m)
        i1 = round(edges[k + 1] / res_m)
        seg = height_map(params, xs[i0 : i1 + 1], ys, seed=seed * 1000 + k) + z0
        heights[:, i0 : i1 + 1] = seg
        z0 = float(np.median(seg[:, -1]))
        cols.append((i0, i1))
    return TerrainMap(heights, 0.0, float(ys[0]), res_m, edges, tuple(cols))
