"""Where each robot's default walking reference comes from, and a standing reference for tests.

HRP-2 (the default robot): ``gym.make("HRP2Walk-v0")`` never plans: it loads the small shipped
file ``envs/assets/default_walk.npz`` (:func:`default_reference_path`,
:func:`load_default_reference`). That file is the ADMM consensus plan
(``planner.admm.plan_walk``) of the default gait (3 steps of 0.40 m, 190 intervals of 20 ms),
made offline by ``scripts/make_default_reference.py``; ``tests/test_env.py`` re-plans it and
checks that the shipped file is up to date. HRP-2's env never imports the planner's solvers
(only ``planner.reference``/``errors``/``gait``).

Another robot (``TalosWalk-v0``, ``G1Walk-v0``): no walk is shipped (Talos's model may not be
redistributed, nor anything derived from it). Its default walk is the ADMM plan of the robot's
default gait, ``plan_walk(**robot.planner_arguments(), gait=robot.gait())``, planned at first use
(5-15 s) and kept in the cache, ``envs.robots.cache_dir() / "references" /
f"{robot.name}_default_walk.npz"`` (written atomically). A cached walk is used while it was
planned for the robot as it is now (its model file's SHA-256 and Pinocchio fingerprint,
``robot.identity()``); one for a changed model, or a damaged file, is planned again. Planning
is deterministic, so every process that plans it writes the same walk.

:func:`standing_reference` builds, without the planner, the robot's half-sitting held still with
gravity-compensating torques and half the weight on each sole (contact inverse dynamics).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

from envs.robots import ASSETS, HRP2_LEGS, Robot, cache_dir, get_robot
from planner.errors import ReferenceFileError
from planner.reference import WalkingReference

DEFAULT_REFERENCE = ASSETS / "default_walk.npz"
"""The default robot's (HRP-2's) shipped default walk."""


def cached_reference_path(robot: str | Robot) -> Path:
    """Where ``robot``'s planned default walk is kept: ``envs.robots.cache_dir() / "references" /
    f"{robot.name}_default_walk.npz"``."""
    return cache_dir() / "references" / f"{get_robot(robot).name}_default_walk.npz"


def plan_default_walk(robot: str | Robot) -> WalkingReference:
    """The ADMM plan of ``robot``'s default gait, ``plan_walk(**robot.planner_arguments(),
    gait=robot.gait(), settings=robot.planner_settings())`` (5-30 s; deterministic)."""
    from planner.admm import plan_walk
    robot = get_robot(robot)
    result = plan_walk(**robot.planner_arguments(), gait=robot.gait(), method="admm",
                       settings=robot.planner_settings())
    return result.reference


def expected_plan_meta(robot: str | Robot) -> dict:
    """``meta["version"]``, ``["gait"]`` and ``["settings"]`` of ``robot``'s default walk as
    this planner plans it (the settings as a plan records them: the sole size is the robot's)."""
    import dataclasses
    import json

    from planner import __version__
    robot = get_robot(robot)
    settings = robot.planner_settings()
    settings = dataclasses.replace(settings, wholebody=dataclasses.replace(
        settings.wholebody, sole_half_size=tuple(robot.sole_half_size)))
    return json.loads(json.dumps({"version": __version__, "gait": robot.gait().to_dict(),
                                  "settings": settings.to_dict()}))


def _planned_as_today(robot: Robot, reference: WalkingReference) -> bool:
    """Whether a cached walk was planned by this planner version, on the robot's default gait
    and with its settings."""
    return all(reference.meta.get(key) == value for key, value in expected_plan_meta(robot).items())


def default_reference_path(robot: str | Robot = HRP2_LEGS) -> Path:
    """The file of ``robot``'s default walk: HRP-2's the shipped ``envs/assets/default_walk.npz``;
    another robot's :func:`cached_reference_path`, planned first (:func:`plan_default_walk`,
    written atomically) when it is missing, damaged, planned for another version of the
    robot's model, or by another planner version, gait or settings (see the module docstring)."""
    robot = get_robot(robot)
    if robot == HRP2_LEGS:
        return DEFAULT_REFERENCE
    path = cached_reference_path(robot)
    try:
        fresh = _planned_as_today(robot, WalkingReference.load(path, **robot.identity()))
    except ReferenceFileError:
        fresh = False
    if not fresh:
        plan_default_walk(robot).save(path)  # (atomic: a temporary file renamed over path)
    return path


def load_default_reference(robot: str | Robot = HRP2_LEGS) -> WalkingReference:
    """``robot``'s default walk (:func:`default_reference_path`), checked against its model
    (``robot.identity()``)."""
    robot = get_robot(robot)
    return WalkingReference.load(default_reference_path(robot), **robot.identity())


def _meta(robot: Robot, source: str, **extra) -> dict:
    return {"robot": {"file": robot.mjcf, "sha256": robot.sha256()}, "source": source, **extra}


def contact_inverse_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                             a: np.ndarray, contacts, share: float = 0.5,
                             sole_frames: tuple[str, str] = HRP2_LEGS.sole_frames
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques (nj,) and sole wrenches (2, 6) realising acceleration ``a`` at (q, v), the
    soles being the frames ``sole_frames`` [left, right] (by default the default robot's).

    The wrenches satisfy the floating-base rows exactly; in double support, among those, the one
    closest (least squares) to ``share`` of the needed force on the left sole, the rest on the right.
    """
    ids = [model.getFrameId(name) for name in sole_frames]
    tau_full = pin.rnea(model, data, q, v, a)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    jacs = [pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED) for fid in ids]
    active = [i for i in range(2) if contacts[i]]
    Jb = np.hstack([jacs[i][:, :6].T for i in active])  # (6, 6 n_active)
    wrenches = np.zeros((2, 6))
    if len(active) == 1:
        f = np.linalg.solve(Jb, tau_full[:6])
    else:
        # weighted least norm, torques 100x costlier than forces: the normal-force split follows
        # from the moment balance and the CoPs stay near the sole centres
        w_inv = np.tile([1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-2], 2)
        f = w_inv * (Jb.T @ np.linalg.solve((Jb * w_inv) @ Jb.T, tau_full[:6]))
    for j, i in enumerate(active):
        wrenches[i] = f[6 * j:6 * j + 6]
    tau = tau_full[6:] - sum(jacs[i][:, 6:].T @ wrenches[i] for i in range(2))
    return tau, wrenches


def _sole_positions(model, data, q, sole_frames):
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[model.getFrameId(name)].translation for name in sole_frames])


def standing_reference(duration: float = 2.0, dt: float = 0.02,
                       robot: str | Robot = HRP2_LEGS) -> WalkingReference:
    """``robot``'s half-sitting held still for ``duration`` [s], gravity compensated, both soles
    in contact."""
    robot = get_robot(robot)
    model = robot.pinocchio_model()
    data = model.createData()
    q0 = robot.half_sitting_configuration()
    n = int(round(duration / dt))
    zero = np.zeros(model.nv)
    tau, wrenches = contact_inverse_dynamics(model, data, q0, zero, zero, (True, True),
                                             sole_frames=robot.sole_frames)
    soles = _sole_positions(model, data, q0, robot.sole_frames)
    com = pin.centerOfMass(model, data, q0)
    return WalkingReference(
        t=dt * np.arange(n + 1), q=np.tile(q0, (n + 1, 1)), v=np.zeros((n + 1, model.nv)),
        tau=np.tile(tau, (n, 1)), contacts=np.ones((n + 1, 2), dtype=bool),
        wrenches=np.tile(wrenches, (n, 1, 1)), com=np.tile(com, (n + 1, 1)),
        momentum=np.zeros((n + 1, 6)), centroidal_com=np.tile(com, (n + 1, 1)),
        centroidal_momentum=np.zeros((n + 1, 6)), centroidal_wrenches=np.tile(wrenches, (n, 1, 1)),
        footsteps=soles[None], sole_positions=np.tile(soles, (n + 1, 1, 1)),
        meta=_meta(robot, "standing_reference", duration=duration, dt=dt))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Write a standing reference (the default walk is "
                                     "made by scripts/make_default_reference.py).")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--duration", type=float, default=2.0, help="[s]")
    args = parser.parse_args(argv)
    ref = standing_reference(args.duration)
    print(f"wrote {ref.save(args.out)}: {ref.n_knots} knots, {ref.duration:.2f} s")


__all__ = ["ReferenceFileError", "default_reference_path", "load_default_reference",
           "cached_reference_path", "plan_default_walk", "standing_reference",
           "contact_inverse_dynamics"]

if __name__ == "__main__":
    main()
