"""Inverse-dynamics (ID) expert: tracks a :class:`~planner.reference.WalkingReference` in MuJoCo.

Each call reads the simulator state, converts it to Pinocchio's convention
(:func:`envs.robot.mj_to_pin`) and solves one small dense QP (``proxsuite.proxqp.dense``)

    min_{a, f}   ‖W_q (a − a*)‖² + w_com ‖J_c a + J̇_c v − c̈*‖² + w_sw ‖J_s a + J̇_s v − ẍ*_s‖²
                 + w_f ‖f − f_ref‖² + w_τ ‖τ(a, f) − τ_ref‖²
    s.t.         M_b a + h_b = Σ_i J_{i,b}ᵀ f_i                  (floating-base rows, 6)
                 J_i a + J̇_i v = −K_c J_i v                       (each stance sole, 6)
                 f_i = 0                                          (each swinging sole, 6)
                 A_cone R_iᵀ f_i ≤ 0, f_z ≥ 0                     (friction pyramid + CoP, 17 rows each)
                 −τ_max ≤ τ(a, f) = M_j a + h_j − Σ_i J_{i,j}ᵀ f_i ≤ τ_max

with variables a ∈ R¹⁸ (generalised acceleration) and f = [f_left; f_right] ∈ R¹² (contact
wrenches [force; torque] at the sole origins, world-aligned axes, the reference's convention);
the torques τ are eliminated. The desired quantities are the reference's feed-forward plus
PD feedback:

- a* = a_ref + K_p ⊖(q_ref, q) + K_d (v_ref − v), where a_ref is the finite difference of the
  reference velocity over the current knot interval and ⊖ is ``pin.difference``;
- c̈* = c̈_ref + K_p,com (c_ref − c) + K_d,com (ċ_ref − ċ) for the centre of mass;
- ẍ*_s for a swinging sole: position and orientation PD towards the reference's sole placement.

Stance/swing comes from the reference's contact flags at the current time. The QP's sparsity
structure never changes (both soles always have wrench variables, the swinging one's are fixed
to zero), so it is built once and only its matrices are updated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import proxsuite

from envs.robot import SOLE_FRAMES, SOLE_HALF_SIZE, load_pinocchio_model, mj_to_pin, torque_limits
from planner.reference import WalkingReference

_BIG = 1e20


def wrench_cone(mu: float, half_size=SOLE_HALF_SIZE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(17, 6) linearised friction pyramid (4 facets) + CoP box + yaw-torque limits, A w in [lb, ub].

    ``w`` = [force; torque] in the sole frame. Same rows as ``crocoddyl.WrenchCone(np.eye(3), mu,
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


@dataclass
class ExpertGains:
    """Gains and weights of the ID expert (SI units; K_d = 2 √K_p unless set)."""

    kp_joint: float = 400.0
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
    w_com: float = 10.0
    w_swing: float = 10.0
    w_wrench: float = 1e-4
    w_torque: float = 1e-5
    friction: float = 0.7
    """Friction coefficient of the pyramids (the floor's is 1.0)."""


class InverseDynamicsController:
    """Whole-body inverse-dynamics QP controller tracking a walking reference.

    Args:
        reference: the walk to track.
        gains: :class:`ExpertGains`.
        model: Pinocchio model of the robot (default: :func:`envs.robot.load_pinocchio_model`).

    Call :meth:`torques` (``[N m]``) or :meth:`action` (normalised by the torque limits, in
    [-1, 1]) with MuJoCo's ``qpos``, ``qvel`` and the reference time ``t`` [s].
    """

    def __init__(self, reference: WalkingReference, gains: ExpertGains | None = None,
                 model: pin.Model | None = None):
        self.model = model if model is not None else load_pinocchio_model()
        self.data = self.model.createData()
        self.gains = gains or ExpertGains()
        self.tau_max = torque_limits()
        self.sole_ids = [self.model.getFrameId(name) for name in SOLE_FRAMES]
        nv = self.model.nv
        self.nv, self.nj = nv, nv - 6
        self.n = nv + 12
        self.n_eq = 6 + 12
        self.cone_a, self.cone_lb, self.cone_ub = wrench_cone(self.gains.friction)
        nc = self.cone_a.shape[0]
        self.n_in = 2 * nc + self.nj
        self.qp = self._new_qp()
        self.failures = 0
        self._contacts = None
        self._initialised = False
        self._A = np.zeros((self.n_eq, self.n))
        self._b = np.zeros(self.n_eq)
        self._C = np.zeros((self.n_in, self.n))
        self._l = np.zeros(self.n_in)
        self._u = np.zeros(self.n_in)
        self._zeros = np.zeros(nv)
        self.last_solution = None
        self._jac_f = np.zeros((12, nv))
        self._T = np.zeros((self.nj, self.n))
        self._eye6 = np.eye(6)
        g = self.gains
        self._kp = np.full(nv, g.kp_joint)
        self._kp[:6] = g.kp_base
        self._kd = 2.0 * np.sqrt(self._kp)
        self._w = np.full(nv, g.w_joint)
        self._w[:6] = g.w_base
        self._kd_com = 2.0 * np.sqrt(g.kp_com)
        self._kd_swing = 2.0 * np.sqrt(g.kp_swing)
        self._H0 = np.zeros((self.n, self.n))
        self._H0[:nv, :nv] = np.diag(self._w)
        self._H0[nv:, nv:] = g.w_wrench * np.eye(12)
        self.set_reference(reference)

    def _new_qp(self):
        qp = proxsuite.proxqp.dense.QP(self.n, self.n_eq, self.n_in)
        qp.settings.eps_abs = 1e-6
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    # ----------------------------------------------------------------- reference
    def set_reference(self, reference: WalkingReference) -> None:
        """Track another reference (precomputes its finite-difference accelerations)."""
        self.reference = reference
        self._q = np.asarray(reference.q, dtype=float).copy()
        for k in range(1, len(self._q)):  # quaternion hemisphere continuity for the nlerp
            if self._q[k, 3:7] @ self._q[k - 1, 3:7] < 0:
                self._q[k, 3:7] *= -1
        self._v = np.asarray(reference.v, dtype=float)
        self._com = np.asarray(reference.com, dtype=float)
        self._soles = np.asarray(reference.sole_positions, dtype=float)
        self._contacts = None
        dt = np.diff(reference.t)
        self._a_ref = np.diff(reference.v, axis=0) / dt[:, None]
        dcom = np.diff(reference.com, axis=0) / dt[:, None]
        self._com_vel = np.vstack([dcom, np.zeros((1, 3))])
        self._com_acc = np.vstack([np.diff(self._com_vel, axis=0) / dt[:, None], np.zeros((1, 3))])
        dsole = np.diff(reference.sole_positions, axis=0) / dt[:, None, None]
        self._sole_vel = np.concatenate([dsole, np.zeros((1, 2, 3))])

    def reset(self) -> None:
        """Forget the QP's warm start (call at the start of an episode: results then depend on
        the state only, so episodes are reproducible)."""
        self.qp = self._new_qp()
        self._initialised = False
        self._contacts = None

    def _knot(self, t: float) -> tuple[int, float]:
        tt = self.reference.t
        k = min(max(int(np.searchsorted(tt, t, side="right")) - 1, 0), len(tt) - 2)
        return k, (t - tt[k]) / (tt[k + 1] - tt[k])

    # ----------------------------------------------------------------- control
    def action(self, qpos: np.ndarray, qvel: np.ndarray, t: float) -> np.ndarray:
        """(12,) normalised torques τ / τ_max, clipped to [-1, 1]."""
        return np.clip(self.torques(qpos, qvel, t) / self.tau_max, -1.0, 1.0)

    def torques(self, qpos: np.ndarray, qvel: np.ndarray, t: float) -> np.ndarray:
        """(12,) joint torques [N m] from MuJoCo's state and the reference at time ``t`` [s]."""
        q, v = mj_to_pin(qpos, qvel)
        return self.torques_pin(q, v, t)

    def _sample(self, t: float):
        """Reference at ``t``: q (nlerp on the quaternion), v, tau, contacts, wrenches, soles, com."""
        ref = self.reference
        k, s = self._knot(t)
        q = self._q[k] + s * (self._q[k + 1] - self._q[k])
        quat = q[3:7]
        quat /= np.sqrt(quat @ quat)
        v = self._v[k] + s * (self._v[k + 1] - self._v[k])
        com = self._com[k] + s * (self._com[k + 1] - self._com[k])
        soles = self._soles[k] + s * (self._soles[k + 1] - self._soles[k])
        contacts = ref.contacts[k + 1] if s >= 1.0 else ref.contacts[k]
        return k, q, v, ref.tau[k], contacts, ref.wrenches[k], com, soles

    def torques_pin(self, q: np.ndarray, v: np.ndarray, t: float) -> np.ndarray:
        """(12,) joint torques [N m] from a Pinocchio state (q, v)."""
        g, model, data, nv = self.gains, self.model, self.data, self.nv
        ref = self.reference
        t = min(max(float(t), ref.t[0]), ref.t[-1])
        k, q_ref, v_ref, tau_ref, contacts, wrenches_ref, com_ref, soles_ref = self._sample(t)

        pin.forwardKinematics(model, data, q, v, self._zeros)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        M = pin.crba(model, data, q)
        M = np.triu(M)
        M = M + M.T - np.diag(np.diag(M))
        h = pin.nonLinearEffects(model, data, q, v)
        com = pin.centerOfMass(model, data, q, v, self._zeros)
        com_vel = data.vcom[0]
        com_drift = data.acom[0]
        J_com = pin.jacobianCenterOfMass(model, data, q, False)

        # desired generalised acceleration, cost on x = [a; f]
        a_des = self._a_ref[k] + self._kp * pin.difference(model, q, q_ref) + self._kd * (v_ref - v)
        H = self._H0.copy()
        c = np.zeros(self.n)
        c[:nv] = -self._w * a_des
        com_des = self._com_acc[k] + g.kp_com * (com_ref - com) \
            + self._kd_com * (self._com_vel[k] - com_vel)
        Haa = H[:nv, :nv]
        Haa += g.w_com * (J_com.T @ J_com)
        c[:nv] += g.w_com * (J_com.T @ (com_drift - com_des))

        A, b, C, lo, up = self._A, self._b, self._C, self._l, self._u
        A[:6, :nv] = M[:6]
        b[:6] = -h[:6]
        nc = self.cone_a.shape[0]
        jac_f = self._jac_f
        for i, fid in enumerate(self.sole_ids):
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            jac_f[6 * i:6 * i + 6] = J
            drift = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
            fcols = slice(nv + 6 * i, nv + 6 * i + 6)
            A[:6, fcols] = -J[:, :6].T
            rows = slice(6 + 6 * i, 12 + 6 * i)
            R = data.oMf[fid].rotation
            cone_rows = slice(nc * i, nc * (i + 1))
            A[rows] = 0.0
            if contacts[i]:
                A[rows, :nv] = J
                b[rows] = -drift - g.kd_contact * (J @ v)
                C[cone_rows, fcols.start:fcols.start + 3] = self.cone_a[:, :3] @ R.T
                C[cone_rows, fcols.start + 3:fcols.start + 6] = self.cone_a[:, 3:] @ R.T
                lo[cone_rows] = self.cone_lb
                up[cone_rows] = self.cone_ub
            else:
                A[rows, fcols] = self._eye6
                b[rows] = 0.0
                C[cone_rows] = 0.0
                lo[cone_rows] = -_BIG
                up[cone_rows] = _BIG
                # swing-sole placement task
                twist = J @ v
                acc = np.empty(6)
                acc[:3] = g.kp_swing * (soles_ref[i] - data.oMf[fid].translation) \
                    + self._kd_swing * (self._sole_vel[k, i] - twist[:3])
                acc[3:] = -g.kp_swing * pin.log3(R) - self._kd_swing * twist[3:]
                Haa += g.w_swing * (J.T @ J)
                c[:nv] += g.w_swing * (J.T @ (drift - acc))
            c[fcols] = -g.w_wrench * wrenches_ref[i]

        # torques tau = T x + t0
        T = self._T
        T[:, :nv] = M[6:]
        T[:, nv:] = -jac_f[:, 6:].T
        t0 = h[6:]
        H += g.w_torque * (T.T @ T)
        c += g.w_torque * (T.T @ (t0 - tau_ref))
        C[2 * nc:] = T
        lo[2 * nc:] = -self.tau_max - t0
        up[2 * nc:] = self.tau_max - t0

        switched = self._contacts is not None and bool(np.any(self._contacts != contacts))
        self._contacts = np.array(contacts, dtype=bool)
        if switched:  # the active set changes: a warm start from the last result stalls
            self.qp = self._new_qp()
            self._initialised = False
        if not self._initialised:
            self.qp.init(H, c, A, b, C, lo, up)
            self._initialised = True
        else:
            self.qp.update(H, c, A, b, C, lo, up)
        self.qp.solve()
        if self.qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            # retry from scratch
            self.failures += 1
            self.qp = self._new_qp()
            self.qp.init(H, c, A, b, C, lo, up)
            self.qp.solve()
        x = self.qp.results.x
        if not np.all(np.isfinite(x)):
            return np.clip(tau_ref, -self.tau_max, self.tau_max)
        self.last_solution = x.copy()
        return np.clip(T @ x + t0, -self.tau_max, self.tau_max)
