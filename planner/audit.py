"""Physics audit of a :class:`~planner.reference.WalkingReference`, recomputed with Pinocchio.

Everything here is recomputed from the reference's saved ``q``, ``v`` and wrenches with
Pinocchio's own algorithms (forward kinematics, CoM, centroidal momentum), never with the
solvers' code, so it checks the plan rather than restating it. It answers the questions a
legged-robotics engineer asks of a walk before a robot takes it:

- are the knees bent (no kinematic singularity)? ``min_knee_flexion`` [rad];
- is the CoM height steady? ``com_height_peak_to_peak`` [m];
- do the stance soles stay put? ``stance_sole_drift`` [m], the largest distance a sole moves
  from where it stood at the start of each stance phase, over that phase;
- are touch-downs soft? ``touchdown_speed`` [m/s], the swing sole's speed one knot before each
  touch-down, by finite difference of its recomputed positions (and its speed at the knot);
- does it end at rest? ``final_rest`` = max(‖v_N‖∞, ‖L_N‖) [rad/s or m/s; kg m²/s];
- do both models agree? ``com_gap`` [m], ``linear_momentum_gap`` / ``angular_momentum_gap``
  as fractions of their peak; ``cone_violation`` [N], the worst violation of the wrench
  polytope (friction pyramid, CoP in the sole, unilaterality) by either model's wrenches;
- are the stored whole-body CoM and momentum the ones its ``q``, ``v`` give?
  ``stored_com_error`` [m], ``stored_momentum_error``.
- are the limits kept? ``joint_range_margin`` [rad], the smallest distance of a saved joint
  angle to its end of the model's range (``lowerPositionLimit``/``upperPositionLimit``,
  negative if outside), and ``torque_limit_margin`` [N m], the smallest ``effortLimit`` − |τ|;
- are lift-offs and touch-downs gradual? ``liftoff_force_fraction``, the largest normal force
  of a sole on its last stance interval before a lift-off, and ``touchdown_force_fraction``, on
  its first after a touch-down, as fractions of m g (m from the model); ``max_torque_jump``
  [N m], the largest change of a joint torque between consecutive intervals of the saved
  ``tau``, at interval ``max_torque_jump_knot`` (the change from it to the next).

Frames: world frame, z up; the soles are flat rectangles of half size (hx, hy) whose frame
origin is the sole centre; wrenches [f; τ] at the sole origin, world-aligned axes. The cone
check takes each wrench into its sole's frame first, [R_iᵀ f; R_iᵀ τ] with R_i the sole's
orientation recomputed from q (forward kinematics), so rotated soles (turning walks) are
checked against their own rectangle; the centroidal wrenches are checked in the soles the
centroidal model has, the gait's (``reference.sole_rotations``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pinocchio as pin

from planner.reference import WalkingReference


@dataclass(frozen=True)
class WalkAudit:
    """Measured properties of a walk (see the module docstring for each)."""

    min_knee_flexion: float
    com_height_peak_to_peak: float
    stance_sole_drift: float
    touchdown_speed: float
    touchdown_speed_at_contact: float
    final_rest: float
    com_gap: float
    linear_momentum_gap: float
    angular_momentum_gap: float
    cone_violation: float
    centroidal_cone_violation: float
    stored_com_error: float
    stored_momentum_error: float
    joint_range_margin: float
    torque_limit_margin: float
    liftoff_force_fraction: float
    touchdown_force_fraction: float
    max_torque_jump: float
    max_torque_jump_knot: int

    def to_dict(self) -> dict:
        return asdict(self)


def _cone_violation(wrenches: np.ndarray, contacts: np.ndarray, mu: float,
                    half_size: tuple[float, float], rotations: np.ndarray | None = None) -> float:
    """Largest violation [N or N m] of f_z ≥ 0, |f_x|, |f_y| ≤ μ/√2 f_z (the inner friction
    pyramid), |τ_x| ≤ hy f_z, |τ_y| ≤ hx f_z (CoP in the sole) and the yaw-torque bounds of a
    flat rectangular sole, over stance wrenches; a nonzero wrench on a swinging sole counts in
    full. ``rotations`` (N+1, 2, 3, 3), world from sole: the wrenches are taken into the sole
    frames first (identity when not given)."""
    hx, hy = half_size
    worst = 0.0
    n = wrenches.shape[0]
    for k in range(n):
        for side in (0, 1):
            f, tau = wrenches[k, side, :3], wrenches[k, side, 3:]
            if rotations is not None:
                R = rotations[k, side]
                f, tau = R.T @ f, R.T @ tau
            if not contacts[k, side]:
                worst = max(worst, float(np.abs(wrenches[k, side]).max()))
                continue
            fz = f[2]
            mu_i = mu / np.sqrt(2.0)
            rows = [-fz, abs(f[0]) - mu_i * fz, abs(f[1]) - mu_i * fz,
                    abs(tau[0]) - hy * fz, abs(tau[1]) - hx * fz]
            # yaw torque of a rectangular sole (Caron, Pham & Nakamura, ICRA 2015, eq. 13-14)
            tz_min = -mu_i * (hx + hy) * fz + abs(hy * f[0] - mu_i * tau[0]) + abs(hx * f[1] - mu_i * tau[1])
            tz_max = mu_i * (hx + hy) * fz - abs(hy * f[0] + mu_i * tau[0]) - abs(hx * f[1] + mu_i * tau[1])
            rows += [tau[2] - tz_max, tz_min - tau[2]]
            worst = max(worst, max(rows))
    return worst


def audit(model: pin.Model, reference: WalkingReference, sole_frames: tuple[str, str],
          knee_joints: tuple[str, ...], friction_coefficient: float = 0.7,
          sole_half_size: tuple[float, float] = (0.115, 0.07)) -> WalkAudit:
    """Audit ``reference`` on ``model`` (Pinocchio, free-flyer first).

    ``sole_frames``: [left, right] frame names; ``knee_joints``: the knee joint names, whose
    angle is their flexion (positive bent, 0 straight).
    """
    data = model.createData()
    q, v = np.asarray(reference.q), np.asarray(reference.v)
    n = len(reference.t) - 1
    dt = reference.dt
    contacts = np.asarray(reference.contacts, dtype=bool)
    sole_ids = [model.getFrameId(name) for name in sole_frames]
    knee_idx = [model.joints[model.getJointId(name)].idx_q for name in knee_joints]

    soles = np.zeros((n + 1, 2, 3))
    rotations = np.zeros((n + 1, 2, 3, 3))
    com = np.zeros((n + 1, 3))
    momentum = np.zeros((n + 1, 6))
    for k in range(n + 1):
        pin.framesForwardKinematics(model, data, q[k])
        for side in (0, 1):
            soles[k, side] = data.oMf[sole_ids[side]].translation
            rotations[k, side] = data.oMf[sole_ids[side]].rotation
        com[k] = pin.centerOfMass(model, data, q[k], False)
        momentum[k] = pin.computeCentroidalMomentum(model, data, q[k], v[k]).vector

    # stance drift: each stance phase of each sole, measured from its first knot
    drift = 0.0
    for side in (0, 1):
        k = 0
        while k <= n:
            if not contacts[k, side]:
                k += 1
                continue
            start = k
            while k <= n and contacts[k, side]:
                k += 1
            segment = soles[start:k, side]
            drift = max(drift, float(np.linalg.norm(segment - segment[0], axis=1).max()))

    touchdown, at_contact = 0.0, 0.0
    for k in range(2, n + 1):
        for side in (0, 1):
            if contacts[k, side] and not contacts[k - 1, side]:
                touchdown = max(touchdown, float(np.linalg.norm(soles[k - 1, side] - soles[k - 2, side]) / dt))
                at_contact = max(at_contact, float(np.linalg.norm(soles[k, side] - soles[k - 1, side]) / dt))

    qj, tau = q[:, 7:], np.asarray(reference.tau)
    joint_margin = float(min((qj - model.lowerPositionLimit[7:]).min(), (model.upperPositionLimit[7:] - qj).min()))
    torque_margin = float((np.asarray(model.effortLimit[6:]) - np.abs(tau)).min())
    weight = float(pin.computeTotalMass(model)) * 9.81
    fz = np.asarray(reference.wrenches)[:, :, 2]
    leaving = contacts[:n] & ~contacts[1:n + 1]
    arriving = np.zeros_like(leaving)
    arriving[1:] = contacts[1:n] & ~contacts[:n - 1]
    jumps = np.abs(np.diff(tau, axis=0)).max(axis=1) if len(tau) > 1 else np.zeros(1)

    final_rest = max(float(np.abs(v[-1]).max()), float(np.linalg.norm(momentum[-1, 3:])))
    c_com = np.asarray(reference.centroidal_com)
    c_mom = np.asarray(reference.centroidal_momentum)
    lin_peak = max(np.linalg.norm(momentum[:, :3], axis=1).max(), 1e-12)
    ang_peak = max(np.linalg.norm(momentum[:, 3:], axis=1).max(), 1e-12)
    return WalkAudit(
        min_knee_flexion=float(q[:, knee_idx].min()),
        com_height_peak_to_peak=float(np.ptp(com[:, 2])),
        stance_sole_drift=drift,
        touchdown_speed=touchdown,
        touchdown_speed_at_contact=at_contact,
        final_rest=final_rest,
        com_gap=float(np.linalg.norm(c_com - com, axis=1).max()),
        linear_momentum_gap=float(np.linalg.norm(c_mom[:, :3] - momentum[:, :3], axis=1).max() / lin_peak),
        angular_momentum_gap=float(np.linalg.norm(c_mom[:, 3:] - momentum[:, 3:], axis=1).max() / ang_peak),
        cone_violation=_cone_violation(np.asarray(reference.wrenches), contacts,
                                       friction_coefficient, sole_half_size, rotations),
        # the centroidal model's soles are the gait's (``sole_rotations``), not the ones q places
        centroidal_cone_violation=_cone_violation(np.asarray(reference.centroidal_wrenches), contacts,
                                                  friction_coefficient, sole_half_size,
                                                  np.asarray(reference.sole_rotations)),
        stored_com_error=float(np.abs(com - np.asarray(reference.com)).max()),
        stored_momentum_error=float(np.abs(momentum - np.asarray(reference.momentum)).max()),
        joint_range_margin=joint_margin,
        torque_limit_margin=torque_margin,
        liftoff_force_fraction=float(fz[leaving].max(initial=0.0) / weight),
        touchdown_force_fraction=float(fz[arriving].max(initial=0.0) / weight),
        max_torque_jump=float(jumps.max()),
        max_torque_jump_knot=int(np.argmax(jumps)),
    )
