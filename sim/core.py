"""N simulated A1s on one world, stepped together with vectorised observations and rewards.

This is the machinery under both :class:`sim.env.QuadrupedEnv` (N = 1, gymnasium) and
:class:`sim.vec_env.BatchedQuadrupedEnv` (N copies, torch). Each robot has its own
``MjModel`` copy (domain randomisation changes masses and gains) and ``MjData``, so the
robots' physics steps run on threads (``sim.threads``), block by block, with the same
results as one after another; everything after the physics step is numpy over the batch.

Actor observation (44; the paper's actor terms), in SI units:
``[projected gravity (3), q - q_default (12), qd (12), previous action (12),
base angular velocity (3), base linear velocity xy (2)]``.
Privileged observation (computed on demand, :meth:`QuadrupedSim.privileged_obs`): the
noise-free actor observation, then the height of the trunk above each point of a
body-yaw-aligned scan grid (``SCAN_X_M`` x ``SCAN_Y_M``), foot contact forces (4, N) and
states (4), ground friction, payload (kg), Kp and Kd factors (12 each).

Everything is read from MuJoCo sensors, which ``mj_step`` evaluates before it integrates:
observations and rewards describe the state at the start of the policy step's last 5 ms
physics step, a one-physics-step sensor latency (the A1's encoders and IMU lag a few ms too).
"Base" velocities are the trunk frame's, which the paper calls the CoM velocity.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import mujoco
import numpy as np

from sim import constants as c
from sim.noise_rows import UniformRows
from sim.randomization import (
    HEIGHT_SCAN_NOISE_M,
    OBS_NOISE,
    PUSH_INTERVAL_S,
    Randomization,
    push_velocity,
)
from sim.rewards import REWARD_TERMS
from sim.robot import sensor_slices
from sim.state import SimState
from sim.tasks import Task
from sim.threads import robot_blocks, sim_threads, step_robots
from sim.world import World

SCAN_X_M = np.linspace(-0.4, 0.8, 13)
SCAN_Y_M = np.linspace(-0.3, 0.3, 7)
ACTOR_OBS_DIM = 3 + 3 * c.NUM_JOINTS + 3 + 2
PRIVILEGED_OBS_DIM = ACTOR_OBS_DIM + SCAN_X_M.size * SCAN_Y_M.size + 8 + 2 + 2 * c.NUM_JOINTS
CONTACT_FORCE_N = 1.0  # a touch sensor above this counts as contact
LIE_POSES = ("belly", "side", "back")
_ACTOR_NOISE = np.concatenate([
    np.full(3, OBS_NOISE["projected_gravity"]), np.full(12, OBS_NOISE["joint_pos"]),
    np.full(12, OBS_NOISE["joint_vel"]), np.zeros(12), np.full(3, OBS_NOISE["base_ang_vel"]),
    np.full(2, OBS_NOISE["base_lin_vel_xy"]),
])
_PROPRIO_OFFSET = np.concatenate([c.DEFAULT_JOINT_POS, np.zeros(c.NUM_JOINTS)])  # q0, 0


@dataclass(frozen=True)
class SimConfig:
    """Switches of the simulation; defaults are the paper's training conditions."""

    episode_length_s: float = 10.0
    pushes: bool = True
    push_interval_s: float = PUSH_INTERVAL_S
    domain_randomization: bool = True
    observation_noise: bool = True
    terminate_on_fall: bool = True

    @property
    def max_steps(self) -> int:
        return round(self.episode_length_s / c.POLICY_DT_S)


class QuadrupedSim:
    """N robots doing one task on one world. Arrays are [N, ...].

    ``state`` (a :class:`SimState`) and ``obs``/``privileged`` are buffers that every step
    overwrites in place: copy what must outlive a step. ``state.command`` starts as the task's
    command and may be changed between steps (:meth:`set_command`). ``threads``: how many
    threads step the physics (default ``sim.threads.sim_threads()``; at most one per robot).
    """

    def __init__(self, world: World, task: Task, n: int = 1, config: SimConfig = SimConfig(),
                 threads: int | None = None):
        self.world, self.task, self.n, self.config = world, task, n, config
        self.models = [copy.copy(world.model) for _ in range(n)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self._trunk_body = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        self._nominal_mass = float(world.model.body_mass[self._trunk_body])
        self.friction = np.array([p.friction for p in world.instances])
        self.dr_values = np.zeros((n, 1 + 2 * c.NUM_JOINTS))  # payload kg, Kp, Kd factors

        self.sensors = np.zeros((n, world.model.nsensordata))
        self.actions = np.zeros((n, 3, c.NUM_JOINTS))  # a_t, a_{t-1}, a_{t-2}
        self.steps = np.zeros(n, dtype=np.int64)
        self.air_time = np.zeros((n, c.NUM_LEGS))
        self.prev_contact = np.zeros((n, c.NUM_LEGS), dtype=bool)
        self.obs = np.zeros((n, ACTOR_OBS_DIM))
        self.privileged = np.zeros((n, PRIVILEGED_OBS_DIM))
        self.state = self._bind_state()
        self.state.command[:] = task.command
        self._targets = np.zeros((n, c.NUM_JOINTS))
        # Per robot: (model, data, its ctrl, its sensordata, its target row, its sensor row);
        # MuJoCo's arrays are fixed for the life of an MjData, so the views are taken once.
        robots = [(mdl, d, d.ctrl, d.sensordata, self._targets[i], self.sensors[i])
                  for i, (mdl, d) in enumerate(zip(self.models, self.datas, strict=True))]
        self.threads = max(1, min(n, sim_threads() if threads is None else threads))
        self._blocks = robot_blocks(robots, self.threads)

        sl = sensor_slices()
        assert sl["joint_pos"].stop == sl["joint_vel"].start, "joint blocks must be adjacent"
        assert sl["base_ang_vel"].stop == sl["base_lin_vel"].start, "IMU blocks must be adjacent"
        self._axes = self.sensors[:, sl["base_rot"]]  # trunk x, y, z axes in the world frame
        self._touch = self.sensors[:, sl["touch"]]
        self._foot_pos = self.sensors[:, sl["foot_pos"]].reshape(n, c.NUM_LEGS, 3)
        self._proprio = self.sensors[:, sl["joint_pos"].start : sl["joint_vel"].stop]
        self._imu = self.sensors[:, sl["base_ang_vel"].start : sl["base_lin_vel"].stop - 1]
        foot = sl["foot_pos"].start
        self._xy_cols = np.array([[sl["base_pos"].start, *range(foot, foot + 12, 3)],
                                  [sl["base_pos"].start + 1, *range(foot + 1, foot + 12, 3)]])
        self._scan = np.stack(np.meshgrid(SCAN_X_M, SCAN_Y_M, indexing="ij"), -1).reshape(-1, 2)
        self._xy = np.zeros((2, n, 1 + c.NUM_LEGS))  # x, y of the trunk and the feet
        self._ground = np.zeros((n, 1 + c.NUM_LEGS))
        self._yaw_rot = np.zeros((n, 2, 2))
        self._noise = np.zeros((n, ACTOR_OBS_DIM))
        self._privileged_tick = -1  # self._tick when ``privileged`` was last filled
        self._tick = 0  # counts steps and resets, to know when ``privileged`` is stale
        # One generator per robot (and one for its scan noise), seeded at its reset, so a
        # robot's episode depends on its seed only: not on its slot, the batch size, the other
        # robots' resets, or whether the privileged observation is read.
        self.rngs = [np.random.default_rng(0) for _ in range(n)]
        self._scan_noise = UniformRows(n, len(self._scan), -HEIGHT_SCAN_NOISE_M,
                                       HEIGHT_SCAN_NOISE_M)
        self._map_center, self._map_half = world.terrain.bounds(margin_m=0.3)
        self._obs_noise_width = 2.0 * _ACTOR_NOISE * task.noise_scale
        self._scales_dt = {k: v * c.POLICY_DT_S for k, v in task.reward_scales.items()}
        self._fall_ends = config.terminate_on_fall and not task.lying_allowed
        self._max_steps = config.max_steps
        self._push_every = max(round(config.push_interval_s / c.POLICY_DT_S), 1)

    def _bind_state(self) -> SimState:
        """A SimState whose arrays are views of the sim's buffers, bound once."""
        n, sl, data = self.n, sensor_slices(), self.sensors
        st = SimState.zeros(n)
        for name in ("base_pos", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel",
                     "torque"):
            setattr(st, name, data[:, sl[name]])
        st.foot_pos_body = data[:, sl["foot_pos_body"]].reshape(n, c.NUM_LEGS, 3)
        st.foot_vel = data[:, sl["foot_vel"]].reshape(n, c.NUM_LEGS, 3)
        st.action, st.last_action, st.last_last_action = (self.actions[:, k] for k in range(3))
        st.step_count = self.steps
        return st

    def set_command(self, ids: np.ndarray, command: np.ndarray) -> None:
        """Set the (vx, vy, vz, wx, wy, wz) body-frame command of robots ``ids``."""
        self.state.command[ids] = command

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray, rng: np.random.Generator, init_pose: str | None = None,
              spawn_x_m: float | None = None, seeds: np.ndarray | None = None) -> None:
        """Reset robots ``ids`` and leave the others as they are.

        Each draws its randomisation (with it on, its joints also start within +-0.05 rad of
        the default pose, as in legged_gym) and is placed at the spawn point (or at
        ``spawn_x_m`` along the course), standing with its trunk parallel to the slope.
        ``init_pose`` is "stand", "lie" (belly, side or back at random) or one of
        ``LIE_POSES``; by default the task's. The command is kept. Each robot's seed is drawn
        from ``rng`` unless ``seeds`` gives them (robots given one seed share their
        randomisation and noise: common random numbers for comparing policies).
        """
        ids = np.atleast_1d(ids)
        pose = init_pose or self.task.init_pose
        seeds = rng.integers(2**63, size=ids.size) if seeds is None else np.atleast_1d(seeds)
        for i, seed in zip(ids, seeds, strict=True):
            robot_rng = self.rngs[i] = np.random.default_rng(seed)
            self._scan_noise.reseed(i, robot_rng.integers(2**63))
            rand = (Randomization.sample(robot_rng, self.task.mass_randomization_kg)
                    if self.config.domain_randomization else Randomization.nominal())
            self._apply_randomization(i, rand)
            d, mdl = self.datas[i], self.models[i]
            mujoco.mj_resetData(mdl, d)
            if pose == "stand":
                d.qpos[:] = self.world.standing_qpos(spawn_x_m)
                if self.config.domain_randomization:
                    d.qpos[7:] += robot_rng.uniform(-0.05, 0.05, size=c.NUM_JOINTS)
            else:
                lie = (pose if pose in LIE_POSES
                       else LIE_POSES[robot_rng.integers(len(LIE_POSES))])
                roll = {"belly": 0.0, "side": np.pi / 2 * robot_rng.choice([-1, 1]),
                        "back": np.pi}[lie]
                d.qpos[:3] = self.world.spawn_pose(spawn_x_m)[0]
                d.qpos[2] -= 0.12
                d.qpos[3:7] = [np.cos(roll / 2), np.sin(roll / 2), 0.0, 0.0]
                d.qpos[7:] = c.LIE_JOINT_POS
            d.ctrl[:] = d.qpos[7:]
            mujoco.mj_forward(mdl, d)
            self.sensors[i] = d.sensordata
        st = self.state
        self.actions[ids] = 0.0
        self.steps[ids] = 0
        self.air_time[ids] = 0.0
        st.start_pos[ids] = st.base_pos[ids]
        st.prev_joint_vel[ids] = st.joint_vel[ids]
        st.foot_contact[ids] = self._touch[ids, :4] > CONTACT_FORCE_N
        st.foot_first_contact[ids] = False
        st.foot_air_time[ids] = 0.0
        others = self.obs.copy()
        self._derive(noisy=ids)  # idempotent for the others, whose observations are put back
        keep = np.ones(self.n, dtype=bool)
        keep[ids] = False
        self.obs[keep] = others[keep]

    def _apply_randomization(self, i: int, rand: Randomization) -> None:
        mdl = self.models[i]
        mdl.body_mass[self._trunk_body] = self._nominal_mass + rand.payload_kg
        kp, kd = c.KP * rand.kp_factor, c.KD * rand.kd_factor
        mdl.actuator_gainprm[:, 0] = kp
        mdl.actuator_biasprm[:, 1] = -kp
        mdl.actuator_biasprm[:, 2] = -kd
        # Quantities MuJoCo derives from masses at compile time (subtree masses, which the
        # chase camera's centre-of-mass tracking uses; inverse weights of the constraint
        # solver) must be recomputed; this overwrites the data's state, which reset then sets.
        mujoco.mj_setConst(mdl, self.datas[i])
        self.dr_values[i] = np.concatenate([[rand.payload_kg], rand.kp_factor, rand.kd_factor])

    # ------------------------------------------------------------------ step
    def step(self, actions: np.ndarray):
        """Apply actions [N, 12] for one policy step (4 physics steps of 5 ms); actions are
        clipped to the joint limits (``ACTION_LOW``, ``ACTION_HIGH``).

        Returns (actor obs [N, 44], reward [N], terminated [N], truncated [N], reward terms
        ``{name: [N]}`` already scaled by weight and dt).
        """
        st = self.state
        self.actions[:, 1:] = self.actions[:, :-1]
        a_t = self.actions[:, 0]
        np.minimum(np.reshape(actions, (self.n, c.NUM_JOINTS)), c.ACTION_HIGH, out=a_t)
        np.maximum(a_t, c.ACTION_LOW, out=a_t)
        np.multiply(a_t, c.ACTION_SCALE, out=self._targets)
        self._targets += c.DEFAULT_JOINT_POS
        st.prev_joint_vel[:] = st.joint_vel
        self.prev_contact[:] = st.foot_contact
        step_robots(self._blocks, self.threads)
        self.steps += 1
        self._track_contacts()
        self._derive()
        terms = {name: REWARD_TERMS[name](st, self.task) * scale
                 for name, scale in self._scales_dt.items()}
        reward = sum(terms.values())
        terminated, truncated = self._done()
        if self.config.pushes:
            self._push()
        return self.obs, reward, terminated, truncated, terms

    def _track_contacts(self) -> None:
        """Foot contacts, touchdowns and air times after a step (legged_gym's bookkeeping)."""
        st = self.state
        contact = st.foot_contact
        np.greater(self._touch[:, :4], CONTACT_FORCE_N, out=contact)
        np.greater(contact, self.prev_contact, out=st.foot_first_contact)
        self.air_time += c.POLICY_DT_S
        st.foot_air_time[:] = self.air_time
        self.air_time[contact] = 0.0

    def _derive(self, noisy: np.ndarray | None = None) -> None:
        """Trunk and foot heights and the actor observation from the sensor buffer, with noise
        drawn for robots ``noisy`` (default: all). It runs every step, so it is a few
        vectorised operations on preallocated buffers."""
        st = self.state
        self._tick += 1
        np.negative(self._axes[:, 2::3], out=st.projected_gravity)  # -R[2, :]
        self._xy[:] = self.sensors[:, self._xy_cols].transpose(1, 0, 2)
        ground = self.world.terrain.height_at(self._xy, out=self._ground)
        np.subtract(st.base_pos[:, 2], ground[:, 0], out=st.base_height)
        np.subtract(self._foot_pos[:, :, 2], ground[:, 1:], out=st.foot_height)

        obs = self._fill_actor_obs(self.obs)
        if self.config.observation_noise:
            for i in range(self.n) if noisy is None else noisy:
                self.rngs[i].random(out=self._noise[i])
            obs += (self._noise - 0.5) * self._obs_noise_width

    def _fill_actor_obs(self, out: np.ndarray) -> np.ndarray:
        """Write the noise-free actor observation into ``out`` [N, 44] and return it."""
        out[:, 0:3] = self.state.projected_gravity
        np.subtract(self._proprio, _PROPRIO_OFFSET, out=out[:, 3:27])
        out[:, 27:39] = self.state.action  # the previous action, from the next decision's view
        out[:, 39:44] = self._imu
        return out

    def privileged_obs(self) -> np.ndarray:
        """[N, PRIVILEGED_OBS_DIM] critic observation of the current step, computed on first
        use after each step (the scan noise has its own generator, seeded at reset, so
        whether and when this is called does not change the rest of the episode)."""
        if self._privileged_tick == self._tick:
            return self.privileged
        st, p = self.state, self.privileged
        k, k2 = ACTOR_OBS_DIM, ACTOR_OBS_DIM + self._scan.shape[0]
        self._fill_actor_obs(p[:, :k])
        heading = self._axes[:, 0:2] / np.hypot(self._axes[:, 0:1], self._axes[:, 1:2])
        rot = self._yaw_rot  # rows (cos, sin), (-sin, cos): body to world for row vectors
        rot[:, 0], rot[:, 1, 0], rot[:, 1, 1] = heading, -heading[:, 1], heading[:, 0]
        pts = (self._scan @ rot).transpose(2, 0, 1) + st.base_pos[:, :2].T[:, :, None]
        np.subtract(st.base_pos[:, 2:3], self.world.terrain.height_at(pts), out=p[:, k:k2])
        if self.config.observation_noise:
            p[:, k:k2] += self._scan_noise.draw()
        p[:, k2 : k2 + 4] = self._touch[:, :4]
        p[:, k2 + 4 : k2 + 8] = st.foot_contact
        p[:, k2 + 8] = self.friction[self.world.terrain.segment_index(st.base_pos[:, 0])]
        p[:, k2 + 9 :] = self.dr_values
        self._privileged_tick = self._tick
        return p

    def _done(self) -> tuple[np.ndarray, np.ndarray]:
        """(terminated, truncated): a fall ends the episode, time or leaving the map cuts it."""
        terminated = self.fallen() if self._fall_ends else np.zeros(self.n, dtype=bool)
        off_map = (np.abs(self.state.base_pos[:, :2] - self._map_center) > self._map_half).any(1)
        truncated = (self.steps >= self._max_steps) | off_map
        return terminated, truncated & ~terminated

    def _push(self) -> None:
        due = self.steps % self._push_every == 0
        if due.any():
            for i in np.flatnonzero(due):  # the paper sets the base velocity
                self.datas[i].qvel[:2] = push_velocity(self.rngs[i], 1)[0]

    def fallen(self) -> np.ndarray:
        """Whether each robot is down now (trunk touching or flipped), whatever the task."""
        return (self._touch[:, 4] > CONTACT_FORCE_N) | (self.state.projected_gravity[:, 2] > 0.0)
