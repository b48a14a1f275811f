"""The robot and a course as MJCF for MuJoCo's own tools (``rsg export-model``), and the
interactive viewer (``rsg view``)."""

import contextlib
import shutil

import mujoco
import numpy as np
import pytest

from rsg.cli import main
from sim.core import SimConfig
from sim.course import course_by_name
from sim.env import QuadrupedEnv
from sim.export import STAND_KEY, export_model
from sim.world import build_world

QUIET = SimConfig(pushes=False, domain_randomization=False, observation_noise=False)
POLICY_STEPS = 100  # 2 s: the robot has settled on its legs


def test_the_exported_model_loads_from_anywhere_and_stands_as_the_env_does(tmp_path):
    course = course_by_name("default")  # height fields and seven textures
    path = export_model(course, tmp_path / "a")
    shutil.move(tmp_path / "a", tmp_path / "b")  # textures are referenced relative to it
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "b" / path.name))
    own = build_world(course).model
    assert (model.nq, model.ngeom, model.nhfield, model.ntex) == (
        own.nq, own.ngeom, own.nhfield, own.ntex)
    np.testing.assert_array_equal(model.tex_data, own.tex_data)
    np.testing.assert_allclose(model.hfield_data, own.hfield_data, atol=1e-6)

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(STAND_KEY).id)
    env = QuadrupedEnv(config=QUIET)
    env.reset(seed=0, options={"course": course})
    np.testing.assert_array_equal(data.qpos, env.data.qpos)
    for _ in range(POLICY_STEPS):  # the zero action holds the default pose under the PD
        env.step(np.zeros(12, dtype=np.float32))
        mujoco.mj_step(model, data, nstep=4)
    assert 0.25 < env.data.qpos[2] < 0.3  # standing
    assert data.qpos[2] == pytest.approx(env.data.qpos[2], abs=1e-3)


def test_export_model_and_view_on_the_command_line(tmp_path, capsys, monkeypatch):
    assert main(["export-model", "--course", "flat", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {tmp_path / 'a1_flat.xml'}: ")
    assert (tmp_path / "textures" / "tex_Indoor_Floor.png").is_file()

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "--course", "flat"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rsg view: no display to open the viewer on") and err.count("\n") == 1


def test_view_simulates_the_standing_robot_until_the_window_closes(monkeypatch):
    import mujoco.viewer

    opened = []

    class Window:  # launch_passive's handle, closed after three frames
        def __init__(self, model, data):
            self.model, self.data, self.frames = model, data, 0
            self.cam = mujoco.MjvCamera()
            opened.append(self)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def is_running(self):
            return self.frames < 3

        def lock(self):
            return contextlib.nullcontext()

        def sync(self):
            self.frames += 1

    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", Window)
    assert main(["view", "--course", "flat"]) == 0
    (window,) = opened
    assert window.frames == 3 and window.data.time == pytest.approx(0.06)
    assert 0.25 < window.data.qpos[2] < 0.4  # standing
    assert window.cam.trackbodyid == window.model.body("trunk").id
