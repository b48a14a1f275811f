"""Compile a course and the A1 into one MuJoCo model.

Each segment is one ground geom carrying its instance's friction (with priority over the
robot's, so the terrain's value is the one used), the class's contact softness and its
texture: a box for flat ground, a height field otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

from sim.constants import DEFAULT_JOINT_POS, PHYSICS_DT_S, SPAWN_HEIGHT_M
from sim.course import Course, TerrainMap, build_terrain_map
from sim.robot import add_a1, look_quat
from sim.terrain import EnvParams, texture_rgb

TERRAIN_GROUP = 0  # geom group of the ground, for rays that must ignore the robot
ROBOT_GROUP = 1
CHASE_CAMERA = "chase"
CHASE_OFFSET_M = np.array([-1.0, -1.9, 0.9])
TEXTURE_METRES = 2.0  # one texture tile covers this many metres
SPAWN_FOOTPRINT_M = (np.linspace(-0.3, 0.3, 13), np.linspace(-0.2, 0.2, 9))  # x, y offsets


@dataclass
class World:
    """A compiled course: the model, its height map and the instance of every segment."""

    model: mujoco.MjModel
    course: Course
    instances: list[EnvParams]
    terrain: TerrainMap
    seed: int

    def spawn_pose(self, x_m: float | None = None) -> tuple[np.ndarray, float]:
        """Trunk position and pitch (rad, nose up > 0) at reset, at ``x_m`` (default: the
        course's spawn point) on y = 0: the trunk parallel to the segment's mean slope."""
        x = self.course.spawn_x_m if x_m is None else x_m
        slope = self.instances[int(self.terrain.segment_index(x))].slope_rad
        return spawn_position(self.terrain, x, slope), slope

    def standing_qpos(self, x_m: float | None = None) -> np.ndarray:
        """The robot's ``qpos`` standing at ``x_m`` (default: the spawn point) in the
        default joint pose, trunk parallel to the slope: an episode's start without
        randomisation."""
        pos, pitch = self.spawn_pose(x_m)
        quat = [np.cos(pitch / 2), 0.0, -np.sin(pitch / 2), 0.0]  # -pitch about y
        return np.concatenate([pos, quat, DEFAULT_JOINT_POS])


def build_world(course: Course, seed: int = 0, instances: list[EnvParams] | None = None) -> World:
    """Build and compile ``course``; instance values missing from it are drawn with ``seed``."""
    instances = course.instances(seed) if instances is None else instances
    terrain = build_terrain_map(course, instances, seed)
    return World(world_spec(course, terrain, instances).compile(), course, instances, terrain,
                 seed)


def shared_world(course: Course, seed: int = 0) -> World:
    """``build_world(course, seed)``, kept for the process's next batch of the same course
    and seed: BO's rounds on one instance, a decision instance's groups of tasks and the
    composites checked on it step one world again and again, and compiling it (height field
    and textures) is 40-250 ms of each. Its users read it and do not change it (a
    ``QuadrupedSim`` randomises copies of its model)."""
    return _shared_world(course.model_dump_json(), seed)


@lru_cache(maxsize=8)  # a model and a height map, about 6 MB each
def _shared_world(course_json: str, seed: int) -> World:
    return build_world(Course.model_validate_json(course_json), seed)


def world_spec(course: Course, terrain: TerrainMap, instances: list[EnvParams]) -> mujoco.MjSpec:
    """The model of ``course`` (its height map and segment instances) and the A1, before
    compilation (``sim.export`` writes it as MJCF)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"a1_{course.name}".replace(" ", "_")
    spec.compiler.degree = False  # joint ranges are given in rad
    spec.option.timestep = PHYSICS_DT_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Elliptic friction cones with a high impedance ratio keep stance feet from creeping
    # (with the default pyramidal cones the standing A1 splays 1 cm in 10 s); same cost.
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 100.0
    # Height-field contacts through libccd rather than MuJoCo's native CCD: on a flat height
    # field the native one gives about 12 contacts per stance foot, several with tilted
    # normals, which hold the feet back (the shipped Forward Walking skill covered 0.03-1.0 m
    # in 4 s on it, 2.2-2.3 m on a box); with libccd it covers 2.1-2.3 m, at half the cost.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_NATIVECCD
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 720
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.headlight.diffuse = [0.25, 0.25, 0.25]
    spec.visual.map.znear = 0.001  # relative to the model extent: keeps the ground under the
    # first-person camera from being clipped
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.55, 0.7, 0.9], rgb2=[0.95, 0.95, 1.0], width=256, height=256)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 10], dir=[0.3, 0.2, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             diffuse=[0.55, 0.55, 0.55], castshadow=True)
    for k, params in enumerate(instances):
        _add_segment(spec, terrain, k, params)
    trunk = add_a1(spec, tuple(spawn_position(terrain, course.spawn_x_m)))
    trunk.add_camera(
        name=CHASE_CAMERA, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
        pos=list(CHASE_OFFSET_M), quat=list(look_quat(-CHASE_OFFSET_M)), fovy=50.0)
    for geom in spec.geoms:
        if geom.contype == 1:
            geom.group = ROBOT_GROUP
    return spec


def footprint_relief(terrain: TerrainMap, x_m: float, slope_rad: float) -> np.ndarray:
    """Ground under the robot's footprint at ``x_m`` (centre line) relative to the plane of
    the slope through the ground at the trunk (m)."""
    dx, dy = np.meshgrid(*SPAWN_FOOTPRINT_M)
    ground = terrain.height_at(np.stack([x_m + dx, dy]))
    return ground - (float(terrain.height_at(np.array([x_m, 0.0]))) + np.tan(slope_rad) * dx)


def spawn_position(terrain: TerrainMap, x_m: float, slope_rad: float = 0.0) -> np.ndarray:
    """Where the trunk starts at ``x_m`` on the centre line: ``SPAWN_HEIGHT_M`` above the
    ground measured across the slope, raised by whatever ground under the robot's footprint
    sticks out of the slope's plane, so no foot starts inside a bump or a step."""
    h0 = float(terrain.height_at(np.array([x_m, 0.0])))
    above_plane = float(footprint_relief(terrain, x_m, slope_rad).max())
    return np.array([x_m, 0.0, h0 + max(above_plane, 0.0) + SPAWN_HEIGHT_M / np.cos(slope_rad)])


def _add_segment(spec: mujoco.MjSpec, terrain: TerrainMap, k: int, params: EnvParams) -> None:
    cls = params.resolved_class
    name = f"seg{k}"
    tex_name = f"tex_{cls.name.replace(' ', '_')}"
    if spec.texture(tex_name) is None:
        rgb = texture_rgb(cls.name)
        tex = spec.add_texture(name=tex_name, type=mujoco.mjtTexture.mjTEXTURE_2D,
                               width=rgb.shape[1], height=rgb.shape[0], nchannel=3)
        tex.data = rgb.tobytes()
    mat = spec.add_material(name=f"mat_{name}", texuniform=True,
                            texrepeat=[1.0 / TEXTURE_METRES] * 2,
                            reflectance=0.15 if cls.pattern in ("ice", "marble") else 0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex_name

    i0, i1 = terrain.segment_cols[k]
    h = terrain.heights[:, i0 : i1 + 1]
    res = terrain.res_m
    x_center = terrain.x0_m + res * (i0 + i1) / 2
    half_x, half_y = res * (i1 - i0) / 2, res * (h.shape[0] - 1) / 2
    y_center = terrain.y0_m + half_y
    lo, hi = float(h.min()), float(h.max())
    common = dict(name=name, material=f"mat_{name}", friction=[params.friction, 0.005, 1e-4],
                  solref=[cls.solref_timeconst_s, 1.0], priority=1, contype=0, conaffinity=1,
                  group=TERRAIN_GROUP)
    if hi - lo < 1e-6:
        thickness = 0.05
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[half_x, half_y, thickness],
                                pos=[x_center, y_center, lo - thickness], **common)
        return
    spec.add_hfield(name=f"hf_{name}", size=[half_x, half_y, hi - lo, 0.1],
                    nrow=h.shape[0], ncol=h.shape[1],
                    userdata=((h - lo) / (hi - lo)).astype(np.float32).ravel().tolist())
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=f"hf_{name}",
                            pos=[x_center, y_center, lo], **common)
