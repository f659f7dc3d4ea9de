"""``HRP2Walk-v0``: the HRP-2 lower limbs in MuJoCo, rewarded for tracking a planned walk."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from envs.robot import (BASE_BODY, FLOOR_GEOM, JOINT_NAMES, NJ, SOLE_FRAMES, SOLE_GEOMS,
                        build_mujoco_model, pin_to_mj, robot_sha256, torque_limits)
from planner.errors import ReferenceFileError
from planner.reference import WalkingReference

N_PREVIEW = 3
"""Number of future reference knots in the observation."""
ACTION_MODES = ("torque", "residual", "pd")


@dataclass(frozen=True)
class RewardWeights:
    """Weights ``w`` and sharpness ``k`` of the DeepMimic-style terms ``w · exp(−k · err²)``.

    The weights sum to 1, so the reward per step lies in [0, 1].
    """

    joint_pos: float = 0.35
    joint_vel: float = 0.10
    com: float = 0.20
    soles: float = 0.20
    base_orientation: float = 0.15
    k_joint_pos: float = 2.0
    """[1/rad²], err² = Σ_j (q_j − q̂_j)² over the 12 joints."""
    k_joint_vel: float = 0.1
    """[s²/rad²], err² = Σ_j (q̇_j − q̂̇_j)²."""
    k_com: float = 100.0
    """[1/m²], err² = ‖c − ĉ‖²."""
    k_soles: float = 40.0
    """[1/m²], err² = Σ_soles ‖p − p̂‖²."""
    k_base_orientation: float = 10.0
    """[1/rad²], err² = (angle of R̂ᵀ R)²."""

    TERMS = ("joint_pos", "joint_vel", "com", "soles", "base_orientation")


class _Track:
    """A reference resampled for fast lookups (joints, CoM, soles, base quaternion, contacts)."""

    def __init__(self, reference: WalkingReference):
        self.reference = reference
        self.t = np.asarray(reference.t, dtype=float)
        self.duration = float(self.t[-1])
        self.dt = float(self.t[1] - self.t[0])
        q = np.asarray(reference.q, dtype=float)
        self.base_pos = q[:, :3]
        quat = q[:, 3:7][:, [3, 0, 1, 2]].copy()  # (w, x, y, z), hemisphere-continuous
        for k in range(1, len(quat)):
            if np.dot(quat[k], quat[k - 1]) < 0:
                quat[k] = -quat[k]
        self.quat = quat
        self.joints = q[:, 7:]
        self.joint_vel = np.asarray(reference.v, dtype=float)[:, 6:]
        self.com = np.asarray(reference.com, dtype=float)
        self.soles = np.asarray(reference.sole_positions, dtype=float)
        self.contacts = np.asarray(reference.contacts, dtype=bool)
        self.n = len(self.t) - 1
        # observation preview rows per knot: joints (12), CoM (3), soles (6), padded with the
        # last knot so that rows k+1..k+N_PREVIEW always exist
        pre = np.concatenate([self.joints, self.com, self.soles.reshape(-1, 6)], axis=1)
        self.preview = np.vstack([pre, np.repeat(pre[-1:], N_PREVIEW, axis=0)])
        # everything the reward interpolates, in one table (one lerp per step)
        self.packed = np.concatenate([self.com, self.soles.reshape(-1, 6), self.quat, self.joints,
                                      self.joint_vel, self.base_pos], axis=1)

    def index(self, time: float) -> tuple[int, float]:
        k = int(time / self.dt + 1e-9)
        k = min(max(k, 0), self.n - 1)
        return k, min(max((time - self.t[k]) / self.dt, 0.0), 1.0)

    def lerp(self, arr: np.ndarray, k: int, s: float) -> np.ndarray:
        return arr[k] + s * (arr[k + 1] - arr[k])


class HRP2WalkEnv(gym.Env):
    """HRP-2's legs (12 torque-controlled joints, 58 kg) walking on flat ground in MuJoCo.

    The robot must track a :class:`~planner.reference.WalkingReference` (by default the shipped
    ADMM plan of 3 steps of 0.40 m, ``envs/assets/default_walk.npz``, made by
    ``scripts/make_default_reference.py``; the env only loads it). The reward is DeepMimic-style
    imitation; an inverse-dynamics expert (:meth:`expert_action`) that walks the reference is
    available for imitation learning, residual learning or as a baseline.

    ## Simulation

    Physics step 2 ms (``timestep``, implicit-fast integrator); one env step is ``frame_skip``
    physics steps (default 10: a **20 ms control step**, one knot of the planner's 20 ms grid,
    so the observation's preview knots are the next control steps). The ID expert, acting once
    per env step, walks ADMM plans (3 steps of 0.40 m; 4 of 0.30 m; 0.6 s single / 0.1 s double
    support) 20/20 with reset noise at 10 ms and 20 ms (worst CoM RMS ~0.25 cm) and up to a
    40 ms control step (``frame_skip=20``, the longest that works: worst CoM RMS ~0.5 cm); at
    48 ms it falls in most episodes. 20 ms is the default: half the tracking error of 40 ms at
    a higher env-step rate (each 40 ms step costs 20 physics steps). The episode starts at reference
    time 0 in the reference's initial state (joint angles and velocities perturbed by
    ``reset_noise_scale``, the lowest sole put on the floor).

    ## Action space

    ``Box(-1, 1, (12,), float32)``, joints in ``envs.robot.JOINT_NAMES`` order (right leg hip yaw,
    hip roll, hip pitch, knee, ankle pitch, ankle roll, then the left leg). ``action_mode``:

    | mode                  | meaning of ``a_j``                                                     |
    |-----------------------|------------------------------------------------------------------------|
    | ``"torque"`` (default)| torque ``τ_j = a_j · τ_max,j`` [N m], held over the control step       |
    | ``"residual"``        | ``τ_j = clip(a*_j + a_j, −1, 1) · τ_max,j`` where a* = expert action   |
    | ``"pd"``              | target ``q̂_j + 0.5 a_j`` [rad] about the reference; at every physics  |
    |                       | step ``τ = τ̂ + K_p (target − q) − K_d q̇``, clipped to ``±τ_max``,    |
    |                       | ``K_p = τ_max / 0.25 rad`` [N m/rad], ``K_d = K_p / 50`` [N m s/rad]   |

    ``τ_max`` = (80, 200, 250, 300, 200, 120) N m per leg; ``τ̂``, ``q̂`` the reference's torque and
    joint angles. Actions outside [−1, 1] are clipped; a wrong shape or a non-finite entry raises
    ``ValueError``.

    ## Observation space

    ``Box(-inf, inf, (102,), float64)``; "base frame" = the waist body's frame.

    | index   | observation                                                            | unit  |
    |---------|------------------------------------------------------------------------|-------|
    | 0       | base height above the floor                                            | m     |
    | 1-3     | gravity direction (unit vector) in the base frame                      | -     |
    | 4-6     | base linear velocity, base frame                                       | m/s   |
    | 7-9     | base angular velocity, base frame                                      | rad/s |
    | 10-21   | joint angles                                                           | rad   |
    | 22-33   | joint velocities                                                       | rad/s |
    | 34-35   | phase clock sin(2π t/T), cos(2π t/T), t reference time, T its duration  | -     |
    | 36      | time remaining T − t                                                   | s     |
    | 37-38   | reference contact flags now [left, right] (1 in contact)               | -     |
    | 39-101  | 3 next reference knots (k+1..k+3, 20 ms apart), 21 values each:       |       |
    |         | joint-angle error q̂_j − q_j (12) [rad]; reference CoM minus base      |       |
    |         | position, base frame (3) [m]; reference sole positions minus base      |       |
    |         | position, base frame, [left, right] (6) [m]                            |       |

    ## Rewards

    ``reward = Σ_i w_i exp(−k_i err_i²)`` over the terms of :class:`RewardWeights`
    (``joint_pos``, ``joint_vel``, ``com``, ``soles``, ``base_orientation``), errors against the
    reference at the current time. Each weighted term is reported as ``info["reward_<term>"]``
    and their sum equals the reward.

    ## Episode end

    Terminated when the base height drops below ``min_base_height`` (0.45 m; half-sitting is
    0.65 m), the base tilts more than ``max_tilt`` (0.6 rad) from upright, or a geom other
    than a sole touches the floor. Truncated at the end of the reference or after
    ``max_episode_steps`` steps.

    ## Info

    ``time`` (reference time [s]), ``reward_<term>``, ``com_error_m``, ``sole_error_m`` (mean
    over both soles), ``joint_error_rad`` (RMS), ``base_orientation_error_rad``,
    ``base_position_error_m``, ``com`` and ``com_ref`` (3,) [m, world], ``soles`` and
    ``soles_ref`` (2, 3), ``base_position`` and ``base_position_ref`` (3,), ``fell`` (bool).

    ## Arguments

    ``gym.make("HRP2Walk-v0", **kwargs)`` or ``HRP2WalkEnv(**kwargs)``:

    | keyword              | default      | meaning                                                |
    |----------------------|--------------|--------------------------------------------------------|
    | ``reference``        | default walk | a ``WalkingReference``, a path to one ``.npz``, or a   |
    |                      |              | folder of ``.npz`` (one drawn per reset with           |
    |                      |              | ``np_random``); robot SHA-256 checked                  |
    | ``frame_skip``       | 10           | physics steps per env step                             |
    | ``timestep``         | 0.002        | physics step [s]                                       |
    | ``reset_noise_scale``| 0.01         | uniform noise ±scale on joint angles [rad] and all     |
    |                      |              | velocities [rad/s, m/s] at reset                       |
    | ``action_mode``      | ``"torque"`` | ``"torque"``, ``"residual"`` or ``"pd"``               |
    | ``reward_weights``   | defaults     | :class:`RewardWeights` or a dict of its fields         |
    | ``max_episode_steps``| None         | truncate after this many steps (None: reference end)   |
    | ``min_base_height``  | 0.45         | termination height [m]                                 |
    | ``max_tilt``         | 0.6          | termination tilt [rad]                                 |
    | ``render_mode``      | None         | ``"human"`` or ``"rgb_array"``                         |
    | ``width, height``    | 640, 480     | rgb_array image size [pixels]                          |

    The env manages its own ``MjModel``/``MjData`` instead of subclassing Gymnasium's
    ``MujocoEnv``: the model is built in code (``envs.robot.build_mujoco_model``: floor and
    actuators added with ``MjSpec``), which ``MujocoEnv`` (an XML path) does not take, and the
    step needs its own substep loop for the ``"pd"`` mode.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 25}

    def __init__(self, reference: WalkingReference | str | os.PathLike | None = None,
                 frame_skip: int = 10, timestep: float = 0.002, reset_noise_scale: float = 0.01,
                 action_mode: str = "torque", reward_weights: RewardWeights | dict | None = None,
                 max_episode_steps: int | None = None, min_base_height: float = 0.45,
                 max_tilt: float = 0.6, render_mode: str | None = None, width: int = 640,
                 height: int = 480):
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; expected one of {ACTION_MODES}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of "
                             f"{self.metadata['render_modes']} or None")
        if not isinstance(frame_skip, (int, np.integer)) or frame_skip < 1:
            raise ValueError(f"frame_skip must be a positive integer, got {frame_skip!r}")
        if reward_weights is None:
            reward_weights = RewardWeights()
        elif isinstance(reward_weights, dict):
            reward_weights = RewardWeights(**reward_weights)
        self.reward_weights = reward_weights
        self._terms = tuple((getattr(reward_weights, t), getattr(reward_weights, "k_" + t))
                            for t in RewardWeights.TERMS)
        self.action_mode = action_mode
        self.frame_skip = int(frame_skip)
        self.reset_noise_scale = float(reset_noise_scale)
        self.max_episode_steps = max_episode_steps
        self.min_base_height = float(min_base_height)
        self.max_tilt = float(max_tilt)
        self.render_mode = render_mode
        self.width, self.height = int(width), int(height)

        self._sha = robot_sha256()
        self._reference_pool = self._resolve_reference(reference)
        self._loaded: dict[str, WalkingReference] = {}
        self._tracks: dict[int, _Track] = {}

        self.model = build_mujoco_model(timestep=timestep)
        self.data = mujoco.MjData(self.model)
        self.dt = self.model.opt.timestep * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self.tau_max = torque_limits()
        self._base_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        self._sole_sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, s)
                            for s in SOLE_FRAMES]
        self._floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        allowed = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in SOLE_GEOMS]
        bad_geom = np.ones(self.model.ngeom, dtype=bool)
        bad_geom[allowed] = False
        bad_geom[self._floor] = False
        # _bad_pair[g1, g2]: a contact between these geoms is a fall (non-sole geom on the floor)
        self._bad_pair = np.zeros((self.model.ngeom, self.model.ngeom), dtype=bool)
        self._bad_pair[bad_geom, self._floor] = True
        self._bad_pair[self._floor, bad_geom] = True
        self._joint_qpos = np.array([self.model.jnt_qposadr[mujoco.mj_name2id(
            self.model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in JOINT_NAMES])
        assert np.array_equal(self._joint_qpos, np.arange(7, 7 + NJ)), "joint order"
        self.kp = self.tau_max / 0.25
        self.kd = self.kp / 50.0
        self.pd_range = 0.5

        self.action_space = spaces.Box(-1.0, 1.0, shape=(NJ,), dtype=np.float32)
        obs_dim = 1 + 3 + 3 + 3 + NJ + NJ + 3 + 2 + N_PREVIEW * (NJ + 3 + 6)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)

        self._expert = None
        self._renderer = None
        self._viewer = None
        self._camera = None
        self.track: _Track | None = None
        self.time = 0.0
        self._steps = 0
        self._select_reference(0)

    # ------------------------------------------------------------------ references
    def _resolve_reference(self, reference) -> list:
        if reference is None:
            from envs.default_reference import default_reference_path
            reference = default_reference_path()
        if isinstance(reference, WalkingReference):
            if reference.robot_sha256 != self._sha:
                raise ReferenceFileError(
                    f"walking reference was made for robot SHA-256 {reference.robot_sha256}, "
                    f"not the installed model ({self._sha})")
            return [reference]
        path = Path(reference)
        if path.is_dir():
            files = sorted(path.glob("*.npz"))
            if not files:
                raise ReferenceFileError(f"reference folder {path} holds no .npz file")
            # validate every file now, so a bad one fails at construction, not mid-training
            for f in files:
                WalkingReference.load(f, robot_sha256=self._sha)
            return [str(f) for f in files]
        WalkingReference.load(path, robot_sha256=self._sha)
        return [str(path)]

    def _select_reference(self, index: int) -> None:
        item = self._reference_pool[index]
        if isinstance(item, str):
            if item not in self._loaded:
                self._loaded[item] = WalkingReference.load(item, robot_sha256=self._sha)
            item = self._loaded[item]
        if id(item) not in self._tracks:
            self._tracks[id(item)] = _Track(item)
        self.track = self._tracks[id(item)]
        if self._expert is not None:
            self._expert.set_reference(item)

    @property
    def reference(self) -> WalkingReference:
        return self.track.reference

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if len(self._reference_pool) > 1:
            self._select_reference(int(self.np_random.integers(len(self._reference_pool))))
        ref = self.reference
        qpos, qvel = pin_to_mj(ref.q[0], ref.v[0])
        noise = self.reset_noise_scale
        qpos[7:] += self.np_random.uniform(-noise, noise, NJ)
        qvel += self.np_random.uniform(-noise, noise, qvel.shape)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_kinematics(m, d)
        lowest = min(d.site_xpos[s][2] for s in self._sole_sites)
        d.qpos[2] -= lowest  # put the lowest sole on the floor
        mujoco.mj_forward(m, d)
        self.time = 0.0
        self._steps = 0
        if self._expert is not None:
            self._expert.reset()
        obs, _, info = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _check_action(self, action) -> np.ndarray:
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (NJ,):
            raise ValueError(f"action must have shape ({NJ},), got shape {action.shape}")
        if not math.isfinite(action.sum()):  # a NaN or an infinity anywhere makes the sum non-finite
            raise ValueError(f"action must be finite, got {action}")
        return action.clip(-1.0, 1.0)

    def step(self, action):
        action = self._check_action(action)
        m, d = self.model, self.data
        if self.action_mode == "pd":
            k, s = self.track.index(self.time)
            ref = self.reference
            target = self.track.lerp(self.track.joints, k, s) + self.pd_range * action
            tau_ff = ref.tau[k]
            lo, hi = -self.tau_max, self.tau_max
            for _ in range(self.frame_skip):
                tau = tau_ff + self.kp * (target - d.qpos[7:]) - self.kd * d.qvel[6:]
                d.ctrl[:] = np.clip(tau, lo, hi)
                mujoco.mj_step(m, d)
        else:
            if self.action_mode == "residual":
                action = np.clip(self.expert_action() + action, -1.0, 1.0)
            d.ctrl[:] = action * self.tau_max
            mujoco.mj_step(m, d, nstep=self.frame_skip)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self.time += self.dt
        self._steps += 1
        obs, reward, info = self._observe()
        terminated = info["fell"]
        truncated = (self.time >= self.track.duration - 1e-9) or (
            self.max_episode_steps is not None and self._steps >= self.max_episode_steps)
        if self.render_mode == "human":
            self.render()
        return obs, reward, bool(terminated), bool(truncated), info

    # ------------------------------------------------------------------ expert
    @property
    def expert(self):
        """The :class:`envs.expert.InverseDynamicsController` for the current reference."""
        if self._expert is None:
            from envs.expert import InverseDynamicsController
            self._expert = InverseDynamicsController(self.reference)
        return self._expert

    def expert_action(self) -> np.ndarray:
        """(12,) the expert's normalised torque action for the current state (float32)."""
        return self.expert.action(self.data.qpos, self.data.qvel, self.time).astype(np.float32)

    # ------------------------------------------------------------------ observation
    def _base(self):
        d = self.data
        rot = d.xmat[self._base_id].reshape(3, 3)
        return d.qpos[:3], rot

    def _observe(self) -> tuple[np.ndarray, float, dict[str, Any]]:
        """Observation, reward and info of the current state (one reference lookup)."""
        k, s = self.track.index(self.time)
        pos, rot = self._base()
        reward, info = self._get_info_and_reward(k, s, pos, rot)
        return self._get_obs(k, pos, rot), reward, info

    def _get_obs(self, k: int, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        d, tr = self.data, self.track
        obs = np.empty(self.observation_space.shape[0])
        obs[0] = pos[2]
        obs[1:4] = -rot[2]  # world -z in base frame: rot.T @ (0, 0, -1)
        obs[4:7] = rot.T @ d.qvel[:3]
        obs[7:10] = d.qvel[3:6]
        obs[10:22] = d.qpos[7:]
        obs[22:34] = d.qvel[6:]
        phase = 2 * np.pi * self.time / tr.duration
        obs[34] = np.sin(phase)
        obs[35] = np.cos(phase)
        obs[36] = tr.duration - self.time
        obs[37:39] = tr.contacts[min(int(round(self.time / tr.dt)), tr.n)]
        preview = tr.preview[k + 1:k + 1 + N_PREVIEW].copy()  # (N_PREVIEW, 21)
        preview[:, :NJ] -= d.qpos[7:]
        points = preview[:, NJ:].reshape(3 * N_PREVIEW, 3)  # CoM, left sole, right sole
        preview[:, NJ:] = ((points - pos) @ rot).reshape(N_PREVIEW, 9)
        obs[39:] = preview.ravel()
        return obs

    def _get_info_and_reward(self, k: int, s: float, pos: np.ndarray, rot: np.ndarray
                             ) -> tuple[float, dict[str, Any]]:
        d, tr = self.data, self.track
        ref = tr.lerp(tr.packed, k, s)
        com_ref, soles_ref, quat_ref = ref[0:3], ref[3:9].reshape(2, 3), ref[9:13]
        com = d.subtree_com[self._base_id].copy()
        soles = d.site_xpos[self._sole_sites]
        e = d.qpos[7:] - ref[13:25]
        joint_err2 = float(e @ e)
        e = d.qvel[6:] - ref[25:37]
        vel_err2 = float(e @ e)
        e = com - com_ref
        com_err2 = float(e @ e)
        e = soles - soles_ref
        sole_err = np.sqrt((e * e).sum(axis=1))
        dot = abs(float(quat_ref @ d.qpos[3:7])) / math.sqrt(float(quat_ref @ quat_ref))
        angle = 2.0 * math.acos(min(dot, 1.0))
        errors = (joint_err2, vel_err2, com_err2, float(sole_err @ sole_err), angle * angle)
        info: dict[str, Any] = {"time": self.time}
        reward = 0.0
        for term, (weight, sharpness), err2 in zip(RewardWeights.TERMS, self._terms, errors):
            value = weight * math.exp(-sharpness * err2)
            info["reward_" + term] = value
            reward += value
        base_ref = ref[37:40]
        e = pos - base_ref
        tilt = math.acos(min(max(float(rot[2, 2]), -1.0), 1.0))
        info.update(
            com_error_m=math.sqrt(com_err2), sole_error_m=0.5 * float(sole_err[0] + sole_err[1]),
            joint_error_rad=math.sqrt(joint_err2 / NJ), base_orientation_error_rad=angle,
            base_position_error_m=math.sqrt(float(e @ e)),
            com=com, com_ref=com_ref, soles=soles.copy(), soles_ref=soles_ref,
            base_position=pos.copy(), base_position_ref=base_ref, tilt_rad=tilt,
            fell=bool(pos[2] < self.min_base_height or tilt > self.max_tilt or self._bad_contact()))
        return reward, info

    def _bad_contact(self) -> bool:
        d = self.data
        if d.ncon == 0:
            return False
        geoms = d.contact.geom[:d.ncon]
        return bool(self._bad_pair[geoms[:, 0], geoms[:, 1]].any())

    # ------------------------------------------------------------------ rendering
    def _tracking_camera(self) -> mujoco.MjvCamera:
        if self._camera is None:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            cam.trackbodyid = self._base_id
            cam.distance = 3.0
            cam.elevation = -15.0
            cam.azimuth = 120.0
            self._camera = cam
        return self._camera

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to the env")
            return None
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
            self._renderer.update_scene(self.data, camera=self._tracking_camera())
            return self._renderer.render()
        if self._viewer is None:
            from mujoco import viewer as mj_viewer
            self._viewer = mj_viewer.launch_passive(self.model, self.data)
            self._viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
            self._viewer.cam.trackbodyid = self._base_id
            self._viewer.cam.distance = 3.0
        self._viewer.sync()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


__all__ = ["HRP2WalkEnv", "RewardWeights", "N_PREVIEW", "ACTION_MODES"]
