"""The 12 environment classes, their instances (:class:`EnvParams`) and their height maps.

The class table is the one home of the (friction, flatness, slope) ranges: the ones of the
terrain prompt in the paper's appendix G (which fixes the appendix table's two sign typos and
names "Steps" "Uneven Terrains"). Slope is the mean inclination in radians along +x, the
walking direction (uphill positive).

Flatness is mapped to heights by one rule (``FLATNESS_M_PER_UNIT``):

* stair classes: step height = flatness cm; the tread follows from the slope,
  ``tread = step / tan(|slope|)``, so the mean inclination is the slope; with no step height
  (or no slope) the stairs degenerate to a ramp (or flat ground);
* every other class: peak-to-peak height of its roughness = 0.4 cm per flatness unit
  (so Grass and Pebble's 25.4 is 10 cm pebbles and Grassland's 9 is 3.6 cm tussocks), the
  roughness pattern set by the class's surface kind: smooth noise, pebbles or blocks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

Surface = Literal["flat", "stairs", "noise", "pebbles", "blocks"]
Range = tuple[float, float]

FLATNESS_M_PER_UNIT: dict[str, float] = {"stairs": 0.01, "rough": 0.004}
MIN_STEP_HEIGHT_M = 0.005  # below this a staircase is built as a ramp
LEVEL_SLOPE_RAD = 0.05  # ground this close to level is level: stairs flatter are no stairs


@dataclass(frozen=True)
class EnvClass:
    """One row of the environment table, with how it is built and how it looks."""

    name: str
    friction: Range
    flatness: Range
    slope_rad: Range
    surface: Surface
    colors: tuple[tuple[int, int, int], tuple[int, int, int]]  # RGB base and accent
    pattern: Literal["planks", "ice", "bricks", "concrete", "marble", "grass", "pebbles",
                     "rocks", "sand"]
    # MuJoCo contact stiffness; larger is softer. Grass and sand 0.03: at 0.05 the feet sank
    # 14 cm into the sand within 3 s and the robot fell through (0.04 sank them 5 cm as well).
    solref_timeconst_s: float = 0.02
    feature_size_m: float = 0.3  # horizontal scale of the roughness

    def midpoint(self) -> EnvParams:
        """The instance at the centre of every range."""
        return EnvParams(
            env_class=self.name, friction=sum(self.friction) / 2,
            flatness=sum(self.flatness) / 2, slope_rad=sum(self.slope_rad) / 2,
        )

    def sample(self, rng: np.random.Generator) -> EnvParams:
        """An instance drawn uniformly from the class's ranges."""
        return EnvParams(
            env_class=self.name, friction=rng.uniform(*self.friction),
            flatness=rng.uniform(*self.flatness), slope_rad=rng.uniform(*self.slope_rad),
        )

    def contains(self, params: EnvParams, tol: float = 1e-9) -> bool:
        """True when every value of ``params`` lies in this class's ranges."""
        pairs = ((params.friction, self.friction), (params.flatness, self.flatness),
                 (params.slope_rad, self.slope_rad))
        return all(lo - tol <= v <= hi + tol for v, (lo, hi) in pairs)


_CLASSES: tuple[EnvClass, ...] = (
    EnvClass("Indoor Floor", (0.6, 0.9), (0.0, 0.0), (0.0, 0.0), "flat",
             ((176, 132, 84), (120, 84, 50)), "planks"),
    EnvClass("Ice Surface", (0.01, 0.1), (0.0, 0.0), (0.0, 0.0), "flat",
             ((165, 200, 230), (110, 150, 200)), "ice"),
    EnvClass("UpStairs", (1.2, 1.5), (0.0, 13.125), (0.0, 0.4), "stairs",
             ((160, 70, 55), (220, 200, 180)), "bricks"),
    EnvClass("DownStairs", (1.2, 1.5), (0.0, 14.375), (-0.26, 0.0), "stairs",
             ((95, 100, 110), (230, 190, 40)), "concrete"),
    EnvClass("Marble Slope Uphill", (0.7, 1.1), (2.25, 2.625), (0.15, 0.25), "noise",
             ((225, 225, 218), (115, 115, 130)), "marble"),
    EnvClass("Marble Slope Downhill", (0.7, 1.1), (3.0, 3.375), (-0.3, -0.18), "noise",
             ((225, 190, 185), (120, 80, 80)), "marble"),
    EnvClass("Grassland", (0.5, 0.7), (0.25, 9.0), (0.0, 0.0), "noise",
             ((70, 140, 50), (40, 95, 30)), "grass", solref_timeconst_s=0.03),
    EnvClass("Grassland Slope Uphill", (0.5, 0.7), (0.25, 6.125), (0.06, 0.1), "noise",
             ((125, 160, 60), (80, 110, 35)), "grass", solref_timeconst_s=0.03),
    EnvClass("Grassland Slope Downhill", (0.5, 0.7), (0.375, 7.75), (-0.25, -0.15), "noise",
             ((40, 110, 60), (20, 70, 35)), "grass", solref_timeconst_s=0.03),
    EnvClass("Grass and Pebble", (0.05, 0.1), (0.0, 25.375), (0.0, 0.0), "pebbles",
             ((85, 130, 60), (150, 150, 145)), "pebbles", solref_timeconst_s=0.03,
             feature_size_m=0.08),
    EnvClass("Uneven Terrains", (0.6, 1.2), (0.0, 12.75), (0.0, 0.0), "blocks",
             ((110, 85, 65), (60, 55, 50)), "rocks", feature_size_m=0.4),
    EnvClass("Grass and Sand", (0.3, 0.4), (0.25, 5.625), (0.0, 0.0), "noise",
             ((215, 190, 130), (95, 140, 60)), "sand", solref_timeconst_s=0.03),
)

ENV_CLASSES: dict[str, EnvClass] = {c.name: c for c in _CLASSES}
ANCHOR_ENV = "Indoor Floor"  # where skills are first built; named tasks default to its skills


def get_env_class(name: str) -> EnvClass:
    """Look a class up by name, ignoring case and spaces; the error lists the known names."""
    key = name.replace(" ", "").lower()
    for cls in _CLASSES:
        if cls.name.replace(" ", "").lower() == key:
            return cls
    raise ValueError(f"unknown environment class {name!r}; known: {', '.join(ENV_CLASSES)}")


class EnvParams(BaseModel):
    """An environment instance: (friction, flatness, slope) and optionally its class.

    Values are checked against physical bounds only, so instances outside every class's
    ranges (the paper's "new environments") are valid.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    env_class: str | None = None
    friction: float = Field(gt=0.0, le=2.0, allow_inf_nan=False, description="Coulomb friction")
    flatness: float = Field(ge=0.0, le=30.0, allow_inf_nan=False, description="roughness units")
    slope_rad: float = Field(ge=-0.6, le=0.6, allow_inf_nan=False, description="uphill > 0")

    @field_validator("env_class")
    @classmethod
    def _known_class(cls, name: str | None) -> str | None:
        return None if name is None else get_env_class(name).name

    @property
    def resolved_class(self) -> EnvClass:
        """The named class, or the class whose ranges lie nearest when no name is given."""
        return get_env_class(self.env_class) if self.env_class else nearest_class(self)


def nearest_class(params: EnvParams, among: Sequence[EnvClass] = _CLASSES) -> EnvClass:
    """The class (of ``among``) whose ranges are nearest to ``params`` (distance to each
    range, scaled by the span of that property over all classes)."""
    spans = [
        max(getattr(c, attr)[1] for c in _CLASSES) - min(getattr(c, attr)[0] for c in _CLASSES)
        for attr in ("friction", "flatness", "slope_rad")
    ]

    def dist(c: EnvClass) -> float:
        values = (params.friction, params.flatness, params.slope_rad)
        ranges = (c.friction, c.flatness, c.slope_rad)
        return sum(
            (max(lo - v, 0.0, v - hi) / span) ** 2
            for v, (lo, hi), span in zip(values, ranges, spans, strict=True)
        )

    return min(among, key=dist)


def step_height_m(params: EnvParams) -> float:
    """Stair riser height of a stair-class instance (0 for other surfaces)."""
    if params.resolved_class.surface != "stairs":
        return 0.0
    return params.flatness * FLATNESS_M_PER_UNIT["stairs"]


def roughness_m(params: EnvParams) -> float:
    """Peak-to-peak roughness height of a non-stair instance (0 for stairs and flat classes)."""
    if params.resolved_class.surface in ("stairs", "flat"):
        return 0.0
    return params.flatness * FLATNESS_M_PER_UNIT["rough"]


def height_map(params: EnvParams, xs_m: np.ndarray, ys_m: np.ndarray, seed: int) -> np.ndarray:
    """Terrain heights [len(ys), len(xs)] (m) on a regular grid, x measured from the start.

    The inclination ``tan(slope) * x`` (quantised into steps for stairs) plus the class's
    roughness of peak-to-peak ``roughness_m``; deterministic in ``seed``.
    """
    surface = params.resolved_class.surface
    grad = math.tan(params.slope_rad)
    x = xs_m[None, :] - xs_m[0]
    step = step_height_m(params)
    if surface == "stairs" and step >= MIN_STEP_HEIGHT_M and abs(grad) > 1e-6:
        tread = step / abs(grad)
        base = math.copysign(step, grad) * np.floor(x / tread)
    else:
        base = grad * x
    heights = np.broadcast_to(base, (len(ys_m), len(xs_m))).copy()
    amplitude = roughness_m(params)
    if amplitude > 0.0:
        res = float(xs_m[1] - xs_m[0])
        heights += amplitude * _roughness(surface, heights.shape, res, params, seed)
    return heights


def _roughness(surface: Surface, shape: tuple[int, int], res_m: float, params: EnvParams,
               seed: int) -> np.ndarray:
    """Roughness pattern of peak-to-peak 1 (locally as well as over the map) on a grid of
    spacing ``res_m`` (``_pattern``, of the class's feature size in cells)."""
    cells = max(params.resolved_class.feature_size_m / res_m, 1.0)
    return _pattern(surface, shape, cells, seed)


@lru_cache(maxsize=8)  # an instance's worlds use a few seeds (BO's, the check's, its own)
def _pattern(surface: Surface, shape: tuple[int, int], cells: float, seed: int) -> np.ndarray:
    """``_roughness``'s pattern, read-only and kept for the next world of the same instance
    and seed (the camera's world of a decision instance, then its batches' shared one):

    * noise: Gaussian-filtered white noise scaled to +-2 standard deviations and clipped
      there (the clipped 5 % are flat tops), in [-0.5, 0.5] about the slope line;
    * pebbles: domes of height U[0.5, 1] and radius up to ``cells`` lying on the slope
      line, in [0, 1];
    * blocks: square blocks of side ``cells`` with heights in [-0.5, 0.5].
    """
    import cv2
    from scipy.ndimage import grey_dilation

    rng = np.random.default_rng(seed)
    if surface == "blocks":
        n = round(cells)
        coarse = rng.uniform(size=(shape[0] // n + 1, shape[1] // n + 1))
        pattern = np.kron(coarse, np.ones((n, n)))[: shape[0], : shape[1]] - 0.5
    elif surface == "pebbles":
        tops = np.where(rng.uniform(size=shape) < 0.25 / cells**2,
                        rng.uniform(0.5, 1.0, size=shape), 0.0)
        r = np.arange(-round(cells), round(cells) + 1)
        dome = -np.add.outer(r**2, r**2) / cells**2  # 0 at the centre, -1 at the radius
        pattern = np.maximum(grey_dilation(tops, structure=dome), 0.0)
    else:
        noise = cv2.GaussianBlur(rng.standard_normal(shape), (0, 0), sigmaX=cells)
        pattern = np.clip((noise - noise.mean()) / (4.0 * noise.std()), -0.5, 0.5)
    pattern.flags.writeable = False
    return pattern


@cache
def texture_rgb(class_name: str, size: int = 256) -> np.ndarray:
    """The class's procedural texture, [size, size, 3] uint8, deterministic per class."""
    import cv2

    cls = get_env_class(class_name)
    rng = np.random.default_rng(sum(map(ord, cls.name)))
    base, accent = (np.array(c, dtype=np.float64) for c in cls.colors)
    yy, xx = np.mgrid[0:size, 0:size] / size

    def noise(sigma: float) -> np.ndarray:
        n = cv2.GaussianBlur(rng.standard_normal((size, size)), (0, 0), sigmaX=sigma)
        return (n - n.min()) / max(np.ptp(n), 1e-12)

    patterns = {
        "planks": (np.abs(np.sin(np.pi * 8 * yy)) < 0.06) * 1.0 + 0.3 * noise(1.5),
        "ice": 0.35 * noise(8) + (noise(1) > 0.85),
        "bricks": ((yy * 8 % 1 < 0.1) | (((xx * 4 + 0.5 * (np.floor(yy * 8) % 2)) % 1) < 0.06))
        * 1.0,
        "concrete": 0.5 * noise(2) + (np.abs(yy - 0.5) < 0.05),
        "marble": (np.abs(np.sin(12 * xx + 6 * noise(20))) < 0.12) * 0.8 + 0.1 * noise(3),
        "grass": 0.8 * noise(1) + 0.2 * noise(10),
        "pebbles": cv2.dilate((rng.uniform(size=(size, size)) < 0.004).astype(np.float64),
                              cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (9, 9))),
        "rocks": 0.6 * noise(6) + 0.4 * ((np.floor(xx * 4) + np.floor(yy * 4)) % 2),
        "sand": 0.4 * noise(1) + 0.6 * (noise(14) > 0.7),
    }
    mix = np.clip(patterns[cls.pattern], 0.0, 1.0)[..., None]
    return ((1.0 - mix) * base + mix * accent).astype(np.uint8)
