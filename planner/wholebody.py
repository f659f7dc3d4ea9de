"""The whole-body optimal-control problem of the ADMM loop (paper sections IV-A.3, IV-F, V-A.2).

The whole-body step solves, over the gait's fixed contact sequence and time grid, the
Lagrangian dynamics (1) of the robot with rigid 6D sole contacts (Crocoddyl's contact
forward dynamics, the solver of ref. [15] of the paper), minimising the regularisation
costs of section V-A.2 plus the augmented-Lagrangian tracking terms of the consensus
variables Φ = (CoM, [m ċ; L], λ) toward a per-knot reference (Algorithm 1, line 6).

Transcription (one Crocoddyl action model instance per knot, so per-knot references can be
changed in place between ADMM iterations without rebuilding anything):

- knot k = 0..N-1: ``IntegratedActionModelEuler`` (semi-implicit Euler, time step dt) of a
  ``DifferentialActionModelContactFwdDynamics`` with a ``ContactModel6D`` on each sole that
  is in contact on interval k (``gait.contacts[k]``), expressed in LOCAL_WORLD_ALIGNED,
  Baumgarte gains [0, 50] (as Crocoddyl's biped utilities). Running costs are multiplied
  by dt by the integrator.
- knot N: terminal model (both soles in contact, no control); its costs are not multiplied
  by dt, so every terminal weight is the running weight times dt: each knot 0..N of the
  CoM / momentum tracking terms is weighted alike, dt ρ/2 ‖r‖².

Touch-down scheme (a "foot switch", no impulse node): at a touch-down knot k (contact on
interval k, not on k-1) the sole's contact model is simply switched on in the model of
interval k; costs evaluated at x_k put the sole on its footstep (placement, flat) with zero
spatial velocity. The velocity being continuous (no impulse node), the solution lives on
the common grid as it is: q, v at the N+1 knots, tau and wrenches per interval. The
centroidal side has no impulses; driving the sole velocity to ~0 at touch-down makes the
missing impulse negligible (the Baumgarte damping of the contact absorbs what is left).

Frames and units: wrenches are [force; torque] [N; N m] of each sole at the sole frame
origin in world-aligned axes (the contact's LOCAL_WORLD_ALIGNED λ), order [left, right];
momentum is pinocchio's h_g = A_g(q) v, [linear; angular] about the CoM in world axes.

Cost per FDDP iteration (default walk, 190 knots, one core): ~35-40 ms, of which calc+calcDiff
~25-30 ms, the backward pass ~6-7 ms and each line-search rollout ~3-5 ms; a knot's
calc+calcDiff is ~80-110 µs, about half of it the contact dynamics and half the costs (the
wrench-cone barrier, 17 rows per stance sole, and the wrench tracking being the dearest terms).
Crocoddyl's own SimpleBipedGaitProblem on talos_legs costs about the same per knot. Two
reductions with an identical cost function: the posture and velocity regularisations share one
state residual, and tracking terms whose ρ is 0 (``reference=None``) are switched off rather
than evaluated with weight 0 (cold solve without reference: calcDiff 26 -> 16 ms).

Convergence (measured, not fixed here): the slow tail of a cold solve (38 iterations on the
default walk, 165 on talos_legs) comes from the wrench-cone barrier; with
``wrench_cone_weight=0`` the same solves take 15 and 24 iterations. The cone is active at the
lift-off and touch-down knots (the optimum would pull on the ground there: up to -140 N without
the cone), where the wrench sits at the apex of the cone with every barrier row near its kink,
and FDDP's line search then rejects steps down to α = 0.002 while it raises its
regularisation. Tried without a robust gain: a minimum normal force (1-50 N), other cone
weights (1-1e3), FDDP's reg_min (1e-7..1e-3: 15-196 iterations, erratic), Crocoddyl's other
solvers (DDP, BoxFDDP, Intro), smooth swing time laws, swing orientation tracking.
Second round (measured, default walk / talos_legs cold without reference, 38 / 165 before):
a C² softplus-squared barrier (``wrench_cone_smoothing``, opt-in) gives 24-27 / 79->200+
iterations (β 0.2-2 N): it removes the default walk's kink cycling (regularisation stays at
its minimum, monotone descent, solution strictly inside the cone) but not talos_legs', whose
single supports ride the CoP edge throughout (2 double-support knots leave no time to shift
the CoM) and whose line search then cuts to α ~ 1/16 at minimum regularisation; the first
tracking solve is unchanged (11: the cone is inactive there). A force regularisation toward a
nominal weight share (step or ramped over double supports, 1e-5..1e-2): 14-100 / 79-200,
erratic, and it biases the wrenches. FDDP th_acceptStep 0.01/0.3, reg factors 3, th_stepInc
0.5, velocity weight 1e-2/1e-3, control weight 1e-2, Baumgarte [0, 30]/[0, 100]: 24-100,
erratic. Crocoddyl's SimpleBipedGaitProblem converges in 14 under a far stronger
regularisation (CoM tracking 1e6, base orientation 2.5e6, velocity 1e3), not comparable with
the paper's 1e-6 posture / 20 base-orientation weights.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import crocoddyl
import numpy as np
import pinocchio as pin

from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import LEFT, RIGHT, SIDE_NAMES, Gait


@dataclass(frozen=True)
class WholeBodySettings:
    """Weights and solver settings of the whole-body problem.

    Each weight w multiplies the activation of its residual: ½‖r‖² for quadratic costs,
    so a weight ρ gives ρ/2 ‖r‖²; running costs are further multiplied by dt.
    """

    friction_coefficient: float = 0.7
    """μ of the sole wrench cones (chosen here, as Crocoddyl's biped examples)."""
    posture_weight: float = 1e-6
    """Posture regularisation toward the initial configuration q0 (paper V-A.2: 1e-6)."""
    base_orientation_weight: float = 20.0
    """Free-flyer orientation toward the identity, SO(3) log residual (paper V-A.2: 20)."""
    velocity_weight: float = 1e-1
    """Generalised velocity regularisation toward 0 (chosen here: conditions FDDP)."""
    control_weight: float = 1e-3
    """Joint torque regularisation toward 0, [N m]² (chosen here: small)."""
    swing_tracking_weight: float = 1e4
    """Swing sole position toward ``gait.sole_positions`` on each swing knot (chosen here)."""
    footstep_weight: float = 1e7
    """Sole placement (position + flat orientation) on its footstep at touch-down (chosen
    here: large, lands within ~0.1 mm)."""
    touchdown_velocity_weight: float = 1e5
    """Sole spatial velocity toward 0 at touch-down (chosen here: kills the impulse)."""
    wrench_cone_weight: float = 10.0
    """Quadratic barrier on the sole wrench cone (friction, CoP in the sole, unilaterality)
    of each stance sole (chosen here, as Crocoddyl's biped examples)."""
    sole_half_size: tuple[float, float] = (0.115, 0.07)
    """Half length and half width of the rectangular soles [m] for the CoP bounds of the cones
    (HRP-2's soles by default, as envs/robot.py SOLE_HALF_SIZE; the planner does not import envs)."""
    wrench_cone_facets: int = 4
    """Facets of the friction pyramid (inner approximation) (chosen here)."""
    wrench_cone_smoothing: float = 0.0
    """Width β [N, or N m on the torque rows] of a smooth (C²) barrier on the cone rows in place
    of Crocoddyl's piecewise-quadratic ``ActivationModelQuadraticBarrier``; 0 (default) keeps the
    quadratic barrier. Each row's violation d (d > 0 outside the cone) costs
    ½ β² softplus(d/β)², ≈ ½ d² outside (as the quadratic barrier), decaying like ½ β² e^{2d/β}
    inside, so the solution stays strictly inside the cone. Chosen here, opt-in: it is a Python
    activation (+~5 ms per FDDP iteration on the default walk, ~260 calls per calc/calcDiff).
    Measured (β = 1 N): default walk cold solve without reference 38 -> 24 iterations, FDDP's
    regularisation staying at its minimum throughout (no kink cycling), cost 2.3447 vs 2.3476,
    min stance fz 63 N vs 2 N; first tracking solve unchanged (11 iterations: the cone is
    inactive there); talos_legs worse (> 200 iterations vs 165: its single supports ride the
    CoP edge and the line search cuts to α ~ 1/16 at minimum regularisation)."""
    min_normal_force: float = 0.0
    """Lower bound of each stance sole's normal force in its cone [N] (chosen here)."""
    baumgarte_gains: tuple[float, float] = (0.0, 50.0)
    """Contact stabilisation gains [position, velocity] (Crocoddyl's biped utilities)."""
    max_iterations: int = 100
    """FDDP iteration limit of a solve (chosen here)."""
    stop_threshold: float = 1e-5
    """FDDP ``th_stop``: a solve converges when ``SolverFDDP.solve`` returns True, i.e. the
    iterate is dynamically feasible and Crocoddyl's stopping criterion ``solver.stop``
    (Σ_k ‖Q_u,k‖², the squared control gradient over the horizon) drops below it, and
    the dynamics defect is below ``feasibility_threshold``. Chosen here: Crocoddyl's
    default 1e-9 is not reached with the wrench-cone barriers (FDDP cycles between
    stop ~1e-9 and ~1e-3 around the touch-down knots, where the quadratic barrier's
    Hessian switches), 1e-5 is reached in ~40 iterations cold. The same value is FDDP's
    ``th_grad``: a step is accepted whatever its cost change when the expected decrease
    |∇| is below it, so that a re-solve from an already converged point returns after one
    iteration instead of raising its regularisation until a noise-level step is accepted
    (measured on the tracking solve of ADMM line 2: 0 iterations, ~40 ms, against 9, ~360 ms).
    ``solver.stop`` depends on FDDP's regularisation at the time, so a point accepted with a
    large regularisation may not pass the test again from the initial one (the cold solve
    without reference re-solves in 16 more iterations)."""
    feasibility_threshold: float = 1e-6
    """Maximum dynamics defect [state-tangent norm] accepted for convergence (chosen here)."""
    threads: int = 1
    """Threads used by Crocoddyl for calc/calcDiff (chosen here: the machines are small)."""


@dataclass(frozen=True)
class WholeBodySolution:
    q: np.ndarray
    """(N+1, nq) configurations at the knots (post-touch-down at a touch-down knot)."""
    v: np.ndarray
    """(N+1, nv) generalised velocities at the knots (pinocchio convention)."""
    tau: np.ndarray
    """(N, nu) joint torques on each interval [N m]."""
    wrenches: np.ndarray
    """(N, 2, 6) sole wrenches [f; τ] at the sole origins, world-aligned, [left, right]."""
    consensus: Consensus
    """Φ_l: CoM(q_k), A_g(q_k) v_k and the wrenches."""
    cost: float
    iterations: int
    converged: bool
    solve_time: float
    """Wall time of the FDDP solve [s] (reference updates excluded)."""
    xs: list = field(repr=False)
    us: list = field(repr=False)
    dynamics_defect: float = float("nan")
    """FDDP's dynamics defect ‖f(x_k, u_k) ⊖ x_{k+1}‖ of the returned iterate (``ffeas``)."""


class _SmoothBarrier(crocoddyl.ActivationModelAbstract):
    """Σ_i ½ β² softplus(d_i/β)², d_i = r_i − ub_i (or lb_i − r_i): a C² one-sided barrier
    (see ``WholeBodySettings.wrench_cone_smoothing``); each row has one finite bound."""

    def __init__(self, lb, ub, beta):
        lb, ub = np.asarray(lb, float), np.asarray(ub, float)
        crocoddyl.ActivationModelAbstract.__init__(self, len(lb))
        upper = np.isfinite(ub)
        self.sign = np.where(upper, 1.0, -1.0)
        self.bound = np.where(upper, ub, lb)
        self.beta = float(beta)

    def calc(self, data, r):
        x = self.sign * (r - self.bound) / self.beta
        sp = np.logaddexp(0.0, x)
        data.a_value = 0.5 * self.beta ** 2 * float(sp @ sp)

    def calcDiff(self, data, r):
        x = self.sign * (r - self.bound) / self.beta
        sp = np.logaddexp(0.0, x)
        sg = 0.5 * (1.0 + np.tanh(0.5 * x))
        data.Ar[:] = self.sign * self.beta * sp * sg
        data.Arr = np.diag(sg * sg + sp * sg * (1.0 - sg))


@dataclass
class _KnotCosts:
    """Handles to one knot's augmented-Lagrangian cost items (None where absent)."""

    com: object
    momentum: object
    wrenches: list  # [left, right] cost items or None for a swinging sole
    scale: float    # 1 for running knots, dt for the terminal knot
    costs: object = None  # the knot's CostModelSum (to switch the tracking terms on and off)
    wrench_names: tuple = (None, None)


class WholeBodyProblem:
    """The whole-body OCP over ``gait``, built once; solve() updates references in place."""

    def __init__(self, model: pin.Model, gait: Gait, left_sole: str, right_sole: str,
                 q0: np.ndarray, settings: WholeBodySettings = WholeBodySettings(),
                 weights: ConsensusWeights = ConsensusWeights()):
        model = self._with_root_joint_name(model)
        self.model = model
        self.data = model.createData()
        self.gait = gait
        self.settings = settings
        self.weights = weights
        self.dt = float(gait.dt)
        self.n_knots = gait.n_knots
        q0 = np.asarray(q0, dtype=float).copy()
        if q0.shape != (model.nq,):
            raise ValueError(f"q0 must have shape ({model.nq},), got {q0.shape}")
        self.q0 = q0
        self.x0 = np.concatenate([q0, np.zeros(model.nv)])
        self.sole_names = (left_sole, right_sole)
        self.sole_ids = tuple(model.getFrameId(name) for name in self.sole_names)
        for name, fid in zip(self.sole_names, self.sole_ids):
            if fid >= model.nframes:
                raise ValueError(f"no frame named {name!r} in the model")
        self.base_id = self._base_frame(model)
        self.mass = float(pin.computeTotalMass(model))

        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFloatingBase(self.state)
        self.nu = self.actuation.nu
        if self.nu != model.nv - 6:
            raise ValueError(f"floating-base actuation has {self.nu} inputs, expected {model.nv - 6}")
        self._knots: list[_KnotCosts] = []
        running = [self._running_model(k) for k in range(self.n_knots)]
        terminal = self._terminal_model()
        self.problem = crocoddyl.ShootingProblem(self.x0, running, terminal)
        self.problem.nthreads = settings.threads
        self.solver = crocoddyl.SolverFDDP(self.problem)
        self.solver.th_stop = settings.stop_threshold
        self.solver.th_grad = settings.stop_threshold
        self._running_models = running
        self._contact_names = [
            [self._contact_name(side) if gait.contacts[k, side] else None for side in (LEFT, RIGHT)]
            for k in range(self.n_knots)
        ]
        self._reference_active = False
        self.last_solution: WholeBodySolution | None = None
        self._last_feasible = False
        self.set_reference(None, weights)

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _with_root_joint_name(model: pin.Model) -> pin.Model:
        """A copy of ``model`` whose free-flyer joint is named "root_joint" (if it was not).

        Crocoddyl 3.2's ActuationModelFloatingBase finds the floating base by that name and
        otherwise takes joint 0 (the universe): with pin 4 it then leaves 17 of 18 rows
        actuated, i.e. pushes the base with "torques" (found by floating_base_residual).
        """
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("the model must have a free-flyer root joint")
        if model.existJointName("root_joint"):
            return model
        model = pin.Model(model)
        model.names[1] = "root_joint"
        return model

    @staticmethod
    def _base_frame(model: pin.Model) -> int:
        """The frame of the free-flyer joint (joint 1)."""
        for fid, frame in enumerate(model.frames):
            if frame.parentJoint == 1 and frame.type == pin.FrameType.JOINT:
                return fid
        for fid, frame in enumerate(model.frames):
            if frame.parentJoint == 1:
                return fid
        raise ValueError("the model has no free-flyer base frame")

    def _contact_name(self, side: int) -> str:
        return f"{SIDE_NAMES[side]}_contact"

    def _contacts(self, active: np.ndarray) -> crocoddyl.ContactModelMultiple:
        contacts = crocoddyl.ContactModelMultiple(self.state, self.nu)
        for side in (LEFT, RIGHT):
            if active[side]:
                contact = crocoddyl.ContactModel6D(
                    self.state, self.sole_ids[side], pin.SE3.Identity(),
                    pin.LOCAL_WORLD_ALIGNED, self.nu, np.array(self.settings.baumgarte_gains))
                contacts.addContact(self._contact_name(side), contact)
        return contacts

    def _regularisation(self, costs: crocoddyl.CostModelSum, scale: float) -> None:
        s, nv = self.settings, self.model.nv
        # posture (weight on x ⊖ x0's configuration rows) and velocity (on its velocity rows)
        # regularisations share one state residual: w_p/2 ‖q ⊖ q0‖² + w_v/2 ‖v‖² exactly,
        # with a single state difference and Jacobian per knot instead of two.
        state = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ActivationModelWeightedQuad(
                np.r_[np.full(nv, s.posture_weight), np.full(nv, s.velocity_weight)]),
            crocoddyl.ResidualModelState(self.state, self.x0, self.nu))
        costs.addCost("state_regularisation", state, scale)
        base = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelFrameRotation(self.state, self.base_id, np.eye(3), self.nu))
        costs.addCost("base_orientation", base, s.base_orientation_weight * scale)

    def _running_model(self, k: int) -> crocoddyl.IntegratedActionModelEuler:
        s, gait = self.settings, self.gait
        active = gait.contacts[k]
        costs = crocoddyl.CostModelSum(self.state, self.nu)
        self._regularisation(costs, 1.0)
        costs.addCost("control", crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelControl(self.state, self.nu)), s.control_weight)
        hx, hy = s.sole_half_size
        touchdowns = {side for (kk, side) in gait.touchdown_knots() if kk == k}
        wrench_items: list = [None, None]
        for side in (LEFT, RIGHT):
            fid, name = self.sole_ids[side], SIDE_NAMES[side]
            if active[side]:
                cone = crocoddyl.WrenchCone(np.eye(3), s.friction_coefficient, np.array([2 * hx, 2 * hy]),
                                            s.wrench_cone_facets, True, s.min_normal_force)
                act = (_SmoothBarrier(cone.lb, cone.ub, s.wrench_cone_smoothing) if s.wrench_cone_smoothing > 0
                       else crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub)))
                cone_cost = crocoddyl.CostModelResidual(
                    self.state, act,
                    crocoddyl.ResidualModelContactWrenchCone(self.state, fid, cone, self.nu, True))
                costs.addCost(f"{name}_wrench_cone", cone_cost, s.wrench_cone_weight)
                force = crocoddyl.CostModelResidual(
                    self.state, crocoddyl.ResidualModelContactForce(self.state, fid, pin.Force.Zero(), 6, self.nu, True))
                costs.addCost(f"{name}_wrench_track", force, 0.0)
                wrench_items[side] = f"{name}_wrench_track"
            else:
                track = crocoddyl.CostModelResidual(
                    self.state, crocoddyl.ResidualModelFrameTranslation(
                        self.state, fid, gait.sole_positions[k, side].copy(), self.nu))
                costs.addCost(f"{name}_swing", track, s.swing_tracking_weight)
            if side in touchdowns:
                target = pin.SE3(np.eye(3), self._footstep(k, side))
                place = crocoddyl.CostModelResidual(
                    self.state, crocoddyl.ResidualModelFramePlacement(self.state, fid, target, self.nu))
                costs.addCost(f"{name}_footstep", place, s.footstep_weight)
                vel = crocoddyl.CostModelResidual(
                    self.state, crocoddyl.ResidualModelFrameVelocity(
                        self.state, fid, pin.Motion.Zero(), pin.LOCAL_WORLD_ALIGNED, self.nu))
                costs.addCost(f"{name}_touchdown_velocity", vel, s.touchdown_velocity_weight)
        self._add_tracking(costs)
        dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(active), costs, 0.0, True)
        model = crocoddyl.IntegratedActionModelEuler(dmodel, self.dt)
        self._knots.append(_KnotCosts(costs.costs["com_track"], costs.costs["momentum_track"],
                                      [costs.costs[n] if n else None for n in wrench_items], 1.0,
                                      costs, tuple(wrench_items)))
        return model

    def _terminal_model(self) -> crocoddyl.IntegratedActionModelEuler:
        costs = crocoddyl.CostModelSum(self.state, self.nu)
        self._regularisation(costs, self.dt)
        self._add_tracking(costs)
        dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(np.array([True, True])), costs, 0.0, True)
        model = crocoddyl.IntegratedActionModelEuler(dmodel, 0.0)
        self._knots.append(_KnotCosts(costs.costs["com_track"], costs.costs["momentum_track"],
                                      [None, None], self.dt, costs, (None, None)))
        return model

    def _add_tracking(self, costs: crocoddyl.CostModelSum) -> None:
        com = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelCoMPosition(self.state, np.zeros(3), self.nu))
        costs.addCost("com_track", com, 0.0)
        momentum = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelCentroidalMomentum(self.state, np.zeros(6), self.nu))
        costs.addCost("momentum_track", momentum, 0.0)

    def _footstep(self, k: int, side: int) -> np.ndarray:
        """The footstep the sole lands on at touch-down knot k: its stance position at k."""
        return np.asarray(self.gait.sole_positions[k, side], dtype=float).copy()

    # ------------------------------------------------------------------ references
    def set_reference(self, reference: Consensus | None, weights: ConsensusWeights | None = None) -> None:
        """Set every knot's tracking references and ρ in place (None: tracking terms off)."""
        if weights is not None:
            self.weights = weights
        w = self.weights
        if reference is None:
            for item in self._knots:
                item.com.weight = 0.0
                item.momentum.weight = 0.0
                for wi in item.wrenches:
                    if wi is not None:
                        wi.weight = 0.0
                self._switch(item, False, False, False)
            self._reference_active = False
            return
        if reference.n_knots != self.n_knots:
            raise ValueError(f"reference has {reference.n_knots} intervals, the problem {self.n_knots}")
        com, momentum, wrenches = reference.com, reference.momentum, reference.wrenches
        for k, item in enumerate(self._knots):
            item.com.weight = w.com * item.scale
            item.com.cost.residual.reference = com[k]
            item.momentum.weight = w.momentum * item.scale
            item.momentum.cost.residual.reference = momentum[k]
            for side, wi in enumerate(item.wrenches):
                if wi is not None:
                    wi.weight = w.wrench
                    wi.cost.residual.reference = pin.Force(wrenches[k, side])
            self._switch(item, w.com > 0, w.momentum > 0, w.wrench > 0)
        self._reference_active = True

    @staticmethod
    def _switch(item: _KnotCosts, com: bool, momentum: bool, wrench: bool) -> None:
        """Zero-weight tracking terms are switched off (not evaluated: the centroidal-momentum
        derivatives are among the dearest terms of a knot); same cost, less work."""
        costs = item.costs
        costs.changeCostStatus("com_track", com)
        costs.changeCostStatus("momentum_track", momentum)
        for name in item.wrench_names:
            if name is not None:
                costs.changeCostStatus(name, wrench)

    def reset(self) -> None:
        """Forget the last solution: the next solve without ``warm_start`` starts cold."""
        self.last_solution = None
        self._last_feasible = False

    # ------------------------------------------------------------------ solve
    def solve(self, reference: Consensus | None = None, weights: ConsensusWeights | None = None,
              warm_start: WholeBodySolution | None = None, max_iterations: int | None = None,
              require_convergence: bool = True) -> WholeBodySolution:
        """Solve with FDDP toward ``reference`` (None: augmented-Lagrangian terms off).

        Warm start: ``warm_start``'s (xs, us), else this problem's last solution, else a cold
        start (xs = x0 everywhere, us = quasi-static torques). Raises ``PlanningError`` when
        FDDP does not converge and ``require_convergence`` is True.
        """
        self.set_reference(reference, weights)
        start = warm_start if warm_start is not None else self.last_solution
        feasible = False
        if start is not None:
            xs = [np.array(x) for x in start.xs]
            us = [np.array(u) for u in start.us]
            # a dynamically feasible warm start lets FDDP stop at once when it is optimal
            # (it only tests its stopping criterion on feasible iterates)
            if start is self.last_solution:
                feasible = self._last_feasible
            else:
                feasible = self.dynamics_defects(start) <= self.settings.feasibility_threshold
        else:
            xs = [self.x0.copy() for _ in range(self.n_knots + 1)]
            us = list(self.problem.quasiStatic(xs[:-1]))
        iterations = self.settings.max_iterations if max_iterations is None else int(max_iterations)
        t0 = time.perf_counter()
        ok = self.solver.solve(xs, us, iterations, feasible)
        solve_time = time.perf_counter() - t0
        ffeas = float(self.solver.ffeas)
        converged = bool(ok) and ffeas <= self.settings.feasibility_threshold
        if require_convergence and not converged:
            raise PlanningError(
                "whole-body solve did not converge: "
                f"{self.solver.iter} FDDP iterations (limit {iterations}), stop = {self.solver.stop:.3e} "
                f"(threshold {self.settings.stop_threshold:.1e}), dynamics defect = {ffeas:.3e} "
                f"(threshold {self.settings.feasibility_threshold:.1e})",
                subproblem="wholebody")
        solution = self._extract(solve_time, converged, ffeas)
        self.last_solution = solution
        self._last_feasible = ffeas <= self.settings.feasibility_threshold
        return solution

    def _extract(self, solve_time: float, converged: bool, ffeas: float = float("nan")) -> WholeBodySolution:
        model, data, nq = self.model, self.data, self.model.nq
        xs = [np.array(x) for x in self.solver.xs]
        us = [np.array(u) for u in self.solver.us]
        X = np.array(xs)
        q, v = X[:, :nq].copy(), X[:, nq:].copy()
        tau = np.array(us)
        wrenches = np.zeros((self.n_knots, 2, 6))
        for k, d in enumerate(self.problem.runningDatas):
            contacts = d.differential.multibody.contacts.contacts
            for side, name in enumerate(self._contact_names[k]):
                if name is not None:
                    wrenches[k, side] = contacts[name].f.vector
        com = np.zeros((self.n_knots + 1, 3))
        momentum = np.zeros((self.n_knots + 1, 6))
        for k in range(self.n_knots + 1):
            com[k] = pin.centerOfMass(model, data, q[k], False)
            momentum[k] = pin.computeCentroidalMomentum(model, data, q[k], v[k]).vector
        return WholeBodySolution(q, v, tau, wrenches, Consensus(com, momentum, wrenches),
                                 float(self.solver.cost), int(self.solver.iter), converged,
                                 solve_time, xs, us, ffeas)

    # ------------------------------------------------------------------ checks
    def dynamics_defects(self, solution: WholeBodySolution) -> float:
        """max over knots of ‖f(x_k, u_k) ⊖ x_{k+1}‖₂ (and ‖x_0 ⊖ x0‖₂), in the state tangent space."""
        xs, us = list(solution.xs), list(solution.us)
        self.problem.calc(xs, us)
        worst = float(np.linalg.norm(self.state.diff(self.x0, xs[0])))
        for k, d in enumerate(self.problem.runningDatas):
            worst = max(worst, float(np.linalg.norm(self.state.diff(xs[k + 1], d.xnext))))
        return worst

    def floating_base_residual(self, solution: WholeBodySolution) -> np.ndarray:
        """(N, 6) RNEA(q_k, v_k, a_k) − Σ_i J_i(q_k)ᵀ λ_i on the 6 unactuated rows [N; N m].

        Recomputed with pinocchio only: a_k = (v_{k+1} − v_k)/dt (semi-implicit Euler
        evaluates the dynamics at (q_k, v_k)), J_i the sole Jacobian in LOCAL_WORLD_ALIGNED
        (the frame of λ_i).
        """
        model, data, dt = self.model, self.data, self.dt
        out = np.zeros((self.n_knots, 6))
        for k in range(self.n_knots):
            q, v = solution.q[k], solution.v[k]
            a = (solution.v[k + 1] - v) / dt
            tau = pin.rnea(model, data, q, v, a).copy()
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for side in (LEFT, RIGHT):
                if self.gait.contacts[k, side]:
                    J = pin.getFrameJacobian(model, data, self.sole_ids[side], pin.LOCAL_WORLD_ALIGNED)
                    tau -= J.T @ solution.wrenches[k, side]
            out[k] = tau[:6]
        return out
