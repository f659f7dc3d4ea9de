"""``HRP2Walk-v0`` (and ``TalosWalk-v0``, ``G1Walk-v0``): a biped's legs in MuJoCo, rewarded for
tracking a planned walk; HRP-2's lower limbs by default, any :class:`envs.robots.Robot` with
``robot=``."""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from envs.robot import mj_to_pin, pin_to_mj
from envs.robots import FLOOR_GEOM, HRP2_LEGS, Robot, get_robot
from envs._observation_kernel import N_OUT as N_KERNEL_OUT
from envs._observation_kernel import observe as observe_kernel
from envs.reference_checks import check_reference
from envs.rendering import (CAMERA_AZIMUTH, CAMERA_DISTANCE, CAMERA_ELEVATION,  # noqa: F401
                            CAMERA_LOOKAT_DROP, HumanViewer, RenderBackendError,
                            ViewerUnavailableError, camera_scale, draw_footsteps, make_renderer,
                            tracking_camera)
from envs.robustness import DomainRandomization, ModelRandomizer, PushSettings, as_settings
from planner.errors import ReferenceFileError
from planner.reference import WalkingReference

N_PREVIEW = 3
"""Number of future reference knots in the observation."""
ACTION_MODES = ("torque", "residual", "pd")
EXPERTS = ("id", "mpc")
"""``expert``: the inverse-dynamics QP tracking the walk's fixed plan (``"id"``) or the plan that
:class:`envs.mpc_expert.MPCExpert` re-plans online from the measured state (``"mpc"``)."""
DEFAULT_TIMESTEP = 0.002
"""[s] physics step."""
DEFAULT_FRAME_SKIP = 10
"""Physics steps per env step (a 20 ms control step)."""
DEFAULT_RESIDUAL_SCALE = 0.05
"""Residual mode: an action of ±1 adds ±5 % of τ_max to the expert. Chosen so that SB3's default
PPO (exploration std 1, actions clipped to ±1) keeps the expert walking: under such noise the
expert completes 10/10 episodes of the default walk at 0.03, 0.05 and 0.07, 8/10 at 0.06, 5/10
at 0.08 and 0/10 at 0.1 (issue 9: at 1, no episode lasted 13 steps)."""
RESET_OPTIONS = ("start_time",)


def observation_layout(nj: int) -> tuple[tuple[str, int, str, str], ...]:
    """The observation's named parts for a robot of ``nj`` joints, in order: (name, size, unit,
    meaning). Its length is 5 nj + 48 (108 for 12 leg joints)."""
    return (
        ("base_height", 1, "m", "base height above the floor"),
        ("gravity", 3, "-", "gravity direction (unit vector) in the base frame"),
        ("base_linear_velocity", 3, "m/s", "base linear velocity, base frame"),
        ("base_angular_velocity", 3, "rad/s", "base angular velocity, base frame"),
        ("joint_angles", nj, "rad", "joint angles, the robot's joint_names order"),
        ("joint_velocities", nj, "rad/s", "joint velocities"),
        ("phase", 2, "-", "sin(2π t/T), cos(2π t/T); t reference time, T its duration"),
        ("time_left", 1, "s", "T − t"),
        ("contacts", 2, "-", "reference contact flags now [left, right] (1 in contact)"),
        ("preview", N_PREVIEW * (nj + 3 + 6), "rad, m",
         "next reference knots k+1..k+3 (see docstring)"),
        ("preview_sole_headings", N_PREVIEW * 2, "rad",
         "reference sole headings at knots k+1..k+3 in the base frame, [left, right] per knot"),
    )


def observation_slices(nj: int) -> dict[str, slice]:
    """``observation_slices(nj)[name]``: where each part of :func:`observation_layout` lies in
    the observation of a robot of ``nj`` joints."""
    out, start = {}, 0
    for name, size, _, _ in observation_layout(nj):
        out[name] = slice(start, start + size)
        start += size
    return out


OBS_LAYOUT: tuple[tuple[str, int, str, str], ...] = observation_layout(HRP2_LEGS.nj)
"""The default robot's (HRP-2's legs) :func:`observation_layout`; an env's own is
``env.obs_layout``."""
OBS_SLICES: dict[str, slice] = observation_slices(HRP2_LEGS.nj)
"""``OBS_SLICES[name]``: where each part of :data:`OBS_LAYOUT` lies in the default robot's
observation (an env's own: ``env.obs_slices``)."""
OBS_DIM = OBS_SLICES["preview_sole_headings"].stop
"""The default robot's observation size (an env's own: ``env.observation_space.shape[0]``)."""


class _ObservationIndex(NamedTuple):
    """Index arrays of the observation step of a robot of ``nj`` joints (see
    ``HRP2WalkEnv._observe``), built by :func:`_observation_index`.

    The state is read as one vector ``src`` = [qpos (nq), qvel (nv), CoM (3), left sole (3),
    right sole (3), sole quaternions (8)]; the reward compares the state and the reference in
    the packed layout [CoM (3), soles (6), base quaternion (4), joints (nj), joint rates (nj),
    base position (3), sole quaternions (8)]."""

    nj: int
    src_size: int
    """length of ``src``."""
    obs_dim: int
    n_packed: int
    """length of the packed reward vectors (24 + 2 nj)."""
    segments: np.ndarray
    """starts of the packed vector's parts: CoM, left sole, right sole, base quaternion,
    joints, rates, base position, left and right sole quaternions."""
    cur: np.ndarray
    """where the packed layout reads ``src``."""
    obs: np.ndarray
    """where the observation reads ``src`` (its other entries are overwritten)."""
    rotated: np.ndarray
    """where the first 2 + 3 N_PREVIEW rows of ``Y @ R`` go in the observation."""
    preview_joint: np.ndarray
    """where the (N_PREVIEW, nj) preview joint errors go."""
    heading: np.ndarray
    """where the preview sole headings go."""
    scalars: np.ndarray
    """where the phase (sine, cosine), the time left and the two contact flags go."""
    base_position: slice
    """the base position's part of the packed vectors."""


@functools.lru_cache(maxsize=8)
def _observation_index(nj: int) -> _ObservationIndex:
    """The :class:`_ObservationIndex` of a robot of ``nj`` joints."""
    nq, nv = 7 + nj, 6 + nj
    slices = observation_slices(nj)
    obs_dim = slices["preview_sole_headings"].stop
    qpos, qvel, com, soles = 0, nq, nq + nv, nq + nv + 3
    squat = soles + 6
    segments = np.cumsum([0, 3, 3, 3, 4, nj, nj, 3, 4])
    cur = np.r_[com:com + 3, soles:soles + 6, qpos + 3:qpos + nq, qvel + 6:qvel + nv,
                qpos:qpos + 3, squat:squat + 8]
    n_packed = 24 + 2 * nj
    assert len(cur) == n_packed and segments[-1] + 4 == n_packed
    obs = np.zeros(obs_dim, dtype=np.intp)  # entries not read from the state: computed
    obs[slices["base_height"]] = qpos + 2
    obs[slices["base_angular_velocity"]] = np.arange(qvel + 3, qvel + 6)
    obs[slices["joint_angles"]] = np.arange(qpos + 7, qpos + nq)
    obs[slices["joint_velocities"]] = np.arange(qvel + 6, qvel + nv)
    preview = slices["preview"]
    per_knot = np.arange(preview.start, preview.stop).reshape(N_PREVIEW, nj + 9)
    rotated = np.concatenate([np.arange(slices["gravity"].start, slices["gravity"].stop),
                              np.arange(slices["base_linear_velocity"].start,
                                        slices["base_linear_velocity"].stop),
                              per_knot[:, nj:].ravel()])
    headings = slices["preview_sole_headings"]
    scalars = np.r_[slices["phase"].start:slices["phase"].stop, slices["time_left"].start,
                    slices["contacts"].start:slices["contacts"].stop].astype(np.intp)
    base = slice(int(segments[6]), int(segments[7]))
    return _ObservationIndex(nj, squat + 8, obs_dim, n_packed, segments, cur, obs,
                             rotated.reshape(-1, 3), np.ascontiguousarray(per_knot[:, :nj]),
                             np.arange(headings.start, headings.stop), scalars, base)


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
    """[1/rad²], err² = Σ_j (q_j − q̂_j)² over the joints."""
    k_joint_vel: float = 0.1
    """[s²/rad²], err² = Σ_j (q̇_j − q̂̇_j)²."""
    k_com: float = 100.0
    """[1/m²], err² = ‖c − ĉ‖²."""
    k_soles: float = 40.0
    """[1/m²], err² = Σ_soles ‖p − p̂‖² (plus the orientation term below, in the same exponential)."""
    k_sole_orientation: float = 10.0
    """[1/rad²] on Σ_soles (angle of R̂ᵀ R)², the soles' orientation errors, in the ``soles``
    term: ``w_soles exp(−k_soles Σ‖p − p̂‖² − k_sole_orientation Σ θ²)`` (chosen here, as
    ``k_base_orientation``; turning walks need it, their soles' headings are part of the walk)."""
    k_base_orientation: float = 10.0
    """[1/rad²], err² = (angle of R̂ᵀ R)²."""

    TERMS = ("joint_pos", "joint_vel", "com", "soles", "base_orientation")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"reward_weights.{f.name} must be a finite number >= 0, got {value!r}")
        total = sum(getattr(self, t) for t in self.TERMS)
        if abs(total - 1.0) > 1e-9:
            raise ValueError(f"reward_weights {', '.join(self.TERMS)} must sum to 1 (so that the "
                             f"reward lies in [0, 1]), they sum to {total!r}")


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
        nj = self.joints.shape[1]
        # observation preview rows per knot: joints (nj), CoM (3), soles (6), padded with the
        # last knot so that rows k+1..k+N_PREVIEW always exist
        pre = np.concatenate([self.joints, self.com, self.soles.reshape(-1, 6)], axis=1)
        self.preview = np.vstack([pre, np.repeat(pre[-1:], N_PREVIEW, axis=0)])
        # the same, split: joint angles (n+1+N, nj) and points (n+1+N, 3, 3): CoM, soles
        self.preview_joints = np.ascontiguousarray(self.preview[:, :nj])
        self.preview_points = np.ascontiguousarray(self.preview[:, nj:]).reshape(-1, 3, 3)
        # everything the reward interpolates, in one table (one lerp per step): CoM (3), soles
        # (6), base quaternion (w, x, y, z) (4), joints (nj), joint rates (nj), base position
        # (3); the layout of the env's "current" vector (see HRP2WalkEnv._observe)
        # sole orientations (w, x, y, z) [left, right], hemisphere-continuous
        rotations = np.asarray(reference.sole_rotations, dtype=float)
        sole_quat = np.zeros((self.n + 1, 2, 4))
        for k in range(self.n + 1):
            for i in range(2):
                mujoco.mju_mat2Quat(sole_quat[k, i], rotations[k, i].ravel())
                if k and np.dot(sole_quat[k, i], sole_quat[k - 1, i]) < 0:
                    sole_quat[k, i] = -sole_quat[k, i]
        self.sole_quat = sole_quat
        # preview sole headings: the soles' x axes (world) at each knot, padded like the preview
        axes = rotations[:, :, :, 0]
        self.preview_sole_axes = np.ascontiguousarray(
            np.vstack([axes, np.repeat(axes[-1:], N_PREVIEW, axis=0)]))
        # per knot k, the rows the observation rotates into the base frame: knots k+1..k+3's
        # CoM, left and right sole (9 rows, minus the base position there), then their soles'
        # x axes (6 rows)
        self.preview_rows = np.stack(
            [np.concatenate([self.preview_points[k + 1:k + 1 + N_PREVIEW].reshape(-1, 3),
                             self.preview_sole_axes[k + 1:k + 1 + N_PREVIEW].reshape(-1, 3)])
             for k in range(self.n)])
        self.packed = np.concatenate([self.com, self.soles.reshape(-1, 6), self.quat, self.joints,
                                      self.joint_vel, self.base_pos, sole_quat.reshape(-1, 8)], axis=1)
        self.packed_diff = np.diff(self.packed, axis=0)
        self.contacts_list = self.contacts.astype(float).tolist()
        self._start_states: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.inv_dt = 1.0 / self.dt

    def start_state(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) in MuJoCo's convention of the reference at ``time`` (copies; cached)."""
        state = self._start_states.get(time)
        if state is None:
            if len(self._start_states) >= 4096:  # (arbitrary start times: keep it bounded)
                self._start_states.clear()
            sample = self.reference.at(time)
            state = self._start_states[time] = pin_to_mj(sample.q, sample.v)
        return state[0].copy(), state[1].copy()

    def index(self, time: float) -> tuple[int, float]:
        k = int(time / self.dt + 1e-9)
        k = min(max(k, 0), self.n - 1)
        return k, min(max((time - self.t[k]) / self.dt, 0.0), 1.0)

    def lerp(self, arr: np.ndarray, k: int, s: float) -> np.ndarray:
        return arr[k] + s * (arr[k + 1] - arr[k])



def _check_number(name: str, value, low: float | None = None, high: float | None = None,
                  low_open: bool = False) -> float:
    """``float(value)`` if it is a finite number in the range, else ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        bounds = (f"{'>' if low_open else '>='} {low}" if low is not None else "") + (
            f"{' and ' if low is not None else ''}<= {high}" if high is not None else "")
        raise ValueError(f"{name} must be a finite number {bounds}, got {value!r}")
    return value


def _check_int(name: str, value, low: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


_VIEW_KEYS = ("_qpos", "_qvel", "_ctrl", "_rot", "_com_row", "_sole_pos", "_sole_xmat",
              "_sole_quat_rows", "_src_parts", "_src", "_kernel_out")
"""HRP2WalkEnv attributes that are views of its MjData or scratch buffers (not pickled: rebuilt
by ``_views``)."""


class HRP2WalkEnv(gym.Env):
    """A biped's legs (torque-controlled joints) walking on flat ground in MuJoCo: by default
    HRP-2's (12 joints, 58 kg), any :class:`envs.robots.Robot` with ``robot=``.

    The robot must track a :class:`~planner.reference.WalkingReference`. By default that is the
    robot's default walk (:mod:`envs.default_reference`): for HRP-2 the shipped ADMM plan of 3
    steps of 0.40 m, ``envs/assets/default_walk.npz``, made by
    ``scripts/make_default_reference.py`` (the env only loads it); for another robot the ADMM
    plan of its default gait, planned at the first use (5-15 s) and kept in the cache. The
    reward is DeepMimic-style imitation; an inverse-dynamics expert (:meth:`expert_action`) that
    walks the reference is available for imitation learning, residual learning or as a baseline.

    ## Robots

    | id              | ``robot``          | joints | mass    | fall height | default push |
    |-----------------|--------------------|--------|---------|-------------|--------------|
    | ``HRP2Walk-v0`` | ``"hrp2_legs"``    | 12     | 58.0 kg | 0.45 m      | 50-150 N     |
    | ``TalosWalk-v0``| ``"talos_legs"``   | 12     | 48.7 kg | 0.707 m     | 42-126 N     |
    | ``G1Walk-v0``   | ``"g1_legs"``      | 12     | 33.3 kg | 0.53 m      | 29-86 N      |

    Every robot fact comes from ``robot`` (:class:`envs.robots.Robot`): the MuJoCo model
    (``robot.build_mujoco_model``; with the visual meshes only when ``render_mode`` is set:
    they carry no mass and collide with nothing), the joints and their order, the sole sites and
    geoms, the base body, the torque limits, the fall height, the identity a reference must
    record (``robot.identity()``) and the expert's Pinocchio model. The sizes below are for
    12 joints; with nj joints the action has nj entries and the observation 5 nj + 48
    (:attr:`obs_layout`, :attr:`obs_slices`).

    ## Simulation

    Physics step 2 ms (``timestep``, implicit-fast integrator); one env step is ``frame_skip``
    physics steps (default 10: a **20 ms control step**, one knot of the planner's 20 ms grid,
    so the observation's preview knots are the next control steps). The ID expert, acting once
    per env step, walks ADMM plans 20/20 with reset noise at 10, 20 and 40 ms control steps
    (``frame_skip=20``, the longest that works; at 48 ms it falls in most episodes).

    ## Episode start (reference-state initialisation)

    An episode starts at reference time ``t0`` in the reference's own state at ``t0``
    (``WalkingReference.at``: configuration and velocity), joint angles and all velocities
    perturbed by ``reset_noise_scale``, the lowest sole then put on the floor (a vertical shift
    of the base). ``t0`` is

    - ``reset(options={"start_time": t0})``: any ``0 <= t0 <= T − dt`` [s] (T the reference's
      duration, dt the control step), else ``ValueError``;
    - otherwise, with probability ``random_start`` (``True`` = 1), a control-step multiple
      ``k dt`` drawn uniformly from ``[0, T − dt]`` with ``np_random`` (DeepMimic's reference-
      state initialisation, Peng et al. 2018);
    - otherwise 0.

    ``reset`` options other than ``start_time`` raise ``ValueError``.

    ## Action space

    ``Box(-1, 1, (nj,), float32)`` (nj = 12), joints in the robot's ``joint_names`` order (for
    HRP-2: right leg hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll, then the left
    leg). ``action_mode``:

    | mode                  | meaning of ``a_j``                                                     |
    |-----------------------|------------------------------------------------------------------------|
    | ``"torque"`` (default)| torque ``τ_j = a_j · τ_max,j`` [N m], held over the control step       |
    | ``"residual"``        | ``τ_j = clip(a*_j + σ_r a_j, −1, 1) · τ_max,j``, a* the expert action, |
    |                       | σ_r = ``residual_scale`` (default 0.05: ±1 adds ±5 % of the range)    |
    | ``"pd"``              | target ``q̂_j + 0.5 a_j`` [rad] about the reference; at every physics  |
    |                       | step ``τ = τ̂ + K_p (target − q) − K_d q̇``, clipped to ``±τ_max``,    |
    |                       | ``K_p = τ_max / 0.25 rad`` [N m/rad], ``K_d = K_p / 50`` [N m s/rad]   |

    ``τ_max`` the robot's torque limits (``robot.torque_limits()``; HRP-2: (80, 200, 250, 300,
    200, 120) N m per leg); ``τ̂``, ``q̂`` the reference's torque and joint angles at the step's
    start. Actions outside [−1, 1] are clipped; a wrong shape or a
    non-finite entry raises ``ValueError``.

    ## Observation space

    ``Box(-inf, inf, (108,), float64)`` for 12 joints (5 nj + 48); "base frame" = the frame of
    the robot's ``base_body`` (HRP-2's waist). Named slices: :attr:`obs_slices` (from
    :attr:`obs_layout`; for 12 joints :data:`OBS_SLICES` and :data:`OBS_LAYOUT`), indices below
    for 12 joints.

    | index   | name                      | observation                                      | unit  |
    |---------|---------------------------|--------------------------------------------------|-------|
    | 0       | ``base_height``           | base height above the floor                      | m     |
    | 1-3     | ``gravity``               | gravity direction (unit vector), base frame      | -     |
    | 4-6     | ``base_linear_velocity``  | base linear velocity, base frame                 | m/s   |
    | 7-9     | ``base_angular_velocity`` | base angular velocity, base frame                | rad/s |
    | 10-21   | ``joint_angles``          | joint angles                                     | rad   |
    | 22-33   | ``joint_velocities``      | joint velocities                                 | rad/s |
    | 34-35   | ``phase``                 | sin(2π t/T), cos(2π t/T), t reference time       | -     |
    | 36      | ``time_left``             | T − t                                            | s     |
    | 37-38   | ``contacts``              | reference contact flags at t [left, right]       | -     |
    | 39-101  | ``preview``               | 3 next reference knots k+1..k+3 (k = ⌊t/dt_ref⌋, |       |
    |         |                           | clamped to the last), 21 values each: joint-     |       |
    |         |                           | angle error q̂_j − q_j (12) [rad]; reference CoM |       |
    |         |                           | minus base position, base frame (3) [m];         |       |
    |         |                           | reference sole positions minus base position,    |       |
    |         |                           | base frame, [left, right] (6) [m]                |       |
    | 102-107 | ``preview_sole_headings`` | the same knots' reference sole headings in the   | rad   |
    |         |                           | base frame (atan2 of the sole x axis there),     |       |
    |         |                           | [left, right] per knot                           |       |

    The current knot's joint errors, the reference joint velocities and the previous action were
    tried as extra entries: a behaviour clone from DART-noised demonstrations walked no further
    with them (2.2 s of 3.8 on average, against 2.5 s without), so they are left out.

    ## Rewards

    ``reward = Σ_i w_i exp(−k_i err_i²)`` over the terms of :class:`RewardWeights`
    (``joint_pos``, ``joint_vel``, ``com``, ``soles``, ``base_orientation``), errors against the
    reference at the current time; the ``soles`` term counts each sole's position and
    orientation error (the reference's ``sole_positions`` and ``sole_rotations``). Each weighted term is reported as ``info["reward_<term>"]``
    and their sum equals the reward; the weights are ≥ 0 and sum to 1, so it lies in [0, 1].

    ## Episode end

    Terminated when the base height drops below ``min_base_height`` (the robot's by default,
    0.694 of its half-sitting base height: HRP-2 0.45 m of 0.65 m), the base tilts more than
    ``max_tilt`` (0.6 rad) from upright, or a geom of the robot other than a sole
    (``robot.sole_geoms``) touches the floor (the legs touching each other is reported as
    ``info["leg_collision"]``, not as a fall). Truncated when less than one control step of the reference
    is left (at its end for a start on the control grid) or after ``max_episode_steps`` steps.
    Each id is registered without a ``TimeLimit``, so an episode made by ``gym.make``
    also ends at its own reference's end, whatever the reference's length. Calling :meth:`step` after a terminal step (or before :meth:`reset`)
    raises ``RuntimeError``: call :meth:`reset`.

    ## Expert

    :meth:`expert_action` (float32 (nj,), normalised like the ``"torque"`` action) is the
    inverse-dynamics QP of :class:`envs.expert.InverseDynamicsController` at the current state.
    It returns in bounded time at any state (iteration cap and time limit, slack on the stance
    rows: :class:`envs.expert.SolverSettings`), always finite and in [−1, 1]. Calling it twice
    at one state solves once. ``info`` reports the call made at the state the step started from
    (``"none"`` if there was none): see below.

    ## Robustness options (off by default, drawn with ``np_random``)

    ``domain_randomization`` (:class:`envs.robustness.DomainRandomization`): floor friction,
    link masses and CoMs, actuator strength, drawn at every reset; ``push``
    (:class:`envs.robustness.PushSettings`): random horizontal pushes on the base.
    :meth:`apply_push` pushes on demand. The defaults in absolute units are HRP-2's scaled to
    the robot (:mod:`envs.robustness`): push forces 50-150 N times the robot's mass over
    HRP-2's, CoM offsets 5 mm times its leg length over HRP-2's; forces or offsets given
    explicitly are used as given. ``domain_randomization`` and ``push_settings`` hold the
    values in use.

    ## Info

    ``time`` (reference time [s]), ``reward_<term>``, ``com_error_m``, ``sole_error_m`` (mean
    over both soles), ``sole_orientation_error_rad`` (mean over both soles), ``joint_error_rad`` (RMS), ``base_orientation_error_rad``,
    ``base_position_error_m``, ``com`` and ``com_ref`` (3,) [m, world], ``soles`` and
    ``soles_ref`` (2, 3), ``base_position`` and ``base_position_ref`` (3,), ``tilt_rad``,
    ``fell`` (bool), ``leg_collision`` (bool: one leg's geoms touch the other's; not a fall),
    ``start_time`` [s]; from :meth:`step` also ``expert_status``
    (``"optimal"``, ``"relaxed"``, ``"failed"`` or ``"none"``), ``expert_slack`` (‖s‖_∞ of the
    stance rows' slack [m/s², rad/s²], 0 if none), ``expert_iterations`` (proxsuite's inner
    iterations), ``expert_relaxed`` and ``expert_failed`` (this episode's counts),
    ``push_force`` (3,) [N, world] applied during the step; with domain randomisation
    ``floor_friction``, ``mass_scale`` (nbody,), ``com_offset_m`` (nbody, 3) and
    ``actuator_strength`` (nj,).

    ## Arguments

    ``gym.make("HRP2Walk-v0", **kwargs)`` (or ``"TalosWalk-v0"``, ``"G1Walk-v0"``: the same
    keywords) or ``HRP2WalkEnv(**kwargs)``; a value out of range raises ``ValueError`` naming
    the argument:

    | keyword                 | default      | meaning                                             |
    |-------------------------|--------------|-----------------------------------------------------|
    | ``robot``               | HRP-2's legs | a name of ``envs.robots.ROBOTS`` or a ``Robot``     |
    | ``reference``           | default walk | a ``WalkingReference``, a path to one ``.npz``, or a|
    |                         |              | folder of ``.npz`` (one drawn per reset with        |
    |                         |              | ``np_random``); checked by                          |
    |                         |              | :func:`envs.reference_checks.check_reference`       |
    |                         |              | (``ReferenceFileError`` naming the key); made for   |
    |                         |              | this robot (``robot.identity()``)                   |
    | ``frame_skip``          | 10           | physics steps per env step (integer >= 1)           |
    | ``timestep``            | 0.002        | physics step [s], in (0, 0.01]                      |
    | ``reset_noise_scale``   | 0.01         | uniform noise ±scale on joint angles [rad] and all  |
    |                         |              | velocities [rad/s, m/s] at reset (>= 0)             |
    | ``action_mode``         | ``"torque"`` | ``"torque"``, ``"residual"`` or ``"pd"``            |
    | ``residual_scale``      | 0.05         | σ_r of the residual mode, in (0, 2]                 |
    | ``random_start``        | False        | probability (or bool) of a random start time        |
    | ``reward_weights``      | defaults     | :class:`RewardWeights` or a dict of its fields      |
    | ``max_episode_steps``   | None         | truncate after this many steps (None: reference end)|
    | ``min_base_height``     | None         | termination height [m], >= 0 (None: the robot's,    |
    |                         |              | ``robot.min_base_height``; HRP-2 0.45 m)            |
    | ``max_tilt``            | 0.6          | termination tilt [rad], in (0, π]                   |
    | ``domain_randomization``| None         | None/False, True (defaults), a dict or a            |
    |                         |              | :class:`~envs.robustness.DomainRandomization`       |
    | ``push``                | None         | None/False, True (defaults), a dict or a            |
    |                         |              | :class:`~envs.robustness.PushSettings` (default     |
    |                         |              | force: 50-150 N × robot mass / HRP-2's)             |
    | ``expert_solver``       | defaults     | :class:`envs.expert.SolverSettings` or a dict       |
    | ``render_mode``         | None         | ``"rgb_array"`` (frames; any ``MUJOCO_GL`` backend) |
    |                         |              | or ``"human"`` (MuJoCo's viewer, real time; needs a |
    |                         |              | display: else the first ``render()``, called by     |
    |                         |              | ``reset()``, raises ``ViewerUnavailableError``)     |
    | ``width, height``       | 640, 480     | rgb_array image size [pixels], at most 1280 × 720   |
    | ``expert``              | ``"id"``     | ``"id"`` (the QP on the walk's plan) or ``"mpc"``   |
    |                         |              | (the same QP on a plan re-planned every 0.1 s from  |
    |                         |              | the state: :mod:`envs.mpc_expert`; its construction |
    |                         |              | plans the walk again, ~10 s a reference)            |
    | ``mpc``                 | None         | :class:`planner.mpc.MPCSettings` or a dict of its   |
    |                         |              | fields (``{"step_adjustment": True}``: a push in a  |
    |                         |              | swing moves its landing, :mod:`planner.stepping`)   |
    | ``mpc_time_limit``      | None         | a re-plan's wall-time bound [s] (None: none)        |
    | ``mpc_tracks``          | ``"plan"``   | what the QP tracks of a re-plan: ``"plan"`` (all of |
    |                         |              | it) or ``"centroidal"`` (CoM, momentum, wrenches;   |
    |                         |              | the walk's joint motion)                            |

    ## Rendering

    ``"rgb_array"`` frames (``width`` × ``height``, default 640 × 480) come from a camera that
    follows the base from a three-quarter front-left view (``CAMERA_AZIMUTH`` −135°,
    ``CAMERA_ELEVATION`` −20°, ``CAMERA_DISTANCE`` 2.2 m for HRP-2: it fills about 60 % of the
    frame height; another robot's distance and aim point scale with its leg length,
    :func:`envs.rendering.camera_scale`), with the reference's footsteps drawn on the floor as
    translucent soles of the robot's size (blue left, red right; drawn only, never simulated).
    Talos's and G1's visual meshes come from the installed example-robot-data. The first frame
    creates MuJoCo's offscreen renderer with the OpenGL backend ``MUJOCO_GL`` names (set it
    before Python starts: ``egl`` with a GPU, ``osmesa`` without one); a missing or broken
    backend raises ``RenderBackendError`` saying what to set.

    ``"human"`` opens MuJoCo's passive viewer at the first ``render()`` (never at
    construction: the env builds anywhere), with the same camera angles tracking the base and
    the same footsteps, and :meth:`step` and :meth:`reset` render: each frame is held so that
    wall time keeps up with simulated time (``dt`` [s] per frame, ``metadata["render_fps"]``
    = 1 / ``dt``; no sleep when the simulation is slower than real time). Closing the window
    stops the drawing; the env runs on. Module :mod:`envs.rendering`.

    :meth:`close` frees the renderer and the viewer; it may be called again, and an env that
    is never closed is cleaned up at exit without an error.

    ## Conventions

    ``metadata["render_fps"]`` = 1 / control step. The env pickles at any time (the renderer
    is dropped and rebuilt on demand).

    The env manages its own ``MjModel``/``MjData`` instead of subclassing Gymnasium's
    ``MujocoEnv``: the model is built in code (``robot.build_mujoco_model``: floor and
    actuators added with ``MjSpec``), which ``MujocoEnv`` (an XML path) does not take, and the
    step needs its own substep loop for the ``"pd"`` mode.
    """

    metadata = {"render_modes": ["human", "rgb_array"],
                "render_fps": 1.0 / (DEFAULT_TIMESTEP * DEFAULT_FRAME_SKIP)}

    def __init__(self, reference: WalkingReference | str | os.PathLike | None = None,
                 frame_skip: int = DEFAULT_FRAME_SKIP, timestep: float = DEFAULT_TIMESTEP,
                 reset_noise_scale: float = 0.01, action_mode: str = "torque",
                 residual_scale: float = DEFAULT_RESIDUAL_SCALE,
                 random_start: bool | float = False,
                 reward_weights: RewardWeights | dict | None = None,
                 max_episode_steps: int | None = None, min_base_height: float | None = None,
                 max_tilt: float = 0.6,
                 domain_randomization: DomainRandomization | dict | bool | None = None,
                 push: PushSettings | dict | bool | None = None,
                 expert_solver=None,
                 render_mode: str | None = None, width: int = 640, height: int = 480,
                 robot: str | Robot = HRP2_LEGS,
                 expert: str = "id", mpc=None, mpc_time_limit: float | None = None,
                 mpc_tracks: str | None = None):
        self.robot = robot = get_robot(robot)
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; expected one of {ACTION_MODES}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; expected one of "
                             f"{self.metadata['render_modes']} or None")
        self.frame_skip = _check_int("frame_skip", frame_skip)
        timestep = _check_number("timestep", timestep, 0.0, 0.01, low_open=True)
        self.reset_noise_scale = _check_number("reset_noise_scale", reset_noise_scale, 0.0)
        self.residual_scale = _check_number("residual_scale", residual_scale, 0.0, 2.0,
                                            low_open=True)
        if isinstance(random_start, (bool, np.bool_)):
            random_start = 1.0 if random_start else 0.0
        self.random_start = _check_number("random_start", random_start, 0.0, 1.0)
        self.max_episode_steps = (None if max_episode_steps is None
                                  else _check_int("max_episode_steps", max_episode_steps))
        if min_base_height is None:
            min_base_height = robot.min_base_height
        self.min_base_height = _check_number("min_base_height", min_base_height, 0.0)
        self.max_tilt = _check_number("max_tilt", max_tilt, 0.0, math.pi, low_open=True)
        if reward_weights is None:
            reward_weights = RewardWeights()
        elif isinstance(reward_weights, dict):
            known = {f.name for f in fields(RewardWeights)}
            unknown = set(reward_weights) - known
            if unknown:
                raise ValueError(f"reward_weights has unknown keys {sorted(unknown)}; known: "
                                 f"{sorted(known)}")
            reward_weights = RewardWeights(**reward_weights)
        elif not isinstance(reward_weights, RewardWeights):
            raise ValueError(f"reward_weights must be None, a dict or a RewardWeights, got "
                             f"{reward_weights!r}")
        self.reward_weights = reward_weights
        self._k_sole_orientation = float(reward_weights.k_sole_orientation)
        self._sole_quat = np.zeros((2, 4))
        # (w, k) of each reward term, in RewardWeights.TERMS order (the kernel's table)
        self._term_table = np.array([(getattr(reward_weights, t), getattr(reward_weights, "k_" + t))
                                     for t in RewardWeights.TERMS], dtype=float)
        # (the settings' robot-relative defaults, HRP-2's figures scaled, resolved for this robot)
        domain_randomization = as_settings(DomainRandomization, domain_randomization,
                                           "domain_randomization")
        self.domain_randomization = (None if domain_randomization is None
                                     else domain_randomization.for_robot(robot))
        push_settings = as_settings(PushSettings, push, "push")
        self.push_settings = None if push_settings is None else push_settings.for_robot(robot)
        self.action_mode = action_mode
        self.render_mode = render_mode

        self._identity = robot.identity()
        self._loaded: dict[str, WalkingReference] = {}
        self._reference_pool = self._resolve_reference(reference)
        self._tracks: dict[int, _Track] = {}

        self.model = robot.build_mujoco_model(timestep=timestep, meshes=render_mode is not None)
        self.data = mujoco.MjData(self.model)
        max_w, max_h = self.model.vis.global_.offwidth, self.model.vis.global_.offheight
        self.width = _check_int("width", width)
        self.height = _check_int("height", height)
        if self.width > max_w or self.height > max_h:
            raise ValueError(f"width, height = {self.width}, {self.height} exceed the offscreen "
                             f"buffer {max_w} x {max_h}")
        self.dt = self.model.opt.timestep * self.frame_skip
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.dt}
        self.tau_max = robot.torque_limits()
        self._base_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
        self._sole_sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, s)
                            for s in robot.sole_frames]
        self._floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        # the floor drawn opaque in group 0 (shown by default), whatever the robot file's default
        # geom class gives it (a generated file puts its geoms in the hidden group 3)
        self.model.geom_group[self._floor] = 0
        self.model.geom_rgba[self._floor, 3] = 1.0
        allowed = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, g)
                   for g in robot.sole_geoms]
        bad_geom = np.ones(self.model.ngeom, dtype=bool)
        bad_geom[allowed] = False
        bad_geom[self._floor] = False
        self._bad_geom_list = bad_geom.tolist()  # one of these touching the floor is a fall
        self._joint_qpos = np.array([self.model.jnt_qposadr[mujoco.mj_name2id(
            self.model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in robot.joint_names])
        assert np.array_equal(self._joint_qpos, np.arange(7, 7 + robot.nj)), "joint order"
        self._index = _observation_index(robot.nj)
        self.obs_layout = observation_layout(robot.nj)
        """This env's observation parts (:func:`observation_layout` of its robot's joints)."""
        self.obs_slices = observation_slices(robot.nj)
        """Where each part of :attr:`obs_layout` lies in this env's observation."""
        self._camera_scale = camera_scale(robot)
        self.kp = self.tau_max / 0.25
        self.kd = self.kp / 50.0
        self.pd_range = 0.5
        self._views()
        self._randomizer = ModelRandomizer(self.model, self._floor)
        self._dr_info: dict[str, Any] = {}

        self.action_space = spaces.Box(-1.0, 1.0, shape=(robot.nj,), dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self._index.obs_dim,),
                                            dtype=np.float64)

        self._renderer = None
        self._viewer = None
        self._camera = None
        self.track: _Track | None = None
        self.time = 0.0
        self.start_time = 0.0
        self._steps = 0
        self._needs_reset = True
        self._version = 0  # counts states: the expert's answer is cached per state
        self._expert_cache: tuple | None = None  # (state version, action, ExpertStatus)
        self._push_force = np.zeros(3)
        self._push_end = -math.inf
        self._next_push = math.inf
        # the expert is built now (~20 ms), so that no expert_action() call pays for it
        from envs.expert import InverseDynamicsController, SolverSettings
        if isinstance(expert_solver, dict):
            expert_solver = SolverSettings(**expert_solver)
        elif expert_solver is not None and not isinstance(expert_solver, SolverSettings):
            raise ValueError(f"expert_solver must be None, a dict or a SolverSettings, got "
                             f"{expert_solver!r}")
        if expert not in EXPERTS:
            raise ValueError(f"unknown expert {expert!r}; expected one of {EXPERTS}")
        self._expert = None
        self._mpc = None
        self._select_reference(0)
        self._expert = InverseDynamicsController(self.reference, solver=expert_solver, robot=robot)
        if expert == "mpc":
            from envs.mpc_expert import MPCExpert
            self._mpc = MPCExpert(self._expert, robot, mpc, mpc_time_limit,
                                  "plan" if mpc_tracks is None else mpc_tracks)
            self._mpc.use(self.reference)
        elif mpc is not None or mpc_time_limit is not None or mpc_tracks is not None:
            raise ValueError("mpc, mpc_time_limit and mpc_tracks are settings of expert='mpc'")

    # ------------------------------------------------------------------ references
    def _load(self, path: str | os.PathLike) -> WalkingReference:
        key = str(path)
        if key not in self._loaded:
            try:
                reference = WalkingReference.load(path, **self._identity)
            except ReferenceFileError:
                raise
            except Exception as exc:  # noqa: BLE001  (a malformed array the loader chokes on)
                raise ReferenceFileError(f"walking reference {path} is malformed: {exc}") from exc
            check_reference(reference, str(path), robot=self.robot)
            self._loaded[key] = reference
        return self._loaded[key]

    def _resolve_reference(self, reference) -> list:
        if reference is None:
            from envs.default_reference import default_reference_path
            reference = default_reference_path(self.robot)
        if isinstance(reference, WalkingReference):
            reference.check_robot(**self._identity)
            check_reference(reference, robot=self.robot)
            return [reference]
        if not isinstance(reference, (str, os.PathLike)):
            raise ValueError(f"reference must be None, a WalkingReference, a path or a folder, "
                             f"got {type(reference).__name__}")
        path = Path(reference)
        if path.is_dir():
            files = sorted(path.glob("*.npz"))
            if not files:
                raise ReferenceFileError(f"reference folder {path} holds no .npz file")
            # validate every file now, so a bad one fails at construction, not mid-training
            for f in files:
                self._load(f)
            return [str(f) for f in files]
        self._load(path)
        return [str(path)]

    def _select_reference(self, index: int) -> None:
        if index not in self._tracks:
            item = self._reference_pool[index]
            if isinstance(item, str):
                item = self._load(item)
            self._tracks[index] = _Track(item)
        self.track = self._tracks[index]
        if self._expert is not None:
            self._expert.set_reference(self.track.reference)
        if self._mpc is not None:
            self._mpc.use(self.track.reference)

    @property
    def reference(self) -> WalkingReference:
        return self.track.reference

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = {} if options is None else options
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: {list(RESET_OPTIONS)}")
        rng = self.np_random
        if len(self._reference_pool) > 1:
            self._select_reference(int(rng.integers(len(self._reference_pool))))
        m, d = self.model, self.data
        duration = self.track.duration
        last_start = duration - self.dt
        if options.get("start_time") is not None:
            start = _check_number("options['start_time']", options["start_time"], 0.0)
            if start > last_start + 1e-9:
                raise ValueError(f"options['start_time'] must be in [0, T − dt] = [0, "
                                 f"{last_start:.6g}] s for this reference, got {start!r}")
        elif self.random_start > 0 and rng.random() < self.random_start:
            start = self.dt * int(rng.integers(int(last_start / self.dt + 1e-9) + 1))
        else:
            start = 0.0
        if self.domain_randomization is not None:
            self._dr_info = self._randomizer.apply(self.domain_randomization, rng)
            mujoco.mj_setConst(m, d)
        qpos, qvel = self.track.start_state(start)
        noise = self.reset_noise_scale
        nj = self.robot.nj
        draw = rng.uniform(-noise, noise, nj + len(qvel))  # joint angles, then velocities
        qpos[7:] += draw[:nj]
        qvel += draw[nj:]
        mujoco.mj_resetData(m, d)
        self._qpos[:] = qpos
        self._qvel[:] = qvel
        mujoco.mj_kinematics(m, d)
        left, right = self._sole_pos
        self._qpos[2] -= min(left[2], right[2])  # put the lowest sole on the floor
        mujoco.mj_forward(m, d)
        self.start_time = self.time = start
        self._steps = 0
        self._needs_reset = False
        self._version += 1
        self._push_force[:] = 0.0
        self._push_end = -math.inf
        self._next_push = (start + rng.uniform(*self.push_settings.interval)
                           if self.push_settings is not None else math.inf)
        self._expert.reset()
        if self._mpc is not None:
            self._mpc.reset(start)
        obs, _, info = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _check_action(self, action) -> np.ndarray:
        action = np.array(action, dtype=np.float64)  # a copy: clipped in place below
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got shape "
                             f"{action.shape}")
        if not math.isfinite(np.add.reduce(action)):  # a NaN or an infinity makes the sum non-finite
            raise ValueError(f"action must be finite, got {action}")
        return np.minimum(np.maximum(action, -1.0, out=action), 1.0, out=action)

    def apply_push(self, force, duration: float) -> None:
        """Push the base body (at its CoM) with ``force`` (3,) [N, world frame] for ``duration``
        [s] from now (rounded to whole control steps), replacing any push in progress."""
        force = np.asarray(force, dtype=float)
        if force.shape != (3,) or not np.all(np.isfinite(force)):
            raise ValueError(f"force must be a finite (3,) vector [N], got {force!r}")
        duration = _check_number("duration", duration, 0.0, low_open=True)
        self._push_force[:] = force
        self._push_end = self.time + duration

    def _update_push(self) -> None:
        settings = self.push_settings
        if settings is not None and self.time >= self._next_push - 1e-9:
            rng = self.np_random
            magnitude = rng.uniform(*settings.force)
            angle = rng.uniform(0.0, 2.0 * math.pi)
            self.apply_push((magnitude * math.cos(angle), magnitude * math.sin(angle), 0.0),
                            settings.duration)
            self._next_push += rng.uniform(*settings.interval)
        if self.time >= self._push_end - 1e-9:
            self._push_force[:] = 0.0
        self.data.xfrc_applied[self._base_id, :3] = self._push_force

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("step() called after the episode ended (terminated or truncated) "
                               "or before the first reset(); call reset() first")
        action = self._check_action(action)
        m, d = self.model, self.data
        cache = self._expert_cache
        status = cache[2] if cache is not None and cache[0] == self._version else None
        if self.push_settings is not None or self._push_end > -math.inf:
            self._update_push()
        if self.action_mode == "pd":
            k, s = self.track.index(self.time)
            target = self.track.lerp(self.track.joints, k, s) + self.pd_range * action
            tau_ff = self.reference.tau[k]
            lo, hi = -self.tau_max, self.tau_max
            for _ in range(self.frame_skip):
                tau = tau_ff + self.kp * (target - d.qpos[7:]) - self.kd * d.qvel[6:]
                d.ctrl[:] = np.clip(tau, lo, hi)
                mujoco.mj_step(m, d)
        else:
            if self.action_mode == "residual":
                action = np.clip(self.expert_action() + self.residual_scale * action, -1.0, 1.0)
                status = self._expert_cache[2]
            np.multiply(action, self.tau_max, out=self._ctrl)
            mujoco.mj_step(m, d, nstep=self.frame_skip)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        self._steps += 1
        self._version += 1
        self.time = self.start_time + self._steps * self.dt
        obs, reward, info = self._observe()
        counts = self._expert.counts
        info["expert_status"] = "none" if status is None else status.status
        info["expert_slack"] = 0.0 if status is None else status.slack
        info["expert_iterations"] = 0 if status is None else status.iterations
        info["expert_relaxed"] = counts["relaxed"]
        info["expert_failed"] = counts["failed"]
        info["push_force"] = self._push_force.copy()
        if self._mpc is not None:
            info["mpc_status"] = self._mpc.last_status
            info["mpc_replans"] = self._mpc.counts["replanned"]
        terminated = info["fell"]
        truncated = (self.track.duration - self.time < self.dt - 1e-9) or (
            self.max_episode_steps is not None and self._steps >= self.max_episode_steps)
        if terminated or truncated:
            self._needs_reset = True
        if self.render_mode == "human":
            self.render()
        return obs, reward, bool(terminated), bool(truncated), info

    # ------------------------------------------------------------------ expert
    @property
    def expert(self):
        """The :class:`envs.expert.InverseDynamicsController` for the current reference."""
        return self._expert

    def expert_action(self) -> np.ndarray:
        """(nj,) the expert's normalised torque action for the current state (float32, in
        [−1, 1], finite); computed once per state (a second call returns a copy)."""
        cache = self._expert_cache
        if cache is None or cache[0] != self._version:
            if self._mpc is not None:  # a re-plan from this state when one is due
                q, v = mj_to_pin(self.data.qpos, self.data.qvel)
                self._mpc.update(q, v, self.time)
            action = self._expert.action(self.data.qpos, self.data.qvel, self.time)
            cache = self._expert_cache = (self._version, action.astype(np.float32),
                                          self._expert.last_status)
        return cache[1].copy()

    # ------------------------------------------------------------------ observation
    def _views(self) -> None:
        """Numpy views of the MjData buffers read every step (each attribute access of MjData
        builds a new array object: ~0.2 µs apiece, ~20 of them a step), and the buffers the
        observation step fills in place."""
        d = self.data
        self._qpos, self._qvel, self._ctrl = d.qpos, d.qvel, d.ctrl
        self._rot = d.xmat[self._base_id].reshape(3, 3)
        self._com_row = d.subtree_com[self._base_id]
        left, right = self._sole_sites
        m = self.model
        # a sole site turned with its body (MuJoCo's "same frame" flag, as in the shipped
        # model) has its body's orientation: its quaternion is then the body's xquat, computed
        # by mj_kinematics; otherwise it is recovered from the site's rotation matrix
        same = (int(mujoco.mjtSameFrame.mjSAMEFRAME_BODY), int(mujoco.mjtSameFrame.mjSAMEFRAME_BODYROT))
        if all(int(m.site_sameframe[site]) in same for site in self._sole_sites):
            self._sole_xmat = ()
            quats = (d.xquat[m.site_bodyid[left]], d.xquat[m.site_bodyid[right]])
        else:
            self._sole_xmat = (d.site_xmat[left], d.site_xmat[right])
            quats = (self._sole_quat[0], self._sole_quat[1])
        self._sole_quat_rows = (self._sole_quat[0], self._sole_quat[1])
        self._sole_pos = (d.site_xpos[left], d.site_xpos[right])
        self._src_parts = (d.qpos, d.qvel, self._com_row, *self._sole_pos, *quats)
        self._src = np.empty(self._index.src_size)
        # the kernel's scalar outputs (rewards, errors, tilt), read back as a list each step
        self._kernel_out = np.empty(N_KERNEL_OUT)

    def _observe(self) -> tuple[np.ndarray, float, dict[str, Any]]:
        """Observation, reward and info of the current state: one reference lookup, one read of
        the state, then one call of the compiled kernel (:func:`envs._observation_kernel.observe`:
        the reward errors of all parts from one pass over the packed vectors, every base-frame
        quantity from one product with the base rotation)."""
        tr, t = self.track, self.time
        k = kc = int(t * tr.inv_dt + 1e-9)  # (t >= 0)
        if k > tr.n - 1:
            k = tr.n - 1
            kc = min(kc, tr.n)
        s = min(max((t - tr.t[k]) * tr.inv_dt, 0.0), 1.0)
        # the state, read once: src (see _gather_indices)
        for quat, xmat in zip(self._sole_quat_rows, self._sole_xmat):
            mujoco.mju_mat2Quat(quat, xmat)
        src = np.concatenate(self._src_parts, out=self._src)
        ix = self._index
        obs, cur, ref = np.empty(ix.obs_dim), np.empty(ix.n_packed), np.empty(ix.n_packed)
        contact_left, contact_right = tr.contacts_list[kc]
        out = self._kernel_out
        observe_kernel(src, ix.cur, ix.obs, ix.segments, ix.rotated, ix.preview_joint,
                       ix.heading, ix.scalars, tr.packed[k], tr.packed_diff[k], s, self._rot,
                       tr.preview_rows[k], tr.preview_joints[k + 1:k + 1 + N_PREVIEW], t,
                       tr.duration, contact_left, contact_right, self._term_table,
                       self._k_sole_orientation, obs, cur, ref, out)
        (r0, r1, r2, r3, r4, com2, left2, right2, joint2, base2, angle, left_angle, right_angle,
         tilt) = out.tolist()
        z = float(src[2])
        info: dict[str, Any] = {
            "time": t, "start_time": self.start_time,
            "reward_joint_pos": r0, "reward_joint_vel": r1, "reward_com": r2, "reward_soles": r3,
            "reward_base_orientation": r4,
            "com_error_m": math.sqrt(com2),
            "sole_error_m": 0.5 * (math.sqrt(left2) + math.sqrt(right2)),
            "sole_orientation_error_rad": 0.5 * (left_angle + right_angle),
            "joint_error_rad": math.sqrt(joint2 / ix.nj), "base_orientation_error_rad": angle,
            "base_position_error_m": math.sqrt(base2),
            "com": cur[0:3], "com_ref": ref[0:3], "soles": cur[3:9].reshape(2, 3),
            "soles_ref": ref[3:9].reshape(2, 3), "base_position": cur[ix.base_position],
            "base_position_ref": ref[ix.base_position], "tilt_rad": tilt,
        }
        bad_floor_contact, legs_touch = self._contacts()
        info["fell"] = bool(z < self.min_base_height or tilt > self.max_tilt or bad_floor_contact)
        info["leg_collision"] = legs_touch
        if self._dr_info:  # (copies: infos must not share objects)
            info.update({key: (value.copy() if isinstance(value, np.ndarray) else value)
                         for key, value in self._dr_info.items()})
        return obs, r0 + r1 + r2 + r3 + r4, info

    def _contacts(self) -> tuple[bool, bool]:
        """(whether a geom other than a sole touches the floor, whether the legs touch each
        other). The robot's geoms collide with the floor and one leg's with the other's
        (``envs.robot.LEG_GEOMS``): a contact without the floor is between the legs."""
        n = self.data.ncon
        if n == 0:
            return False, False
        bad, floor = self._bad_geom_list, self._floor
        fall = legs = False
        for g1, g2 in self.data.contact.geom[:n].tolist():
            if g1 == floor:
                fall = fall or bad[g2]
            elif g2 == floor:
                fall = fall or bad[g1]
            else:
                legs = True
        return fall, legs

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_renderer"] = state["_viewer"] = state["_camera"] = None  # rebuilt on demand
        for key in _VIEW_KEYS:  # views of self.data and of buffers: rebuilt
            del state[key]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()

    # ------------------------------------------------------------------ rendering
    def _tracking_camera(self) -> mujoco.MjvCamera:
        """The offscreen frames' camera, aimed at the base as it is now
        (:func:`envs.rendering.tracking_camera`)."""
        self._camera = tracking_camera(self._camera, self.data, self._base_id, self._camera_scale)
        return self._camera

    def render(self):
        """``"rgb_array"``: the current frame, (height, width, 3) uint8; the first call creates
        the offscreen renderer (:class:`~envs.rendering.RenderBackendError` if ``MUJOCO_GL``'s
        backend cannot). ``"human"``: shows the current state in MuJoCo's viewer, opened by the
        first call (:class:`~envs.rendering.ViewerUnavailableError` without a display), and
        sleeps to keep real time (one control step per call); returns None. Without a render
        mode: warns and returns None."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to the env")
            return None
        reference = self.reference
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = make_renderer(self.model, self.width, self.height)
            self._renderer.update_scene(self.data, camera=self._tracking_camera())
            draw_footsteps(self._renderer.scene, reference.footsteps, reference.footstep_yaws,
                           self.robot.sole_half_size)
            return self._renderer.render()
        if self._viewer is None:
            self._viewer = HumanViewer(self.model, self.data, self._base_id, self.dt,
                                       self._camera_scale, self.robot.sole_half_size)
        self._viewer.show(reference.footsteps, reference.footstep_yaws)
        return None

    def close(self):
        """Free the renderer and close the viewer; safe to call again, and a later
        :meth:`render` opens them anew."""
        renderer, self._renderer = getattr(self, "_renderer", None), None
        viewer, self._viewer = getattr(self, "_viewer", None), None
        if renderer is not None:
            renderer.close()
        if viewer is not None:
            viewer.close()

    def __del__(self):
        # an env dropped without close() frees its GL context here (and at interpreter exit,
        # envs.rendering closes what is still open before the GL modules are torn down)
        try:
            self.close()
        except Exception:  # noqa: BLE001  (a finaliser must not raise)
            pass


__all__ = ["HRP2WalkEnv", "RewardWeights", "N_PREVIEW", "ACTION_MODES", "OBS_LAYOUT",
           "OBS_SLICES", "OBS_DIM", "observation_layout", "observation_slices",
           "DEFAULT_RESIDUAL_SCALE", "ViewerUnavailableError", "RenderBackendError"]
