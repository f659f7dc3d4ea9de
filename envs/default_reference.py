"""Where the env's default walking reference comes from, and simple references for development.

``gym.make("HRP2Walk-v0")`` never plans: it loads the small shipped file
``envs/assets/default_walk.npz`` (:func:`default_reference_path`, :func:`load_default_reference`).
That file is regenerated offline by the planner; until the ADMM planner ships it, it is made by
:func:`kinematic_walking_reference` (``python -m envs.default_reference``).

Two references are built here without the planner:

- :func:`standing_reference`: half-sitting held still, gravity-compensating torques, half the
  weight on each sole;
- :func:`kinematic_walking_reference`: the gait's footsteps and swing arcs, a CoM trajectory from
  a ZMP least-squares fit (cart-table model) and inverse kinematics at each knot; velocities by
  finite differences and torques/wrenches by contact inverse dynamics, so the reference is
  dynamically consistent on the floating-base rows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

from envs.robot import (ASSETS, SOLE_FRAMES, half_sitting_configuration, leg_length,
                        load_pinocchio_model, robot_sha256)
from planner.errors import ReferenceFileError
from planner.gait import GaitParameters, build_gait
from planner.reference import WalkingReference

DEFAULT_REFERENCE = ASSETS / "default_walk.npz"
GRAVITY = 9.81


def default_reference_path() -> Path:
    """Path of the shipped default walk (``envs/assets/default_walk.npz``)."""
    return DEFAULT_REFERENCE


def load_default_reference() -> WalkingReference:
    """The shipped default walk, checked against the installed robot file's SHA-256."""
    return WalkingReference.load(default_reference_path(), robot_sha256=robot_sha256())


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


def _zmp_reference(gait) -> np.ndarray:
    """(N+1, 2) ZMP path: stance-sole centre in single support, linear blends in double support."""
    n = gait.n_knots
    zmp = np.zeros((n + 1, 2))
    mid0 = gait.footsteps[0, :, :2].mean(axis=0)
    centres = [mid0]
    for phase in gait.phases:
        if phase.swing_side is not None:
            stance = 1 - phase.swing_side
            centres.append(gait.sole_positions[phase.start, stance, :2])
    centres.append(gait.footsteps[-1, :, :2].mean(axis=0))
    ci = 0
    for phase in gait.phases:
        length = phase.stop - phase.start
        for kk in range(phase.start, phase.stop):
            if phase.swing_side is None:
                s = (kk - phase.start) / length
                s = 0.5 - 0.5 * np.cos(np.pi * s)
                zmp[kk] = (1 - s) * centres[ci] + s * centres[ci + 1]
            else:
                zmp[kk] = centres[ci]
        if phase.swing_side is None:
            ci += 1
    zmp[n] = centres[-1]
    return zmp


def _com_from_zmp(zmp: np.ndarray, height: float, dt: float, smooth: float = 1e-7) -> np.ndarray:
    """CoM xy (N+1, 2) whose cart-table ZMP c - h/g c̈ fits ``zmp``, starting and ending at rest."""
    n1 = zmp.shape[0]
    D2 = np.zeros((n1, n1))
    for k in range(1, n1 - 1):
        D2[k, k - 1:k + 2] = [1, -2, 1]
    D2 /= dt * dt
    P = np.eye(n1) - height / GRAVITY * D2
    D3 = np.diff(np.eye(n1), 3, axis=0) / dt ** 3
    big = 1e4
    E = np.zeros((4, n1))
    E[0, 0] = E[1, 1] = E[2, -1] = E[3, -2] = big
    lhs = np.vstack([P, np.sqrt(smooth) * D3, E])
    out = np.zeros((n1, 2))
    for d in range(2):
        rhs = np.concatenate([zmp[:, d], np.zeros(D3.shape[0]),
                              big * np.array([zmp[0, d], zmp[0, d], zmp[-1, d], zmp[-1, d]])])
        out[:, d] = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    return out


def _ik(model, data, q, com_target, sole_targets, iters: int = 30) -> np.ndarray:
    ids = [model.getFrameId(name) for name in SOLE_FRAMES]
    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        com = pin.centerOfMass(model, data, q, False)
        Jc = pin.jacobianCenterOfMass(model, data, q, False)
        rows, errs = [], []
        for fid, target in zip(ids, sole_targets):
            target_se3 = pin.SE3(np.eye(3), target)
            err = pin.log6(data.oMf[fid].actInv(target_se3)).vector
            rows.append(pin.getFrameJacobian(model, data, fid, pin.LOCAL))
            errs.append(err)
        rows.append(Jc)
        errs.append(com_target - com)
        base_rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        Jb = np.zeros((3, model.nv))
        Jb[:, 3:6] = np.eye(3)
        rows.append(Jb)
        errs.append(pin.log3(base_rot.T))
        J = np.vstack(rows)
        e = np.concatenate(errs)
        if np.linalg.norm(e) < 1e-10:
            break
        dq = np.linalg.solve(J.T @ J + 1e-10 * np.eye(model.nv), J.T @ e)
        q = pin.integrate(model, q, dq)
    return q


def kinematic_walking_reference(params: GaitParameters = GaitParameters()) -> WalkingReference:
    """A walk made without the planner: ZMP-fitted CoM, IK per knot, contact inverse dynamics."""
    model = load_pinocchio_model()
    data = model.createData()
    q0 = half_sitting_configuration()
    soles0 = _sole_positions(model, data, q0)
    start = soles0.mean(axis=0)
    start[2] = 0.0
    gait = build_gait(params, leg_length=leg_length(model), start=start)
    com0 = pin.centerOfMass(model, data, q0)
    height = float(com0[2])
    dt, n = gait.dt, gait.n_knots
    zmp = _zmp_reference(gait)
    com_xy = _com_from_zmp(zmp, height, dt)
    com_xy += com0[:2] - com_xy[0]
    sole_targets = gait.sole_positions.copy()
    sole_targets[..., 2] += soles0[0, 2]
    qs = np.zeros((n + 1, model.nq))
    q = q0.copy()
    for k in range(n + 1):
        q = _ik(model, data, q, np.array([*com_xy[k], height]), sole_targets[k])
        qs[k] = q
    vs = np.zeros((n + 1, model.nv))
    for k in range(1, n):
        vs[k] = pin.difference(model, qs[k - 1], qs[k + 1]) / (2 * dt)
    accs = np.diff(vs, axis=0) / dt
    taus = np.zeros((n, model.nv - 6))
    wrenches = np.zeros((n, 2, 6))
    for k in range(n):
        left = np.asarray(sole_targets[k, 0, :2])
        right = np.asarray(sole_targets[k, 1, :2])
        span = right - left
        share = 1.0 - float(np.clip(np.dot(zmp[k] - left, span) / np.dot(span, span), 0, 1))
        taus[k], wrenches[k] = contact_inverse_dynamics(model, data, qs[k], vs[k], accs[k],
                                                        gait.contacts[k], share)
    com = np.zeros((n + 1, 3))
    momentum = np.zeros((n + 1, 6))
    for k in range(n + 1):
        com[k] = pin.centerOfMass(model, data, qs[k])
        pin.computeCentroidalMomentum(model, data, qs[k], vs[k])
        momentum[k] = data.hg.vector
    soles = np.zeros((n + 1, 2, 3))
    for k in range(n + 1):
        soles[k] = _sole_positions(model, data, qs[k])
    return WalkingReference(
        t=gait.t.copy(), q=qs, v=vs, tau=taus, contacts=gait.contacts.copy(), wrenches=wrenches,
        com=com, momentum=momentum, centroidal_com=com.copy(), centroidal_momentum=momentum.copy(),
        centroidal_wrenches=wrenches.copy(), footsteps=gait.footsteps.copy(), sole_positions=soles,
        meta=_meta("kinematic_walking_reference", gait=params.to_dict()))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="(Re)make the default walk without the planner.")
    parser.add_argument("--out", type=Path, default=DEFAULT_REFERENCE)
    parser.add_argument("--standing", action="store_true", help="a standing reference instead")
    args = parser.parse_args(argv)
    ref = standing_reference() if args.standing else kinematic_walking_reference()
    print(f"wrote {ref.save(args.out)}: {ref.n_knots} knots, {ref.duration:.2f} s")


__all__ = ["ReferenceFileError", "default_reference_path", "load_default_reference",
           "standing_reference", "kinematic_walking_reference", "contact_inverse_dynamics"]

if __name__ == "__main__":
    main()
