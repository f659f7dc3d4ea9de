"""Algorithm 1 of the paper: ADMM consensus between the centroidal and whole-body problems.

Glossary (section IV-C; every trajectory spans the whole horizon, see :mod:`planner.consensus`)

- Φ_c: consensus variables of the centroidal solution d_c: (c, m ċ, L, λ).
- Φ_l: the same quantities mapped from the whole-body solution d_l: (CoM(q), A_g(q) v, g_λ(q, v, τ)).
- ρ = (ρ_c, ρ_m, ρ_λ): the penalties of eq. (8). ρ⁰ = ``ADMMSettings.weights`` (the paper's but ρ_c, see there)
  also defines the norm every residual is reported in,
  ‖x‖_ρ⁰ = sqrt(Σ_k dt (ρ⁰_c‖x_c,k‖² + ρ⁰_m‖x_m,k‖² + ρ⁰_λ‖x_λ,k‖²)), the norm of the penalty (8);
  ρᵏ, the penalties of iteration k, equal ρ⁰ unless ``ADMMSettings.residual_balancing`` adapts
  them, and σ = ρᵏ / ρ⁰ (per part).
- Φ_d: the scaled dual, z = y / ρᵏ (section IV-B), one trajectory per coupling constraint.
- Residuals (one definition, :func:`residuals`): Boyd et al.'s (2011, section 3.3) for the
  problem written in the variables x̃ = sqrt(dt ρ⁰) x, where ρ⁰ is a unit penalty: the primal
  residual r = ‖Φ_c − Φ_l‖_ρ⁰ (eq. (7a)-(7c)) and the dual residual s = ‖σ (Φ_l^k − Φ_l^{k−1})‖_ρ⁰,
  each also split into its CoM, momentum and wrench parts.
- Gaps (:func:`consensus_gaps`): the same residuals in physical units, part by part: the
  largest CoM distance [m], linear and angular momentum norms and wrench entry over the walk.
  The default stopping test (``ADMMSettings.stopping_test``) compares them with tolerances
  stated in those units (:func:`gap_tolerances`).

Methods (same interface, for comparison):

- ``admm``: Algorithm 1 with the options of sections IV-D, IV-E and IV-F.
- ``hierarchical``: the pipeline people use, tuned as they tune it: a standalone centroidal
  plan that holds the CoM height (``ADMMSettings.hierarchical_centroidal``), then the
  whole-body problem once, tracking its CoM, momentum and wrenches with strong weights
  (``ADMMSettings.hierarchical_weights``, as Crocoddyl's biped example tracks its CoM).
- ``first_iteration``: ADMM's iteration 1 alone (the whole-body problem tracks the centroidal
  plan with the ADMM penalties ρ as weights): where ADMM starts from.
- ``feedback``: alternate with no dual, each solver tracking the other's last output (the
  heuristic of the paper's reference [9]); its whole-body steps track with the strong
  hierarchical weights, as its references are the centroidal plans themselves.

:func:`paper_objective` evaluates the unscaled objective (3a), l_c + l_l, on any method's output.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable, Literal

import numpy as np
import pinocchio as pin

from planner import __version__
from planner.centroidal import GRAVITY, CentroidalProblem, CentroidalSettings, CentroidalSolution
from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import Gait, GaitParameters, build_gait
from planner.model_identity import model_fingerprint
from planner.reference import FORMAT_VERSION
from planner.reference import WalkingReference
from planner.wholebody import WholeBodyProblem, WholeBodySettings, WholeBodySolution

Method = Literal["admm", "hierarchical", "feedback", "first_iteration"]
METHODS: tuple[str, ...] = ("admm", "hierarchical", "feedback", "first_iteration")
DualInitialization = Literal["residual", "zero"]
StoppingTest = Literal["physical", "boyd", "none"]
STOPPING_TESTS: tuple[str, ...] = ("physical", "boyd", "none")
GAP_PARTS = ("com", "linear_momentum", "angular_momentum", "wrench")
"""The parts of :func:`consensus_gaps`, in its order."""


@dataclass(frozen=True)
class ADMMSettings:
    """Settings of the consensus loop; defaults are the paper's (section V)."""

    max_iterations: int = 30
    """Most ADMM iterations (section V-B shows 10); the loop stops earlier when its stopping
    test (``stopping_test``) is met."""
    stopping_test: StoppingTest = "physical"
    """``physical`` (default): stop when every consensus part's primal gap and dual gap
    (:func:`consensus_gaps`) is under its tolerance, each in its own unit: ``com_tolerance``,
    ``momentum_tolerance``, ``wrench_tolerance`` (primal) and ``dual_com_tolerance``,
    ``momentum_tolerance``, ``dual_wrench_tolerance`` (dual). ``boyd``: Boyd et al.'s test
    (2011, section 3.3.1) with its textbook scaling (``absolute_tolerance``,
    ``relative_tolerance``). ``none``: run ``max_iterations`` (for studies of the loop)."""
    com_tolerance: float = 5e-5
    """Primal CoM gap [m]: max_k ‖c_k − CoM(q_k)‖ (chosen here: 0.05 mm, a fiftieth of the
    stance soles' allowed drift, 0.5 mm, and far below what a position-controlled robot
    resolves; the two models then put the CoM at the same place to within the joints'
    encoder resolution times the leg length, ~1e-4 m)."""
    momentum_tolerance: float = 2e-3
    """Primal and dual momentum gaps, as a fraction of the walk's peak of each part (chosen
    here: 0.2 %): max_k ‖m ċ_k − (A_g v)_lin,k‖ ≤ 0.2 % of max_k ‖m ċ_k‖ and the same for the
    angular momentum L, whose peak (2.3 kg m²/s on the default walk) is what the legs'
    swing makes; at 0.2 % the angular-momentum gap is 5e-3 kg m²/s, a torque of 0.25 N m
    over one 20 ms knot."""
    wrench_tolerance: float = 0.05
    """Primal wrench gap [N, N m]: the largest entry of λ_c − λ_l over knots and soles
    (chosen here: 0.05 N, about 1e-4 of the robot's weight: the two models' contact forces are
    the same to within a force sensor's resolution)."""
    dual_com_tolerance: float = 5e-5
    """Dual CoM gap [m]: max_k ‖σ_c (CoM(q_k)ᵏ − CoM(q_k)ᵏ⁻¹)‖, how far one iteration still
    moves the whole-body CoM (chosen here: the primal CoM tolerance)."""
    dual_wrench_tolerance: float = 2e-3
    """Dual wrench gap, as a fraction of m g: the largest entry of σ_λ (λ_lᵏ − λ_lᵏ⁻¹), how far
    one iteration still moves a contact force (chosen here: 0.2 %, the momentum tolerance's
    fraction, 1.1 N on HRP-2). Not the primal 0.05 N: on the default walk this change is
    concentrated on one normal force next to the last touch-down and shrinks by only ~5 % an
    iteration (0.83 N at iteration 16, 0.36 N at 30, 0.21 N at 40), with the primal gaps
    already under their tolerances from iteration 17; 0.05 N would take ~70 iterations for
    a plan whose two models already agree."""
    absolute_tolerance: float = 1e-4
    """ε_abs of Boyd et al.'s stopping test (2011, section 3.3.1; ``stopping_test="boyd"``),
    in the scaled variables x̃ = sqrt(dt ρ⁰) x of the residuals: the loop stops when
    r ≤ ε_pri and s ≤ ε_dual (:func:`residuals`, :func:`tolerances`), with
    ε_pri = √p ε_abs + ε_rel max(‖Φ_c‖_ρ⁰, ‖Φ_l‖_ρ⁰) and ε_dual = √p ε_abs + ε_rel ‖σ Φ_d‖_ρ⁰,
    where p is the number of consensus entries (the textbook scaling) and σ Φ_d is the
    unscaled dual y in the same variables."""
    relative_tolerance: float = 1e-3
    """ε_rel of the same test (Boyd et al. suggest 1e-3 or 1e-4)."""
    weights: ConsensusWeights = ConsensusWeights(com=3.0)
    """ρ_c = 3 [1/m²], ρ_m = 1e-2, ρ_λ = 1e-4: section V-A's penalties but for ρ_c, three times
    the paper's 1 (chosen here). The whole-body step's own CoM-height regularisation weighs
    3e3 [1/m²] (``WholeBodySettings.com_height_weight``), so with ρ_c = 1 its CoM moves toward
    the consensus target by ~1/6000 of the gap a step and the CoM gap closes last. Measured
    on the eight walks of tests/test_walk_physics.py, the physical stopping test is met at
    iterations 16-35 with ρ_c = 1 (both 90° turns past the 30-iteration cap), 16-24 with
    ρ_c = 3 and 16-24 with ρ_c = 10 (two walks fewer over 20); but with ρ_c = 10 the first
    whole-body solve, which tracks the standalone centroidal plan with these weights, left one
    walk of a 1,000-walk run with a discretisation remainder of 5.1 % of m g at iteration 2
    (over ``CentroidalSettings.max_remainder_fraction``: no plan), 0.8 % with ρ_c = 3. ρ only
    sets how fast ADMM approaches its fixed point, not the fixed point."""
    centroidal_objective_scale: float = 0.01
    """Each centroidal step minimises the centroidal problem's own objective (feasibility
    barrier, CoM height, CoM velocity and wrench regularisation), scaled by this factor, plus
    the penalty, as the ADMM step of eq. (9)-(10) does. 0: the penalty alone, the literal
    reading of section V-A ("for subsequent iterations, we solely minimize the dual terms"),
    which leaves nothing on the centroidal side to hold the CoM height. 0.01 is chosen here
    (not in the paper): with the paper's ρ and a factor of 1 the objectives of the two sides
    pull apart (CoM gap 12 mm after 10 iterations, 0.9 mm with 0.01)."""
    hierarchical_weights: ConsensusWeights = ConsensusWeights(com=1e4, momentum=0.1, wrench=1e-2)
    """Tracking weights of the ``hierarchical`` baseline's whole-body solve and of the
    ``feedback`` baseline's whole-body steps (chosen here: CoM 1e4 [1/m²], momentum 0.1,
    wrenches 1e-2, strong enough that the CoM is tracked to about a millimetre, as a
    hierarchical pipeline does). The momentum weight stays at 0.1 because the centroidal
    plan's angular momentum is not one the legs make (section II-C): tracked with 1, it moves
    the stance soles (0.52 mm of drift on the default walk instead of 0.36 mm)."""
    hierarchical_centroidal: CentroidalSettings = CentroidalSettings(com_height_weight=3e4)
    """Settings of the ``hierarchical`` baseline's standalone centroidal plan (a problem of its
    own, built on its first use): the ADMM's first centroidal solve with the CoM height held,
    as a practitioner tunes a centroidal plan that is tracked as is (chosen here: w_z = 3e4
    [1/m²]; with the ADMM's w_z = 1 the plan's CoM dips 5 cm at the double supports and the
    tracked walk bobs as much, with 3e3 2.5 cm, with 3e4 0.8 cm)."""
    residual_balancing: bool = False
    """Boyd et al.'s residual balancing (2011, section 3.4.1), per part (CoM, momentum,
    wrenches): after iteration k, a part's penalty ρ_i is multiplied by ``balancing_factor``
    when its primal residual exceeds ``balancing_ratio`` times its dual residual, and divided by
    it in the opposite case; its scaled dual is rescaled so that the unscaled dual y = ρ Φ_d
    is kept. The norms of the residuals and of Boyd's test stay in ρ⁰ (see the module
    docstring). False (default): ρ = ρ⁰ throughout, the paper's fixed penalties. Measured on
    the default walk (30 iterations): the dual residual is the wrench part at the knots before
    each lift-off, and balancing only lowers ρ_λ; with μ = 10, τ = 2 Boyd's test is still not
    met (final primal 4.4e-4 instead of 2.4e-4); with τ = 10 it is met at iteration 28, with a
    final primal residual of 2.4e-3."""
    balancing_ratio: float = 10.0
    """μ of the residual balancing (Boyd et al. suggest 10)."""
    balancing_factor: float = 2.0
    """τ of the residual balancing (Boyd et al. suggest 2)."""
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
    final_cone_iterations: int = 1
    """FDDP iterations of the last whole-body step with every wrench-cone barrier on (where
    ``relax_wholebody_cones`` relaxes them): when an iteration meets the stopping test, or at
    the iteration limit, its whole-body step is taken again from the previous whole-body
    iterate toward the same target with the barriers on, and that is the plan (its record
    replaces the iteration's; the test is checked on it, and the loop goes on from it if it is
    not met). Its wrenches then lie in the cone (3f), which the relaxed steps only approach:
    measured at the stop, the worst cone violation of the whole-body wrenches was 44 mN on the
    0.8 m steps and 11.5 mN on the fast walk without it, 0 after one iteration with it, and the
    CoM and wrench gaps fell. 0: no such step."""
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
    first_solve_iterations: int | None = None
    """FDDP iteration cap of ADMM's first whole-body solve (Algorithm 1, line 2; and of the
    ``feedback`` baseline's): with a cap, that solve returns its iterate after at most this many
    iterations, converged or not, once it is dynamically feasible (a first solve not feasible at
    the cap goes on to convergence). None (default): solved to convergence, as the
    ``hierarchical`` and ``first_iteration`` baselines, whose output it is, always are.
    Measured: the default walk's converged first solve takes 13 iterations, and a cap of 10
    left its plan's final gaps under their tolerances; but in a 1,000-walk run of the turning
    and sideways distribution (with ρ_c = 10), 6 of 751 walks then failed at iteration 2, the
    discretisation remainder of the capped first iterate being 5.1-6.5 % of m g, over
    ``CentroidalSettings.max_remainder_fraction`` (5 %); uncapped, with ρ_c = 3, all six plan."""
    wholebody_step_iterations: int | None = 2
    """FDDP iteration cap of each whole-body step after the first (inexact ADMM): the step
    warm-starts from the previous whole-body solution and returns its iterate after at most
    this many iterations, converged or not; it must still be dynamically feasible (FDDP keeps a
    feasible warm start feasible), else the step fails. None: solve every step to convergence.
    The first whole-body solve (line 2) is always solved to convergence.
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
    rho_com: float = float("nan")
    """ρ_c of this iteration's steps [1/m²] (ρ⁰_c unless residual balancing changed it)."""
    rho_momentum: float = float("nan")
    """ρ_m of this iteration's steps."""
    rho_wrench: float = float("nan")
    """ρ_λ of this iteration's steps [1/N²]."""
    remainder_force: float = float("nan")
    """max_k ‖δh_k‖ / dt [N] of the discretisation remainder δ added to this iteration's
    centroidal dynamics (from the previous whole-body iterate; NaN where none is added)."""
    remainder_weight_fraction: float = float("nan")
    """The same as a fraction of m g (above ``CentroidalSettings.max_remainder_fraction``
    the centroidal step raises ``PlanningError``)."""
    wrench: float = float("nan")
    """Primal wrench gap: the largest entry of λ_c − λ_l [N, N m] (:func:`consensus_gaps`;
    ``com``, ``linear_momentum`` and ``angular_momentum`` are the other primal gaps)."""
    dual_com: float = float("nan")
    """Dual CoM gap [m] (:func:`consensus_gaps` of σ (Φ_lᵏ − Φ_lᵏ⁻¹); NaN at iteration 1)."""
    dual_linear_momentum: float = float("nan")
    """Dual linear-momentum gap [kg m/s]."""
    dual_angular_momentum: float = float("nan")
    """Dual angular-momentum gap [kg m²/s]."""
    dual_wrench: float = float("nan")
    """Dual wrench gap [N, N m]."""
    tolerance_com: float = float("nan")
    """Tolerance of the primal CoM gap [m] (:func:`gap_tolerances`; NaN where no physical test
    applies)."""
    tolerance_linear_momentum: float = float("nan")
    """Tolerance of the primal and dual linear-momentum gaps [kg m/s]."""
    tolerance_angular_momentum: float = float("nan")
    """Tolerance of the primal and dual angular-momentum gaps [kg m²/s]."""
    tolerance_wrench: float = float("nan")
    """Tolerance of the primal wrench gap [N]."""
    dual_tolerance_com: float = float("nan")
    """Tolerance of the dual CoM gap [m]."""
    dual_tolerance_wrench: float = float("nan")
    """Tolerance of the dual wrench gap [N]."""

    def primal_gaps(self) -> np.ndarray:
        """(4,) the primal gaps in the order of ``GAP_PARTS``."""
        return np.array([self.com, self.linear_momentum, self.angular_momentum, self.wrench])

    def dual_gaps(self) -> np.ndarray:
        """(4,) the dual gaps in the order of ``GAP_PARTS``."""
        return np.array([self.dual_com, self.dual_linear_momentum, self.dual_angular_momentum, self.dual_wrench])

    def primal_gap_tolerances(self) -> np.ndarray:
        return np.array([self.tolerance_com, self.tolerance_linear_momentum, self.tolerance_angular_momentum,
                         self.tolerance_wrench])

    def dual_gap_tolerances(self) -> np.ndarray:
        return np.array([self.dual_tolerance_com, self.tolerance_linear_momentum, self.tolerance_angular_momentum,
                         self.dual_tolerance_wrench])

    def physical_test_met(self) -> bool:
        """Every primal and dual gap under its tolerance (False where a value is NaN)."""
        return bool(np.all(self.primal_gaps() <= self.primal_gap_tolerances())
                    and np.all(self.dual_gaps() <= self.dual_gap_tolerances()))

    def boyd_test_met(self) -> bool:
        """Boyd's r ≤ ε_pri and s ≤ ε_dual (False where a value is NaN)."""
        return bool(self.primal <= self.primal_tolerance and self.dual <= self.dual_tolerance)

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
    dual: Consensus | None = field(default=None, repr=False)
    """Φ_d, the scaled dual of the last iteration (``admm``; None for the one-pass methods):
    what a receding horizon (:mod:`planner.mpc`) starts its duals from."""


PARTS = ("com", "momentum", "wrench")
"""The three coupling constraints (3b)-(3d), in the order of ``ConsensusWeights``' fields."""


def _scaled(phi: Consensus, sigma: tuple[float, float, float]) -> Consensus:
    """``phi`` with its CoM, momentum and wrench parts multiplied by ``sigma``."""
    return Consensus(sigma[0] * phi.com, sigma[1] * phi.momentum, sigma[2] * phi.wrenches)


def residuals(phi_c: Consensus, phi_l: Consensus, phi_l_previous: Consensus | None,
              weights: ConsensusWeights, dt: float,
              sigma: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> dict[str, np.ndarray]:
    """Boyd's primal and dual residuals of an ADMM iterate (see the module docstring).

    Returns ``primal`` and ``dual``, each (3,): the ‖·‖_ρ⁰ norms (``weights`` = ρ⁰) of the CoM,
    momentum and wrench parts of r = Φ_c − Φ_l and of s = σ (Φ_l − Φ_l_previous); the totals
    are the Euclidean norms of these vectors. ``dual`` is NaN without ``phi_l_previous``.
    """
    primal = (phi_c - phi_l).part_norms(weights, dt)
    if phi_l_previous is None:
        return {"primal": primal, "dual": np.full(3, np.nan)}
    return {"primal": primal, "dual": _scaled(phi_l - phi_l_previous, sigma).part_norms(weights, dt)}


def tolerances(phi_c: Consensus, phi_l: Consensus, phi_d: Consensus, weights: ConsensusWeights,
               dt: float, absolute: float, relative: float,
               sigma: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> tuple[float, float]:
    """(ε_pri, ε_dual) of Boyd et al. (2011), section 3.3.1, in ‖·‖_ρ⁰ (``weights`` = ρ⁰; see
    ``ADMMSettings.absolute_tolerance``): √p ε_abs + ε_rel max(‖Φ_c‖, ‖Φ_l‖) and
    √p ε_abs + ε_rel ‖σ Φ_d‖, with p the number of consensus entries (the textbook scaling:
    ε_abs is in the scaled variables x̃ = sqrt(dt ρ⁰) x)."""
    n = phi_c.n_knots
    root_p = np.sqrt(3 * (n + 1) + 6 * (n + 1) + 12 * n)
    eps_primal = root_p * absolute + relative * max(phi_c.scaled_norm(weights, dt), phi_l.scaled_norm(weights, dt))
    eps_dual = root_p * absolute + relative * _scaled(phi_d, sigma).scaled_norm(weights, dt)
    return float(eps_primal), float(eps_dual)


def consensus_gaps(difference: Consensus) -> np.ndarray:
    """(4,) the gaps of a consensus difference in physical units, in the order of ``GAP_PARTS``:
    max_k ‖Δc_k‖ [m], max_k ‖Δ(m ċ)_k‖ [kg m/s], max_k ‖ΔL_k‖ [kg m²/s] and the largest
    entry of Δλ over knots and soles [N, N m]. Of Φ_c − Φ_l it is the primal gap (how far the
    two models disagree), of σ (Φ_lᵏ − Φ_lᵏ⁻¹) the dual gap (how far one iteration still moves
    the whole-body side)."""
    return np.array([np.linalg.norm(difference.com, axis=1).max(),
                     np.linalg.norm(difference.momentum[:, :3], axis=1).max(),
                     np.linalg.norm(difference.momentum[:, 3:], axis=1).max(),
                     np.abs(difference.wrenches).max(initial=0.0)])


def gap_tolerances(settings: ADMMSettings, phi_l: Consensus, weight: float) -> tuple[np.ndarray, np.ndarray]:
    """(primal, dual) tolerances (4,) of the physical stopping test, in the units and order of
    :func:`consensus_gaps`: the momentum ones are ``settings.momentum_tolerance`` times the peak
    over the walk of ‖m ċ‖ and ‖L‖ of the whole-body iterate ``phi_l``; the dual wrench one is
    ``settings.dual_wrench_tolerance`` times the robot's weight ``weight`` [N]."""
    peaks = np.array([np.linalg.norm(phi_l.momentum[:, :3], axis=1).max(),
                      np.linalg.norm(phi_l.momentum[:, 3:], axis=1).max()])
    momentum = settings.momentum_tolerance * peaks
    primal = np.r_[settings.com_tolerance, momentum, settings.wrench_tolerance]
    dual = np.r_[settings.dual_com_tolerance, momentum, settings.dual_wrench_tolerance * weight]
    return primal, dual


def _gap_text(gaps: np.ndarray, tolerance: np.ndarray) -> str:
    units = ("m", "kg m/s", "kg m^2/s", "N")
    return ", ".join(f"{name} {g:.2e} <= {t:.2e} {u}" for name, g, t, u in zip(GAP_PARTS, gaps, tolerance, units))


def _record(iteration: int, phi_c: Consensus, phi_l: Consensus, phi_l_previous: Consensus | None,
            weights: ConsensusWeights, dt: float, centroidal: CentroidalSolution,
            wholebody: WholeBodySolution,
            thresholds: tuple[float, float] = (float("nan"), float("nan")),
            penalty: ConsensusWeights | None = None,
            gap_thresholds: tuple[np.ndarray, np.ndarray] | None = None) -> IterationRecord:
    """The record of one iteration; ``weights`` = ρ⁰ (the norms), ``penalty`` = ρᵏ (the steps),
    ``thresholds`` = Boyd's (ε_pri, ε_dual), ``gap_thresholds`` = :func:`gap_tolerances`."""
    penalty = weights if penalty is None else penalty
    sigma = tuple(getattr(penalty, part) / getattr(weights, part) for part in PARTS)
    parts = residuals(phi_c, phi_l, phi_l_previous, weights, dt, sigma)
    stats = (phi_c - phi_l).stats()
    primal_gap = consensus_gaps(phi_c - phi_l)
    dual_gap = (np.full(4, np.nan) if phi_l_previous is None
                else consensus_gaps(_scaled(phi_l - phi_l_previous, sigma)))
    gap_primal_tol, gap_dual_tol = (np.full(4, np.nan),) * 2 if gap_thresholds is None else gap_thresholds
    return IterationRecord(
        iteration=iteration, primal=float(np.linalg.norm(parts["primal"])),
        dual=float(np.linalg.norm(parts["dual"])),
        com=stats["com_max"], linear_momentum=stats["linear_momentum_max"],
        angular_momentum=stats["angular_momentum_max"], force=stats["force_max"],
        com_rms=stats["com_rms"], linear_momentum_rms=stats["linear_momentum_rms"],
        angular_momentum_rms=stats["angular_momentum_rms"], force_rms=stats["force_rms"],
        cost_centroidal=float(centroidal.cost), cost_wholebody=float(wholebody.cost),
        iterations_centroidal=int(centroidal.iterations), iterations_wholebody=int(wholebody.iterations),
        time_centroidal=float(centroidal.solve_time), time_wholebody=float(wholebody.solve_time),
        primal_tolerance=float(thresholds[0]), dual_tolerance=float(thresholds[1]),
        rho_com=float(penalty.com), rho_momentum=float(penalty.momentum), rho_wrench=float(penalty.wrench),
        remainder_force=centroidal.remainder_force,
        remainder_weight_fraction=centroidal.remainder_weight_fraction,
        wrench=float(primal_gap[3]),
        dual_com=float(dual_gap[0]), dual_linear_momentum=float(dual_gap[1]),
        dual_angular_momentum=float(dual_gap[2]), dual_wrench=float(dual_gap[3]),
        tolerance_com=float(gap_primal_tol[0]), tolerance_linear_momentum=float(gap_primal_tol[1]),
        tolerance_angular_momentum=float(gap_primal_tol[2]), tolerance_wrench=float(gap_primal_tol[3]),
        dual_tolerance_com=float(gap_dual_tol[0]), dual_tolerance_wrench=float(gap_dual_tol[3]),
    )


def balance_penalties(penalty: ConsensusWeights, phi_d: Consensus, primal: np.ndarray, dual: np.ndarray,
                      ratio: float, factor: float) -> tuple[ConsensusWeights, Consensus]:
    """Residual balancing (Boyd et al. 2011, section 3.4.1), per part: ρ_i ← factor ρ_i when
    primal_i > ratio dual_i, ρ_i ← ρ_i / factor when dual_i > ratio primal_i; the scaled dual
    Φ_d = y / ρ is rescaled so that y is kept. Returns the new (ρ, Φ_d)."""
    scale = np.ones(3)
    for i in range(3):
        if primal[i] > ratio * dual[i]:
            scale[i] = factor
        elif dual[i] > ratio * primal[i]:
            scale[i] = 1.0 / factor
    if np.all(scale == 1.0):
        return penalty, phi_d
    new = ConsensusWeights(*(float(getattr(penalty, part) * scale[i]) for i, part in enumerate(PARTS)))
    return new, _scaled(phi_d, tuple(1.0 / scale))


class ConsensusPlanner:
    """Both subproblems of one walk, built once, and the loops that couple them.

    The planner takes a Pinocchio model (free-flyer first), the names of its left and right
    sole frames, an initial configuration ``q0`` standing on both soles, and a gait. It holds
    the built problems (immutable descriptions); each :meth:`plan` call runs from the same
    initial guesses, so the same inputs always give the same reference.
    """

    def __init__(self, model: pin.Model, left_sole: str, right_sole: str, q0: np.ndarray,
                 gait: Gait | GaitParameters = GaitParameters(),
                 settings: PlannerSettings = PlannerSettings(), *,
                 sole_half_size: tuple[float, float],
                 robot_meta: dict | None = None):
        """``sole_half_size`` (half length, half width) [m] of the rectangular soles is the one
        size of the plan: the centroidal and whole-body wrench cones (it replaces
        ``settings.wholebody.sole_half_size``), the gait's clearance check and the reference's
        ``meta["sole_half_size"]``. ``meta["robot"]`` always holds the model's
        :func:`~planner.model_identity.model_fingerprint`, which an env checks a reference
        against; ``robot_meta`` adds to it (the model file and its SHA-256, for a person)."""
        for name in (left_sole, right_sole):
            if not model.existFrame(name):
                raise ValueError(f"the model has no sole frame named {name!r}")
        q0 = np.asarray(q0, dtype=float)
        if q0.shape != (model.nq,) or not np.all(np.isfinite(q0)):
            raise ValueError(f"q0 must be a finite configuration of shape ({model.nq},), got {q0.shape}")
        sole_half_size = tuple(float(v) for v in sole_half_size)
        if len(sole_half_size) != 2 or not all(np.isfinite(v) and v > 0 for v in sole_half_size):
            raise ValueError(f"sole_half_size must be two positive lengths [m], got {sole_half_size!r}")
        self.sole_half_size = sole_half_size
        settings = dataclasses.replace(
            settings, wholebody=dataclasses.replace(settings.wholebody, sole_half_size=sole_half_size))
        self.model = model
        self.left_sole, self.right_sole = left_sole, right_sole
        self.q0 = q0.copy()
        self.settings = settings
        # the robot is always known by its model; robot_meta adds the file it came from
        self.robot_meta = {"model_fingerprint": model_fingerprint(model), **(robot_meta or {})}
        data = model.createData()
        self.mass = float(pin.computeTotalMass(model))
        leg = _leg_length(model, data, right_sole)
        self.leg_length = leg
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
        self._hierarchical_centroidal: CentroidalProblem | None = None

    @property
    def hierarchical_centroidal(self) -> CentroidalProblem:
        """The ``hierarchical`` baseline's standalone centroidal problem
        (``ADMMSettings.hierarchical_centroidal``), built on first use."""
        if self._hierarchical_centroidal is None:
            self._hierarchical_centroidal = CentroidalProblem(
                self.gait, self.mass, self.com0, self.sole_half_size, self.leg_length,
                self.settings.admm.hierarchical_centroidal, self.settings.admm.weights)
        return self._hierarchical_centroidal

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
                    remainder: np.ndarray | None = None,
                    penalty: ConsensusWeights | None = None,
                    problem: CentroidalProblem | None = None) -> CentroidalSolution:
        """``reference`` None: the first, standalone solve (Algorithm 1's d_c^0) of ``problem``
        (default: the ADMM's centroidal problem); else the ADMM step with penalties ``penalty``."""
        problem = self.centroidal if problem is None else problem
        try:
            if reference is None:
                return problem.solve_initial()
            # the penalties enter the problem as parameters (no rebuild)
            problem.weights = self.settings.admm.weights if penalty is None else penalty
            return problem.solve(reference, fixed_angular_momentum=fixed_angular_momentum,
                                 own_objective=self.settings.admm.centroidal_objective_scale,
                                 remainder=remainder)
        except PlanningError as exc:
            raise PlanningError(f"centroidal subproblem failed at ADMM iteration {iteration}: {exc}",
                                subproblem="centroidal", iteration=iteration,
                                history=[h.to_dict() for h in history]) from exc

    def _wholebody(self, iteration: int, history: list, reference: Consensus,
                   weights: ConsensusWeights | None = None, first_solve: bool = False,
                   initial_cap: bool = False) -> WholeBodySolution:
        """The whole-body step toward ``reference`` with tracking weights ``weights`` (default
        ρ⁰). ``first_solve``: Algorithm 1's d_l^0 (or a baseline's one pass) with every
        wrench-cone barrier on, solved to convergence, or, with ``initial_cap``, to at most
        ``ADMMSettings.first_solve_iterations`` iterations; otherwise an inexact ADMM step
        (``ADMMSettings.wholebody_step_iterations``, ``relax_wholebody_cones``)."""
        cap = self.settings.admm.wholebody_step_iterations
        weights = self.settings.admm.weights if weights is None else weights
        keep = self.settings.admm.relax_wholebody_cones
        self.wholebody.set_cones(first_solve or keep is None, keep or 0)
        if first_solve:
            cap = self.settings.admm.first_solve_iterations if initial_cap else None
        try:
            if cap is None:
                return self.wholebody.solve(reference, weights)
            # inexact step: at most ``cap`` FDDP iterations from the last solution; the iterate
            # must still be dynamically feasible (FDDP keeps a feasible warm start feasible)
            cap = min(int(cap), self.settings.wholebody.max_iterations)
            solution = self.wholebody.solve(reference, weights, max_iterations=cap, require_convergence=False)
            feasible = solution.dynamics_defect <= self.settings.wholebody.feasibility_threshold
            if first_solve and not feasible:
                # the capped first solve is not feasible yet: it goes on to convergence from its
                # iterate (the cap only shortens a solve that is already feasible)
                more = self.wholebody.solve(reference, weights,
                                            max_iterations=self.settings.wholebody.max_iterations - cap)
                return dataclasses.replace(more, iterations=solution.iterations + more.iterations,
                                           solve_time=solution.solve_time + more.solve_time)
            if not feasible:
                raise PlanningError(
                    f"whole-body step is not dynamically feasible after {solution.iterations} FDDP "
                    f"iterations: defect {solution.dynamics_defect:.3e}", subproblem="wholebody")
            return solution
        except PlanningError as exc:
            raise PlanningError(f"whole-body subproblem failed at ADMM iteration {iteration}: {exc}",
                                subproblem="wholebody", iteration=iteration,
                                history=[h.to_dict() for h in history]) from exc

    def _cones_relaxed(self) -> bool:
        """Whether the ADMM steps relax the whole-body cone barriers and a last step restores
        them (``relax_wholebody_cones``, ``final_cone_iterations``)."""
        admm = self.settings.admm
        return admm.relax_wholebody_cones is not None and admm.final_cone_iterations > 0

    def _final_cone_step(self, iteration: int, history: list, reference: Consensus,
                         weights: ConsensusWeights, previous: WholeBodySolution,
                         relaxed: WholeBodySolution) -> WholeBodySolution:
        """The whole-body step of ``iteration`` taken again toward ``reference`` from the
        whole-body iterate before it, with every wrench-cone barrier on, for at most
        ``ADMMSettings.final_cone_iterations`` FDDP iterations (dynamically feasible, else the
        step fails); its time and iterations include the relaxed step's, which it replaces."""
        self.wholebody.set_cones(True)
        try:
            solution = self.wholebody.solve(reference, weights, warm_start=previous,
                                            max_iterations=self.settings.admm.final_cone_iterations,
                                            require_convergence=False)
        except PlanningError as exc:
            raise PlanningError(f"whole-body subproblem failed at ADMM iteration {iteration} (last step, "
                                f"cone barriers on): {exc}", subproblem="wholebody", iteration=iteration,
                                history=[h.to_dict() for h in history]) from exc
        if not solution.dynamics_defect <= self.settings.wholebody.feasibility_threshold:
            raise PlanningError(
                f"whole-body subproblem failed at ADMM iteration {iteration}: its last step (cone barriers "
                f"on) is not dynamically feasible: defect {solution.dynamics_defect:.3e}",
                subproblem="wholebody", iteration=iteration, history=[h.to_dict() for h in history])
        return dataclasses.replace(solution, iterations=relaxed.iterations + solution.iterations,
                                   solve_time=relaxed.solve_time + solution.solve_time)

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
        if admm.stopping_test not in STOPPING_TESTS:
            raise ValueError(f"ADMMSettings.stopping_test must be one of {STOPPING_TESTS}, "
                             f"got {admm.stopping_test!r}")
        iterations = admm.max_iterations if max_iterations is None else int(max_iterations)
        if iterations < 1:
            raise ValueError(f"max_iterations must be at least 1, got {iterations}")
        weights, dt = admm.weights, self.gait.dt
        if method == "hierarchical":
            self.hierarchical_centroidal  # built outside the timing, as the ADMM's problems are
        # the whole-body tracking weights of the one-pass and feedback baselines
        tracking = admm.hierarchical_weights if method in ("hierarchical", "feedback") else weights
        penalty = weights  # ρᵏ (residual balancing changes it; ρ⁰ = weights defines the norms)
        start = time.perf_counter()
        history: list[IterationRecord] = []
        consensus_history: list[tuple[Consensus, Consensus]] = []

        def log(iteration, d_c, d_l):
            """The record of a one-pass solve or of iteration 1 (no previous whole-body iterate)."""
            record = _record(iteration, d_c.consensus, d_l.consensus, None, weights, dt, d_c, d_l,
                             penalty=penalty)
            history.append(record)
            consensus_history.append((d_c.consensus, d_l.consensus))
            if callback is not None:
                callback(record)
            return record

        # Algorithm 1, lines 1-2: d_c^0 from the feasibility-proxy problem (section V-A),
        # d_l^0 from the whole-body problem tracking it.
        self.centroidal.reset()
        self.wholebody.reset()
        if method == "hierarchical":
            d_c = self._centroidal(1, history, None, problem=self.hierarchical_centroidal)
            d_l = self._wholebody(1, history, d_c.consensus, tracking, first_solve=True)
            log(1, d_c, d_l)
            return self._result(d_c, d_l, history, consensus_history, method, start, "one pass")
        d_c = self._centroidal(1, history, None)
        d_l = self._wholebody(1, history, d_c.consensus, tracking, first_solve=True,
                              initial_cap=method != "first_iteration" and iterations > 1)
        log(1, d_c, d_l)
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
            d_c = self._centroidal(iteration, history, target_c, fixed_l, remainder, penalty)
            phi_c = d_c.consensus
            # line 6: the whole-body step tracks Φ_c + Φ_d (section IV-F: λ_c + dual is its
            # contact-force reference)
            target_l = phi_c + phi_d
            step_weights = penalty if method == "admm" else tracking
            previous_l = self.wholebody.last_solution
            d_l = self._wholebody(iteration, history, target_l, step_weights)
            phi_l_previous = phi_l
            phi_d_before = phi_d

            def finish(d_l):
                """Line 7 (the dual update; none for the direct-feedback baseline) and the
                iteration's record, for the whole-body iterate ``d_l``."""
                phi_l = d_l.consensus
                if method == "admm":
                    phi_d = phi_d_before + phi_c - phi_l
                    sigma = tuple(getattr(penalty, part) / getattr(weights, part) for part in PARTS)
                    tolerance = tolerances(phi_c, phi_l, phi_d, weights, dt, admm.absolute_tolerance,
                                           admm.relative_tolerance, sigma)
                    gap_tolerance = gap_tolerances(admm, phi_l, self.mass * -GRAVITY[2])
                else:
                    phi_d, sigma = phi_d_before, (1.0, 1.0, 1.0)
                    tolerance, gap_tolerance = (float("nan"),) * 2, None
                record = _record(iteration, d_c.consensus, phi_l, phi_l_previous, weights, dt, d_c, d_l,
                                 tolerance, penalty, gap_tolerance)
                return phi_l, phi_d, sigma, record

            phi_l, phi_d, sigma, record = finish(d_l)
            stop = (method == "admm" and ((admm.stopping_test == "physical" and record.physical_test_met())
                                          or (admm.stopping_test == "boyd" and record.boyd_test_met())))
            if (stop or iteration == iterations) and self._cones_relaxed():
                # the last whole-body step again, with every cone barrier on (final_cone_iterations)
                d_l = self._final_cone_step(iteration, history, target_l, step_weights, previous_l, d_l)
                phi_l, phi_d, sigma, record = finish(d_l)
            self.wholebody.last_solution = d_l
            history.append(record)
            consensus_history.append((d_c.consensus, phi_l))
            if callback is not None:
                callback(record)
            if admm.stopping_test == "physical" and method == "admm" and record.physical_test_met():
                stop_reason = (f"converged: every consensus gap under its tolerance at iteration {iteration} "
                               f"(primal {_gap_text(record.primal_gaps(), record.primal_gap_tolerances())}; "
                               f"dual {_gap_text(record.dual_gaps(), record.dual_gap_tolerances())})")
                break
            if admm.stopping_test == "boyd" and method == "admm" and record.boyd_test_met():
                stop_reason = (f"converged: Boyd's test met at iteration {iteration} (primal "
                               f"{record.primal:.3e} <= {record.primal_tolerance:.3e}, dual {record.dual:.3e} "
                               f"<= {record.dual_tolerance:.3e})")
                break
            if method == "admm" and admm.residual_balancing:
                parts = residuals(phi_c, phi_l, phi_l_previous, weights, dt, sigma)
                penalty, phi_d = balance_penalties(penalty, phi_d, parts["primal"], parts["dual"],
                                                   admm.balancing_ratio, admm.balancing_factor)
        else:
            test = {"physical": " before every consensus gap was under its tolerance",
                    "boyd": " before Boyd's test was met", "none": " (no stopping test)"}[admm.stopping_test]
            stop_reason = f"iteration limit ({iterations}) reached{test}"
        return self._result(d_c, d_l, history, consensus_history, method, start, stop_reason,
                            phi_d if method == "admm" else None)

    # ------------------------------------------------------------------ output
    def _result(self, d_c: CentroidalSolution, d_l: WholeBodySolution, history, consensus_history,
                method: str, start: float, stop_reason: str, dual: Consensus | None = None) -> PlanResult:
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
            "sole_half_size": list(self.sole_half_size),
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
        return PlanResult(reference, d_c, d_l, history, consensus_history, wall, dual)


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
              settings: PlannerSettings = PlannerSettings(), *, sole_half_size: tuple[float, float],
              robot_meta: dict | None = None,
              callback: Callable[[IterationRecord], None] | None = None) -> PlanResult:
    """Plan one walk (builds the problems, runs ``method``); ``sole_half_size`` as in
    :class:`ConsensusPlanner`."""
    planner = ConsensusPlanner(model, left_sole, right_sole, q0, gait, settings,
                               sole_half_size=sole_half_size, robot_meta=robot_meta)
    return planner.plan(method, callback=callback)


def paper_objective(planner: ConsensusPlanner, result: PlanResult) -> dict[str, float]:
    """The paper's objective (3a), unscaled, evaluated on ``result`` (any method's output).

    - ``centroidal``: l_c, the objective of the ADMM's centroidal problem's first solve (the
      feasibility barrier, CoM height, CoM velocity, angular-momentum and wrench terms of
      ``planner.settings.centroidal``, without any penalty) at the plan's centroidal
      trajectory ``result.centroidal``;
    - ``wholebody``: l_l, the whole-body problem's own cost (posture, velocity, base, CoM
      height, control, swing, landing, footstep, rest and wrench-cone barrier terms of
      ``planner.settings.wholebody``, every cone barrier on, no tracking term) at the plan's
      whole-body trajectory;
    - ``total``: l_c + l_l, the objective (3a); ``admm_fixed_point``: s l_c + l_l with
      s = ``ADMMSettings.centroidal_objective_scale``, the objective whose consensus ADMM's
      steps approach (they minimise s l_c and l_l plus the penalty).

    Every method is scored with the same two functions (the ``hierarchical`` baseline's own
    centroidal problem weighs the CoM height more, but its plan is scored with l_c too).
    The whole-body problem's references are left off afterwards (the next ``plan`` sets them).
    """
    if result.centroidal.com.shape[0] != planner.gait.n_knots + 1:
        raise ValueError("result was not planned on this planner's gait")
    problem = planner.centroidal
    objective = getattr(planner, "_objective_function", None)
    if objective is None:
        import casadi as ca

        nlp = problem._nlp  # the NLP's cost is s_init l_c + (penalty); p(None, 1) gives l_c
        objective = ca.Function("l_c", [nlp["x"], nlp["p"]], [nlp["f"]])
        planner._objective_function = objective
    solution = result.centroidal
    x = problem._pack_x(solution.com, solution.momentum, solution.wrenches)
    p, _ = problem._pack_reference(None, 1.0)
    l_c = float(objective(x, p))
    wholebody = planner.wholebody
    wholebody.set_reference(None)
    wholebody.set_cones(True)
    l_l = float(wholebody.problem.calc(list(result.wholebody.xs), list(result.wholebody.us)))
    scale = planner.settings.admm.centroidal_objective_scale
    return {"centroidal": l_c, "wholebody": l_l, "total": l_c + l_l, "admm_fixed_point": scale * l_c + l_l}
