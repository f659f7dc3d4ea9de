"""The numeric core of ``HRP2WalkEnv``'s observation step, compiled with Numba.

One call does what would otherwise take ~45 numpy calls of ~0.5 µs each (the reference
interpolated at the current time, the reward errors of every part, the base-frame vectors of
the observation), so that the env's own time per step stays small next to MuJoCo's physics
(issue 15: ≥ 80 % of the ``mj_step`` rate with random actions). ``HRP2WalkEnv._observe``
documents the quantities; ``tests/test_env.py`` checks them against an independent numpy
computation. Compiled on first use and cached on disk (``cache=True``: Numba's own cache
folder next to this file, or its user-wide one where that is not writable).
"""

from __future__ import annotations

import math

import numba
import numpy as np

N_OUT = 14
"""Length of the kernel's scalar output: the five reward terms, the squared errors of the CoM,
left sole, right sole, joints and base position, the base, left and right sole orientation
errors [rad] and the base tilt [rad]."""


@numba.njit(cache=True, nogil=True)
def observe(src, cur_index, obs_index, segments, rotated_index, preview_joint_index,
            heading_index, scalar_index, packed_k, diff_k, s, rot, preview_rows_k,
            preview_joints_k, t, duration, contact_left, contact_right, terms,
            k_sole_orientation, obs, cur, ref, out):
    """Fill ``obs`` (the observation), ``cur`` and ``ref`` (the packed reward layout,
    24 + 2 nj) and ``out`` (:data:`N_OUT`,) in place, for a robot of nj joints
    (nj = ``preview_joints_k.shape[1]``; nq = 7 + nj).

    ``src``: the state read once ([qpos (nq), qvel (nq − 1), CoM (3), left sole, right sole (3
    each), sole quaternions (8)], MuJoCo's conventions, world frame). ``cur = src[cur_index]``
    is the state in the packed reward layout and ``ref = packed_k + s diff_k`` the reference there,
    linearly interpolated at fraction ``s`` of knot interval k. Per part (``segments``: the
    starts of the parts): e² = Σ (cur − ref)², and for the quaternion parts the angle
    2 acos(|cur · ref| / ‖ref‖) [rad]. Rewards w exp(−k x) with ``terms`` (5, 2) = (w, k) of the
    joint, joint velocity, CoM, sole and base orientation terms. The observation: ``src``
    gathered at ``obs_index``, then the rows [−e_z, base linear velocity, preview points minus
    the base position] times ``rot`` (the base rotation, world from base: rows @ R gives
    base-frame vectors) at ``rotated_index``, the preview soles' x-axis headings in the base frame
    at ``heading_index``, the preview joint errors at ``preview_joint_index``, and at
    ``scalar_index`` (5,) the phase (sine, cosine), the time left [s] and the reference
    contact flags [left, right].
    """
    nq = 7 + preview_joints_k.shape[1]
    n_seg = segments.shape[0]
    sq = np.zeros(n_seg)
    dots = np.zeros(n_seg)
    norms = np.zeros(n_seg)
    part = 0
    for i in range(cur_index.shape[0]):
        if part + 1 < n_seg and i >= segments[part + 1]:
            part += 1
        r = packed_k[i] + s * diff_k[i]
        c = src[cur_index[i]]
        ref[i] = r
        cur[i] = c
        e = c - r
        sq[part] += e * e
        dots[part] += c * r
        norms[part] += r * r
    angle = 2.0 * math.acos(min(abs(dots[3]) / math.sqrt(norms[3]), 1.0))
    left_angle = 2.0 * math.acos(min(abs(dots[7]) / math.sqrt(norms[7]), 1.0))
    right_angle = 2.0 * math.acos(min(abs(dots[8]) / math.sqrt(norms[8]), 1.0))
    out[0] = terms[0, 0] * math.exp(-terms[0, 1] * sq[4])
    out[1] = terms[1, 0] * math.exp(-terms[1, 1] * sq[5])
    out[2] = terms[2, 0] * math.exp(-terms[2, 1] * sq[0])
    out[3] = terms[3, 0] * math.exp(-terms[3, 1] * (sq[1] + sq[2])
                                    - k_sole_orientation * (left_angle ** 2 + right_angle ** 2))
    out[4] = terms[4, 0] * math.exp(-terms[4, 1] * angle * angle)
    out[5] = sq[0]
    out[6] = sq[1]
    out[7] = sq[2]
    out[8] = sq[4]
    out[9] = sq[6]
    out[10] = angle
    out[11] = left_angle
    out[12] = right_angle
    out[13] = math.acos(min(max(rot[2, 2], -1.0), 1.0))

    for i in range(obs_index.shape[0]):
        obs[i] = src[obs_index[i]]
    n_headings = heading_index.shape[0]
    for row in range(rotated_index.shape[0]):
        if row == 0:  # gravity direction −e_z
            y0, y1, y2 = 0.0, 0.0, -1.0
        elif row == 1:  # base linear velocity (world)
            y0, y1, y2 = src[nq], src[nq + 1], src[nq + 2]
        else:  # a preview point minus the base position
            y0 = preview_rows_k[row - 2, 0] - src[0]
            y1 = preview_rows_k[row - 2, 1] - src[1]
            y2 = preview_rows_k[row - 2, 2] - src[2]
        for col in range(3):
            obs[rotated_index[row, col]] = y0 * rot[0, col] + y1 * rot[1, col] + y2 * rot[2, col]
    first_axis = preview_rows_k.shape[0] - n_headings
    for j in range(n_headings):
        a0 = preview_rows_k[first_axis + j, 0]
        a1 = preview_rows_k[first_axis + j, 1]
        a2 = preview_rows_k[first_axis + j, 2]
        x = a0 * rot[0, 0] + a1 * rot[1, 0] + a2 * rot[2, 0]
        y = a0 * rot[0, 1] + a1 * rot[1, 1] + a2 * rot[2, 1]
        obs[heading_index[j]] = math.atan2(y, x)
    for a in range(preview_joint_index.shape[0]):
        for b in range(preview_joint_index.shape[1]):
            obs[preview_joint_index[a, b]] = preview_joints_k[a, b] - src[7 + b]
    phase = 2.0 * math.pi * t / duration
    obs[scalar_index[0]] = math.sin(phase)
    obs[scalar_index[1]] = math.cos(phase)
    obs[scalar_index[2]] = duration - t
    obs[scalar_index[3]] = contact_left
    obs[scalar_index[4]] = contact_right
