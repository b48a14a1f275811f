"""N simulated A1s on one world, stepped together with vectorised observations and rewards.

This is the machinery under both :class:`sim.env.QuadrupedEnv` (N = 1, gymnasium) and
:class:`sim.vec_env.BatchedQuadrupedEnv` (N copies, torch). Each robot has its own
``MjModel`` copy (domain randomisation changes masses and gains) and ``MjData``; everything
after the physics step is numpy over the batch.

Actor observation (44, DESIGN.md "Observations"), in SI units:
``[projected gravity (3), q - q_default (12), qd (12), previous action (12),
base angular velocity (3), base linear velocity xy (2)]``.
Privileged observation: the noise-free actor observation, then the height of the trunk above
each point of a body-yaw-aligned scan grid (``SCAN_X_M`` x ``SCAN_Y_M``), foot contact forces
(4, N) and states (4), ground friction, payload (kg), Kp and Kd factors (12 each).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from sim import constants as c
from sim.randomization import (
    HEIGHT_SCAN_NOISE_M,
    OBS_NOISE,
    PUSH_INTERVAL_S,
    Randomization,
    push_velocity,
)
from sim.rewards import REWARD_TERMS
from sim.state import SimState
from sim.tasks import Task
from sim.robot import sensor_slices
from sim.world import World

SCAN_X_M = np.linspace(-0.4, 0.8, 13)
SCAN_Y_M = np.linspace(-0.3, 0.3, 7)
ACTOR_OBS_DIM = 3 + 3 * c.NUM_JOINTS + 3 + 2
PRIVILEGED_OBS_DIM = ACTOR_OBS_DIM + SCAN_X_M.size * SCAN_Y_M.size + 8 + 2 + 2 * c.NUM_JOINTS
CONTACT_FORCE_N = 1.0  # a touch sensor above this counts as contact
ACTION_CLIP = 100.0
LIE_POSES = ("belly", "side", "back")
_ACTOR_NOISE = np.concatenate([
    np.full(3, OBS_NOISE["projected_gravity"]), np.full(12, OBS_NOISE["joint_pos"]),
    np.full(12, OBS_NOISE["joint_vel"]), np.zeros(12), np.full(3, OBS_NOISE["base_ang_vel"]),
    np.full(2, OBS_NOISE["base_lin_vel_xy"]),
])


@dataclass(frozen=True)
class SimConfig:
    """Switches of the simulation; defaults are the paper's training conditions."""

    episode_length_s: float = 10.0
    pushes: bool = True
    push_interval_s: float = PUSH_INTERVAL_S
    domain_randomization: bool = True
    observation_noise: bool = True
    terminate_on_fall: bool = True
    privileged_obs: bool = True

    @property
    def max_steps(self) -> int:
        return int(round(self.episode_length_s / c.POLICY_DT_S))


class QuadrupedSim:
    """N robots doing one task on one world. Arrays are [N, ...]."""

    def __init__(self, world: World, task: Task, n: int = 1, config: SimConfig = SimConfig()):
        self.world, self.task, self.n, self.config = world, task, n, config
        self.models = [copy.copy(world.model) for _ in range(n)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._trunk_body = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self._nominal_mass = float(world.model.body_mass[self._trunk_body])
        self._slices = sensor_slices()
        self.friction = np.array([p.friction for p in world.instances])
        self.randomization = [Randomization.nominal() for _ in range(n)]
        self._static = np.zeros((n, 1 + 2 * c.NUM_JOINTS))  # payload, Kp and Kd factors

        self.sensors = np.zeros((n, world.model.nsensordata))
        self.prev_joint_vel = np.zeros((n, c.NUM_JOINTS))
        self.prev_contact = np.zeros((n, c.NUM_LEGS), dtype=bool)
        self.air_time = np.zeros((n, c.NUM_LEGS))
        self.actions = np.zeros((n, 3, c.NUM_JOINTS))  # a_t, a_{t-1}, a_{t-2}
        self.steps = np.zeros(n, dtype=np.int64)
        self.start_pos = np.zeros((n, 3))
        self.command = np.tile(np.asarray(task.command, dtype=np.float64), (n, 1))
        self.state: SimState = SimState.zeros(n)
        st = self.state  # buffers the state shares with the sim for good
        st.action, st.last_action, st.last_last_action = (self.actions[:, k] for k in range(3))
        st.prev_joint_vel, st.command, st.start_pos = self.prev_joint_vel, self.command, self.start_pos
        st.step_count = self.steps
        self.obs = np.zeros((n, ACTOR_OBS_DIM))
        self.privileged = np.zeros((n, PRIVILEGED_OBS_DIM))
        self._scan = np.stack(np.meshgrid(SCAN_X_M, SCAN_Y_M, indexing="ij"), -1).reshape(-1, 2)
        self._lookup = np.zeros((2, n, 1 + c.NUM_LEGS + self._scan.shape[0]))  # x, y of points
        self._yaw_rot = np.zeros((n, 2, 2))
        self._noise = np.zeros((n, ACTOR_OBS_DIM + self._scan.shape[0]))
        self._obs_noise_width = 2.0 * _ACTOR_NOISE * task.noise_scale
        self._fall_ends = config.terminate_on_fall and not task.lying_allowed
        self._max_steps = config.max_steps
        self._push_every = max(int(round(config.push_interval_s / c.POLICY_DT_S)), 1)

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray, rng: np.random.Generator, init_pose: str | None = None) -> None:
        """Reset robots ``ids``: draw their randomisation, place them at the spawn point.

        ``init_pose`` is "stand", "lie" (belly, side or back at random) or one of
        ``LIE_POSES``; by default the task's.
        """
        ids = np.atleast_1d(ids)
        pose = init_pose or self.task.init_pose
        for i in ids:
            rand = (Randomization.sample(rng, self.task.mass_randomization_kg)
                    if self.config.domain_randomization else Randomization.nominal())
            self._apply_randomization(i, rand)
            d, mdl = self.datas[i], self.models[i]
            mujoco.mj_resetData(mdl, d)
            d.qpos[:3] = self.world.spawn_pos()
            if pose == "stand":
                d.qpos[7:] = c.DEFAULT_JOINT_POS
                if self.config.domain_randomization:
                    d.qpos[7:] += rng.uniform(-0.05, 0.05, size=c.NUM_JOINTS)
            else:
                lie = pose if pose in LIE_POSES else LIE_POSES[rng.integers(len(LIE_POSES))]
                roll = {"belly": 0.0, "side": np.pi / 2 * rng.choice([-1, 1]), "back": np.pi}[lie]
                d.qpos[2] -= 0.12
                d.qpos[3:7] = [np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0]
                d.qpos[7:] = c.LIE_JOINT_POS
            d.ctrl[:] = d.qpos[7:]
            mujoco.mj_forward(mdl, d)
            self.sensors[i] = d.sensordata
            self.start_pos[i] = d.qpos[:3]
        self.actions[ids] = 0.0
        self.steps[ids] = 0
        self.air_time[ids] = 0.0
        self.prev_contact[ids] = self.sensors[ids, self._slices["touch"]][:, :4] > CONTACT_FORCE_N
        self._update(rng, reset_ids=ids)

    def _apply_randomization(self, i: int, rand: Randomization) -> None:
        mdl = self.models[i]
        mdl.body_mass[self._trunk_body] = self._nominal_mass + rand.payload_kg
        kp, kd = c.KP * rand.kp_factor, c.KD * rand.kd_factor
        mdl.actuator_gainprm[:, 0] = kp
        mdl.actuator_biasprm[:, 1] = -kp
        mdl.actuator_biasprm[:, 2] = -kd
        self.randomization[i] = rand
        self._static[i] = np.concatenate([[rand.payload_kg], rand.kp_factor, rand.kd_factor])

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray, rng: np.random.Generator):
        """Apply actions [N, 12] for one policy step (4 physics steps of 5 ms).

        Returns (actor obs [N, 44], reward [N], terminated [N], truncated [N], reward terms
        ``{name: [N]}`` already scaled by weight and dt).
        """
        a = np.asarray(actions, dtype=np.float64).reshape(self.n, c.NUM_JOINTS)
        a = np.minimum(np.maximum(a, -ACTION_CLIP), ACTION_CLIP)
        self.actions[:, 1:] = self.actions[:, :-1]
        self.actions[:, 0] = a
        targets = c.DEFAULT_JOINT_POS + c.ACTION_SCALE * a
        self.prev_joint_vel[:] = self.state.joint_vel
        self.prev_contact[:] = self.state.foot_contact
        for i, (mdl, d) in enumerate(zip(self.models, self.datas, strict=True)):
            d.ctrl[:] = targets[i]
            mujoco.mj_step(mdl, d, nstep=c.SUBSTEPS)
            self.sensors[i] = d.sensordata
        self.steps += 1
        self._update(rng)
        terms = {name: REWARD_TERMS[name](self.state, self.task) * (scale * c.POLICY_DT_S)
                 for name, scale in self.task.reward_scales.items()}
        reward = sum(terms.values())
        terminated, truncated = self._done()
        if self.config.pushes:
            self._push(rng)
        return self.obs, reward, terminated, truncated, terms

    def _update(self, rng: np.random.Generator, reset_ids: np.ndarray | None = None) -> None:
        """Derive the SimState and the observations from the sensor buffer.

        The state's arrays are views of buffers that the next step overwrites: copy what must
        outlive a step. This runs every step, so it is kept to a few vectorised operations.
        """
        s, sl, n = self.state, self._slices, self.n
        data = self.sensors
        axes = data[:, sl["base_rot"]]  # trunk x, y, z axes in the world frame
        s.base_pos = data[:, sl["base_pos"]]
        s.projected_gravity = -axes[:, 2::3]  # -R[2, :], world down in the body frame
        s.base_lin_vel = data[:, sl["base_lin_vel"]]
        s.base_ang_vel = data[:, sl["base_ang_vel"]]
        s.joint_pos = data[:, sl["joint_pos"]]
        s.joint_vel = data[:, sl["joint_vel"]]
        s.torque = data[:, sl["torque"]]
        foot_pos = data[:, sl["foot_pos"]].reshape(n, c.NUM_LEGS, 3)
        s.foot_pos_body = data[:, sl["foot_pos_body"]].reshape(n, c.NUM_LEGS, 3)
        s.foot_vel = data[:, sl["foot_vel"]].reshape(n, c.NUM_LEGS, 3)

        # One terrain lookup for the trunk, the feet and (privileged) the scan points, which
        # turn with the trunk's heading; off-map points read the edge height.
        pts = self._lookup
        pts[:, :, 0] = s.base_pos[:, :2].T
        pts[:, :, 1:5] = foot_pos[:, :, :2].transpose(2, 0, 1)
        if self.config.privileged_obs:
            heading = axes[:, 0:2] / np.hypot(axes[:, 0:1], axes[:, 1:2])
            yaw_rot = self._yaw_rot
            yaw_rot[:, 0], yaw_rot[:, 1, 0], yaw_rot[:, 1, 1] = heading, -heading[:, 1], heading[:, 0]
            pts[:, :, 5:] = (self._scan @ yaw_rot).transpose(2, 0, 1) + pts[:, :, :1]
        ground = self.world.terrain.height_at(pts)
        s.base_height = s.base_pos[:, 2] - ground[:, 0]
        s.foot_height = foot_pos[:, :, 2] - ground[:, 1:5]

        touch = data[:, sl["touch"]]
        contact = touch[:, :4] > CONTACT_FORCE_N
        s.foot_first_contact = contact & ~self.prev_contact
        self.air_time += c.POLICY_DT_S
        s.foot_air_time = self.air_time.copy()
        self.air_time *= ~contact
        s.foot_contact = contact
        if reset_ids is not None:  # a fresh episode has no touchdown and no joint acceleration
            s.foot_first_contact[reset_ids] = False
            self.prev_joint_vel[reset_ids] = s.joint_vel[reset_ids]

        obs = self.obs
        obs[:, 0:3] = s.projected_gravity
        np.subtract(s.joint_pos, c.DEFAULT_JOINT_POS, out=obs[:, 3:15])
        obs[:, 15:27] = s.joint_vel
        obs[:, 27:39] = s.action  # the previous action, from the next decision's view
        obs[:, 39:42] = s.base_ang_vel
        obs[:, 42:44] = s.base_lin_vel[:, :2]
        noise = self.config.observation_noise
        if noise:
            self._noise[:] = rng.random((n, self._noise.shape[1]))
        if self.config.privileged_obs:
            p, k, k2 = self.privileged, ACTOR_OBS_DIM, ACTOR_OBS_DIM + self._scan.shape[0]
            p[:, :k] = obs
            np.subtract(s.base_pos[:, 2:3], ground[:, 5:], out=p[:, k:k2])
            if noise:
                p[:, k:k2] += (self._noise[:, ACTOR_OBS_DIM:] - 0.5) * (2 * HEIGHT_SCAN_NOISE_M)
            p[:, k2 : k2 + 4] = touch[:, :4]
            p[:, k2 + 4 : k2 + 8] = contact
            p[:, k2 + 8] = self.friction[self.world.terrain.segment_index(s.base_pos[:, 0])]
            p[:, k2 + 9 :] = self._static
        if noise:
            obs += (self._noise[:, :ACTOR_OBS_DIM] - 0.5) * self._obs_noise_width

    def _done(self) -> tuple[np.ndarray, np.ndarray]:
        """(terminated, truncated): a fall ends the episode, time or leaving the map cuts it."""
        terminated = self.fallen() if self._fall_ends else np.zeros(self.n, dtype=bool)
        pos = self.state.base_pos
        off_map = ~self.world.terrain.contains(pos[:, 0], pos[:, 1])
        truncated = (self.steps >= self._max_steps) | off_map
        return terminated, truncated & ~terminated

    def _push(self, rng: np.random.Generator) -> None:
        due = self.steps % self._push_every == 0
        if due.any():
            ids = np.flatnonzero(due)
            for i, kick in zip(ids, push_velocity(rng, ids.size), strict=True):
                self.datas[i].qvel[:2] += kick

    def fallen(self) -> np.ndarray:
        """Whether each robot is down now (trunk touching or flipped), whatever the task."""
        touch = self.sensors[:, self._slices["touch"]]
        return (touch[:, 4] > CONTACT_FORCE_N) | (self.state.projected_gravity[:, 2] > 0.0)
