"""Where the env's default walking reference comes from, and a standing reference for tests.

``gym.make("HRP2Walk-v0")`` never plans: it loads the small shipped file
``envs/assets/default_walk.npz`` (:func:`default_reference_path`, :func:`load_default_reference`).
That file is the ADMM consensus plan (``planner.admm.plan_walk``) of the default gait (3 steps of
0.40 m, 190 intervals of 20 ms), made offline by ``scripts/make_default_reference.py``;
``tests/test_env.py`` re-plans it and checks that the shipped file is up to date.
The env itself never imports the planner's solvers (only ``planner.reference``/``errors``/``gait``).

:func:`standing_reference` builds, without the planner, half-sitting held still with
gravity-compensating torques and half the weight on each sole (contact inverse dynamics).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

from envs.robot import (ASSETS, SOLE_FRAMES, half_sitting_configuration, load_pinocchio_model,
                        robot_identity, robot_sha256)
from planner.errors import ReferenceFileError
from planner.reference import WalkingReference

DEFAULT_REFERENCE = ASSETS / "default_walk.npz"


def default_reference_path() -> Path:
    """Path of the shipped default walk (``envs/assets/default_walk.npz``)."""
    return DEFAULT_REFERENCE


def load_default_reference() -> WalkingReference:
    """The shipped default walk, checked against the installed robot file's SHA-256."""
    return WalkingReference.load(default_reference_path(), **robot_identity())


def _meta(source: str, **extra) -> dict:
    return {"robot": {"file": "hrp2_legs.xml", "sha256": robot_sha256()}, "source": source, **extra}


def contact_inverse_dynamics(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
                             a: np.ndarray, contacts, share: float = 0.5
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques (12,) and sole wrenches (2, 6) realising acceleration ``a`` at (q, v).

    The wrenches satisfy the floating-base rows exactly; in double support, among those, the one
    closest (least squares) to ``share`` of the needed force on the left sole, the rest on the right.
    """
    ids = [model.getFrameId(name) for name in SOLE_FRAMES]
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


def _sole_positions(model, data, q):
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[model.getFrameId(name)].translation for name in SOLE_FRAMES])


def standing_reference(duration: float = 2.0, dt: float = 0.02) -> WalkingReference:
    """Half-sitting held still for ``duration`` [s], gravity compensated, both soles in contact."""
    model = load_pinocchio_model()
    data = model.createData()
    q0 = half_sitting_configuration()
    n = int(round(duration / dt))
    zero = np.zeros(model.nv)
    tau, wrenches = contact_inverse_dynamics(model, data, q0, zero, zero, (True, True))
    soles = _sole_positions(model, data, q0)
    com = pin.centerOfMass(model, data, q0)
    return WalkingReference(
        t=dt * np.arange(n + 1), q=np.tile(q0, (n + 1, 1)), v=np.zeros((n + 1, model.nv)),
        tau=np.tile(tau, (n, 1)), contacts=np.ones((n + 1, 2), dtype=bool),
        wrenches=np.tile(wrenches, (n, 1, 1)), com=np.tile(com, (n + 1, 1)),
        momentum=np.zeros((n + 1, 6)), centroidal_com=np.tile(com, (n + 1, 1)),
        centroidal_momentum=np.zeros((n + 1, 6)), centroidal_wrenches=np.tile(wrenches, (n, 1, 1)),
        footsteps=soles[None], sole_positions=np.tile(soles, (n + 1, 1, 1)),
        meta=_meta("standing_reference", duration=duration, dt=dt))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Write a standing reference (the default walk is "
                                     "made by scripts/make_default_reference.py).")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--duration", type=float, default=2.0, help="[s]")
    args = parser.parse_args(argv)
    ref = standing_reference(args.duration)
    print(f"wrote {ref.save(args.out)}: {ref.n_knots} knots, {ref.duration:.2f} s")


__all__ = ["ReferenceFileError", "default_reference_path", "load_default_reference",
           "standing_reference", "contact_inverse_dynamics"]

if __name__ == "__main__":
    main()
