"""Camera frames of the robot's view: the first-person RGB-D frame with the camera's pose
(what perception reads), and a labelled grid of frames (the 12 classes side by side)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from sim.core import SimConfig
from sim.env import QuadrupedEnv
from sim.robot import EGO_CAMERA
from sim.terrain import EnvParams
from sim.video import overlay

SETTLE_STEPS = 10  # let the robot land on its feet before the frame is taken


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One camera frame with what is needed to measure the scene from it.

    ``depth_m`` is the distance along the optical axis (None for a plain image);
    ``world_from_camera`` rotates camera axes (MuJoCo's: looking along -z, image up +y) into
    the world (z up), as the robot's IMU and the camera mount give it.
    """

    rgb: np.ndarray  # [H, W, 3] uint8
    depth_m: np.ndarray | None  # [H, W] m
    fovy_deg: float
    world_from_camera: np.ndarray  # [3, 3]


def camera_frame(env: QuadrupedEnv, camera: str = EGO_CAMERA) -> CameraFrame:
    """The current RGB-D frame of one of the env's cameras, with its pose."""
    cam_id = mujoco.mj_name2id(env.sim.models[0], mujoco.mjtObj.mjOBJ_CAMERA, camera)
    return CameraFrame(rgb=env.render_camera(camera), depth_m=env.render_camera(camera, True),
                       fovy_deg=float(env.sim.models[0].cam_fovy[cam_id]),
                       world_from_camera=env.data.cam_xmat[cam_id].reshape(3, 3).copy())


def render_ego(params: EnvParams, seed: int = 0, width: int = 320, height: int = 240
               ) -> CameraFrame:
    """The first-person frame of a robot standing at the start of ``params``'s terrain
    (roughness pattern and start pose from ``seed``)."""
    env = QuadrupedEnv(params, config=SimConfig(pushes=False), width=width, height=height)
    env.reset(seed=seed, options={"terrain_seed": seed})
    for _ in range(SETTLE_STEPS):
        env.step(np.zeros(12, dtype=np.float32))
    frame = camera_frame(env)
    env.close()
    return frame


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
