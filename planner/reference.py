"""`WalkingReference`: the walk the planner outputs, the contract between planner and env.

One ``.npz`` file, readable without this code (``numpy.load``). Keys, shapes, units, frames:

=======================  =============  ==========================================================
key                      shape          meaning
=======================  =============  ==========================================================
``t``                    (N+1,)         knot times [s]
``q``                    (N+1, nq)      configuration, Pinocchio convention: base position [m],
                                        base quaternion (x, y, z, w), joint angles [rad]
``v``                    (N+1, nv)      velocity, Pinocchio convention: base twist in the base
                                        frame [m/s, rad/s], joint rates [rad/s]
``tau``                  (N, nj)        joint torques [N m], held over interval k
``contacts``             (N+1, 2)       bool, soles in contact on interval k, order [left, right]
``wrenches``             (N, 2, 6)      whole-body contact wrench [force N; torque N m] of each
                                        sole at the sole frame origin, world-aligned axes
``com``                  (N+1, 3)       whole-body CoM(q) [m, world]
``momentum``             (N+1, 6)       whole-body A_g(q) v = [m ċ; L] about the CoM [kg m/s, kg m²/s]
``centroidal_com``       (N+1, 3)       centroidal c [m, world]
``centroidal_momentum``  (N+1, 6)       centroidal [m ċ; L] about the CoM, world axes
``centroidal_wrenches``  (N, 2, 6)      centroidal contact wrenches, same convention as ``wrenches``
``footsteps``            (S+1, 2, 3)    sole positions [m, world] after each of the S steps
``sole_positions``       (N+1, 2, 3)    nominal sole positions of the gait [m, world]
``sole_rotations``       (N+1, 2, 3, 3) nominal sole orientations of the gait: rotation matrix
                                        world from sole (column j = sole axis j in world axes;
                                        sole x forward, z up out of the sole), [left, right];
                                        flat soles: R_z(yaw), yaw positive to the left (about
                                        world z); the identity on straight walks
``footstep_yaws``        (S+1, 2)       sole headings [rad, about world z, + left] after each of
                                        the S steps, beside ``footsteps``
``meta``                 ()             JSON string: robot file name and SHA-256, gait parameters,
                                        solver settings, per-iteration residuals and timings,
                                        package version, ``format_version``
=======================  =============  ==========================================================

Format versions (``meta["format_version"]``, :data:`FORMAT_VERSION`): 1 (no such entry) has no
``sole_rotations`` or ``footstep_yaws``: such a file loads with identity sole rotations and zero
footstep headings (its walks were straight and flat; a file of version 1 whose ``meta`` says
it turned is refused). 2 adds both keys. A file of a later version than this code reads is
refused with :class:`ReferenceFileError`.
"""

from __future__ import annotations

import json
import os
import secrets
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import ReferenceFileError

ARRAY_KEYS = ("t", "q", "v", "tau", "contacts", "wrenches", "com", "momentum",
              "centroidal_com", "centroidal_momentum", "centroidal_wrenches",
              "footsteps", "sole_positions", "sole_rotations", "footstep_yaws")
ORIENTATION_KEYS = ("sole_rotations", "footstep_yaws")
"""The keys format version 2 added (absent from version-1 files)."""
FORMAT_VERSION = 2
"""The reference file format this code writes (``meta["format_version"]``)."""


def field_shapes(n_knots: int, nq: int | None = None, nv: int | None = None,
                 nu: int | None = None) -> dict[str, tuple]:
    """The shape of each per-knot array of a reference of ``n_knots`` intervals (see the module
    docstring); ``None`` where the robot's nq, nv or actuator count is not given."""
    n = n_knots
    return {
        "q": (n + 1, nq), "v": (n + 1, nv), "tau": (n, nu), "contacts": (n + 1, 2),
        "wrenches": (n, 2, 6), "com": (n + 1, 3), "momentum": (n + 1, 6),
        "centroidal_com": (n + 1, 3), "centroidal_momentum": (n + 1, 6),
        "centroidal_wrenches": (n, 2, 6), "sole_positions": (n + 1, 2, 3),
        "sole_rotations": (n + 1, 2, 3, 3),
    }


@dataclass(frozen=True)
class ReferenceSample:
    """The reference at one time ``t`` (see :meth:`WalkingReference.at`)."""

    t: float
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    contacts: np.ndarray
    wrenches: np.ndarray
    com: np.ndarray
    sole_positions: np.ndarray


def _strict_json(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, so that ``json.dumps(...,
    allow_nan=False)`` writes strict JSON (``null``, not the ``NaN`` that strict readers reject)."""
    if isinstance(value, dict):
        return {key: _strict_json(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_strict_json(item) for item in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.ndarray):
        return _strict_json(value.tolist())
    return value


def _create_temporary(path: Path) -> tuple[int, str]:
    """A new, empty file beside ``path`` with a unique hidden name: its descriptor and name.

    Created by ``os.open`` with mode 0o666, which the umask then narrows as it does for
    ``open()`` (``tempfile.mkstemp`` would make it 0o600, and the rename would keep that)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        tmp = str(path.parent / f".{path.stem}.{secrets.token_hex(8)}.npz.tmp")
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:
            continue


def _slerp(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (any component order), shortest arc."""
    dot = float(np.dot(q0, q1))
    if dot < 0.0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        out = q0 + s * (q1 - q0)
        return out / np.linalg.norm(out)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    return (np.sin((1 - s) * theta) * q0 + np.sin(s * theta) * q1) / np.sin(theta)


@dataclass
class WalkingReference:
    """A planned walk; see the module docstring for every field's shape, unit and frame."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    contacts: np.ndarray
    wrenches: np.ndarray
    com: np.ndarray
    momentum: np.ndarray
    centroidal_com: np.ndarray
    centroidal_momentum: np.ndarray
    centroidal_wrenches: np.ndarray
    footsteps: np.ndarray
    sole_positions: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    sole_rotations: np.ndarray | None = None
    """(N+1, 2, 3, 3), world from sole; None: the identity (a straight, flat walk)."""
    footstep_yaws: np.ndarray | None = None
    """(S+1, 2) [rad]; None: zeros."""

    def __post_init__(self) -> None:
        n = len(self.t) - 1
        if self.sole_rotations is None:
            self.sole_rotations = np.broadcast_to(np.eye(3), (n + 1, 2, 3, 3)).copy()
        if self.footstep_yaws is None:
            self.footstep_yaws = np.zeros(np.shape(self.footsteps)[:2])
        self.sole_rotations = np.asarray(self.sole_rotations, dtype=float)
        self.footstep_yaws = np.asarray(self.footstep_yaws, dtype=float)
        for key, shape in field_shapes(n).items():
            arr = getattr(self, key)
            if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
                raise ReferenceFileError(
                    f"walking reference field {key!r} has shape {arr.shape}, expected {shape} "
                    f"for N = {n} intervals")

    # ------------------------------------------------------------------ queries
    @property
    def n_knots(self) -> int:
        return len(self.t) - 1

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def sole_yaws(self) -> np.ndarray:
        """(N+1, 2) sole headings [rad, about world z, + left] from ``sole_rotations``."""
        R = self.sole_rotations
        return np.arctan2(R[..., 1, 0], R[..., 0, 0])

    @property
    def robot_sha256(self) -> str | None:
        return self.meta.get("robot", {}).get("sha256")

    def at(self, time: float) -> ReferenceSample:
        """The reference at ``time`` [s], clamped to [0, duration].

        Configuration: base position and joints interpolated linearly, the base quaternion by
        slerp (a geodesic on R³ × SO(3)); velocity linearly; torques, wrenches and contacts
        are held over each interval (they are piecewise constant in both problems).
        """
        time = float(np.clip(time, self.t[0], self.t[-1]))
        k = int(min(np.searchsorted(self.t, time, side="right") - 1, self.n_knots - 1))
        k = max(k, 0)
        s = (time - self.t[k]) / (self.t[k + 1] - self.t[k])
        q0, q1 = self.q[k], self.q[k + 1]
        q = q0 + s * (q1 - q0)
        q[3:7] = _slerp(q0[3:7], q1[3:7], s)
        v = self.v[k] + s * (self.v[k + 1] - self.v[k])
        com = self.com[k] + s * (self.com[k + 1] - self.com[k])
        soles = self.sole_positions[k] + s * (self.sole_positions[k + 1] - self.sole_positions[k])
        contact_knot = k + 1 if s >= 1.0 else k
        return ReferenceSample(time, q, v, self.tau[k].copy(), self.contacts[contact_knot].copy(),
                               self.wrenches[k].copy(), com, soles)

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | os.PathLike) -> Path:
        """Write one ``.npz`` atomically (a temporary file renamed over ``path``); ``meta`` as
        strict JSON (non-finite numbers written as ``null``). The file's mode is the one
        ``open()`` would give it (0o666 less the umask: 0o644 under umask 022), not the
        owner-only 0o600 of a ``tempfile.mkstemp`` file, so that others can read the walk."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_suffix(".npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {key: np.asarray(getattr(self, key)) for key in ARRAY_KEYS}
        fd, tmp = _create_temporary(path)
        try:
            with os.fdopen(fd, "wb") as f:
                meta = json.dumps(_strict_json(self.meta), sort_keys=True, allow_nan=False)
                np.savez(f, meta=np.array(meta), **arrays)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, robot_sha256: str | None = None,
             model_fingerprint: str | None = None) -> "WalkingReference":
        """Read a reference written by :meth:`save`.

        Raises :class:`ReferenceFileError` when the file is missing, truncated or corrupt, lacks
        a key, is of a later format version, or (with ``robot_sha256`` or ``model_fingerprint``)
        was made for another robot (:meth:`check_robot`). Version-1 files (no sole
        orientations) load with identity orientations.
        """
        path = Path(path)
        if not path.is_file():
            raise ReferenceFileError(f"walking reference {path} does not exist")
        not_a_reference = f"walking reference {path} is damaged or not a WalkingReference"
        try:
            archive = np.load(path, allow_pickle=False)
        except ValueError:
            # numpy found neither an .npz (zip) nor an .npy header and would unpickle the
            # bytes; its message suggests allow_pickle=, which is never the fix here
            raise ReferenceFileError(f"{not_a_reference}: it is not an .npz archive") from None
        except (zipfile.BadZipFile, EOFError, OSError) as exc:
            raise ReferenceFileError(f"walking reference {path} is truncated or corrupt: {exc}") from exc
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ReferenceFileError(f"{not_a_reference}: it holds one .npy array, not an .npz "
                                     f"archive of named arrays")
        try:
            with archive as data:
                if not set(ARRAY_KEYS) & set(data.files):
                    raise ReferenceFileError(f"{not_a_reference}: it has none of a reference's "
                                             f"arrays (it holds {sorted(data.files)})")
                meta = json.loads(str(data["meta"])) if "meta" in data.files else None
                if "meta" in data.files and not isinstance(meta, dict):
                    raise ReferenceFileError(f"{not_a_reference}: its meta is not a JSON object")
                version = meta.get("format_version", 1) if isinstance(meta, dict) else None
                if isinstance(version, int) and version > FORMAT_VERSION:
                    raise ReferenceFileError(
                        f"walking reference {path} has format version {version}; this code reads "
                        f"versions up to {FORMAT_VERSION}: update the package")
                required = ARRAY_KEYS if version != 1 else tuple(
                    key for key in ARRAY_KEYS if key not in ORIENTATION_KEYS)
                missing = [key for key in required + ("meta",) if key not in data.files]
                if missing:
                    raise ReferenceFileError(f"{not_a_reference}: it lacks the keys {missing}")
                arrays = {key: data[key] for key in ARRAY_KEYS if key in data.files}
        except ReferenceFileError:
            raise
        except ValueError as exc:
            if "allow_pickle" in str(exc):  # an object array: never in a reference
                raise ReferenceFileError(f"{not_a_reference}: it holds object (pickled) "
                                         f"arrays") from None
            raise ReferenceFileError(f"walking reference {path} is truncated or corrupt: {exc}") from exc
        except (zipfile.BadZipFile, EOFError, OSError) as exc:
            raise ReferenceFileError(f"walking reference {path} is truncated or corrupt: {exc}") from exc
        if version == 1 and "sole_rotations" not in arrays:
            gait = meta.get("gait", {}) if isinstance(meta.get("gait"), dict) else {}
            if gait.get("turn", 0) or gait.get("lateral", 0):
                raise ReferenceFileError(
                    f"walking reference {path} is of format version 1 (no sole orientations) but "
                    f"its gait turns or steps sideways (turn {gait.get('turn')}, lateral "
                    f"{gait.get('lateral')}): re-plan it")
        try:
            arrays["contacts"] = arrays["contacts"].astype(bool)
            reference = cls(**arrays, meta=meta)
        except (ReferenceFileError, TypeError, ValueError, IndexError) as exc:
            raise ReferenceFileError(f"{not_a_reference}: {exc}") from exc
        reference.check_robot(robot_sha256, model_fingerprint, source=f"walking reference {path}")
        return reference

    def check_robot(self, robot_sha256: str | None = None, model_fingerprint: str | None = None,
                    source: str = "walking reference") -> None:
        """Raise :class:`ReferenceFileError` unless this walk was planned for the robot given by
        the SHA-256 of its model file and/or the fingerprint of its Pinocchio model
        (:func:`planner.model_identity.model_fingerprint`, which every plan records). Each one
        given is compared where the walk records it; at least one must be comparable."""
        if robot_sha256 is None and model_fingerprint is None:
            return
        robot = self.meta.get("robot", {}) if isinstance(self.meta.get("robot"), dict) else {}
        replan = ("plan it again for this robot: scripts/plan.py --robot NAME, or plan_walk("
                  "**robot.planner_arguments(), gait=..., settings=robot.planner_settings()) with "
                  "its envs.robots description")
        compared = False
        if model_fingerprint is not None and robot.get("model_fingerprint") is not None:
            if robot["model_fingerprint"] != model_fingerprint:
                raise ReferenceFileError(
                    f"{source} was planned for another robot model (fingerprint "
                    f"{robot['model_fingerprint'][:12]}…, this one's {model_fingerprint[:12]}…): {replan}")
            compared = True
        if robot_sha256 is not None and robot.get("sha256") is not None:
            if robot["sha256"] != robot_sha256:
                raise ReferenceFileError(
                    f"{source} was made for robot file {robot.get('file')!r} with SHA-256 "
                    f"{robot['sha256']}, not the installed model (SHA-256 {robot_sha256}): {replan}")
            compared = True
        if not compared:
            raise ReferenceFileError(
                f"{source} records no robot (its meta has neither the model's fingerprint nor the "
                f"robot file's SHA-256), so it cannot be checked against this robot: {replan}")

    def equals(self, other: "WalkingReference") -> bool:
        """Exact equality of every array and of ``meta``."""
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name))
                   for f in fields(self) if f.name != "meta") and self.meta == other.meta
