"""A course and the A1 in MuJoCo's interactive viewer, for ``rsg view``: the robot stands in
the default pose and the PD actuators hold it (as under the env's zero action), simulated in
real time until the window is closed, the camera following the trunk."""

from __future__ import annotations

import os
import sys
import time

from sim import constants as c
from sim.course import Course
from sim.world import build_world

VIEW_DISTANCE_M = 2.0  # of the camera from the trunk it follows


class NoDisplayError(OSError):
    """No screen to open a window on."""


def has_display() -> bool:
    """Whether a window can be opened: always on macOS and Windows, on other systems when
    an X11 or Wayland display is named (``DISPLAY``, ``WAYLAND_DISPLAY``)."""
    return sys.platform in ("darwin", "win32") or bool(
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view(course: Course, seed: int = 0) -> None:
    """Open ``course`` (values missing from it drawn with ``seed``) in
    ``mujoco.viewer.launch_passive`` and simulate until the window closes."""
    if not has_display():
        raise NoDisplayError("no display to open the viewer on (neither DISPLAY nor "
                             "WAYLAND_DISPLAY is set); `rsg export-model` writes the model "
                             "as MJCF to open where there is one")
    import mujoco.viewer  # GLFW: loaded only where a window can open

    world = build_world(course, seed)
    model, data = world.model, mujoco.MjData(world.model)
    data.qpos[:] = world.standing_qpos()
    data.ctrl[:] = c.DEFAULT_JOINT_POS
    with mujoco.viewer.launch_passive(model, data) as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING  # follows the trunk
        viewer.cam.trackbodyid = model.body("trunk").id
        viewer.cam.distance, viewer.cam.azimuth, viewer.cam.elevation = VIEW_DISTANCE_M, 120, -20
        start = time.perf_counter()
        while viewer.is_running():
            with viewer.lock():
                mujoco.mj_step(model, data, nstep=c.SUBSTEPS)
            viewer.sync()
            time.sleep(max(0.0, data.time - (time.perf_counter() - start)))
