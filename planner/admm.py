"""Algorithm 1 of the paper: ADMM consensus between the centroidal and whole-body problems.

Glossary (section IV-C; every trajectory spans the whole horizon, see :mod:`planner.consensus`)

- Φ_c: consensus variables of the centroidal solution d_c: (c, m ċ, L, λ).
- Φ_l: the same quantities mapped from the whole-body solution d_l: (CoM(q), A_g(q) v, g_λ(q, v, τ)).
- Φ_d: the scaled dual, z = y / ρ (section IV-B), one trajectory per coupling constraint.
- r = Φ_c − Φ_l: the primal residual (7a)-(7c); s = ρ (Φ_l^k − Φ_l^{k-1}): the dual residual
  (Boyd et al. 2011, section 3.3). Both are reported in the ρ-weighted norm
  ‖x‖_ρ = sqrt(Σ_k dt (ρ_c‖x_c‖² + ρ_m‖x_m‖² + ρ_λ‖x_λ‖²)), the norm of the penalty (8).

Methods (same interface, for comparison):

- ``admm``: Algorithm 1 with the options of sections IV-D, IV-E and IV-F.
- ``hierarchical``: the pipeline people use: the centroidal problem once, then the whole-body
  problem once tracking its CoM, momentum and wrenches with strong weights
  (``ADMMSettings.hierarchical_weights``, as Crocoddyl's biped example tracks its CoM).
- ``first_iteration``: ADMM's iteration 1 alone (the whole-body problem tracks the centroidal
  plan with the ADMM penalties ρ as weights): where ADMM starts from.
- ``feedback``: alternate with no dual, each solver tracking the other's last output
  (the heuristic of the paper's reference [9]).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import pinocchio as pin

from planner import __version__
from planner.centroidal import CentroidalProblem, CentroidalSettings, CentroidalSolution
from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import Gait, GaitParameters, build_gait
from planner.reference import FORMAT_VERSION
from planner.reference import WalkingReference
from planner.wholebody import WholeBodyProblem, WholeBodySettings, WholeBodySolution

Method = Literal["admm", "hierarchical", "feedback", "first_iteration"]
METHODS: tuple[str, ...] = ("admm", "hierarchical", "feedback", "first_iteration")
DualInitialization = Literal["residual", "zero"]


@dataclass(frozen=True)
class ADMMSettings:
    """Settings of the consensus loop; defaults are the paper's (section V)."""

    max_iterations: int = 30
    """Most ADMM iterations (section V-B shows 10); the loop stops earlier when Boyd's test
    below is met."""
    absolute_tolerance: float = 1e-4
    """ε_abs of Boyd et al.'s stopping test (2011, section 3.3.1), per consensus entry, in
    the entry's own unit (m, kg m/s, N): the loop stops when
    ‖r‖_ρ ≤ √p_ρ ε_abs + ε_rel max(‖Φ_c‖_ρ, ‖Φ_l‖_ρ) and ‖s‖_ρ ≤ √p_ρ ε_abs + ε_rel ‖Φ_d‖_ρ,
    r = Φ_c − Φ_l, s = Φ_l^k − Φ_l^{k−1}, with √p_ρ = ‖1‖_ρ, the ρ-weighted norm of a
    residual of 1 in every entry (so ε_abs is a per-entry tolerance)."""
    relative_tolerance: float = 1e-3
    """ε_rel of the same test (Boyd et al. suggest 1e-3 or 1e-4)."""
    weights: ConsensusWeights = ConsensusWeights()
    """ρ_c = 1, ρ_m = 1e-2, ρ_λ = 1e-4 (section V-A)."""
    centroidal_objective_scale: float = 0.01
    """Each centroidal step minimises the centroidal problem's own objective (feasibility
    barrier, CoM height, CoM velocity and wrench regularisation), scaled by this factor, plus
    the penalty, as the ADMM step of eq. (9)-(10) does. 0: the penalty alone, the literal
    reading of section V-A ("for subsequent iterations, we solely minimize the dual terms"),
    which leaves nothing on the centroidal side to hold the CoM height. 0.01 is chosen here
    (not in the paper): with the paper's ρ and a factor of 1 the objectives of the two sides
    pull apart (CoM gap 12 mm after 10 iterations, 0.9 mm with 0.01)."""
    hierarchical_weights: ConsensusWeights = ConsensusWeights(com=1e4, momentum=1.0, wrench=1e-2)
    """Tracking weights of the ``hierarchical`` baseline's whole-body solve (chosen here: CoM
    1e4 [1/m²], momentum 1, wrenches 1e-2, strong enough that the CoM is tracked to a few
    millimetres, as a hierarchical pipeline does)."""
    relax_wholebody_cones: int | None = 0
    """Section IV-F: once the whole-body step tracks the centroidal wrenches, which lie in K
    (hard constraints of the centroidal problem, with its lift-off and touch-down ceilings),
    its own cone (3f) "can be relaxed": in the ADMM steps the wrench-cone barriers are kept
    only on this many intervals each side of a contact switch (0, the default: none; they
    cost a third of each derivative pass). At the switch knots the wrenches sit on faces of
    K (5 % of m g, the CoP at a sole corner): barriers kept there are active and their
    switching Hessian stalls FDDP's inexact steps (primal residual rising at iterations 5-8
    with 3 kept). None: every barrier on in every step. The audit checks the final
    whole-body wrenches."""
    discretisation_correction: bool = True
    """Each centroidal step adds the latest whole-body iterate's integrator remainder δ
    (:meth:`CentroidalProblem.discretisation_remainder`, O(dt²) per interval) to its Euler
    dynamics, so that the centroidal momentum change over a knot is the whole-body model's
    and the two discretisations agree exactly at consensus (a defect correction). False: the
    plain Euler step of eq. (2), which leaves a residual floor of the order of that remainder."""
    fix_angular_momentum: bool = True
    """Section IV-E: fix L in the centroidal step to the AM part of Φ_l − Φ_d."""
    dual_initialization: DualInitialization = "residual"
    """``residual``: Φ_d ← Φ_c − Φ_l (Algorithm 1, line 3). ``zero``: Φ_d ← 0, so the first
    centroidal re-solve tracks the whole-body output itself: the effect the paper's section IV-D
    describes for its suggested Φ_d¹ ← Φ_c¹ ("the feedback from the first iteration equal to
    the output")."""
    wholebody_step_iterations: int | None = 2
    """FDDP iteration cap of each whole-body step after the first (inexact ADMM): the step
    warm-starts from the previous whole-body solution and returns its iterate after at most
    this many iterations, converged or not; it must still be dynamically feasible (FDDP keeps a
    feasible warm start feasible), else the step fails. None: solve every step to convergence.
    The first whole-body solve (line 2, the hierarchical plan) is always solved to convergence.
    Measured on the default walk: with a cap of 2 the steps take 1-2 FDDP iterations and the
    residual is that of exact steps (7.1e-4 at iteration 20 either way); a cap of 1 gives
    1.4e-2 instead of 7.6e-3 at iteration 10."""


@dataclass(frozen=True)
class PlannerSettings:
    """Everything that defines a plan besides the robot and the gait."""

    admm: ADMMSettings = ADMMSettings()
    centroidal: CentroidalSettings = CentroidalSettings()
    wholebody: WholeBodySettings = WholeBodySettings()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class IterationRecord:
    """One ADMM iteration (``meta["iterations"]`` of the reference holds these as dicts)."""

    iteration: int
    primal: float
    dual: float
    com: float
    linear_momentum: float
    angular_momentum: float
    force: float
    com_rms: float
    linear_momentum_rms: float
    angular_momentum_rms: float
    force_rms: float
    cost_centroidal: float
    cost_wholebody: float
    iterations_centroidal: int
    iterations_wholebody: int
    time_centroidal: float
    time_wholebody: float
    primal_tolerance: float = float("nan")
    """Boyd's ε_pri at this iteration (NaN where the test does not apply)."""
    dual_tolerance: float = float("nan")
    """Boyd's ε_dual at this iteration (NaN where the test does not apply)."""
    remainder_force: float = float("nan")
    """max_k ‖δh_k‖ / dt [N] of the discretisation remainder δ added to this iteration's
    centroidal dynamics (from the previous whole-body iterate; NaN where none is added)."""
    remainder_weight_fraction: float = float("nan")
    """The same as a fraction of m g (above ``CentroidalSettings.max_remainder_fraction``
    the centroidal step raises ``PlanningError``)."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass
class PlanResult:
    """A finished plan: the reference, both final solutions and the per-iteration record."""

    reference: WalkingReference
    centroidal: CentroidalSolution
    wholebody: WholeBodySolution
    history: list[IterationRecord]
    consensus_history: list[tuple[Consensus, Consensus]] = field(repr=False)
    """(Φ_c, Φ_l) after each iteration, for the figures."""
    wall_time: float = 0.0


def _record(iteration: int, phi_c: Consensus, phi_l: Consensus, phi_l_previous: Consensus | None,
            weights: ConsensusWeights, dt: float, centroidal: CentroidalSolution,
            wholebody: WholeBodySolution,
            tolerances: tuple[float, float] = (float("nan"), float("nan"))) -> IterationRecord:
    residual = phi_c - phi_l
    stats = residual.stats()
    dual = (phi_l - phi_l_previous).scaled_norm(weights, dt) if phi_l_previous is not None else float("nan")
    return IterationRecord(
        iteration=iteration, primal=residual.scaled_norm(weights, dt), dual=dual,
        com=stats["com_max"], linear_momentum=stats["linear_momentum_max"],
        angular_momentum=stats["angular_momentum_max"], force=stats["force_max"],
        com_rms=stats["com_rms"], linear_momentum_rms=stats["linear_momentum_rms"],
        angular_momentum_rms=stats["angular_momentum_rms"], force_rms=stats["force_rms"],
        cost_centroidal=float(centroidal.cost), cost_wholebody=float(wholebody.cost),
        iterations_centroidal=int(centroidal.iterations), iterations_wholebody=int(wholebody.iterations),
        time_centroidal=float(centroidal.solve_time), time_wholebody=float(wholebody.solve_time),
        primal_tolerance=float(tolerances[0]), dual_tolerance=float(tolerances[1]),
        remainder_force=centroidal.remainder_force,
        remainder_weight_fraction=centroidal.remainder_weight_fraction,
    )


class ConsensusPlanner:
    """Both subproblems of one walk, built once, and the loops that couple them.

    The planner takes a Pinocchio model (free-flyer first), the names of its left and right
    sole frames, an initial configuration ``q0`` standing on both soles, and a gait. It holds
    the built problems (immutable descriptions); each :meth:`plan` call runs from the same
    initial guesses, so the same inputs always give the same reference.
    """

    def __init__(self, model: pin.Model, left_sole: str, right_sole: str, q0: np.ndarray,
                 gait: Gait | GaitParameters = GaitParameters(),
                 settings: PlannerSettings = PlannerSettings(),
                 sole_half_size: tuple[float, float] = (0.115, 0.07),
                 robot_meta: dict | None = None):
        for name in (left_sole, right_sole):
            if not model.existFrame(name):
                raise ValueError(f"the model has no sole frame named {name!r}")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (model.nq,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be a finite configuration of shape ({model.nq},), got {q0.shape}")
        self.model = model
        self.left_sole, self.right_sole = left_sole, right_sole
        self.q0 = q0.copy()
        self.settings = settings
        self.robot_meta = dict(robot_meta or {})
        data = model.createData()
        self.mass = float(pin.computeTotalMass(model))
        leg = _leg_length(model, data, right_sole)
        if isinstance(gait, GaitParameters):
            width = self._sole_width(data)
            if abs(width - gait.step_width) > 1e-9 and (gait.turn != 0 or gait.lateral != 0):
                # turning and sideways walks start standing step_width apart (their soles'
                # clearance is checked from the first knot); straight walks keep q0 as given
                self.q0 = stance_configuration(model, self.q0, left_sole, right_sole, gait.step_width)
                width = self._sole_width(data)
            gait = build_gait(gait, leg_length=leg, start=self._sole_midpoint(data),
                              sole_half_size=sole_half_size,
                              # the soles start where q0 stands them (the historical
                              # ±step_width/2 when that is where they stand)
                              initial_width=None if abs(width - gait.step_width) < 1e-9 else width)
        self.com0 = pin.centerOfMass(model, data, self.q0).copy()
        self.gait = gait
        self.centroidal = CentroidalProblem(gait, self.mass, self.com0, sole_half_size, leg,
                                            settings.centroidal, settings.admm.weights)
        self.wholebody = WholeBodyProblem(model, gait, left_sole, right_sole, self.q0,
                                          settings.wholebody, settings.admm.weights)

    def _sole_width(self, data: pin.Data) -> float:
        """Lateral distance [m] between the soles at q0 (world y)."""
        pin.framesForwardKinematics(self.model, data, self.q0)
        left = data.oMf[self.model.getFrameId(self.left_sole)].translation
        right = data.oMf[self.model.getFrameId(self.right_sole)].translation
        return float(abs(left[1] - right[1]))

    def _sole_midpoint(self, data: pin.Data) -> np.ndarray:
        pin.framesForwardKinematics(self.model, data, self.q0)
        left = data.oMf[self.model.getFrameId(self.left_sole)].translation
        right = data.oMf[self.model.getFrameId(self.right_sole)].translation
        mid = 0.5 * (left + right)
        mid[2] = 0.0
        return mid

    # ------------------------------------------------------------------ helpers
    def _centroidal(self, iteration: int, history: list, reference: Consensus | None,
                    fixed_angular_momentum: np.ndarray | None = None,
                    remainder: np.ndarray | None = None) -> CentroidalSolution:
        try:
            if reference is None:
                return self.centroidal.solve_initial()
            return self.centroidal.solve(reference, fixed_angular_momentum=fixed_angular_momentum,
                                         own_objective=self.settings.admm.centroidal_objective_scale,
                                         remainder=remainder)
        except PlanningError as exc:
            raise PlanningError(f"centroidal subproblem failed at ADMM iteration {iteration}: {exc}",
                                subproblem="centroidal", iteration=iteration,
                                history=[h.to_dict() for h in history]) from exc

    def _wholebody(self, iteration: int, history: list, reference: Consensus,
                   weights: ConsensusWeights | None = None) -> WholeBodySolution:
        cap = self.settings.admm.wholebody_step_iterations
        weights = self.settings.admm.weights if weights is None else weights
        keep = self.settings.admm.relax_wholebody_cones
        self.wholebody.set_cones(iteration < 2 or keep is None, keep or 0)
        try:
            if iteration < 2 or cap is None:
                return self.wholebody.solve(reference, weights)
            # inexact step: at most ``cap`` FDDP iterations from the last solution; the iterate
            # must still be dynamically feasible (FDDP keeps a feasible warm start feasible)
            cap = min(int(cap), self.settings.wholebody.max_iterations)
            solution = self.wholebody.solve(reference, weights, max_iterations=cap, require_convergence=False)
            if not solution.dynamics_defect <= self.settings.wholebody.feasibility_threshold:
                raise PlanningError(
                    f"whole-body step is not dynamically feasible after {solution.iterations} FDDP "
                    f"iterations: defect {solution.dynamics_defect:.3e}", subproblem="wholebody")
            return solution
        except PlanningError as exc:
            raise PlanningError(f"whole-body subproblem failed at ADMM iteration {iteration}: {exc}",
                                subproblem="wholebody", iteration=iteration,
                                history=[h.to_dict() for h in history]) from exc

    # ------------------------------------------------------------------ loops
    def plan(self, method: Method = "admm", max_iterations: int | None = None,
             callback: Callable[[IterationRecord], None] | None = None) -> PlanResult:
        """Run ``method`` and return the consensus plan.

        ``callback`` is called with each iteration's record as soon as it is done (a progress
        line). Raises :class:`PlanningError` (which subproblem, which iteration, the history so
        far) when a subproblem fails.
        """
        if method not in METHODS:
            raise ValueError(f"unknown planning method {method!r}; choose one of {METHODS}")
        admm = self.settings.admm
        iterations = admm.max_iterations if max_iterations is None else int(max_iterations)
        if iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {iterations}")
        weights, dt = admm.weights, self.gait.dt
        start = time.perf_counter()
        history: list[IterationRecord] = []
        consensus_history: list[tuple[Consensus, Consensus]] = []

        def log(iteration, d_c, d_l, phi_l_previous, tolerances=(float("nan"), float("nan"))):
            record = _record(iteration, d_c.consensus, d_l.consensus, phi_l_previous, weights, dt, d_c, d_l,
                             tolerances)
            history.append(record)
            consensus_history.append((d_c.consensus, d_l.consensus))
            if callback is not None:
                callback(record)
            return record

        # Algorithm 1, lines 1-2: d_c^0 from the feasibility-proxy problem (section V-A),
        # d_l^0 from the whole-body problem tracking it (the hierarchical plan).
        self.centroidal.reset()
        self.wholebody.reset()
        d_c = self._centroidal(1, history, None)
        if method == "hierarchical":
            d_l = self._wholebody(1, history, d_c.consensus, admm.hierarchical_weights)
            log(1, d_c, d_l, None)
            return self._result(d_c, d_l, history, consensus_history, method, start, "one pass")
        d_l = self._wholebody(1, history, d_c.consensus)
        log(1, d_c, d_l, None)
        if method == "first_iteration" or iterations == 1:
            return self._result(d_c, d_l, history, consensus_history, method, start,
                                "one pass" if method == "first_iteration" else "iteration limit (1) reached")

        phi_c, phi_l = d_c.consensus, d_l.consensus
        if method == "admm":
            # line 3 (or the section IV-D variant)
            phi_d = phi_c - phi_l if admm.dual_initialization == "residual" else Consensus.zeros(self.gait.n_knots)
        else:
            phi_d = Consensus.zeros(self.gait.n_knots)
        for iteration in range(2, iterations + 1):
            # line 5: the centroidal step tracks Φ_l − Φ_d
            target_c = phi_l - phi_d
            fixed_l = target_c.momentum[:, 3:] if admm.fix_angular_momentum else None
            remainder = (self.centroidal.discretisation_remainder(phi_l)
                         if admm.discretisation_correction else None)
            d_c = self._centroidal(iteration, history, target_c, fixed_l, remainder)
            phi_c = d_c.consensus
            # line 6: the whole-body step tracks Φ_c + Φ_d (section IV-F: λ_c + dual is its
            # contact-force reference)
            d_l = self._wholebody(iteration, history, phi_c + phi_d)
            phi_l_previous, phi_l = phi_l, d_l.consensus
            # line 7: dual update (no dual for the direct-feedback baseline)
            if method == "admm":
                phi_d = phi_d + phi_c - phi_l
            tolerances = self._tolerances(phi_c, phi_l, phi_d) if method == "admm" else (float("nan"),) * 2
            record = log(iteration, d_c, d_l, phi_l_previous, tolerances)
            if record.primal <= record.primal_tolerance and record.dual <= record.dual_tolerance:
                stop_reason = (f"converged: Boyd's test met at iteration {iteration} (primal "
                               f"{record.primal:.3e} <= {record.primal_tolerance:.3e}, dual {record.dual:.3e} "
                               f"<= {record.dual_tolerance:.3e})")
                break
        else:
            stop_reason = f"iteration limit ({iterations}) reached before Boyd's test was met"
        return self._result(d_c, d_l, history, consensus_history, method, start, stop_reason)

    def _tolerances(self, phi_c: Consensus, phi_l: Consensus, phi_d: Consensus) -> tuple[float, float]:
        """(ε_pri, ε_dual) of Boyd et al. (2011), section 3.3.1, in the ρ-weighted norm (see
        ADMMSettings.absolute_tolerance)."""
        admm, dt = self.settings.admm, self.gait.dt
        w, n = admm.weights, self.gait.n_knots
        root_p = float(np.sqrt(dt * (w.com * 3 * (n + 1) + w.momentum * 6 * (n + 1) + w.wrench * 12 * n)))
        eps_primal = root_p * admm.absolute_tolerance + admm.relative_tolerance * max(
            phi_c.scaled_norm(w, dt), phi_l.scaled_norm(w, dt))
        eps_dual = root_p * admm.absolute_tolerance + admm.relative_tolerance * phi_d.scaled_norm(w, dt)
        return eps_primal, eps_dual

    # ------------------------------------------------------------------ output
    def _result(self, d_c: CentroidalSolution, d_l: WholeBodySolution, history, consensus_history,
                method: str, start: float, stop_reason: str) -> PlanResult:
        wall = time.perf_counter() - start
        meta = {
            "stop_reason": stop_reason,
            "robot": self.robot_meta,
            "method": method,
            "gait": self.gait.parameters.to_dict(),
            "settings": self.settings.to_dict(),
            "iterations": [h.to_dict() for h in history],
            "wall_time": wall,
            "mass": self.mass,
            "sole_frames": [self.left_sole, self.right_sole],
            "version": __version__,
            "format_version": FORMAT_VERSION,
        }
        reference = WalkingReference(
            t=self.gait.t.copy(), q=d_l.q.copy(), v=d_l.v.copy(), tau=d_l.tau.copy(),
            contacts=self.gait.contacts.copy(), wrenches=d_l.wrenches.copy(),
            com=d_l.consensus.com.copy(), momentum=d_l.consensus.momentum.copy(),
            centroidal_com=d_c.com.copy(), centroidal_momentum=d_c.momentum.copy(),
            centroidal_wrenches=d_c.wrenches.copy(), footsteps=self.gait.footsteps.copy(),
            sole_positions=self.gait.sole_positions.copy(), meta=meta,
            sole_rotations=self.gait.sole_rotations() + 0.0,  # (+ 0.0: no signed zeros)
            footstep_yaws=self.gait.footstep_yaws.copy())
        return PlanResult(reference, d_c, d_l, history, consensus_history, wall)


def stance_configuration(model: pin.Model, q0: np.ndarray, left_sole: str, right_sole: str,
                         width: float, iterations: int = 50, tolerance: float = 1e-12) -> np.ndarray:
    """A copy of ``q0`` with the soles moved ``width`` [m] apart (world y), symmetrically
    about their midpoint, flat and at their height, the CoM at its place and height and the
    base at its orientation: Gauss-Newton (damped by 1e-9) on these 18 equations in the 18
    velocity coordinates, from ``q0``, so it stays on q0's bent-knee branch. Raises ``ValueError`` naming ``width``
    when the legs do not reach."""
    data = model.createData()
    ids = [model.getFrameId(left_sole), model.getFrameId(right_sole)]
    pin.framesForwardKinematics(model, data, q0)
    targets = [pin.SE3(data.oMf[f]) for f in ids]
    mid = 0.5 * (targets[0].translation + targets[1].translation)
    for side, sign in ((0, 1.0), (1, -1.0)):
        targets[side].translation = mid + np.array([0.0, sign * width / 2, 0.0])
    com_target = pin.centerOfMass(model, data, q0).copy()
    base_target = data.oMi[1].rotation.copy()
    q, nv = np.asarray(q0, dtype=float).copy(), model.nv
    J, e = np.zeros((18, nv)), np.zeros(18)
    damping = 1e-9
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J[:3] = pin.jacobianCenterOfMass(model, data, q, False)
        e[:3] = com_target - data.com[0]
        for side in (0, 1):
            J[3 + 6 * side:9 + 6 * side] = pin.getFrameJacobian(model, data, ids[side], pin.LOCAL)
            e[3 + 6 * side:9 + 6 * side] = pin.log6(data.oMf[ids[side]].actInv(targets[side])).vector
        J[15:] = pin.getJointJacobian(model, data, 1, pin.LOCAL)[3:]
        e[15:] = pin.log3(data.oMi[1].rotation.T @ base_target)
        H = J.T @ J
        H[np.diag_indices(nv)] += damping
        dq = np.linalg.solve(H, J.T @ e)
        q = pin.integrate(model, q, dq)
        if np.abs(dq).max() < tolerance:
            break
    pin.framesForwardKinematics(model, data, q)
    err = max(float(np.linalg.norm(data.oMf[ids[s]].translation - targets[s].translation)) for s in (0, 1))
    if err > 1e-6:
        raise ValueError(f"gait parameter 'step_width' = {width} m: the legs cannot stand the soles "
                         f"that far apart from q0 (sole error {err:.2e} m)")
    return q


def _leg_length(model: pin.Model, data: pin.Data, sole: str) -> float:
    """Distance [m] from the sole to the first joint of its leg at the neutral configuration."""
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    frame = model.frames[model.getFrameId(sole)]
    joint = frame.parentJoint
    while model.parents[joint] > 1:
        joint = model.parents[joint]
    return float(np.linalg.norm(data.oMf[model.getFrameId(sole)].translation - data.oMi[joint].translation))


def plan_walk(model: pin.Model, left_sole: str, right_sole: str, q0: np.ndarray,
              gait: GaitParameters = GaitParameters(), method: Method = "admm",
              settings: PlannerSettings = PlannerSettings(), robot_meta: dict | None = None,
              sole_half_size: tuple[float, float] = (0.115, 0.07),
              callback: Callable[[IterationRecord], None] | None = None) -> PlanResult:
    """Plan one walk (builds the problems, runs ``method``)."""
    planner = ConsensusPlanner(model, left_sole, right_sole, q0, gait, settings, sole_half_size, robot_meta)
    return planner.plan(method, callback=callback)
