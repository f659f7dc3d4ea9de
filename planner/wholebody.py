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
  is in contact on interval k (``gait.contacts[k]``), expressed in LOCAL_WORLD_ALIGNED, whose
  placement reference is the sole's footstep and whose Baumgarte gains (position and
  velocity) hold the sole on it. Running costs are multiplied by dt by the integrator.
- touch-down knot k (contact on interval k, not on k-1): an impulse node before interval k's
  model, ``ActionModelImpulseFwdDynamics`` with a ``ImpulseModel6D`` on every sole in contact
  from k on (as Crocoddyl's biped example): the configuration is kept and the velocity jumps
  so that those soles stop (a rigid, inelastic impact). Its costs see the pre-impact state:
  the landing sole's placement on its footstep and its arrival velocity (soft landing). The
  solution's ``v[k]`` is the post-impact velocity, ``v_pre_impact[k]`` the one before, and
  ``impulses[k]`` the impulse of each sole.
- knot N: terminal model (both soles in contact, no control); its costs are not multiplied
  by dt, so every terminal weight is the running weight times dt: each knot 0..N of the
  CoM / momentum tracking terms is weighted alike, dt ρ/2 ‖r‖². It also carries the rest
  cost ‖v_N‖² (paper constraint 3j: the walk ends at rest).

The states are ``xs[state_index[k]]`` at the knots; ``xs`` has one more state per impulse
node. The centroidal side has no impulses; the soft landing keeps the impulses small
(~0.01 N s on the default walk), and what is left enters the centroidal step through the
discretisation remainder (``CentroidalProblem.discretisation_remainder``).

Frames and units: wrenches are [force; torque] [N; N m] of each sole at the sole frame
origin in world-aligned axes (the contact's LOCAL_WORLD_ALIGNED λ), order [left, right];
momentum is pinocchio's h_g = A_g(q) v, [linear; angular] about the CoM in world axes.

Sole headings (turning walks, issue 8): every sole placement (:meth:`footstep_placement`: the
contacts' references, the impulse nodes' placement costs, the kinematic warm start) carries
the gait's heading R_z(``gait.sole_yaws[k, i]``); the cone barrier of a stance sole is
``crocoddyl.WrenchCone(R, ...)`` (rows A diag(R, R)ᵀ for the world-aligned λ); a swinging sole
of a turning walk also tracks its heading (``<side>_swing_heading``, weight
``swing_tracking_weight``); the base is regularised toward upright with the soles' mean
heading (:meth:`base_rotation`). On straight walks every rotation is exactly the identity.

Limits: every knot carries a quadratic barrier on the joint positions outside the model's
ranges shrunk by ``joint_limit_margin`` (free flyer and velocities unbounded), every interval
one on the joint torques outside ±(``model.effortLimit`` − ``torque_limit_margin``); Pinocchio
reads both from the MJCF (``range``, ``actuatorfrcrange``). The margins keep the saved q and
tau inside the limits themselves, which ``planner/audit.py`` checks.

Lift-off and touch-down: this problem has no force ceiling of its own. The centroidal problem
bounds a sole's normal force to ``CentroidalSettings.switch_force_fraction`` of m g on its last
stance interval before lift-off and its first after touch-down, and its force-rate cost
spreads the load transfer over the double support; the whole-body wrenches follow them
through the consensus (Φ's λ): on the default walk the leaving sole carries 5 % of m g at its
last stance knot and the arriving one at its first (``planner/audit.py`` measures both).

Cost of a derivative pass: the posture and velocity regularisations share one state residual,
and tracking terms whose ρ is 0 (``reference=None``) are switched off rather than evaluated
with weight 0 (same cost function, less work).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import crocoddyl
import numpy as np
import pinocchio as pin

from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import LEFT, RIGHT, SIDE_NAMES, Gait, yaw_rotation


@dataclass(frozen=True)
class WholeBodySettings:
    """Weights and solver settings of the whole-body problem.

    Each weight w multiplies the activation of its residual: ½‖r‖² for quadratic costs,
    so a weight ρ gives ρ/2 ‖r‖²; running costs are further multiplied by dt. The paper
    (section V-A.2) gives only the posture (1e-6) and base-orientation (20) weights; every
    other weight is chosen here and says so.
    """

    friction_coefficient: float = 0.7
    """μ of the sole wrench cones (chosen here, as Crocoddyl's biped examples)."""
    posture_weight: float = 1.0
    """Joint-posture regularisation toward the half-sitting joint angles of q0 [1/rad²]
    (not the paper's 1e-6, chosen here). With the paper's value nothing holds the knees:
    the control cost is cheapest with straight legs, a kinematic singularity (knee
    flexion 0.006 rad, CoM height swinging by 5.5 cm). 1 keeps the knees bent (≥ 0.3 rad)
    and the CoM height within a few cm, while the swing leg still bends as it must."""
    com_height_weight: float = 3e3
    """CoM height toward the initial one, (c_z − c0_z)² [1/m²] on every knot (chosen here, not
    in the paper): the same regularisation the centroidal problem has, so that both models
    want the same height; the walk keeps its CoM within a few centimetres, as a pattern
    generator's walk does, instead of rising onto straight legs."""
    base_orientation_weight: float = 20.0
    """Free-flyer orientation toward upright with the soles' mean heading (the identity on
    straight walks), SO(3) log residual (paper V-A.2: 20)."""
    velocity_weight: float = 1e-1
    """Generalised velocity regularisation toward 0 (chosen here: conditions FDDP)."""
    control_weight: float = 1e-4
    """Joint torque regularisation toward 0, [N m]² (chosen here: small)."""
    swing_tracking_weight: float = 1e4
    """Swing sole position toward ``gait.sole_positions`` on each swing knot (chosen here)."""
    soft_landing_weight: float = 1e3
    """Swing sole linear velocity toward ``gait.sole_velocities`` (which end at 0) on the last
    ``soft_landing_knots`` knots of each swing (chosen here): the sole arrives slowly."""
    soft_landing_knots: int = 5
    """Knots before each touch-down that carry the soft-landing cost (chosen here: 0.1 s)."""
    impact_velocity_weight: float = 1e4
    """Landing sole's spatial velocity just before its impact, toward 0 (chosen here): with it
    the touch-down impulse is small, which the centroidal model (no impulses) then matches."""
    footstep_weight: float = 1e7
    """Sole placement (position + orientation) on its footstep at each touch-down, on the
    impulse node (chosen here, as Crocoddyl's biped example's 1e8 foot-switch tracking)."""
    terminal_velocity_weight: float = 1e3
    """‖v_N‖² at the last knot (chosen here): the walk ends at rest (paper constraint 3j)."""
    torque_limit_weight: float = 1e2
    """Weight of the quadratic barrier on the joint torques outside ±(``model.effortLimit`` −
    ``torque_limit_margin``) on every interval (chosen here; 0 switches it off). For the MJCF
    robot Pinocchio reads the effort limit from each joint's ``actuatorfrcrange``, the limit of
    the env's actuators. A barrier rather than Crocoddyl's box-constrained FDDP: from the
    kinematic warm start, and from the unbounded optimum when a bound is active, Box-FDDP
    (crocoddyl 3.2) accepts no step on this problem and raises its regularisation until it
    stops."""
    torque_limit_margin: float = 2.0
    """Distance [N m] inside each torque limit where the barrier starts (chosen here)."""
    joint_limit_weight: float = 1e4
    """Weight of the quadratic barrier on the joint positions outside
    [lowerPositionLimit + joint_limit_margin, upperPositionLimit − joint_limit_margin] of the
    model (the MJCF joints' ``range``), on every knot (chosen here: ½ w dt e² per knot, stiff
    enough that on a test walk whose unbounded knee exceeds a lowered range by 0.09 rad, the
    bounded one stays inside the inner bound to within 2 mrad, the margin taking up the rest;
    0 switches it off). The free-flyer and the velocities are not bounded."""
    joint_limit_margin: float = 0.02
    """Distance [rad] inside each joint range where the barrier starts (chosen here): the
    barrier is a penalty, so it may be entered by a little; the margin keeps q inside the range."""
    wrench_cone_weight: float = 10.0
    """Quadratic barrier on the sole wrench cone (friction, CoP in the sole, unilaterality)
    of each stance sole (chosen here, as Crocoddyl's biped examples)."""
    sole_half_size: tuple[float, float] = (0.115, 0.07)
    """Half length and half width of the rectangular soles [m] for the CoP bounds of the cones
    (HRP-2's soles by default, as envs/robot.py SOLE_HALF_SIZE; the planner does not import envs)."""
    wrench_cone_facets: int = 4
    """Facets of the friction pyramid (inner approximation) (chosen here)."""
    min_normal_force: float = 0.0
    """Lower bound of each stance sole's normal force in its cone [N] (chosen here)."""
    baumgarte_gains: tuple[float, float] | None = None
    """Contact stabilisation gains [position 1/s², velocity 1/s] of the 6D sole contacts. The
    contact acceleration is a = −K_p e − K_d ė, e the sole's placement error from its
    footstep: the position gain holds each stance sole on its footstep (drift < 0.5 mm; with
    [0, 50], as Crocoddyl's biped utilities, it sinks by ~3 mm over a walk). None (default,
    chosen here): critically damped, K_d = 1.2 / dt and K_p = (K_d / 2)², i.e. [900, 60] at
    dt = 20 ms; the discrete contact dynamics needs K_d dt < 2, and gains much below these
    leave more drift on long steps (0.6 mm at [400, 40] on 0.8 m steps)."""
    contact_gain_dt: float = 1.2
    """K_d dt of the default gains (see ``baumgarte_gains``; chosen here)."""
    impulse_damping: float = 1e-12
    """``JMinvJt_damping`` of the touch-down impulse models (as Crocoddyl's biped example)."""
    max_iterations: int = 100
    """FDDP iteration limit of a solve (chosen here)."""
    stop_threshold: float = 1e-5
    """FDDP ``th_stop``: a solve converges when ``SolverFDDP.solve`` returns True, i.e. the
    iterate is dynamically feasible and Crocoddyl's stopping criterion ``solver.stop``
    (Σ_k ‖Q_u,k‖², the squared control gradient over the horizon) drops below it, and the
    dynamics defect is below ``feasibility_threshold`` (chosen here: Crocoddyl's default 1e-9
    is not reached with the wrench-cone barriers, which make FDDP cycle around the switches).
    The same value is FDDP's ``th_grad``: a step is accepted whatever its cost change when the
    expected decrease is below it, so that a re-solve from an already converged point returns
    at once instead of raising its regularisation until a noise-level step is accepted."""
    feasibility_threshold: float = 1e-6
    """Maximum dynamics defect [state-tangent norm] accepted for convergence (chosen here)."""
    cold_start: str = "kinematic"
    """Initial guess of a cold solve that has a reference: "kinematic" (default), a kinematic
    fit of the reference's CoM with the soles on the gait's placements and the base upright
    (:meth:`WholeBodyProblem.kinematic_guess`); "standing", q0 at rest at every knot."""
    threads: int = 1
    """Threads used by Crocoddyl for calc/calcDiff (chosen here: the machines are small)."""


@dataclass(frozen=True)
class WholeBodySolution:
    q: np.ndarray
    """(N+1, nq) configurations at the knots."""
    v: np.ndarray
    """(N+1, nv) generalised velocities at the knots (pinocchio convention); at a touch-down
    knot, the velocity just after the impact."""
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
    v_pre_impact: np.ndarray | None = field(repr=False, default=None)
    """(N+1, nv) velocities just before each knot: equal to ``v`` except at touch-down knots."""
    impulses: np.ndarray | None = field(repr=False, default=None)
    """(N+1, 2, 6) contact impulses [N s; N m s] of the touch-down impact at each knot
    (world-aligned, at the sole origins; 0 away from touch-downs)."""


def fddp_iteration_count(solver, limit: int) -> int:
    """FDDP iterations (derivative and backward passes) of the last ``solver.solve`` with
    iteration limit ``limit``: Crocoddyl's ``iter`` is the 0-based index of the iteration the
    solve stopped in, or the limit when it ran out, so the count is one more, at most ``limit``."""
    return min(int(solver.iter) + 1, int(limit))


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
                 weights: ConsensusWeights = ConsensusWeights(), *, terminal_rest: bool = True):
        """``q0``: the standing configuration the walk starts from (the first state, at rest,
        and the posture of the regularisation); ``terminal_rest``: the last knot's velocity is
        driven to rest (a walk's end); False leaves it to the tracking terms (a receding
        horizon that ends mid-walk, :mod:`planner.mpc`, whose first state is then set with
        :meth:`set_initial_state`)."""
        self.terminal_rest = bool(terminal_rest)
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
        if settings.baumgarte_gains is None:
            kd = settings.contact_gain_dt / self.dt
            kp = (kd / 2) ** 2
        else:
            kp, kd = (float(g) for g in settings.baumgarte_gains)
        if not (kp >= 0 and kd >= 0 and kd * self.dt < 2.0):
            raise ValueError(f"contact gains [{kp}, {kd}] (settings.baumgarte_gains / contact_gain_dt) "
                             f"must be non-negative with K_d dt < 2 (dt = {self.dt} s)")
        self.contact_gains = np.array([kp, kd])
        """[K_p, K_d] of the sole contacts."""
        self.q0 = q0
        self.x0 = np.concatenate([q0, np.zeros(model.nv)])
        self.sole_names = (left_sole, right_sole)
        self.sole_ids = tuple(model.getFrameId(name) for name in self.sole_names)
        for name, fid in zip(self.sole_names, self.sole_ids):
            if fid >= model.nframes:
                raise ValueError(f"no frame named {name!r} in the model")
        self.base_id = self._base_frame(model)
        self.mass = float(pin.computeTotalMass(model))
        self.com0 = pin.centerOfMass(model, self.data, q0).copy()

        self.effort_limit = np.asarray(model.effortLimit[6:], dtype=float).copy()
        """(nu,) joint torque limits [N m] (the model's ``effortLimit``, joint rows)."""
        margin = float(settings.joint_limit_margin)
        self.joint_bounds = (np.asarray(model.lowerPositionLimit[7:], dtype=float) + margin,
                             np.asarray(model.upperPositionLimit[7:], dtype=float) - margin)
        """(lower, upper) joint positions [rad] where the joint-limit barrier starts."""
        if settings.joint_limit_weight > 0 and not np.all(self.joint_bounds[0] < self.joint_bounds[1]):
            raise ValueError(f"settings.joint_limit_margin = {margin} rad leaves an empty joint range")
        self.torque_bound = self.effort_limit - float(settings.torque_limit_margin)
        """(nu,) |τ| [N m] where the torque-limit barrier starts."""
        if settings.torque_limit_weight > 0 and not np.all(self.torque_bound > 0):
            raise ValueError(f"settings.torque_limit_margin = {settings.torque_limit_margin} N m leaves no "
                             f"torque within the model's effortLimit {self.effort_limit}")
        self.state = crocoddyl.StateMultibody(model)
        self.actuation = crocoddyl.ActuationModelFloatingBase(self.state)
        self.nu = self.actuation.nu
        if self.nu != model.nv - 6:
            raise ValueError(f"floating-base actuation has {self.nu} inputs, expected {model.nv - 6}")
        self._touchdowns: dict[int, list[int]] = {}
        for k, side in gait.touchdown_knots():
            self._touchdowns.setdefault(k, []).append(side)
        self._knots: list[_KnotCosts] = []
        # nodes in time order: an impulse node before the knot of each touch-down, then the
        # knot's running model; xs has one state more than there are nodes
        nodes: list = []
        self.state_index = np.zeros(self.n_knots + 1, dtype=int)
        """index in ``xs`` of the state at knot k (after the impact at a touch-down knot)."""
        self.running_index = np.zeros(self.n_knots, dtype=int)
        """index in the problem's nodes (and ``us``) of interval k's running model."""
        self.impulse_index: dict[int, int] = {}
        """touch-down knot -> index of its impulse node (its input is the pre-impact state)."""
        for k in range(self.n_knots + 1):
            if k in self._touchdowns:
                self.impulse_index[k] = len(nodes)
                nodes.append(self._impulse_model(k))
            self.state_index[k] = len(nodes)
            if k < self.n_knots:
                self.running_index[k] = len(nodes)
                nodes.append(self._running_model(k))
        terminal = self._terminal_model()
        self.problem = crocoddyl.ShootingProblem(self.x0, nodes, terminal)
        self.problem.nthreads = settings.threads
        self.solver = crocoddyl.SolverFDDP(self.problem)
        self.solver.th_stop = settings.stop_threshold
        self.solver.th_grad = settings.stop_threshold
        self._smallest_step = float(min(self.solver.alphas))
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

    def sole_rotation(self, k: int, side: int) -> np.ndarray:
        """(3, 3) rotation of sole ``side`` at knot k, world from sole: R_z(gait.sole_yaws[k, side])
        (flat soles; exactly the identity on straight walks)."""
        if self.gait.sole_yaws[k, side] == 0.0:
            return np.eye(3)
        return self.gait.sole_rotation(k, side)

    def base_rotation(self, k: int) -> np.ndarray:
        """(3, 3) reference rotation of the base at knot k: upright, heading the mean of the two
        sole headings (the identity on straight walks)."""
        yaw = float(np.mean(self.gait.sole_yaws[k]))
        return np.eye(3) if yaw == 0.0 else yaw_rotation(yaw)

    def footstep_placement(self, k: int, side: int) -> pin.SE3:
        """Placement of sole ``side`` at knot k [m, world]: its footstep in stance, its swing
        path in swing (position and heading, flat)."""
        return pin.SE3(self.sole_rotation(k, side),
                       np.asarray(self.gait.sole_positions[k, side], dtype=float).copy())

    def _contacts(self, k: int, active: np.ndarray) -> crocoddyl.ContactModelMultiple:
        contacts = crocoddyl.ContactModelMultiple(self.state, self.nu)
        for side in (LEFT, RIGHT):
            if active[side]:
                contact = crocoddyl.ContactModel6D(
                    self.state, self.sole_ids[side], self.footstep_placement(k, side),
                    pin.LOCAL_WORLD_ALIGNED, self.nu, self.contact_gains.copy())
                contacts.addContact(self._contact_name(side), contact)
        return contacts

    def _regularisation(self, costs: crocoddyl.CostModelSum, scale: float, nu: int, k: int) -> None:
        s, nv = self.settings, self.model.nv
        # posture (weight on the joint rows of x ⊖ x0) and velocity (its velocity rows) share
        # one state residual: w_p/2 ‖q_j − q0_j‖² + w_v/2 ‖v‖², one state difference per knot
        state = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ActivationModelWeightedQuad(
                np.r_[np.zeros(6), np.full(nv - 6, s.posture_weight), np.full(nv, s.velocity_weight)]),
            crocoddyl.ResidualModelState(self.state, self.x0, nu))
        costs.addCost("state_regularisation", state, scale)
        base = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelFrameRotation(self.state, self.base_id, self.base_rotation(k), nu))
        costs.addCost("base_orientation", base, s.base_orientation_weight * scale)
        if s.joint_limit_weight > 0:
            # r = x ⊖ x_zero: its joint rows are the joint positions themselves (x_zero has the
            # joints at 0); the free-flyer and velocity rows are unbounded
            lower = np.r_[np.full(6, -np.inf), self.joint_bounds[0], np.full(nv, -np.inf)]
            upper = np.r_[np.full(6, np.inf), self.joint_bounds[1], np.full(nv, np.inf)]
            x_zero = np.r_[self.q0[:7], np.zeros(self.model.nq - 7), np.zeros(nv)]
            limits = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(lower, upper, 1.0)),
                crocoddyl.ResidualModelState(self.state, x_zero, nu))
            costs.addCost("joint_limits", limits, s.joint_limit_weight * scale)
        if s.com_height_weight > 0:
            height = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(np.array([0.0, 0.0, 1.0])),
                crocoddyl.ResidualModelCoMPosition(self.state, self.com0.copy(), nu))
            costs.addCost("com_height", height, s.com_height_weight * scale)

    def _running_model(self, k: int) -> crocoddyl.IntegratedActionModelEuler:
        s, gait = self.settings, self.gait
        active = gait.contacts[k]
        costs = crocoddyl.CostModelSum(self.state, self.nu)
        self._regularisation(costs, 1.0, self.nu, k)
        costs.addCost("control", crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelControl(self.state, self.nu)), s.control_weight)
        if s.torque_limit_weight > 0:
            bounds = crocoddyl.ActivationBounds(-self.torque_bound, self.torque_bound, 1.0)
            costs.addCost("torque_limits", crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelQuadraticBarrier(bounds),
                crocoddyl.ResidualModelControl(self.state, self.nu)), s.torque_limit_weight)
        hx, hy = s.sole_half_size
        wrench_items: list = [None, None]
        for side in (LEFT, RIGHT):
            fid, name = self.sole_ids[side], SIDE_NAMES[side]
            if active[side]:
                # the cone of the rotated sole, for the LOCAL_WORLD_ALIGNED wrench:
                # A B(R)ᵀ with B(R) = diag(R, R) (crocoddyl.WrenchCone's R, world from sole)
                cone = crocoddyl.WrenchCone(self.sole_rotation(k, side), s.friction_coefficient, np.array([2 * hx, 2 * hy]),
                                            s.wrench_cone_facets, True, s.min_normal_force)
                cone_cost = crocoddyl.CostModelResidual(
                    self.state,
                    crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub)),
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
                if gait.turns:  # the heading along the swing (turning walks only: straight
                    # walks keep their historical problem); same weight as the position
                    heading = crocoddyl.CostModelResidual(
                        self.state, crocoddyl.ResidualModelFrameRotation(
                            self.state, fid, self.sole_rotation(k, side), self.nu))
                    costs.addCost(f"{name}_swing_heading", heading, s.swing_tracking_weight)
                if self._knots_to_touchdown(k, side) <= s.soft_landing_knots:
                    target = pin.Motion(gait.sole_velocities[k, side].copy(), np.zeros(3))
                    landing = crocoddyl.CostModelResidual(
                        self.state,
                        crocoddyl.ActivationModelWeightedQuad(np.r_[np.ones(3), np.zeros(3)]),
                        crocoddyl.ResidualModelFrameVelocity(
                            self.state, fid, target, pin.LOCAL_WORLD_ALIGNED, self.nu))
                    costs.addCost(f"{name}_soft_landing", landing, s.soft_landing_weight)
        self._add_tracking(costs, self.nu)
        dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(k, active), costs, 0.0, True)
        model = crocoddyl.IntegratedActionModelEuler(dmodel, self.dt)
        self._knots.append(_KnotCosts(costs.costs["com_track"], costs.costs["momentum_track"],
                                      [costs.costs[n] if n else None for n in wrench_items], 1.0,
                                      costs, tuple(wrench_items)))
        return model

    def _knots_to_touchdown(self, k: int, side: int) -> int:
        """Knots from k to the next touch-down of ``side`` (a large number if none)."""
        for kk in range(k + 1, self.n_knots + 1):
            if self.gait.contacts[kk, side]:
                return kk - k
        return self.n_knots + 1

    def _impulse_model(self, k: int) -> crocoddyl.ActionModelImpulseFwdDynamics:
        """The impact at touch-down knot k: both soles' velocities jump to zero (rigid,
        inelastic 6D impulses, as Crocoddyl's biped example); the landing sole is pulled onto
        its footstep placement."""
        impulses = crocoddyl.ImpulseModelMultiple(self.state)
        for side in (LEFT, RIGHT):
            if self.gait.contacts[k, side]:
                impulses.addImpulse(f"{SIDE_NAMES[side]}_impulse", crocoddyl.ImpulseModel6D(
                    self.state, self.sole_ids[side], pin.LOCAL_WORLD_ALIGNED))
        costs = crocoddyl.CostModelSum(self.state, 0)
        for side in self._touchdowns[k]:
            place = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ResidualModelFramePlacement(
                    self.state, self.sole_ids[side], self.footstep_placement(k, side), 0))
            costs.addCost(f"{SIDE_NAMES[side]}_footstep", place, self.settings.footstep_weight)
            # the impulse node's costs see the pre-impact state: the sole's velocity at impact
            arrival = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ResidualModelFrameVelocity(
                    self.state, self.sole_ids[side], pin.Motion.Zero(), pin.LOCAL_WORLD_ALIGNED, 0))
            costs.addCost(f"{SIDE_NAMES[side]}_impact_velocity", arrival, self.settings.impact_velocity_weight)
        self._regularisation(costs, self.dt, 0, k)
        model = crocoddyl.ActionModelImpulseFwdDynamics(self.state, impulses, costs, 0.0,
                                                        self.settings.impulse_damping, True)
        return model

    def _terminal_model(self) -> crocoddyl.IntegratedActionModelEuler:
        costs = crocoddyl.CostModelSum(self.state, self.nu)
        self._regularisation(costs, self.dt, self.nu, self.n_knots)
        nv = self.model.nv
        if self.terminal_rest:
            rest = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(np.r_[np.zeros(nv), np.ones(nv)]),
                crocoddyl.ResidualModelState(self.state, self.x0, self.nu))
            costs.addCost("rest", rest, self.settings.terminal_velocity_weight)
        else:
            # a horizon's cost-to-go stand-in (set_terminal_state): off until set
            to_go = crocoddyl.CostModelResidual(
                self.state, crocoddyl.ActivationModelWeightedQuad(np.ones(2 * nv)),
                crocoddyl.ResidualModelState(self.state, self.x0, self.nu))
            costs.addCost("terminal_state", to_go, 0.0)
            self._terminal_state_cost = costs.costs["terminal_state"]
        self._add_tracking(costs, self.nu)
        # the soles in contact at the last knot (a walk ends on both)
        dmodel = crocoddyl.DifferentialActionModelContactFwdDynamics(
            self.state, self.actuation, self._contacts(self.n_knots, self.gait.contacts[self.n_knots]), costs,
            0.0, True)
        model = crocoddyl.IntegratedActionModelEuler(dmodel, 0.0)
        self._knots.append(_KnotCosts(costs.costs["com_track"], costs.costs["momentum_track"],
                                      [None, None], self.dt, costs, (None, None)))
        return model

    def _add_tracking(self, costs: crocoddyl.CostModelSum, nu: int) -> None:
        com = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelCoMPosition(self.state, np.zeros(3), nu))
        costs.addCost("com_track", com, 0.0)
        momentum = crocoddyl.CostModelResidual(
            self.state, crocoddyl.ResidualModelCentroidalMomentum(self.state, np.zeros(6), nu))
        costs.addCost("momentum_track", momentum, 0.0)

    def kinematic_guess(self, com: np.ndarray, iterations: int = 10, tolerance: float = 1e-6,
                        posture_weight: float = 1e-4) -> tuple[list, list]:
        """(xs, us): a kinematic fit of the CoM trajectory ``com`` (N+1, 3) [m, world].

        At each knot, Gauss-Newton from the previous knot's solution fits the 18 equations
        CoM(q) = com[k], each sole on its gait placement (footstep, or swing path; flat, with its
        heading) and the base upright with the soles' mean heading (:meth:`base_rotation`), with a weak pull of the joints toward q0 (``posture_weight``) that keeps
        the legs on the bent-knee branch where the CoM is out of reach; it stops when a step is
        below ``tolerance``.
        Velocities are the finite differences the integrator implies (q_{k+1} = q_k ⊕ dt v_{k+1}),
        torques quasi-static, clipped to the torque barrier's bounds ±``torque_bound`` (with a
        torque barrier): a guess beyond them starts FDDP where the barrier's quadratic dominates
        the cost, and its steps then shrink to 1/8-1/32 (G1's 35 N m ankles: the quasi-static
        torques of its 0.2 m sideways walk reach 1.22 times the bound, and the first solve took
        238 iterations unclipped; HRP-2's and Talos's stay under 52 % of theirs, so their guesses
        are the unclipped ones). The guess is not dynamically feasible; FDDP starts from it as an
        infeasible warm start.
        """
        model, data, nv = self.model, self.model.createData(), self.model.nv
        com = np.asarray(com, dtype=float)
        if com.shape != (self.n_knots + 1, 3):
            raise ValueError(f"com must have shape ({self.n_knots + 1}, 3), got {com.shape}")
        q = self.q0.copy()
        qs = np.zeros((self.n_knots + 1, model.nq))
        J = np.zeros((18, nv))
        e = np.zeros(18)
        base_targets = [self.base_rotation(k) for k in range(self.n_knots + 1)]
        for k in range(self.n_knots + 1):
            targets = [self.footstep_placement(k, side) for side in (LEFT, RIGHT)]
            for _ in range(iterations):
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                J[:3] = pin.jacobianCenterOfMass(model, data, q, False)
                e[:3] = com[k] - data.com[0]
                for side in (LEFT, RIGHT):
                    fid = self.sole_ids[side]
                    J[3 + 6 * side:9 + 6 * side] = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
                    e[3 + 6 * side:9 + 6 * side] = pin.log6(data.oMf[fid].actInv(targets[side])).vector
                J[15:] = pin.getFrameJacobian(model, data, self.base_id, pin.LOCAL)[3:]
                e[15:] = pin.log3(data.oMf[self.base_id].rotation.T @ base_targets[k])
                H = J.T @ J
                H[6:, 6:][np.diag_indices(nv - 6)] += posture_weight
                H[:6, :6][np.diag_indices(6)] += 1e-9
                g = J.T @ e
                g[6:] += posture_weight * (self.q0[7:] - q[7:])
                dq = np.linalg.solve(H, g)
                q = pin.integrate(model, q, dq)
                if np.abs(dq).max() < tolerance:
                    break
            qs[k] = q
        xs = []
        v = np.zeros(nv)
        for k in range(self.n_knots + 1):
            if k > 0:
                v = pin.difference(model, qs[k - 1], qs[k]) / self.dt
            state = np.concatenate([qs[k], v if k < self.n_knots else np.zeros(nv)])
            if k in self.impulse_index:
                xs.append(state.copy())  # pre-impact
            xs.append(state)
        us = list(self.problem.quasiStatic(xs[:-1]))
        if self.settings.torque_limit_weight > 0:
            for node in self.running_index:
                us[node] = np.clip(us[node], -self.torque_bound, self.torque_bound)
        return xs, us

    def running_data(self, k: int):
        """Crocoddyl data of interval k's running model."""
        return self.problem.runningDatas[int(self.running_index[k])]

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

    def set_cones(self, active: bool, keep_near_switches: int = 0) -> None:
        """Switch the stance soles' wrench-cone barriers (constraint (3f)) on or off; with
        ``active=False``, those on the ``keep_near_switches`` intervals each side of a contact
        switch stay on (the switch between intervals kk − 1 and kk: intervals
        kk − n .. kk + n − 1; 0 keeps none)."""
        contacts = self.gait.contacts
        switches = [k for k in range(1, self.n_knots + 1) if np.any(contacts[k] != contacts[k - 1])]
        n = int(keep_near_switches)
        for k, names in enumerate(self._contact_names):
            near = any(-n <= k - kk < n for kk in switches)
            costs = self._knots[k].costs
            for side, name in enumerate(names):
                if name is not None:
                    costs.changeCostStatus(f"{SIDE_NAMES[side]}_wrench_cone", bool(active or near))

    def reset(self) -> None:
        """Forget the last solution: the next solve without ``warm_start`` starts cold."""
        self.last_solution = None
        self._last_feasible = False

    def set_terminal_state(self, x: np.ndarray, position_weight: float, velocity_weight: float) -> None:
        """The terminal penalty of a horizon (``terminal_rest=False``): ½ (w_q ‖q_N ⊖ q‖² +
        w_v ‖v_N − v‖²) toward ``x`` = [q; v] (the walk's plan at the horizon's end), with the
        weights w_q [1/rad², 1/m²] and w_v [s²/rad², s²/m²]."""
        if self.terminal_rest:
            raise ValueError("a terminal state penalty needs terminal_rest=False (a walk's end is at rest)")
        x = np.asarray(x, dtype=float)
        if x.shape != (self.state.nx,) or not np.all(np.isfinite(x)):
            raise ValueError(f"terminal state must be a finite vector of shape ({self.state.nx},), got {x.shape}")
        weights = (float(position_weight), float(velocity_weight))
        if not all(np.isfinite(w) and w >= 0 for w in weights):
            raise ValueError(f"terminal state weights must be non-negative, got {weights}")
        item = self._terminal_state_cost
        item.cost.residual.reference = x.copy()
        nv = self.model.nv
        item.cost.activation.weights = np.r_[np.full(nv, weights[0]), np.full(nv, weights[1])]
        item.weight = 1.0

    def set_initial_state(self, x: np.ndarray) -> None:
        """The first state x_0 = [q; v] of the problem (pinocchio convention: q with an
        (x, y, z, w) quaternion, v with the base twist in the base frame): a measured state
        to re-plan from. It does not move the regularisation's posture (``q0``)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.state.nx,) or not np.all(np.isfinite(x)):
            raise ValueError(f"initial state must be a finite vector of shape ({self.state.nx},), got {x.shape}")
        self.problem.x0 = x.copy()
        self._last_feasible = False

    # ------------------------------------------------------------------ solve
    def solve(self, reference: Consensus | None = None, weights: ConsensusWeights | None = None,
              warm_start: WholeBodySolution | None = None, max_iterations: int | None = None,
              require_convergence: bool = True,
              initial_guess: tuple[list, list] | None = None) -> WholeBodySolution:
        """Solve with FDDP toward ``reference`` (None: augmented-Lagrangian terms off).

        Warm start: ``initial_guess`` (xs, us), taken as not dynamically feasible (a shifted
        solution, :mod:`planner.mpc`: FDDP closes its gaps), else ``warm_start``'s (xs, us),
        else this problem's last solution, else a cold start (xs = x0 everywhere, us =
        quasi-static torques). Raises ``PlanningError`` when FDDP does not converge and
        ``require_convergence`` is True.
        """
        self.set_reference(reference, weights)
        start = warm_start if warm_start is not None else self.last_solution
        feasible = False
        if initial_guess is not None:
            xs, us = (list(part) for part in initial_guess)
            if len(xs) != self.problem.T + 1 or len(us) != self.problem.T:
                raise ValueError(f"initial_guess needs {self.problem.T + 1} states and {self.problem.T} "
                                 f"controls, got {len(xs)} and {len(us)}")
        elif start is not None:
            xs = [np.array(x) for x in start.xs]
            us = [np.array(u) for u in start.us]
            # a dynamically feasible warm start lets FDDP stop at once when it is optimal
            # (it only tests its stopping criterion on feasible iterates)
            if start is self.last_solution:
                feasible = self._last_feasible
            else:
                feasible = self.dynamics_defects(start) <= self.settings.feasibility_threshold
        elif reference is not None and self.settings.cold_start == "kinematic":
            xs, us = self.kinematic_guess(reference.com)
        else:
            xs = [np.array(self.problem.x0) for _ in range(self.problem.T + 1)]
            us = list(self.problem.quasiStatic(xs[:-1]))
        iterations = self.settings.max_iterations if max_iterations is None else int(max_iterations)
        t0 = time.perf_counter()
        ok = self.solver.solve(xs, us, iterations, feasible)
        used = fddp_iteration_count(self.solver, iterations)
        solve_time = time.perf_counter() - t0
        ffeas = float(self.solver.ffeas)
        converged = bool(ok) and ffeas <= self.settings.feasibility_threshold
        if require_convergence and not converged:
            raise PlanningError(
                "whole-body solve did not converge: "
                f"{used} FDDP iterations (limit {iterations}), stop = {self.solver.stop:.3e} "
                f"(threshold {self.settings.stop_threshold:.1e}), dynamics defect = {ffeas:.3e} "
                f"(threshold {self.settings.feasibility_threshold:.1e})",
                subproblem="wholebody")
        solution = self._extract(solve_time, converged, ffeas, used)
        self.last_solution = solution
        self._last_feasible = ffeas <= self.settings.feasibility_threshold
        return solution

    def _extract(self, solve_time: float, converged: bool, ffeas: float,
                 iterations: int) -> WholeBodySolution:
        model, data, nq = self.model, self.data, self.model.nq
        xs = [np.array(x) for x in self.solver.xs]
        us = [np.array(u) for u in self.solver.us]
        # the problem's datas hold FDDP's last trial rollout: the returned iterate itself when
        # that trial was accepted, which is certain when its step length is above the line
        # search's smallest (the search stops at the first accepted length); otherwise (every
        # length rejected, or the smallest accepted) evaluate the iterate before reading its
        # contact wrenches
        if not self.solver.stepLength > self._smallest_step:
            self.problem.calc(self.solver.xs, self.solver.us)
        X = np.array(xs)
        q, v = X[self.state_index, :nq].copy(), X[self.state_index, nq:].copy()
        v_pre = v.copy()
        impulses = np.zeros((self.n_knots + 1, 2, 6))
        for k, node in self.impulse_index.items():
            v_pre[k] = X[node, nq:]
            found = self.problem.runningDatas[node].multibody.impulses.impulses
            for side in (LEFT, RIGHT):
                name = f"{SIDE_NAMES[side]}_impulse"
                if self.gait.contacts[k, side]:
                    impulses[k, side] = found[name].f.vector
        tau = np.array([us[i] for i in self.running_index])
        wrenches = np.zeros((self.n_knots, 2, 6))
        for k in range(self.n_knots):
            contacts = self.running_data(k).differential.multibody.contacts.contacts
            for side, name in enumerate(self._contact_names[k]):
                if name is not None:
                    wrenches[k, side] = contacts[name].f.vector
        com = np.zeros((self.n_knots + 1, 3))
        momentum = np.zeros((self.n_knots + 1, 6))
        for k in range(self.n_knots + 1):
            com[k] = pin.centerOfMass(model, data, q[k], False)
            momentum[k] = pin.computeCentroidalMomentum(model, data, q[k], v[k]).vector
        return WholeBodySolution(q, v, tau, wrenches, Consensus(com, momentum, wrenches),
                                 float(self.solver.cost), int(iterations),
                                 converged,
                                 solve_time, xs, us, ffeas, v_pre, impulses)

    def node_codes(self, first_knot: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(codes of ``xs`` (T+1,), codes of ``us`` (T,)) naming each state and control by
        what it is, for a problem whose knot 0 is knot ``first_knot`` of a longer walk: 2 K + 1
        for the state at walk knot K (after any impact) and interval K's torques, 2 K for the
        state before the impact at touch-down knot K and that impulse node's (empty) control.
        Two problems over windows of one walk share a code exactly where they share a node."""
        x_codes = np.zeros(self.problem.T + 1, dtype=np.int64)
        u_codes = np.zeros(self.problem.T, dtype=np.int64)
        knots = first_knot + np.arange(self.n_knots + 1)
        x_codes[self.state_index] = 2 * knots + 1
        u_codes[self.running_index] = 2 * knots[:-1] + 1
        for k, node in self.impulse_index.items():
            x_codes[node] = 2 * (first_knot + k)
            u_codes[node] = 2 * (first_knot + k)
        return x_codes, u_codes

    # ------------------------------------------------------------------ checks
    def dynamics_defects(self, solution: WholeBodySolution) -> float:
        """max over knots of ‖f(x_k, u_k) ⊖ x_{k+1}‖₂ (and ‖x_0 ⊖ x0‖₂), in the state tangent space."""
        xs, us = list(solution.xs), list(solution.us)
        self.problem.calc(xs, us)
        worst = float(np.linalg.norm(self.state.diff(self.problem.x0, xs[0])))
        for i, d in enumerate(self.problem.runningDatas):
            worst = max(worst, float(np.linalg.norm(self.state.diff(xs[i + 1], d.xnext))))
        return worst

    def floating_base_residual(self, solution: WholeBodySolution) -> np.ndarray:
        """(N, 6) RNEA(q_k, v_k, a_k) − Σ_i J_i(q_k)ᵀ λ_i on the 6 unactuated rows [N; N m].

        Recomputed with pinocchio only: a_k = (v⁻_{k+1} − v_k)/dt (semi-implicit Euler
        evaluates the dynamics at (q_k, v_k); v⁻ the velocity before an impact), J_i the sole
        Jacobian in LOCAL_WORLD_ALIGNED (the frame of λ_i).
        """
        model, data, dt = self.model, self.data, self.dt
        out = np.zeros((self.n_knots, 6))
        for k in range(self.n_knots):
            q, v = solution.q[k], solution.v[k]
            a = (solution.v_pre_impact[k + 1] - v) / dt
            tau = pin.rnea(model, data, q, v, a).copy()
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            for side in (LEFT, RIGHT):
                if self.gait.contacts[k, side]:
                    J = pin.getFrameJacobian(model, data, self.sole_ids[side], pin.LOCAL_WORLD_ALIGNED)
                    tau -= J.T @ solution.wrenches[k, side]
            out[k] = tau[:6]
        return out
