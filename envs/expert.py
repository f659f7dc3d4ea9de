"""Inverse-dynamics (ID) expert: tracks a :class:`~planner.reference.WalkingReference` in MuJoCo.

Each call reads the simulator state, converts it to Pinocchio's convention
(:func:`envs.robot.mj_to_pin`) and solves one small QP

    min_{a, f}   ‖W_q (a − a*)‖² + w_com ‖J_c a + J̇_c v − c̈*‖² + w_sw Σ_swing ‖J_s a + J̇_s v − ẍ*_s‖²
                 + w_f ‖f − f_ref‖² + w_τ ‖τ(a, f) − τ_ref‖²
    s.t.         M_b a + h_b = Σ_i J_{i,b}ᵀ f_i                  (floating-base rows, 6)
                 J_i a + J̇_i v = −K_c J_i v                       (each stance sole, 6)
                 f_i = 0                                          (each swinging sole, 6)
                 A_cone (R_iᵀ f_i) ∈ [lb, ub]                     (friction pyramid + CoP + yaw, 17 rows each)
                 −τ_max ≤ τ(a, f) = M_j a + h_j − Σ_i J_{i,j}ᵀ f_i ≤ τ_max

with variables a ∈ R^nv (generalised acceleration; nv = 6 + nj, 18 for 12 leg joints) and
f = [f_left; f_right] ∈ R¹² (contact wrenches [force; torque] at the sole origins,
world-aligned axes, the reference's convention); the torques τ are eliminated.

The robot (``robot=``, an :class:`envs.robots.Robot`, HRP-2's legs by default) gives the model,
the sole frames and their size (the CoP box), the torque limits τ_max and the scale of the two
weights in force units (:meth:`ExpertGains.for_robot`); every size of the QP follows from its
nv (:class:`envs._expert_kernels.KKTLayout`).

Rotated soles (turning walks, issue 8): R_i is sole i's orientation at the current state
(forward kinematics of the measured q), so its cone, CoP box and yaw-torque rows are those of
the sole as it stands, turned or not (``A_cone diag(R_iᵀ, R_iᵀ)`` = the rows of
``crocoddyl.WrenchCone(R_i, ...)``); the stance rows are 6-D in LOCAL_WORLD_ALIGNED, so they
hold the sole's heading as well as its position; a swinging sole's orientation target is the
plan's FK(q_ref), which turns with the walk.

Desired quantities = the reference's feed-forward + PD feedback, all taken from the **planned
motion itself** (q, v and a_k = (v_{k+1} − v_k)/dt of the reference), so that the tasks agree
with each other when the robot is on the plan:

- a* = a_k + K_p ⊖(q_ref, q) + K_d (v_ref − v) (⊖ = ``pin.difference``);
- c̈* = c̈_ref + K_p,com (c_ref − c) + K_d,com (ċ_ref − ċ), with ċ_ref = J_c(q_ref) v_ref and
  c̈_ref = (ċ_{k+1} − ċ_k)/dt;
- ẍ*_s for a swinging sole: the planned sole's acceleration J_s a_k + J̇_s v_k at the knot plus a
  pose PD towards the planned sole placement FK(q_ref) (position and orientation) and velocity.

  The swing task used to servo the *nominal gait* arc (``sole_positions``) with no feed-forward
  acceleration: the plan's swing foot does not follow that arc exactly (the whole-body OCP
  only approximately tracks it), so after every lift-off the QP traded stance-foot force for
  swing-foot tracking, braking the body by ~50 N for ~0.15 s: 3 cm CoM lag in every single
  support (1.7-1.9 cm CoM RMS). With plan-consistent swing targets the RMS is 0.3-0.5 cm at a
  10 ms control step.

Gains: K_p,joint = 200 /s² and w_com = 30 (were 400 and 10). The torques are held over the
control step; with the stiffer posture servo the error grew quickly with the step (CoM RMS
1.2 cm at 20 ms, some falls at 30 ms). With these the CoM RMS stays <= ~0.5 cm up to a 40 ms
step (most episodes fall at 48 ms).

Stance/swing comes from the reference's contact flags at the current time. The sizes never
change (both soles always have wrench variables; a swinging one's are fixed to zero).

Solving: the equality-constrained QP is solved first by one dense KKT solve (LAPACK). That is
the QP's exact optimum whenever it satisfies the inequalities (convex problem), which is the
case at almost every step of a walk (the planned wrenches are well inside their cones). Only
otherwise (10-20 % of the steps at a 40 ms control step, mostly around touch-down, often with
many cone rows active at once) the full QP is solved with ``proxsuite.proxqp.dense``,
warm-started from the KKT solution (its sizes never change, so contact switches change only
its data; a fresh proxsuite object per solve, ~10 µs, keeps each result a function of the state
alone). A primal-dual active-set loop on the KKT system was tried instead and settled only ~40 %
of those steps (degenerate cone rows).

Bounded time, any state (issue 9). Away from the plan (a learner's or a noisy action) the stance
rows ``J_i a + J̇_i v = −K_c J_i v`` can be incompatible with the friction cones and the torque
limits: the hard QP is then infeasible, and proxsuite used to iterate for minutes
(12.9 million iterations, 187 s for one call) before returning a garbage iterate. So

- the full QP is first tried as it is (the **hard QP**, proxsuite's default settings, warm
  start from the KKT solution), under a cap of ``max_iter_hard`` outer iterations and half the
  time limit. On the plan it always solves (``"optimal"``);
- if it does not (declared infeasible, capped or late), a **soft QP** carries a slack
  ``s_i ∈ R⁶`` on each stance sole's rows, ``J_i a + J̇_i v + K_c J_i v = s_i``, weighted
  ``w_slack ‖s‖²`` (:class:`SolverSettings`). It is always feasible: ``f = 0`` satisfies the
  cones, and for any torques in the limits the floating-base rows give an acceleration (forward
  dynamics). These are the only rows that can become infeasible (swinging soles' ``f_i = 0``
  and the floating-base rows always hold together with some ``a``). On 228 such off-plan
  problems proxsuite's default BCL penalty update left 25 % (weight 10⁴) to 74 % (10⁶) unsolved
  within 60 outer iterations, some wrongly declared infeasible; so the soft QP uses the plain
  update (``bcl_update=False``), a looser tolerance (``eps_abs_soft``), a weight of 10⁴ and
  resumes after an infeasibility verdict too, which settles > 99 % of them;
- proxsuite has no time limit of its own: it is run in chunks of ``chunk_iter`` outer
  iterations, each resumed from the previous iterate, and stops when solved, at the cap
  (``max_iter_hard`` + ``max_iter`` outer iterations, each of at most ``max_iter_in`` inner
  ones) or once ``time_limit`` is spent;
- the result is always **finite torques inside the limits**: the iterate's torques clipped to
  ``±τ_max``, or the reference torques if the iterate is not finite.

Each call's outcome is :attr:`InverseDynamicsController.last_status`
(:class:`ExpertStatus`): ``"optimal"`` (the KKT shortcut, the hard QP, or the soft QP with a
slack below ``slack_tolerance``), ``"relaxed"`` (the soft QP solved, but only by using the slack:
the stance soles are allowed to accelerate) or ``"failed"`` (the soft QP stopped at the cap or
the time limit: its last iterate is used). Driven by the expert's action plus noise of std 1,
or by uniform random actions (20 episodes each, ``scripts/bench_expert.py``), ~25 % of the
calls are optimal, ~75 % relaxed and < 1 % failed, the worst call 11 ms. :attr:`InverseDynamicsController.counts` counts each status
since :meth:`~InverseDynamicsController.reset` (the env resets it every episode).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import tempfile
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from envs._proxsuite import proxsuite
from scipy.linalg import lapack

from envs._expert_kernels import (assemble_kkt, feasible, interpolate_configuration,
                                  joint_torques, kkt_layout, mujoco_to_pinocchio)
from envs.robots import HRP2_LEGS, Robot, get_robot
from planner.reference import WalkingReference

_BIG = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
_MAX_ITER = proxsuite.proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED
_GUESS = proxsuite.proxqp.InitialGuess


def _csr(G: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row pointers, column indices, values) of the dense matrix ``G``'s nonzero entries."""
    rows, cols = np.nonzero(G)
    ptr = np.searchsorted(rows, np.arange(G.shape[0] + 1)).astype(np.int64)
    return ptr, cols.astype(np.int64), G[rows, cols].copy()


def wrench_cone(mu: float, half_size: tuple[float, float] = HRP2_LEGS.sole_half_size
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(17, 6) linearised friction pyramid (4 facets) + CoP box + yaw-torque limits, A w in [lb, ub].

    ``w`` = [force; torque] in the sole frame; ``half_size`` [m] the sole's half length and half
    width (default: the default robot's). Same rows as ``crocoddyl.WrenchCone(np.eye(3), mu,
    [2 lx, 2 ly], 4, True)``, built here to avoid the dependency.
    """
    lx, ly = half_size
    m = mu / np.sqrt(2.0)  # inner approximation of the cone
    rows = [
        [1, 0, -m, 0, 0, 0], [-1, 0, -m, 0, 0, 0], [0, 1, -m, 0, 0, 0], [0, -1, -m, 0, 0, 0],
        [0, 0, 1, 0, 0, 0],  # f_z >= 0
        [0, 0, -ly, 1, 0, 0], [0, 0, -ly, -1, 0, 0],  # CoP in y: |tau_x| <= ly f_z
        [0, 0, -lx, 0, 1, 0], [0, 0, -lx, 0, -1, 0],  # CoP in x: |tau_y| <= lx f_z
    ]
    mu_t = -m * (lx + ly)
    for sx, sy, sz in [(1, 1, -1), (1, -1, -1), (-1, 1, -1), (-1, -1, -1),
                       (1, 1, 1), (1, -1, 1), (-1, 1, 1), (-1, -1, 1)]:
        # yaw-torque bounds (Caron et al. 2015)
        rows.append([sx * ly, sy * lx, mu_t, sz * sx * m, sz * sy * m, sz])
    a = np.array(rows, dtype=float)
    lb = np.full(17, -_BIG)
    ub = np.zeros(17)
    lb[4], ub[4] = 0.0, _BIG
    return a, lb, ub


@functools.lru_cache(maxsize=16)
def _size_ratios(robot: Robot) -> tuple[float, float]:
    """(m_HRP-2 / m, m_HRP-2 l_HRP-2 / (m l)) for ``robot`` of mass m and leg length l: how its
    forces (∝ m g) and joint torques (∝ m g l) compare with HRP-2's, inverted."""
    mass = HRP2_LEGS.mass() / robot.mass()
    return mass, mass * (HRP2_LEGS.leg_length() / robot.leg_length())


@dataclass
class ExpertGains:
    """Gains and weights of the ID expert (SI units; K_d = 2 √K_p), tuned on HRP-2.

    The stiffnesses [1/s²] and the weights of the acceleration tasks (posture, CoM, swing
    [(m/s²)⁻², (rad/s²)⁻²]) do not depend on the robot's size. ``w_wrench`` [N⁻²] and
    ``w_torque`` [(N m)⁻²] weigh quantities that scale with it: :meth:`for_robot` scales them so
    that those terms weigh the same against the acceleration tasks on any robot (the
    controller's default; on HRP-2 it changes nothing).
    """

    kp_joint: float = 200.0
    """Joint configuration stiffness [1/s²]."""
    kp_base: float = 100.0
    """Base pose stiffness [1/s²] (position and orientation)."""
    kp_com: float = 100.0
    """CoM stiffness [1/s²]."""
    kp_swing: float = 400.0
    """Swinging-sole placement stiffness [1/s²]."""
    kd_contact: float = 20.0
    """Stance-sole velocity damping in the contact constraint [1/s]."""
    w_joint: float = 1.0
    w_base: float = 1.0
    w_com: float = 30.0
    w_swing: float = 10.0
    w_wrench: float = 1e-4
    w_torque: float = 1e-5
    friction: float = 0.7
    """Friction coefficient of the pyramids (the floor's is 1.0)."""

    def for_robot(self, robot: str | Robot) -> "ExpertGains":
        """These gains, given for HRP-2, for ``robot`` (a name or a :class:`~envs.robots.Robot`)
        of mass m and leg length l: ``w_wrench`` times (m_HRP-2 / m)² (contact wrenches scale
        with m g) and ``w_torque`` times (m_HRP-2 l_HRP-2 / (m l))² (joint torques with m g l);
        the rest unchanged. Exactly these gains for HRP-2 (both ratios are 1)."""
        mass, torque = _size_ratios(get_robot(robot))
        return dataclasses.replace(self, w_wrench=self.w_wrench * mass ** 2,
                                   w_torque=self.w_torque * torque ** 2)


@dataclass(frozen=True)
class SolverSettings:
    """Bounds on the expert's QP solve (issue 9: every call returns in bounded time)."""

    max_iter_hard: int = 20
    """Cap on proxsuite's outer (proximal) iterations for the hard QP (no slack), tried first."""
    max_iter: int = 100
    """Cap on proxsuite's outer iterations for the soft QP (slack on the stance rows)."""
    max_iter_in: int = 20
    """Cap on proxsuite's inner iterations per outer iteration: at most
    ``(max_iter_hard + max_iter) · max_iter_in`` inner iterations per call."""
    chunk_iter: int = 5
    """Outer iterations per proxsuite call between two checks of the time limit."""
    time_limit: float = 0.010
    """[s] no further chunk is started once this much time has been spent in the call (half of
    it for the hard QP). A call this limit cuts short depends on the machine's speed (it is
    then usually ``"failed"``); all others depend on the state only."""
    eps_abs: float = 1e-6
    """proxsuite's absolute tolerance on the primal and dual residuals, hard QP."""
    eps_abs_soft: float = 1e-4
    """The same for the soft QP (rows and costs of ~10³: 10⁻⁷ relative)."""
    w_slack: float = 1e4
    """Weight of ``‖s‖²``, the stance rows' slack [(m/s²)⁻², (rad/s²)⁻²]: ~300 × the CoM
    task. Higher weights make proxsuite settle fewer of the soft QPs (10⁶: ~30 %)."""
    slack_tolerance: float = 1e-3
    """[m/s², rad/s²] a solved soft QP whose slack ``‖s‖_∞`` exceeds this is ``"relaxed"``."""

    def __post_init__(self) -> None:
        for name in ("max_iter_hard", "max_iter", "max_iter_in", "chunk_iter"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"SolverSettings.{name} must be a positive integer, got {value!r}")
        for name in ("time_limit", "eps_abs", "eps_abs_soft", "w_slack", "slack_tolerance"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"SolverSettings.{name} must be a positive finite number, "
                                 f"got {value!r}")


EXPERT_STATUSES = ("optimal", "relaxed", "failed")


class ExpertStatus(NamedTuple):
    """What one expert call did (see the module docstring)."""

    status: str
    """``"optimal"``, ``"relaxed"`` or ``"failed"``."""
    slack: float
    """``‖s‖_∞`` of the stance rows' slack [m/s², rad/s²] (0 on the KKT shortcut)."""
    outer_iterations: int
    """proxsuite's outer (proximal) iterations, both QPs (0 on the KKT shortcut); at most
    ``max_iter_hard + max_iter``."""
    iterations: int
    """proxsuite's inner iterations, both QPs; at most ``max_iter_in`` per outer one."""
    qp: bool
    """Whether the inequality-constrained QP was solved (False: the KKT shortcut)."""


_KKT_STATUS = ExpertStatus("optimal", 0.0, 0, 0, False)


class InverseDynamicsController:
    """Whole-body inverse-dynamics QP controller tracking a walking reference.

    Args:
        reference: the walk to track.
        gains: :class:`ExpertGains` (default: ``ExpertGains().for_robot(robot)``; given ones are
            used as they are).
        model: Pinocchio model of the robot (default: ``robot.pinocchio_model()``).
        solver: :class:`SolverSettings` (the QP's iteration cap, time limit and slack weight).
        robot: the robot (a name or an :class:`envs.robots.Robot`; default HRP-2's legs): its
            sole frames and sole size, torque limits and default model and gains.

    Call :meth:`torques` (``[N m]``) or :meth:`action` (normalised by the torque limits, in
    [-1, 1]) with MuJoCo's ``qpos``, ``qvel`` and the reference time ``t`` [s]; both always
    return finite values inside the limits. ``last_status`` is the last call's
    :class:`ExpertStatus`, ``counts`` the number of calls of each status since :meth:`reset`.
    ``qp_calls`` counts (since construction) the calls whose equality-only optimum violated an
    inequality (solved by proxsuite), ``failures`` those where proxsuite stopped at its cap.

    Pickles (the Pinocchio model travels in Pinocchio's text form: its binary form does not
    round-trip a model built from MJCF), and the copy continues exactly like the original.
    """

    def __init__(self, reference: WalkingReference, gains: ExpertGains | None = None,
                 model: pin.Model | None = None, solver: SolverSettings | None = None,
                 robot: str | Robot = HRP2_LEGS):
        self.robot = robot = get_robot(robot)
        self.model = model if model is not None else robot.pinocchio_model()
        self.data = self.model.createData()
        self.gains = g = gains or ExpertGains().for_robot(robot)
        self.solver = solver or SolverSettings()
        self.tau_max = robot.torque_limits()
        self.sole_ids = [self.model.getFrameId(name) for name in robot.sole_frames]
        nv = self.model.nv
        if nv != robot.nv:
            raise ValueError(f"the expert's model must have nv = {robot.nv} (a free flyer and "
                             f"{robot.nj} joints, {robot.name}), got {nv}")
        self.nv, self.nj = nv, nv - 6
        self._layout = L = kkt_layout(nv)
        self.n = n = nv + 12
        self.n_eq = 6 + 12
        self.cone_a, self.cone_lb, self.cone_ub = wrench_cone(g.friction, robot.sole_half_size)
        self._nc = nc = self.cone_a.shape[0]
        self.n_in = 2 * nc + self.nj
        self.failures = 0
        self.qp_calls = 0
        self.last_solution = None
        self.last_status: ExpertStatus | None = None
        self.counts = dict.fromkeys(EXPERT_STATUSES, 0)
        self._zeros = np.zeros(nv)
        kp = np.full(nv, g.kp_joint)
        kp[:6] = g.kp_base
        self._kp, self._kd = kp, 2.0 * np.sqrt(kp)
        self._kd_com = 2.0 * np.sqrt(g.kp_com)
        self._kd_swing = 2.0 * np.sqrt(g.kp_swing)
        w = np.full(nv, g.w_joint)
        w[:6] = g.w_base

        # weighted task stack S x ≈ r: H = SᵀS, g = −Sᵀr (rows: posture, wrench, CoM, swing L,
        # swing R, torque)
        # (the row layout is envs._expert_kernels.KKTLayout's: row_com, row_swing, row_tau, n_r)
        self._r_sw = [slice(L.row_swing, L.row_swing + 6), slice(L.row_swing + 6, L.row_tau)]
        self._S = np.zeros((L.n_r, n))
        self._sw_post = np.sqrt(w)
        self._S[:nv, :nv] = np.diag(self._sw_post)
        self._S[nv:nv + 12, nv:] = np.sqrt(g.w_wrench) * np.eye(12)
        # those rows are S[:n_diag] = diag(d): SᵀS = diag(d²) + UᵀU, U the other rows
        self._d = np.concatenate([self._sw_post, np.full(12, np.sqrt(g.w_wrench))])
        self._d2 = self._d * self._d
        self._s_com = np.sqrt(g.w_com)
        self._s_sw = np.sqrt(g.w_swing)
        self._s_tau = np.sqrt(g.w_torque)

        # KKT system [H Aᵀ; A 0] [x; y] = [−g; b]
        self._K = np.zeros((n + self.n_eq, n + self.n_eq))
        self._rhs = np.zeros(n + self.n_eq)
        self._C = np.zeros((self.n_in, n))
        self._l = np.zeros(self.n_in)
        self._u = np.zeros(self.n_in)
        self._jac_f = np.zeros((12, nv))
        self._T = np.zeros((self.nj, n))
        self._A_swing = np.zeros((2, 6, n))
        for i in range(2):
            self._A_swing[i, :, nv + 6 * i:nv + 6 * i + 6] = np.eye(6)
        self._sole_placements = np.tile(np.eye(4), (2, 1, 1))  # the soles' poses at the state
        self._drift = np.zeros((2, 6))  # their classical accelerations at a = 0 (J̇ v)
        self._log = np.zeros((2, 3))  # a swinging sole's orientation error log(R_ref Rᵀ)
        self._mode = None  # the contact flags for which the constant rows of S and A are set
        # the cone rows signed so that each is violated where it is > 0 (each row of the
        # wrench cone has one finite bound, 0: ub = 0, or lb = 0 for f_z >= 0)
        upper = (self.cone_ub == 0.0) & (self.cone_lb == -_BIG)
        lower = (self.cone_lb == 0.0) & (self.cone_ub == _BIG)
        assert np.all(upper | lower), "each wrench-cone row has one bound, 0"
        self._cone_signed_t = np.ascontiguousarray((self.cone_a * np.where(upper, 1.0, -1.0)[:, None]).T)
        self._s_wr = np.sqrt(g.w_wrench)
        # the full QP's variables are [a; f; s], s (12,) the stance rows' slack
        self.n_soft = n + 12
        self._H_soft = np.zeros((self.n_soft, self.n_soft))
        self._H_soft[n:, n:] = self.solver.w_slack * np.eye(12)
        self._g_soft = np.zeros(self.n_soft)
        self._A_soft = np.zeros((self.n_eq, self.n_soft))
        self._C_soft = np.zeros((self.n_in, self.n_soft))
        self._x0_soft = np.zeros(self.n_soft)
        self._z0 = np.zeros(self.n_in)
        self._qp = None
        self._views()
        self._rhs_maps = {mode: self._rhs_map(mode) for mode in
                          ((True, True), (True, False), (False, True), (False, False))}
        self._rhs_csr = {mode: (w, *_csr(G)) for mode, (w, G) in self._rhs_maps.items()}
        self._z = np.zeros(L.nz)
        self._tables: dict[int, tuple] = {}
        self.set_reference(reference)

    def _rhs_map(self, contacts) -> tuple[np.ndarray, np.ndarray]:
        """(w, G) with [r; b] = w ⊙ ρ − G z for the contact flags: ρ the reference part (per
        knot, interpolated: ``_rb_table``), z the state part (see the Z_* offsets), r the
        weighted task targets (rows of S) and b the equality right-hand sides. Row by row:

        - posture: r = √w_q (a_k + K_d v_ref − (K_d v − K_p ⊖(q_ref, q)));
        - wrench: r = √w_f f_ref;
        - CoM: r = √w_com (c̈_k + K_p c_ref + K_d ċ_ref − (K_p c + K_d J_c v + J̇_c v));
        - swinging sole i: r = √w_sw (ẍ_ref + K_d ẋ_ref + K_p [p_ref; 0]
          − (K_d J_i v + K_p [p; −log(R_ref Rᵀ)] + J̇_i v)), zero for a stance sole;
        - torque: r = √w_τ (τ_ref − h_j);
        - b: −h_b (floating base), −(J̇_i v + K_c J_i v) (stance sole i), 0 (swinging).
        """
        g, nv, nj, L = self.gains, self.nv, self.nj, self._layout
        w = np.zeros(L.n_rb)
        G = np.zeros((L.n_rb, L.nz))
        j = np.arange(nv)
        w[:nv] = self._sw_post
        G[j, L.z_diff + j] = -self._sw_post * self._kp
        G[j, L.z_v + j] = self._sw_post * self._kd
        w[nv:nv + 12] = self._s_wr
        c = np.arange(3)
        rows = L.row_com + c
        w[rows] = self._s_com
        G[rows, L.z_com + c] = self._s_com * g.kp_com
        G[rows, L.z_jcomv + c] = self._s_com * self._kd_com
        G[rows, L.z_acom + c] = self._s_com
        six = np.arange(6)
        for i in range(2):
            if not contacts[i]:
                rows = L.row_swing + 6 * i + six
                w[rows] = self._s_sw
                G[rows, L.z_jv + 6 * i + six] = self._s_sw * self._kd_swing
                G[rows, L.z_drift + 6 * i + six] = self._s_sw
                G[rows[:3], L.z_p + 3 * i + c] = self._s_sw * g.kp_swing
                G[rows[3:], L.z_log + 3 * i + c] = -self._s_sw * g.kp_swing
            else:
                rows = L.n_r + 6 + 6 * i + six
                G[rows, L.z_drift + 6 * i + six] = 1.0
                G[rows, L.z_jv + 6 * i + six] = g.kd_contact
        rows = L.row_tau + np.arange(nj)
        w[rows] = self._s_tau
        G[rows, L.z_h + 6 + np.arange(nj)] = self._s_tau
        G[L.n_r + six, L.z_h + six] = 1.0
        return w, G

    _VIEW_KEYS = ("_A", "_b", "_A_rows_f", "_S_sw", "_jac_rows", "_sole_R", "_sole_p")

    def _views(self) -> None:
        """Views of the KKT buffers written every call (rebuilt after unpickling)."""
        n, nv = self.n, self.nv
        K, rhs, S = self._K, self._rhs, self._S
        self._A = K[n:, :n]
        self._b = rhs[n:]
        self._A_rows_f = [self._A[6 + 6 * i:12 + 6 * i, nv:] for i in range(2)]
        self._S_sw = [S[sw, :nv] for sw in self._r_sw]
        self._jac_rows = [self._jac_f[6 * i:6 * i + 6] for i in range(2)]
        self._sole_R = self._sole_placements[:, :3, :3]  # the soles' rotations
        self._sole_p = self._sole_placements[:, :3, 3]  # and positions

    def _new_qp(self):
        st = self.solver
        qp = proxsuite.proxqp.dense.QP(self.n_soft, self.n_eq, self.n_in)
        qp.settings.eps_abs = st.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        qp.settings.max_iter_in = st.max_iter_in
        return qp

    # ----------------------------------------------------------------- pickling
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("model", "data", "_qp") + self._VIEW_KEYS:  # (a pickled proxsuite QP
            state.pop(key)                                        # crashes when used)
        # Pinocchio's binary serialisation (what pickle uses) does not read back a model built
        # from MJCF ("input stream error"); its text form does
        fd, path = tempfile.mkstemp(suffix=".txt")
        os.close(fd)
        try:
            self.model.saveToText(path)
            with open(path, encoding="utf-8") as f:
                state["_model_text"] = f.read()
        finally:
            os.unlink(path)
        return state

    def __setstate__(self, state: dict) -> None:
        text = state.pop("_model_text")
        fd, path = tempfile.mkstemp(suffix=".txt")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            model = pin.Model()
            model.loadFromText(path)
        finally:
            os.unlink(path)
        self.__dict__.update(state)
        self.model = model
        self.data = model.createData()
        self._qp = None
        self._views()

    # ----------------------------------------------------------------- reference
    def set_reference(self, reference: WalkingReference) -> None:
        """Track another reference: precomputes per knot the accelerations a_k, the CoM
        velocity and the soles' planned placements, velocities and accelerations (~2 ms; cached
        per reference object, so switching back and forth is free)."""
        cached = self._tables.get(id(reference))
        if cached is not None and cached[0] is reference:
            self.__dict__.update(cached[1])
            return
        before = set(self.__dict__)
        self._compute_tables(reference)
        keys = (set(self.__dict__) - before) | {"reference", "_t0", "_dt", "_nk", "_uniform", "_tt",
                                                "_q", "_v", "_tau", "_wrenches", "_contacts",
                                                "_a_ref", "_com", "_vcom", "_acom", "_sole_pos",
                                                "_sole_rot", "_sole_vel", "_sole_acc",
                                                "_sole_omega", "_t_first", "_t_last",
                                                "_contact_list", "_q_diff", "_rb_table",
                                                "_rb_diff"}
        if len(self._tables) >= 16:
            self._tables.clear()
        self._tables[id(reference)] = (reference, {key: self.__dict__[key] for key in keys})

    def _compute_tables(self, reference: WalkingReference) -> None:
        model, data = self.model, self.data
        self.reference = reference
        t = np.asarray(reference.t, dtype=float)
        self._t0, self._dt, self._nk = float(t[0]), float(t[1] - t[0]), len(t) - 1
        self._uniform = bool(np.all(np.abs(np.diff(t) - self._dt) < 1e-9))
        self._tt = t
        q = np.asarray(reference.q, dtype=float).copy()
        for k in range(1, len(q)):  # quaternion hemisphere continuity for the nlerp
            if q[k, 3:7] @ q[k - 1, 3:7] < 0:
                q[k, 3:7] *= -1
        v = np.asarray(reference.v, dtype=float)
        self._q, self._v = q, v
        self._tau = np.asarray(reference.tau, dtype=float)
        self._wrenches = np.asarray(reference.wrenches, dtype=float).reshape(-1, 12)
        self._contacts = np.asarray(reference.contacts, dtype=bool)
        dt = np.diff(t)
        n1 = len(t)
        a = np.zeros((n1, model.nv))
        a[:-1] = np.diff(v, axis=0) / dt[:, None]
        self._a_ref = a
        com = np.zeros((n1, 3))
        vcom = np.zeros((n1, 3))
        pos = np.zeros((n1, 2, 3))
        rot = np.zeros((n1, 2, 3, 3))
        vel = np.zeros((n1, 2, 6))
        acc = np.zeros((n1, 2, 6))
        for k in range(n1):
            com[k] = pin.centerOfMass(model, data, q[k], v[k])
            vcom[k] = data.vcom[0]
            pin.forwardKinematics(model, data, q[k], v[k], a[k])
            pin.updateFramePlacements(model, data)
            for i, fid in enumerate(self.sole_ids):
                pos[k, i] = data.oMf[fid].translation
                rot[k, i] = data.oMf[fid].rotation
                vel[k, i] = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
                acc[k, i] = pin.getFrameClassicalAcceleration(model, data, fid,
                                                              pin.LOCAL_WORLD_ALIGNED).vector
        self._com, self._vcom = com, vcom
        self._acom = np.zeros((n1, 3))
        self._acom[:-1] = np.diff(vcom, axis=0) / dt[:, None]
        self._sole_pos, self._sole_rot, self._sole_vel, self._sole_acc = pos, rot, vel, acc
        # relative rotation over each interval, for the interpolation R_k exp(s ω_k)
        self._sole_omega = np.zeros((n1, 2, 3))
        for k in range(n1 - 1):
            for i in range(2):
                self._sole_omega[k, i] = pin.log3(rot[k, i].T @ rot[k + 1, i])
        # what a call reads per knot, in the forms it uses: the interpolated quantities in one
        # table (q, v, CoM, CoM velocity, sole positions, sole velocities; see torques_pin) and
        # its differences between knots, the weighted wrench rows, the contact flags
        self._t_first, self._t_last = float(t[0]), float(t[-1])
        self._contact_list = [tuple(bool(c) for c in row) for row in self._contacts]

        def diff(x):  # x[k + 1] − x[k] per knot (0 at the last)
            out = np.zeros_like(x)
            out[:-1] = np.diff(x, axis=0)
            return out

        self._q_diff = diff(q)
        # the reference part of [r; b] (see _rhs_map), unweighted, and its change per knot
        g, nv, L = self.gains, model.nv, self._layout
        kd, kd_com, kd_sw = self._kd, self._kd_com, self._kd_swing
        rt = np.zeros((n1, L.n_rb))
        rd = np.zeros((n1, L.n_rb))
        dv, dcom, dvcom, dpos, dvel = diff(v), diff(com), diff(vcom), diff(pos), diff(vel)
        rt[:, :nv] = a + kd * v
        rd[:, :nv] = kd * dv
        rt[:len(self._wrenches), nv:nv + 12] = self._wrenches  # (per interval: k < n)
        rt[:, L.row_com:L.row_swing] = self._acom + g.kp_com * com + kd_com * vcom
        rd[:, L.row_com:L.row_swing] = g.kp_com * dcom + kd_com * dvcom
        for i in range(2):
            rows = slice(L.row_swing + 6 * i, L.row_swing + 6 + 6 * i)
            rt[:, rows] = acc[:, i] + kd_sw * vel[:, i]
            rd[:, rows] = kd_sw * dvel[:, i]
            rt[:, rows.start:rows.start + 3] += g.kp_swing * pos[:, i]
            rd[:, rows.start:rows.start + 3] += g.kp_swing * dpos[:, i]
        rt[:len(self._tau), L.row_tau:L.n_r] = self._tau
        self._rb_table, self._rb_diff = rt, rd

    def reset(self) -> None:
        """Forget solver state (results depend on the state only, so episodes are reproducible)
        and zero :attr:`counts`."""
        self._qp = None
        self.last_status = None
        self.counts = dict.fromkeys(EXPERT_STATUSES, 0)

    def _knot(self, t: float) -> tuple[int, float]:
        if self._uniform:
            k = int((t - self._t0) / self._dt + 1e-9)
        else:
            k = int(np.searchsorted(self._tt, t, side="right")) - 1
        k = min(max(k, 0), self._nk - 1)
        return k, (t - self._tt[k]) / (self._tt[k + 1] - self._tt[k])

    # ----------------------------------------------------------------- control
    def action(self, qpos: np.ndarray, qvel: np.ndarray, t: float) -> np.ndarray:
        """(nj,) normalised torques τ / τ_max, clipped to [-1, 1]."""
        # (the torques are within ±τ_max, so each ratio is within [-1, 1]: x / x = 1 exactly)
        return np.divide(self.torques(qpos, qvel, t), self.tau_max)

    def torques(self, qpos: np.ndarray, qvel: np.ndarray, t: float) -> np.ndarray:
        """(nj,) joint torques [N m] from MuJoCo's state and the reference at time ``t`` [s]."""
        # MuJoCo -> Pinocchio (what envs.robot.mj_to_pin returns, compiled)
        q, v = np.empty(self.model.nq), np.empty(self.nv)
        mujoco_to_pinocchio(np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float), q, v)
        return self.torques_pin(q, v, t)

    def _set_mode(self, contacts) -> None:
        """Write the rows of S and A that depend on the contact flags only: a stance sole has
        no swing task and no wrench-only rows, a swinging one the rows f_i = 0."""
        for i in range(2):
            if contacts[i]:
                self._A_rows_f[i][:] = 0.0
                self._S_sw[i][:] = 0.0
            else:
                self._A[6 + 6 * i:12 + 6 * i] = self._A_swing[i]
        self._mode = contacts

    def torques_pin(self, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
        """(nj,) joint torques [N m] from a Pinocchio state (q, v)."""
        model, data = self.model, self.data
        t = min(max(float(t), self._t_first), self._t_last)
        k, s = self._knot(t)
        q_ref = np.empty(model.nq)
        interpolate_configuration(self._q[k], self._q_diff[k], s, q_ref)
        contacts = self._contact_list[k + 1] if s >= 1.0 else self._contact_list[k]

        pin.forwardKinematics(model, data, q, v, self._zeros)
        pin.computeJointJacobians(model, data)  # (from the placements just computed)
        pin.updateFramePlacements(model, data)
        # (from the kinematics above: the same values as centerOfMass(q, v, 0), jacobianCenterOfMass(q))
        com = pin.centerOfMass(model, data, pin.KinematicLevel.ACCELERATION, False)
        J_com = pin.jacobianCenterOfMass(model, data, False)
        jac_f, drift, sole_R = self._jac_f, self._drift, self._sole_R
        placements = self._sole_placements  # (rotations and positions are views of these)
        for i, fid in enumerate(self.sole_ids):
            self._jac_rows[i][:] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            drift[i] = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
            placements[i] = data.oMf[fid].homogeneous
        M = pin.crba(model, data, q)
        h = pin.nonLinearEffects(model, data, q, v)

        if contacts != self._mode:
            self._set_mode(contacts)
        log = self._log
        for i in range(2):
            if not contacts[i]:  # swinging sole: orientation error to the planned placement
                R_ref = self._sole_rot[k, i] @ pin.exp3(s * self._sole_omega[k, i])
                log[i] = pin.log3(R_ref @ sole_R[i].T)
        # [r; b] = w ⊙ ρ − G z (see _rhs_map), the state rows of S and A, T, H = SᵀS and Sᵀr
        # (envs._expert_kernels.assemble_kkt)
        w, ptr, col, val = self._rhs_csr[contacts]
        T = self._T
        assemble_kkt(M, h, J_com, com, data.acom[0], v, pin.difference(model, q, q_ref), jac_f,
                     self._sole_p, log, drift, self._rb_table[k], self._rb_diff[k], s, w, ptr,
                     col, val, contacts[0], contacts[1], self._s_com, self._s_sw, self._s_tau,
                     self._d, self._d2, self._z, self._S, T, self._K, self._rhs)
        t0 = h[6:]
        _, _, x_y, info = lapack.dgesv(self._K, self._rhs)
        x = x_y[:self.n]
        tau = np.empty(self.nj)
        finite = joint_torques(T, x, t0, tau)  # τ = T x + t0
        if info == 0 and finite and self._feasible(x, tau, contacts):
            status = _KKT_STATUS
        else:
            x, status = self._solve_qp(x_y, T, t0, contacts)
            finite = joint_torques(T, x, t0, tau)
        self.last_status = status
        self.counts[status.status] += 1
        if not finite:
            return self._tau[k].clip(-self.tau_max, self.tau_max)
        self.last_solution = x
        return np.minimum(np.maximum(tau, -self.tau_max, out=tau), self.tau_max, out=tau)

    def _feasible(self, x: np.ndarray, tau: np.ndarray, contacts, tol: float = 1e-9) -> bool:
        """Whether the KKT solution satisfies the torque limits and the stance soles' cones
        (:func:`envs._expert_kernels.feasible`)."""
        return feasible(x, tau, self.tau_max, self._sole_R, self._cone_signed_t,
                        bool(contacts[0]), bool(contacts[1]), tol)

    def _solve_qp(self, x_y, T, t0, contacts) -> tuple[np.ndarray, ExpertStatus]:
        """The full QP (inequalities, slack on the stance rows) with proxsuite, warm-started
        from the KKT solution, under the iteration cap and the time limit of ``self.solver``."""
        n, nv, nc = self.n, self.nv, self._nc
        C, lo, up = self._C, self._l, self._u
        for i in range(2):
            rows = slice(nc * i, nc * (i + 1))
            c0 = nv + 6 * i
            if contacts[i]:
                R = self._sole_R[i]
                C[rows, c0:c0 + 3] = self.cone_a[:, :3] @ R.T
                C[rows, c0 + 3:c0 + 6] = self.cone_a[:, 3:] @ R.T
                lo[rows] = self.cone_lb
                up[rows] = self.cone_ub
            else:
                C[rows] = 0.0
                lo[rows] = -_BIG
                up[rows] = _BIG
        C[2 * nc:] = T
        lo[2 * nc:] = -self.tau_max - t0
        up[2 * nc:] = self.tau_max - t0
        self.qp_calls += 1
        # variables [a; f; s]; the hard QP has no s in its rows (s is then 0: its only term is
        # w_slack ‖s‖²), the soft one has the stance rows J_i a − s_i = b_i
        H, gvec, A, C_soft = self._H_soft, self._g_soft, self._A_soft, self._C_soft
        H[:n, :n] = self._K[:n, :n]
        gvec[:n] = -self._rhs[:n]
        A[:, :n] = self._A
        A[:, n:] = 0.0
        C_soft[:, :n] = C
        x0 = self._x0_soft
        x0[:n] = x_y[:n]
        x0[n:] = 0.0
        y0 = x_y[n:]
        if not (math.isfinite(x0.sum()) and math.isfinite(y0.sum())):
            x0[:] = 0.0
            y0 = np.zeros(self.n_eq)
        # a new solver every time (~10 µs here): the result is then a function of this call's
        # data only, not of the calls before it (proxsuite keeps its penalty parameters across
        # solves), so episodes are reproducible and copies continue exactly
        self._qp = self._new_qp()
        self._qp.init(H, gvec, A, self._b, C_soft, lo, up)
        qp, st = self._qp, self.solver
        deadline = time.perf_counter() + st.time_limit
        # 1. the hard QP, warm-started from the KKT solution (on the plan it always solves)
        qp.settings.bcl_update = True
        qp.settings.eps_abs = st.eps_abs
        qp.settings.initial_guess = _GUESS.WARM_START
        qp.settings.max_iter = min(st.chunk_iter, st.max_iter_hard)
        qp.solve(x0, y0, self._z0)
        outer, inner = self._continue(qp, st.max_iter_hard, deadline - 0.5 * st.time_limit)
        if qp.results.info.status == _SOLVED and math.isfinite(qp.results.x.sum()):
            return qp.results.x[:n].copy(), ExpertStatus("optimal", 0.0, outer, inner, True)
        # 2. infeasible or not converged: the soft QP, with slack on the stance rows
        for i in range(2):
            if contacts[i]:
                A[6 + 6 * i:12 + 6 * i, n + 6 * i:n + 6 * i + 6] = -np.eye(6)
        qp.init(H, gvec, A, self._b, C_soft, lo, up)
        # (proxsuite's default augmented-Lagrangian BCL update stalls on these feasible problems
        # or wrongly declares them infeasible ~20 % of the time off the plan; the plain update
        # settles them)
        qp.settings.bcl_update = False
        qp.settings.eps_abs = st.eps_abs_soft
        qp.settings.initial_guess = _GUESS.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.settings.max_iter = min(st.chunk_iter, st.max_iter)
        qp.solve()
        # (feasible by construction: an infeasibility verdict is numerical, so carry on)
        outer_soft, inner_soft = self._continue(qp, st.max_iter, deadline, resume_infeasible=True)
        outer, inner = outer + outer_soft, inner + inner_soft
        x_soft = qp.results.x
        finite = math.isfinite(x_soft.sum())
        slack = float(np.abs(x_soft[n:]).max()) if finite else math.inf
        if qp.results.info.status != _SOLVED or not finite:
            self.failures += 1
            name = "failed"
        else:
            name = "relaxed" if slack > st.slack_tolerance else "optimal"
        return x_soft[:n].copy(), ExpertStatus(name, slack, outer, inner, True)

    def _continue(self, qp, budget: int, deadline: float, resume_infeasible: bool = False
                  ) -> tuple[int, int]:
        """Continue a proxsuite solve that stopped at its chunk's cap (or, with
        ``resume_infeasible``, for any reason but success), in chunks of ``chunk_iter`` outer
        iterations each resumed from the previous iterate, until it is solved, ``budget`` outer
        iterations are spent or ``deadline`` (``perf_counter``) is passed: proxsuite has no
        time limit of its own. Returns the (outer, inner) iterations spent, the first solve's
        included."""
        info = qp.results.info
        outer, inner = int(info.iter_ext), int(info.iter)
        qp.settings.initial_guess = _GUESS.WARM_START_WITH_PREVIOUS_RESULT
        while ((info.status == _MAX_ITER or (resume_infeasible and info.status != _SOLVED))
               and outer < budget and time.perf_counter() < deadline):
            qp.settings.max_iter = min(self.solver.chunk_iter, budget - outer)
            qp.solve()
            info = qp.results.info
            outer += max(int(info.iter_ext), 1)
            inner += int(info.iter)
        return outer, inner
