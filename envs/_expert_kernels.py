"""Compiled (Numba) pieces of the expert's control step (:mod:`envs.expert`): the state
conversion and the reference configuration at its start, the assembly of its KKT system from
Pinocchio's terms, and the torques and feasibility test of its solution, each otherwise up to a
few dozen numpy calls of ~0.5 µs (issue 15:
the expert in the loop at ≥ 50 % of the ``mj_step`` rate). ``tests/test_expert.py`` checks them
against numpy computations of the same quantities.

The layout of the KKT system (the names of ``InverseDynamicsController``): variables
x = [a (nv); f (12)], the wrenches [f_L, τ_L, f_R, τ_R] in world axes; the task stack S
(rows: posture nv, wrench 12, CoM 3, swing left 6, swing right 6, torque nj); z the state part
of the task targets and equality right-hand sides, [r; b] = w ⊙ ρ − G z. The sizes are the
robot's (:class:`KKTLayout`): each kernel reads nv from its arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from typing import NamedTuple


class KKTLayout(NamedTuple):
    """Where each part of the expert's KKT system lies, for a robot of ``nv`` velocities
    (``nj = nv − 6`` actuated joints; two soles of 6-D wrenches). Every size follows from ``nv``:
    :func:`kkt_layout` gives it to Python, and the kernels compute it from their arrays' shapes
    (:func:`_offsets`)."""

    z_diff: int
    """z: ⊖(q_ref, q) (nv)."""
    z_v: int
    """z: v (nv)."""
    z_com: int
    """z: c (3)."""
    z_jcomv: int
    """z: J_c v (3)."""
    z_acom: int
    """z: J̇_c v (3)."""
    z_jv: int
    """z: J_i v of both soles (12)."""
    z_p: int
    """z: sole positions (6)."""
    z_log: int
    """z: log(R_ref,i R_iᵀ) of both soles (6)."""
    z_drift: int
    """z: J̇_i v of both soles (12)."""
    z_h: int
    """z: h = nle(q, v) (nv)."""
    nz: int
    """length of z."""
    n_diag: int
    """the first rows of S (posture nv, wrench 12): a constant diagonal d, one per variable."""
    row_com: int
    row_swing: int
    row_tau: int
    n_r: int
    """rows of the task stack S (… CoM 3, swing left 6, swing right 6, torque nj)."""
    n_rb: int
    """rows of [r; b] (b: 6 floating-base rows, then 6 rows per sole)."""
    n_x: int
    """variables x = [a (nv); f (12)]."""


@numba.njit(cache=True, nogil=True)
def _offsets(nv):
    """The fields of :class:`KKTLayout` for ``nv`` velocities, as a tuple (callable in kernels)."""
    nj = nv - 6
    z_diff = 0
    z_v = z_diff + nv
    z_com = z_v + nv
    z_jcomv = z_com + 3
    z_acom = z_jcomv + 3
    z_jv = z_acom + 3
    z_p = z_jv + 12
    z_log = z_p + 6
    z_drift = z_log + 6
    z_h = z_drift + 12
    nz = z_h + nv
    n_diag = nv + 12
    row_com = n_diag
    row_swing = row_com + 3
    row_tau = row_swing + 12
    n_r = row_tau + nj
    n_rb = n_r + 18
    return (z_diff, z_v, z_com, z_jcomv, z_acom, z_jv, z_p, z_log, z_drift, z_h, nz, n_diag,
            row_com, row_swing, row_tau, n_r, n_rb, nv + 12)


def kkt_layout(nv: int) -> KKTLayout:
    """The :class:`KKTLayout` of a robot of ``nv`` velocities (a free flyer, nv − 6 joints)."""
    if nv < 7:
        raise ValueError(f"the expert needs a free flyer and at least one joint (nv >= 7), "
                         f"got nv = {nv}")
    return KKTLayout(*_offsets.py_func(int(nv)))


@numba.njit(cache=True, nogil=True)
def mujoco_to_pinocchio(qpos, qvel, q, v):
    """Write Pinocchio's (q, v) of MuJoCo's free-flyer (qpos, qvel) into ``q``, ``v``
    (what :func:`envs.robot.mj_to_pin` returns): the quaternion (w, x, y, z) reordered to
    (x, y, z, w), the base linear velocity turned from the world frame into the base frame
    (Rᵀ ṗ, R of the normalised quaternion); the rest copied."""
    w, x, y, z = qpos[3], qpos[4], qpos[5], qpos[6]
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    q[0], q[1], q[2] = qpos[0], qpos[1], qpos[2]
    q[3], q[4], q[5], q[6] = qpos[4], qpos[5], qpos[6], qpos[3]
    for i in range(7, qpos.shape[0]):
        q[i] = qpos[i]
    vx, vy, vz = qvel[0], qvel[1], qvel[2]
    v[0] = (1 - 2 * (y * y + z * z)) * vx + 2 * (x * y + w * z) * vy + 2 * (x * z - w * y) * vz
    v[1] = 2 * (x * y - w * z) * vx + (1 - 2 * (x * x + z * z)) * vy + 2 * (y * z + w * x) * vz
    v[2] = 2 * (x * z + w * y) * vx + 2 * (y * z - w * x) * vy + (1 - 2 * (x * x + y * y)) * vz
    for i in range(3, qvel.shape[0]):
        v[i] = qvel[i]


@numba.njit(cache=True, nogil=True)
def feasible(x, tau, tau_max, sole_R, cone_signed_t, left, right, tol):
    """Whether the torques ``tau`` are within ±``tau_max`` and each stance sole's wrench lies in
    its cone up to ``tol``: the cone rows, signed to be ≤ 0 inside (``cone_signed_t``,
    (6, n_rows)), applied to the sole's [f; τ] turned into its own frame (Rᵀ u, R =
    ``sole_R[side]``). ``x`` = [a (nv); f (12)], the wrenches [f_L, τ_L, f_R, τ_R] in world
    axes; ``left``, ``right``: the contact flags (a swinging sole's wrench is not tested)."""
    for i in range(tau.shape[0]):
        if abs(tau[i]) - tau_max[i] > 0.0:
            return False
    nv = x.shape[0] - 12
    local = np.empty(6)
    for side in range(2):
        if (side == 0 and not left) or (side == 1 and not right):
            continue
        for part in range(2):  # force, then torque
            base = nv + 6 * side + 3 * part
            for col in range(3):
                local[3 * part + col] = (x[base] * sole_R[side, 0, col]
                                         + x[base + 1] * sole_R[side, 1, col]
                                         + x[base + 2] * sole_R[side, 2, col])
        for row in range(cone_signed_t.shape[1]):
            value = 0.0
            for k in range(6):
                value += local[k] * cone_signed_t[k, row]
            if value > tol:
                return False
    return True


@numba.njit(cache=True, nogil=True)
def assemble_kkt(M, h, J_com, com, acom, v, diff, jac_f, sole_p, log, drift, rb_k, rb_dk, s,
                 w, g_ptr, g_col, g_val, left, right, s_com, s_sw, s_tau, d, d2, z, S, T, K, rhs):
    """Write the expert's KKT system [H Aᵀ; A 0] [x; y] = [Sᵀr; b] into ``K``, ``rhs`` (and
    the state rows of ``S``, the torque map ``T`` = [M_j, −J_f,jᵀ] (τ = T x + h_j) and ``z``)
    from Pinocchio's terms at the state: ``M`` (its upper triangle, as CRBA fills it; the lower
    one is filled in place), ``h`` = nle(q, v), ``J_com``, ``com``, ``acom`` (J̇_c v), ``v``,
    ``diff`` = ⊖(q_ref, q), ``jac_f`` (12, nv) the soles' Jacobians (LOCAL_WORLD_ALIGNED),
    ``sole_p`` (2, 3), ``log`` (2, 3), ``drift`` (2, 6) J̇_i v.

    [r; b] = w ⊙ (rb_k + s rb_dk) − G z with G in CSR form (``g_ptr``, ``g_col``, ``g_val``)
    for the contact flags ``left``, ``right``; H = SᵀS = diag(d²) + UᵀU (U the rows of S after
    the diagonal ones), Sᵀr = d ⊙ r_diag + Uᵀ r_U. A: floating-base rows [M_b, −J_f,bᵀ] and per
    stance sole its Jacobian rows (a swinging sole's rows f_i = 0 are the constant ones written
    by ``InverseDynamicsController._set_mode``, as are the zeroed rows of S)."""
    nv = M.shape[0]
    (z_diff, z_v, z_com, z_jcomv, z_acom, z_jv, z_p, z_log, z_drift, z_h, _, n_diag, row_com,
     row_swing, row_tau, n_r, n_rb, n) = _offsets(nv)
    for i in range(1, nv):  # CRBA fills the upper triangle only
        for j in range(i):
            M[i, j] = M[j, i]
    # z, the state part
    for i in range(nv):
        z[z_diff + i] = diff[i]
        z[z_v + i] = v[i]
        z[z_h + i] = h[i]
    for i in range(3):
        z[z_com + i] = com[i]
        z[z_acom + i] = acom[i]
        acc = 0.0
        for j in range(nv):
            acc += J_com[i, j] * v[j]
        z[z_jcomv + i] = acc
    for i in range(12):
        acc = 0.0
        for j in range(nv):
            acc += jac_f[i, j] * v[j]
        z[z_jv + i] = acc
        z[z_drift + i] = drift[i // 6, i % 6]
    for i in range(6):
        z[z_p + i] = sole_p[i // 3, i % 3]
        z[z_log + i] = log[i // 3, i % 3]
    # [r; b]: r the task targets, b into rhs[n:]
    r = np.empty(n_r)
    for i in range(n_rb):
        acc = w[i] * (rb_k[i] + s * rb_dk[i])
        for p in range(g_ptr[i], g_ptr[i + 1]):
            acc -= g_val[p] * z[g_col[p]]
        if i < n_r:
            r[i] = acc
        else:
            rhs[n + i - n_r] = acc
    # the state rows of S and A, and T
    for i in range(3):
        for j in range(nv):
            S[row_com + i, j] = J_com[i, j] * s_com
    A0 = n  # A = K[n:, :n]
    for i in range(6):
        for j in range(nv):
            K[A0 + i, j] = M[i, j]
        for c in range(12):
            K[A0 + i, nv + c] = -jac_f[c, i]
    for side in range(2):
        stance = left if side == 0 else right
        for i in range(6):
            for j in range(nv):
                if stance:
                    K[A0 + 6 + 6 * side + i, j] = jac_f[6 * side + i, j]
                else:
                    S[row_swing + 6 * side + i, j] = jac_f[6 * side + i, j] * s_sw
    n_tau = T.shape[0]
    for a in range(n_tau):
        for j in range(nv):
            T[a, j] = M[6 + a, j]
        for c in range(12):
            T[a, nv + c] = -jac_f[c, 6 + a]
        for j in range(n):
            S[row_tau + a, j] = T[a, j] * s_tau
    # H = diag(d²) + UᵀU and Sᵀr; rows of U that are zero (a stance sole's swing rows) or zero
    # beyond the first nv columns (CoM, swing) are summed over their nonzero part only
    for i in range(n):
        for j in range(i, n):
            K[i, j] = 0.0
        rhs[i] = d[i] * r[i]
    for row in range(n_diag, n_r):
        if row_swing <= row < row_tau:
            side = (row - row_swing) // 6
            if (side == 0 and left) or (side == 1 and right):
                continue
        width = n if row >= row_tau else nv
        r_row = r[row]
        for i in range(width):
            u = S[row, i]
            if u == 0.0:
                continue
            rhs[i] += u * r_row
            for j in range(i, width):
                K[i, j] += u * S[row, j]
    for i in range(n):
        K[i, i] += d2[i]
        for j in range(i + 1, n):
            K[j, i] = K[i, j]
    # Aᵀ in the upper right block
    for i in range(n, K.shape[0]):
        for j in range(n):
            K[j, i] = K[i, j]


@numba.njit(cache=True, nogil=True)
def interpolate_configuration(q_k, dq_k, s, q):
    """q = q_k + s dq_k with its quaternion (entries 3:7) renormalised (normalised linear
    interpolation between knots, the reference's hemisphere continuity made beforehand)."""
    for i in range(q.shape[0]):
        q[i] = q_k[i] + s * dq_k[i]
    norm = math.sqrt(q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6])
    for i in range(3, 7):
        q[i] /= norm


@numba.njit(cache=True, nogil=True)
def joint_torques(T, x, t0, tau):
    """τ = T x + t0 into ``tau``; returns whether every entry is finite."""
    finite = True
    for i in range(T.shape[0]):
        acc = t0[i]
        for j in range(T.shape[1]):
            acc += T[i, j] * x[j]
        tau[i] = acc
        finite = finite and math.isfinite(acc)
    return finite
