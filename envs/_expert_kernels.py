"""Compiled (Numba) pieces of the expert's control step (:mod:`envs.expert`): the state
conversion at its start and the feasibility test of its KKT solution at its end,
each a few dozen numpy calls of ~0.5 µs otherwise (issue 15: the expert in the loop at ≥ 50 %
of the ``mj_step`` rate). ``tests/test_expert.py`` checks both against numpy computations."""

from __future__ import annotations

import math

import numba
import numpy as np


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
