"""Camera frames of the robot's view: the first-person RGB-D frame of a terrain instance, and
a labelled grid of frames (the 12 classes side by side)."""

from __future__ import annotations

import cv2
import numpy as np

from sim.core import SimConfig
from sim.env import QuadrupedEnv
from sim.robot import EGO_CAMERA
from sim.terrain import EnvParams
from sim.video import overlay

SETTLE_STEPS = 10  # let the robot land on its feet before the frame is taken


def render_ego(params: EnvParams, seed: int = 0, width: int = 320, height: int = 240
               ) -> tuple[np.ndarray, np.ndarray]:
    """(RGB [H, W, 3] uint8, depth [H, W] m) from the first-person camera of a robot standing
    at the start of ``params``'s terrain (roughness pattern and start pose from ``seed``)."""
    env = QuadrupedEnv(params, config=SimConfig(pushes=False), width=width, height=height)
    env.reset(seed=seed, options={"terrain_seed": seed})
    for _ in range(SETTLE_STEPS):
        env.step(np.zeros(12, dtype=np.float32))
    rgb = env.render_camera(EGO_CAMERA)
    depth = env.render_camera(EGO_CAMERA, depth=True)
    env.close()
    return rgb, depth


def gallery(frames: dict[str, np.ndarray], columns: int = 4) -> np.ndarray:
    """Frames of one size tiled row by row, each labelled with its key."""
    tiles = [overlay(f, [name]) for name, f in frames.items()]
    blank = np.zeros_like(tiles[0])
    tiles += [blank] * (-len(tiles) % columns)
    rows = [np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, len(tiles), columns)]
    return np.concatenate(rows, axis=0)


def save_png(path, rgb: np.ndarray) -> None:
    """Write an RGB image (opencv wants BGR)."""
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {path}")
