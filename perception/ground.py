"""The ground ahead from a depth frame: back-projection into a level, heading-aligned frame and
a least-squares plane fit (pure functions).

The level frame has its origin at the camera, x along the camera's heading (its optical axis
projected on the horizontal), y to the left, z up. With the plane ``z = a + b x + c y`` fitted
to the points ahead, the slope along the walking direction is ``atan(b)`` (uphill positive, as
``sim.terrain`` defines it) and the roughness is the spread of the residuals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.cameras import CameraFrame

AHEAD_X_M = (0.25, 2.0)  # the ground "in near front" (appendix G) the fit uses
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


def measure_ground(frames: list[CameraFrame]) -> GroundFit | None:
    """The median fit over the frames that have depth (None when none can be fitted)."""
    fits = [fit for f in frames if f.depth_m is not None
            for fit in [fit_ground(level_points(f))] if fit is not None]
    if not fits:
        return None
    return GroundFit(slope_rad=float(np.median([f.slope_rad for f in fits])),
                     roughness_m=float(np.median([f.roughness_m for f in fits])),
                     n_points=sum(f.n_points for f in fits))
