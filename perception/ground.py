"""The ground ahead from a depth frame: back-projection into a level, heading-aligned frame and
a least-squares plane fit (pure functions).

The level frame has its origin at the camera, x along the camera's heading (its optical axis
projected on the horizontal), y to the left, z up. With the plane ``z = a + b x + c y`` fitted
to the points ahead, the slope along the walking direction is ``atan(b)`` (uphill positive, as
``sim.terrain`` defines it) and the roughness is the spread of the residuals.

The query describes the ground the feet are about to reach (``ground_ahead``): the near band
``NEAR_X_M`` decides. One plane through the whole window ``AHEAD_X_M`` (0.5-2.2 m ahead of the
trunk) mixes in the next segment's slope before every change of slope: 0.75 m before level
ground meets 0.3 rad stairs it reads 0.13-0.19 rad, i.e. stairs, under feet that are still
on level ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.consistency import slope_fits
from sim.cameras import CameraFrame
from sim.terrain import EnvClass

AHEAD_X_M = (0.25, 2.0)  # the whole window: the ground "in near front" (appendix G)
# The near band: the camera (0.24 m ahead of the trunk, 0.28 m up, 0.6 rad down, 70 deg) sees
# the ground from about 0.1 m on, so 0.35-1 m ahead of the trunk, the next stride or two.
NEAR_X_M = (0.0, 0.75)
HALF_WIDTH_M = 0.6
ROUGHNESS_PERCENTILES = (1.0, 99.0)  # robust peak-to-peak of the residuals
MIN_POINTS = 50


@dataclass(frozen=True)
class GroundFit:
    slope_rad: float  # inclination along the heading, uphill positive
    roughness_m: float  # peak-to-peak of the residuals about the plane
    n_points: int


def level_points(frame: CameraFrame) -> np.ndarray:
    """[P, 3] points of the depth frame in the level frame (pixels with no finite depth
    dropped).

    A pixel (u, v) at depth d is ``d ((u + 0.5 - W/2) / f, -(v + 0.5 - H/2) / f, -1)`` in
    camera axes with ``f = (H / 2) / tan(fovy / 2)``; it is rotated into the world, then by
    minus the heading about z.
    """
    if frame.depth_m is None:
        raise ValueError("the frame has no depth")
    depth = np.asarray(frame.depth_m, dtype=np.float64)
    h, w = depth.shape
    f = (h / 2) / math.tan(math.radians(frame.fovy_deg) / 2)
    v, u = np.mgrid[0:h, 0:w]
    cam = np.stack([(u + 0.5 - w / 2) / f, -(v + 0.5 - h / 2) / f, -np.ones_like(depth)], -1)
    seen = np.isfinite(depth)
    world = (cam[seen] * depth[seen, None]) @ np.asarray(frame.world_from_camera).T
    forward = np.asarray(frame.world_from_camera) @ np.array([0.0, 0.0, -1.0])
    yaw = math.atan2(forward[1], forward[0])
    c, s = math.cos(yaw), math.sin(yaw)
    return world @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def fit_ground(points: np.ndarray, ahead_x_m: tuple[float, float] = AHEAD_X_M,
               half_width_m: float = HALF_WIDTH_M) -> GroundFit | None:
    """Least-squares plane ``z = a + b x + c y`` through the points ahead ([P, 3], level
    frame); None when fewer than ``MIN_POINTS`` lie there."""
    x, y, z = np.asarray(points, dtype=np.float64).T
    keep = (x >= ahead_x_m[0]) & (x <= ahead_x_m[1]) & (np.abs(y) <= half_width_m)
    if keep.sum() < MIN_POINTS:
        return None
    design = np.stack([np.ones(keep.sum()), x[keep], y[keep]], axis=1)
    coef, *_ = np.linalg.lstsq(design, z[keep], rcond=None)
    residual = z[keep] - design @ coef
    lo, hi = np.percentile(residual, ROUGHNESS_PERCENTILES)
    return GroundFit(slope_rad=math.atan(coef[1]), roughness_m=float(hi - lo),
                     n_points=int(keep.sum()))


def ground_ahead(points: np.ndarray, cls: EnvClass | None = None) -> GroundFit | None:
    """The ground the feet are about to reach ([P, 3] points, level frame): the plane of the
    near band ``NEAR_X_M``, the whole window's only

    * when the near band holds fewer than ``MIN_POINTS`` points (its ground hidden), or
    * when the near band's slope contradicts ``cls`` (the classifier's class) and the whole
      window's fits it (``perception.consistency.slope_fits``): stairs whose treads are
      longer than the near band (a 13 cm riser at 0.1 rad is a 1.3 m tread) show it one
      level tread.

    None when neither can be fitted."""
    near, whole = fit_ground(points, NEAR_X_M), fit_ground(points)
    if near is None or whole is None:
        return whole if near is None else near
    if (cls is not None and not slope_fits(cls, near.slope_rad)
            and slope_fits(cls, whole.slope_rad)):
        return whole
    return near


def measure_ground(frames: list[CameraFrame], cls: EnvClass | None = None
                   ) -> GroundFit | None:
    """The median of the frames' ``ground_ahead`` (given the class ``cls``) over those that
    have depth (None when none can be fitted)."""
    fits = [fit for f in frames if f.depth_m is not None
            for fit in [ground_ahead(level_points(f), cls)] if fit is not None]
    if not fits:
        return None
    return GroundFit(slope_rad=float(np.median([f.slope_rad for f in fits])),
                     roughness_m=float(np.median([f.roughness_m for f in fits])),
                     n_points=sum(f.n_points for f in fits))
