"""The A1 and a course as MJCF that MuJoCo's own tools open (``simulate``, ``python -m
mujoco.viewer --mjcf FILE``), for ``rsg export-model``.

The world is the env's (``sim.world.world_spec``), written by ``MjSpec.to_xml``
(``mj_saveLastXML`` saves only a model that was loaded from XML). MJCF cannot carry a
texture's pixels, so each procedural texture is written as a PNG under ``textures/`` and
referenced relative to the XML; height fields are written inline (``elevation``); the robot
is primitives, so there are no meshes. The keyframe ``stand`` is the standing pose an
episode starts from with the default joint targets as its controls: loaded
(``mj_resetDataKeyframe``, or the viewer's Load key) the PD actuators hold the robot as the
env does under the zero action.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np

from sim.constants import DEFAULT_JOINT_POS
from sim.course import Course
from sim.files import atomic_path
from sim.world import build_world, world_spec

STAND_KEY = "stand"
TEXTURE_DIR = "textures"


def export_model(course: Course, out: str | Path, seed: int = 0) -> Path:
    """Write ``course`` (values missing from it drawn with ``seed``, as the env draws them)
    and the A1 into the folder ``out``: ``<model name>.xml`` and its textures' PNGs; returns
    the XML's path."""
    out = Path(out)
    world = build_world(course, seed)
    spec = world_spec(course, world.terrain, world.instances)
    spec.add_key(name=STAND_KEY, qpos=world.standing_qpos().tolist(),
                 ctrl=DEFAULT_JOINT_POS.tolist())
    for texture in spec.textures:
        if texture.data:  # a pixel buffer (the sky is a builtin gradient)
            _write_png(out / TEXTURE_DIR / f"{texture.name}.png", np.frombuffer(
                texture.data, np.uint8).reshape(texture.height, texture.width, -1))
            texture.file, texture.data = f"{TEXTURE_DIR}/{texture.name}.png", b""
    spec.modelfiledir = str(out)  # to_xml compiles the spec: files are found from here
    xml = spec.to_xml()
    path = out / (re.sub(r"[^\w.-]", "_", spec.modelname) + ".xml")  # a course names it
    with atomic_path(path) as tmp:
        tmp.write_text(xml)
    return path


def _write_png(path: Path, rgb: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {path}")

