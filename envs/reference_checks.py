"""Checks that a :class:`~planner.reference.WalkingReference` can drive a robot in the env.

:func:`check_reference` raises :class:`planner.ReferenceFileError` naming the key (and the
source) for every malformed reference the env could otherwise accept silently or fail on with
a raw numpy error (issue 9):

- column counts for the robot (``robot=``, HRP-2's legs by default): ``q`` has ``robot.nq``
  (19 for 12 leg joints), ``v`` ``robot.nv`` (18), ``tau`` ``robot.nj`` (12) columns;
  ``contacts`` is (N+1, 2); ``wrenches`` (N, 2, 6); ``com`` (N+1, 3); ``sole_positions``
  (N+1, 2, 3); ``sole_rotations`` (N+1, 2, 3, 3); ``footsteps`` (S+1, 2, 3) with S ≥ 0 and
  ``footstep_yaws`` (S+1, 2);
- at least two knots;
- a time grid ``t`` that starts at 0, is strictly increasing and uniform (the env and the
  expert both index the reference as ``k = ⌊t / dt⌋``);
- finite values in every array;
- unit base quaternions in ``q`` (to 10⁻⁶);
- rotation matrices in ``sole_rotations`` (RᵀR = I and det R = 1, to 10⁻⁶).
"""

from __future__ import annotations

import numpy as np

from envs.robots import HRP2_LEGS, Robot, get_robot
from planner.errors import ReferenceFileError
from planner.reference import ARRAY_KEYS, WalkingReference, field_shapes

GRID_TOLERANCE = 1e-9
"""[s] the largest accepted deviation of a knot time from ``k · dt`` (and of t[0] from 0)."""


def _fail(source: str, key: str, message: str) -> None:
    raise ReferenceFileError(f"walking reference {source}: key {key!r} {message}")


def check_reference(reference: WalkingReference, source: str = "(in memory)",
                    robot: str | Robot = HRP2_LEGS) -> None:
    """Raise :class:`ReferenceFileError` naming the key if ``reference`` cannot drive the env of
    ``robot`` (a name or an :class:`envs.robots.Robot`)."""
    robot = get_robot(robot)
    nq, nv, nj = robot.nq, robot.nv, robot.nj
    t = np.asarray(reference.t)
    if t.ndim != 1:
        _fail(source, "t", f"must be 1-D, has shape {t.shape}")
    if len(t) < 2:
        _fail(source, "t", f"must hold at least two knots, holds {len(t)}")
    n = len(t) - 1
    for key, shape in field_shapes(n, nq, nv, nj).items():
        arr = np.asarray(getattr(reference, key))
        if arr.shape != shape:
            _fail(source, key, f"has shape {arr.shape}, expected {shape} for this robot "
                               f"(nq = {nq}, nv = {nv}, {nj} actuated joints) and N = {n} "
                               f"intervals ({robot.name})")
    footsteps = np.asarray(reference.footsteps)
    if footsteps.ndim != 3 or footsteps.shape[0] < 1 or footsteps.shape[1:] != (2, 3):
        _fail(source, "footsteps", f"has shape {footsteps.shape}, expected (S+1, 2, 3)")
    if np.shape(reference.footstep_yaws) != footsteps.shape[:2]:
        _fail(source, "footstep_yaws", f"has shape {np.shape(reference.footstep_yaws)}, expected "
                                       f"{footsteps.shape[:2]} (one heading per footstep)")
    for key in ARRAY_KEYS:
        arr = np.asarray(getattr(reference, key))
        if arr.dtype == bool:
            continue
        if not np.issubdtype(arr.dtype, np.number):
            _fail(source, key, f"must be numeric, has dtype {arr.dtype}")
        bad = ~np.isfinite(arr)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            _fail(source, key, f"holds {int(bad.sum())} non-finite values (first at index {first})")
    contacts = np.asarray(reference.contacts)
    if contacts.dtype != bool and not np.isin(contacts, (0, 1)).all():
        _fail(source, "contacts", "must hold booleans (0 or 1)")
    if abs(t[0]) > GRID_TOLERANCE:
        _fail(source, "t", f"must start at 0, starts at {t[0]!r}")
    steps = np.diff(t)
    if not (steps > 0).all():
        k = int(np.argmax(steps <= 0))
        _fail(source, "t", f"must be strictly increasing, t[{k + 1}] = {t[k + 1]!r} <= "
                           f"t[{k}] = {t[k]!r}")
    dt = (t[-1] - t[0]) / n
    deviation = np.abs(t - dt * np.arange(n + 1))
    if deviation.max() > GRID_TOLERANCE:
        k = int(np.argmax(deviation))
        _fail(source, "t", f"must be a uniform grid, t[{k}] = {t[k]!r} is {deviation[k]:.3g} s "
                           f"off {k} · dt (dt = {dt!r} s)")
    norms = np.linalg.norm(np.asarray(reference.q)[:, 3:7], axis=1)
    if np.abs(norms - 1.0).max() > 1e-6:
        k = int(np.argmax(np.abs(norms - 1.0)))
        _fail(source, "q", f"base quaternion (columns 3-6) at knot {k} has norm {norms[k]!r}, not 1")
    R = np.asarray(reference.sole_rotations, dtype=float)
    off = np.abs(np.einsum("...ji,...jk->...ik", R, R) - np.eye(3)).max(axis=(-2, -1))
    off = np.maximum(off, np.abs(np.linalg.det(R) - 1.0))
    if off.max() > 1e-6:
        k, i = (int(x) for x in np.unravel_index(np.argmax(off), off.shape))
        _fail(source, "sole_rotations", f"at knot {k}, sole {i} is not a rotation matrix "
                                        f"(off by {off.max():.3g})")


__all__ = ["check_reference", "GRID_TOLERANCE"]
