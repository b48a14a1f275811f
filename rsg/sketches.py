"""Task queries from sketches: a drawn CoM path becomes an 11 x 7 profile of eq. (3).

A sketch is a drawn CoM path, seen from above: a JSON list of (x, y) points in metres, or an
image of a dark stroke on a light background (``path_from_image``: the stroke's pixels
ordered into a path from its end, smoothed). The path is resampled at the 11 profile points
spread evenly along its length and walked at a stated speed (``turning``: the heading
along the path, smoothed, and its curvature); with ``heading="tangent"``
the robot turns along the path (vx = speed, yaw rate = speed x curvature), with
``"fixed"`` it keeps its start heading (the velocity is the path's direction, no turning).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.sparse.csgraph import shortest_path

from rsg.contexts import PROFILE_POINTS, TaskQuery, profile_rows
from sim.files import read_rgb

Heading = Literal["tangent", "fixed"]
SHIPPED_SKETCH = Path(__file__).parent / "data" / "sketch_s_curve.png"  # an S, 2.4 m at 5 mm/px
SKETCH_SMOOTHING = 0.08  # heading smoothing, a share of the path's length (a hand's wobble)


def resample(path_m: np.ndarray, n: int) -> np.ndarray:
    """[P, 2] points -> [n, 2] points evenly spaced along the path's length."""
    path_m = np.asarray(path_m, dtype=np.float64)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path_m, axis=0), axis=1) > 1e-9])
    path_m = path_m[keep]
    if len(path_m) < 2:
        raise ValueError("a sketch needs at least two distinct points")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path_m, axis=0), axis=1))])
    target = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(target, s, path_m[:, 0]), np.interp(target, s, path_m[:, 1])], 1)


def turning(path_m: np.ndarray, smoothing: float = SKETCH_SMOOTHING, points: int = 200
            ) -> tuple[np.ndarray, np.ndarray]:
    """(heading [points] rad, curvature [points] 1/m) along a path resampled evenly by arc
    length. The segment headings are smoothed with a Gaussian of ``smoothing`` times the
    path's length, after extending them linearly past both ends (so the ends keep their
    turning), and differentiated over the arc length."""
    fine = resample(path_m, points + 1)
    step_m = float(np.linalg.norm(fine[1] - fine[0]))
    segments = np.diff(fine, axis=0)
    heading = np.unwrap(np.arctan2(segments[:, 1], segments[:, 0]))
    sigma = max(1.0, smoothing * points)
    pad = int(3 * sigma)
    k = np.arange(-pad, 0)
    window = max(3, pad)
    start = np.polyfit(np.arange(window), heading[:window], 1)
    end = np.polyfit(np.arange(window), heading[-window:], 1)
    extended = np.concatenate([np.polyval(start, k), heading,
                               np.polyval(end, window - 1 - k[::-1])])
    smooth = gaussian_filter1d(extended, sigma, mode="nearest")[pad: pad + len(heading)]
    return smooth, np.gradient(smooth, step_m)


def sketch_profile(path_m: np.ndarray, speed_mps: float, heading: Heading = "tangent",
                   name: str = "sketch") -> TaskQuery:
    """The profile of walking a drawn path at ``speed_mps`` (module docstring)."""
    if speed_mps <= 0.0:
        raise ValueError("the sketch's speed must be positive")
    angle, curvature = turning(path_m)
    idx = np.linspace(0, len(angle) - 1, PROFILE_POINTS).round().astype(int)
    zeros = np.zeros(PROFILE_POINTS)
    if heading == "tangent":
        v = np.stack([np.full(PROFILE_POINTS, speed_mps), zeros, zeros], 1)
        yaw_rate = speed_mps * curvature[idx]
    elif heading == "fixed":
        rel = angle[idx] - angle[0]
        v = speed_mps * np.stack([np.cos(rel), np.sin(rel), zeros], 1)
        yaw_rate = zeros
    else:
        raise ValueError(f"heading is tangent or fixed, not {heading!r}")
    return TaskQuery.from_array(profile_rows(v, yaw_rate), name)


def path_from_image(image: np.ndarray, metres_per_pixel: float = 0.01) -> np.ndarray:
    """[P, 2] path (x right, y up, metres, from its start) of the largest dark stroke in a
    BGR or grey image: its pixels gathered into cells of about the stroke's width, ordered
    along the stroke from its lower end (cells not joined to it are dropped)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    _, ink = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    n_ink, labels, stats, _ = cv2.connectedComponentsWithStats(ink)
    if n_ink < 2:
        raise ValueError("no stroke found in the sketch image")
    stroke = (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    # one point per cell of about the stroke's width, so the walk follows its middle
    width_px = 2.0 * float(cv2.distanceTransform(stroke, cv2.DIST_L2, 3).max())
    rows, cols = np.nonzero(stroke)
    pixels = np.stack([cols, -rows], 1).astype(np.float64)
    cell_px = max(2.0, 1.5 * width_px)
    cells = np.floor(pixels / cell_px).astype(np.int64)
    _, cell_of = np.unique(cells, axis=0, return_inverse=True)
    cell_of = cell_of.ravel()
    points = np.stack([np.bincount(cell_of, pixels[:, k]) / np.bincount(cell_of)
                       for k in range(2)], 1)
    # along the stroke: shortest paths between neighbouring cells; the ends are found by a
    # double sweep (the cell farthest from any cell, and the one farthest from that); the
    # path starts at the end lower on the page, as if walked up the sheet, and visits the
    # cells in order of their distance along the stroke from it
    dist = np.linalg.norm(points[:, None] - points[None], axis=-1)
    graph = np.where(dist < 1.6 * cell_px, dist, 0.0)

    def along(source: int) -> np.ndarray:
        return shortest_path(graph, directed=False, indices=source)

    def farthest(d: np.ndarray) -> int:
        return int(np.argmax(np.where(np.isfinite(d), d, -1.0)))

    one = farthest(along(0))
    other = farthest(along(one))
    start = one if points[one, 1] <= points[other, 1] else other
    from_start = along(start)
    reached = np.flatnonzero(np.isfinite(from_start))
    order = reached[np.argsort(from_start[reached])]
    path = np.stack([gaussian_filter1d(points[order, k], 1.5, mode="nearest")
                     for k in range(2)], 1) * metres_per_pixel  # the cells' zig-zag
    return path - path[0]


def load_sketch(path: Path, metres_per_pixel: float = 0.01) -> np.ndarray:
    """A sketch file: ``.json`` (a list of [x, y] in metres) or an image."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        points = np.asarray(json.loads(path.read_text()), dtype=np.float64)
        if points.ndim != 2 or points.shape[1] != 2 or not np.isfinite(points).all():
            raise ValueError(f"{path}: a sketch is a JSON list of [x, y] points")
        return points
    return path_from_image(cv2.cvtColor(read_rgb(path), cv2.COLOR_RGB2GRAY), metres_per_pixel)
