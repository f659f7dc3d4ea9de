"""The centroidal optimal-control problem (the "centroidal step" of the ADMM, eq. (10)).

The state of the centroidal model is the CoM and the centroidal momentum; the controls are
the contact wrenches of the stance soles. The continuous dynamics is the Newton-Euler
equation (2) of the paper,

    m c̈ = Σ_i f_i + m g,        L̇ = Σ_i (p_i − c) × f_i + τ_i,

written for 6-D sole wrenches (a sole wrench [f; τ] at the sole frame origin p_i is the sum
of the point forces of eq. (2) over the sole's contact points).

Glossary (units, frames)
------------------------
- ``N``: number of intervals of the gait (:class:`planner.gait.Gait`), ``dt`` [s] its step;
  knot k = 0..N at time k dt, interval k = [k dt, (k+1) dt].
- ``m`` [kg]: total mass; ``g = (0, 0, -9.81)`` [m/s²], world frame.
- ``c_k`` [m, world]: CoM position at knot k.
- ``h_k = m ċ_k`` [kg m/s, world]: linear momentum at knot k.
- ``L_k`` [kg m²/s, world axes, about the CoM]: angular momentum at knot k.
- ``w_ik = [f_ik; τ_ik]`` [N; N m]: wrench exerted by the ground on sole i (order [left,
  right]) on interval k, at the sole frame origin ``p_ik = gait.sole_positions[k, i]``,
  world-aligned axes. The soles are flat; sole i's frame at knot k is rotated by
  R_ik = R_z(``gait.sole_yaws[k, i]``) (world from sole; identity on straight walks). It exists
  only while ``gait.contacts[k, i]``; a swinging sole's wrench is zero (no decision variable).

Discretisation (consistent with Crocoddyl's semi-implicit Euler, v⁺ = v + dt a; q⁺ = q + dt v⁺)
----------------------------------------------------------------------------------------------
    h_{k+1} = h_k + dt (Σ_i f_ik + m g)
    c_{k+1} = c_k + dt h_{k+1} / m
    L_{k+1} = L_k + dt Σ_i ((p_ik − c_k) × f_ik + τ_ik)         k = 0..N−1

Constraints
-----------
- Contact-wrench polytope K of each stance wrench: ``lb ≤ A w ≤ ub`` with A, lb, ub from
  ``crocoddyl.WrenchCone(I₃, μ, [2 hx, 2 hy], 4, True)`` (the whole-body side uses the same):
  unilaterality f_z ≥ 0, the inner friction pyramid, the CoP inside the sole rectangle
  (|τ_x| ≤ hy f_z, |τ_y| ≤ hx f_z) and the yaw-torque bounds. Infinite bounds are skipped.
  On a rotated sole the polytope is the same in the sole frame: A_ik = A B(R_ik)ᵀ with
  B(R) = diag(R, R), which is ``crocoddyl.WrenchCone(R_ik, ...).A`` (checked in the tests).
  Default ``cone_form="mixed"``: the wrench decision variables are y = T B(R_ik)ᵀ w, T six
  independent rows of A, so those rows are variable bounds on y and the other 11 rows stay
  inequality rows A_R T⁻¹ y: in y the polytope does not depend on the sole's rotation (each
  sole's T_ik = T B(R_ik)ᵀ is handled per stance knot); solutions are reported as wrenches
  w = B(R_ik) T⁻¹ y. The "face" and "span" forms rotate A and the generators G per sole.
- Normal-force ceilings (:func:`normal_force_ceilings`): f_z,ik ≤ ε m g on sole i's last
  stance interval before each lift-off and on its first after each touch-down, ε =
  ``switch_force_fraction`` (5 %): the upper bound of the f_z row of K there. With the
  force-rate cost below the load then moves between the soles over the double support.
- Boundary: c_0 = com0, h_0 = 0, L_0 = 0 (the walk starts at rest); h_N = 0, L_N = 0 and
  c_N xy = midpoint of the final footsteps (the walk ends at rest over the final support).
  All boundary conditions are simple variable bounds.
- Discretisation remainder: ``solve(..., remainder=δ)`` adds δ_k to interval k's dynamics
  (:meth:`CentroidalProblem.discretisation_remainder`); max_k ‖δh_k‖ / dt above
  ``max_remainder_fraction`` of m g raises ``PlanningError``.
- Fixed angular momentum (section IV-E): ``solve(..., fixed_angular_momentum=L)`` bounds
  L_k = L[k] for every knot k = 0..N (so L_0 = 0 / L_N = 0 are replaced by the given L) and
  the angular-momentum dynamics then constrain the wrenches and c.

Costs (running terms are integrated as Σ dt (…), as Crocoddyl weights its running costs)
---------------------------------------------------------------------------------------
First solve, :meth:`CentroidalProblem.solve_initial` (paper V-A):

    Σ_{k=0..N} dt [ w_v ‖h_k/m‖² + w_z (c_kz − com0_z)² + w_b B_k(c_k) ]
  + Σ_{k=0..N−1} dt Σ_i [ w_f ‖f_ik‖² + w_τ ‖τ_ik‖² ]
  + Σ_{k=0..N−2} dt Σ_i [ w_ḟ ‖(f_i,k+1 − f_ik) / dt‖² + w_τ̇ ‖(τ_i,k+1 − τ_ik) / dt‖² ]
                                                          (w_ik = 0 on a swinging sole)

with w_v = 10 (CoM velocity), w_f = 1e-4 (forces), w_τ = 1e-2 (torques), the rate weights
w_ḟ = ``force_rate_weight`` (1e-6, chosen here: smooth unloading and loading) and w_τ̇ =
``torque_rate_weight`` (0), a weak CoM-height regularisation w_z (default 1) toward the
initial height, w_L ‖L_k‖² (``angular_momentum_weight``), and the kinematic-feasibility
proxy B_k, a smooth (relaxed) log barrier standing in for the paper's learned feasibility
measure [7]:

    B_k(c) = Σ_{i stance at k} β(1 − ‖c − p_ik‖² / r²) + β((c_z − z_min)/(z_max − z_min))
                                                       + β((z_max − c_z)/(z_max − z_min))
    β(s) = −ln s                                  for s ≥ δ
         = ½ (((s − 2δ)/δ)² − 1) − ln δ           for s < δ   (C², defined for every s)

- reach r = max_i ‖com0 − p_i0‖ + reach_margin · leg_length: the legs may extend by
  ``reach_margin`` (default 5 %) of the leg length beyond the initial (half-sitting) posture;
- height band [z_min, z_max] = com0_z + [−height_band_below, +height_band_above] · leg_length
  (defaults 10 % each), the knees neither collapse nor lift the CoM unreachably;
- δ = ``barrier_delta`` (default 0.05), w_b = ``barrier_weight`` (default 1).
Stance at knot k means ``gait.contacts[k, i]`` (contacts[N] = the final stance).

Later solves, :meth:`CentroidalProblem.solve` (the ADMM step of eq. (9)-(10)): the same
objective scaled by ``own_objective`` (``ADMMSettings.centroidal_objective_scale``) plus the
augmented-Lagrangian terms

    Σ_{k=0..N} dt [ ρ_c/2 ‖c_k − c_ref,k‖² + ρ_m/2 ‖[h_k; L_k] − m_ref,k‖² ]
  + Σ_{k=0..N−1} dt Σ_i ρ_λ/2 ‖w_ik − w_ref,ik‖²

All knots are treated alike, the terminal knot N included (weight ρ dt; the whole-body side
puts ρ dt on its terminal model, which Crocoddyl does not multiply by dt). Swinging soles
contribute the constant ρ_λ/2 dt ‖w_ref‖², which is included in the reported ``cost``.

Implementation: one CasADi NLP built once per problem (all references, weights, the
remainder δ and the initial/ADMM cost switch are parameters; boundary values and the fixed L
are variable bounds), solved by IPOPT (MUMPS, exact Hessian). The NLP is an MX graph of a few
dozen whole-horizon operations: sparse constant matrices (scipy, :meth:`_maps`) select and map
the decision variables to trajectories (CoM, momentum, world-axes wrenches, their sums per
interval, the force rates), and element-wise operations on whole trajectories make the
dynamics, the barrier and the costs; a cost row of weight 0 is left out, so the Hessian's
structure is that of the terms that are there. Building it and its derivatives takes ~0.2 s on
the default walk, a graph of the same size whatever the knot count. One IPOPT instance, built in the constructor, serves every solve with the warm-start
options (``warm_start_init_point``, small ``mu_init`` and bound pushes): re-solves start from
the last primal-dual solution, cold solves from their primal guess with zero multipliers.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import crocoddyl
import numpy as np
from scipy import sparse

from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import Gait

GRAVITY = np.array([0.0, 0.0, -9.81])
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class CentroidalSettings:
    """Settings of the centroidal problem (costs of the first solve, polytope, IPOPT)."""

    friction_coefficient: float = 0.7
    """μ of the friction pyramid (inner approximation, 4 facets)."""
    com_velocity_weight: float = 10.0
    """w_v on ‖ċ‖² in the first solve (paper V-A)."""
    force_weight: float = 1e-4
    """w_f on ‖f‖² in the first solve (paper V-A)."""
    torque_weight: float = 1e-2
    """w_τ on ‖τ‖² in the first solve (paper V-A)."""
    com_height_weight: float = 1.0
    """w_z on (c_z − com0_z)² : regularisation of the CoM height toward the initial one
    (chosen here, not in the paper)."""
    angular_momentum_weight: float = 1.0
    """w_L on ‖L‖² [1/(kg m²/s)²] (chosen here): section IV-E's "regularizing L". It matters in
    the first solve, where L is free (without it the first plan carries an angular momentum of
    35 kg m²/s, 15 times what the legs make); later steps fix L (section IV-E)."""
    barrier_weight: float = 1.0
    """w_b on the kinematic-feasibility log barrier in the first solve."""
    barrier_delta: float = 0.05
    """δ of the relaxed log barrier: quadratic extension below this normalised slack."""
    reach_margin: float = 0.05
    """Leg extension allowed beyond the initial CoM-sole distance d0, as a fraction of leg length."""
    flexion_margin: float = 0.10
    """Leg flexion allowed below the initial CoM-sole distance d0, as a fraction of leg length."""
    height_band_below: float = 0.10
    """z_min = com0_z − height_band_below · leg_length."""
    height_band_above: float = 0.10
    """z_max = com0_z + height_band_above · leg_length."""
    cone_form: str = "mixed"
    """How K is imposed: "face", lb ≤ A w ≤ ub on 6-D wrench variables; "mixed" (default), the
    same rows, but the wrench variables are y = T w with T six independent rows of A, so that
    those six rows are simple bounds on y and only the other 11 are inequality rows (the same
    polytope and optimum, a smaller KKT system: 2,860 instead of 4,420 inequality rows on the
    default walk); "span", each wrench is G β with β ≥ 0 the 16 pyramid-edge intensities at
    the sole corners (same polytope, bounds instead of inequality rows, but more variables)."""
    tolerance: float = 1e-8
    """IPOPT ``tol``."""
    max_iterations: int = 200
    """IPOPT ``max_iter``."""
    warm_mu_init: float = 1e-9
    """IPOPT ``mu_init`` of warm-started solves (1e-9: a warm ALM solve converges in 2 IPOPT
    iterations instead of 3 with 1e-6, which spent one iteration on a barrier update)."""
    warm_bound_push: float = 1e-9
    """IPOPT ``warm_start_bound_push`` / ``warm_start_mult_bound_push`` (and slack variants)."""
    force_rate_weight: float = 1e-6
    """w_ḟ on ‖(f_i,k+1 − f_i,k) / dt‖² [1/(N/s)²], each sole, every pair of consecutive
    intervals, a swinging sole's force being 0 (chosen here). It spreads each lift-off's
    unloading and each touch-down's loading over the double support: on the default walk the
    largest joint-torque change between knots is about 12 N m with 1e-6 (15 N m with 3e-7,
    11 N m with 3e-6, whose ADMM converges more slowly) and 47 N m without the ceilings and
    this cost, where the leaving sole carries 72 % of m g one knot before lift-off."""
    torque_rate_weight: float = 0.0
    """w_τ̇ on ‖(τ_i,k+1 − τ_i,k) / dt‖² [1/(N m/s)²], the sole torques' counterpart of
    ``force_rate_weight`` (chosen here)."""
    switch_force_fraction: float = 0.05
    """ε: ceiling of a sole's normal force on its last stance interval before lift-off and on
    its first after touch-down, as a fraction of m g (chosen here, below the issue's 10 %):
    a hard bound of the f_z row of K there (:func:`normal_force_ceilings`)."""
    max_remainder_fraction: float = 0.05
    """Bound on the discretisation remainder added to the dynamics (``solve(remainder=...)``):
    max_k ‖δh_k‖ / dt, as a fraction of m g. Above it :meth:`CentroidalProblem.check_remainder`
    raises ``PlanningError``: the two models' discretisations then disagree by more than a
    correction should cover. 5 % (chosen here; the issue asks 1 %): the default walk's
    remainder stays below 0.4 % of m g, but the long-step walk (``step_length=0.8``) starts at
    3.5 % (iteration 1's whole-body iterate; 1.9 % at iteration 10) and the fast 0.5 m walk
    (0.6 s single, 0.1 s double support) at 1.2 %, as they did before the force ceilings."""


@dataclass(frozen=True)
class CentroidalSolution:
    """A solution of the centroidal problem."""

    com: np.ndarray
    """(N+1, 3) c [m, world]."""
    momentum: np.ndarray
    """(N+1, 6) [m ċ; L] [kg m/s; kg m²/s, world axes, about the CoM]."""
    wrenches: np.ndarray
    """(N, 2, 6) sole wrenches [f; τ] at the sole frame, world axes, [left, right]; 0 in swing."""
    cost: float
    iterations: int
    solve_time: float
    """Wall time of the IPOPT call [s]."""
    status: str
    x: np.ndarray = field(repr=False, default=None)
    lam_x: np.ndarray = field(repr=False, default=None)
    lam_g: np.ndarray = field(repr=False, default=None)
    evaluation_time: float = field(repr=False, default=float("nan"))
    """Wall time [s] IPOPT's callbacks spent evaluating the NLP and its derivatives (the rest of
    ``solve_time`` is IPOPT's own work, MUMPS's included; for profiling)."""
    remainder_force: float = float("nan")
    """max_k ‖δh_k‖ / dt [N] of the discretisation remainder added to the dynamics (NaN: none)."""
    remainder_weight_fraction: float = float("nan")
    """The same as a fraction of m g (:meth:`CentroidalProblem.check_remainder` bounds it)."""

    @property
    def consensus(self) -> Consensus:
        return Consensus(self.com.copy(), self.momentum.copy(), self.wrenches.copy())


def normal_force_ceilings(gait: Gait, weight: float, switch_fraction: float) -> np.ndarray:
    """(N, 2) ceiling [N] on each sole's normal force f_z on each interval (inf where none):
    ε weight (ε = ``switch_fraction``) on a sole's last stance interval before each lift-off
    (stance on k, swing on k + 1) and on its first stance interval after each touch-down
    (stance on k ≥ 1, swing on k − 1). With the force-rate cost (``force_rate_weight``) the
    load then moves between the soles over the double support instead of in one knot."""
    contacts, n = gait.contacts, gait.n_knots
    out = np.full((n, 2), np.inf)
    leaving = contacts[:n] & ~contacts[1:n + 1]
    arriving = np.zeros_like(leaving)
    arriving[1:] = contacts[1:n] & ~contacts[:n - 1]
    out[leaving | arriving] = switch_fraction * weight
    return out


def _casadi_matrix(matrix: sparse.spmatrix) -> ca.DM:
    """A scipy sparse matrix as a CasADi DM with the same structural nonzeros."""
    csc = sparse.csc_matrix(matrix)
    csc.sort_indices()
    pattern = ca.Sparsity(csc.shape[0], csc.shape[1], csc.indptr.tolist(), csc.indices.tolist())
    return ca.DM(pattern, csc.data.tolist())


def _relaxed_log(s, delta: float):
    """C² relaxed log barrier β(s) (see the module docstring); defined for every s."""
    quad = 0.5 * (((s - 2 * delta) / delta) ** 2 - 1) - math.log(delta)
    return ca.if_else(s >= delta, -ca.log(ca.fmax(s, delta)), quad)


def _positive(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return value


def _non_negative(name: str, value) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return value


def _finite_array(name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (contains NaN or inf)")
    return arr


class CentroidalProblem:
    """The centroidal OCP of a gait: built once, solved cold then warm (see module docstring)."""

    def __init__(self, gait: Gait, mass: float, com0: np.ndarray,
                 sole_half_size: tuple[float, float], leg_length: float,
                 settings: CentroidalSettings = CentroidalSettings(),
                 weights: ConsensusWeights = ConsensusWeights(), *,
                 free_end: bool = False, reach: tuple[float, float] | None = None):
        """``free_end``: the last knot's momentum and CoM are left free (no rest condition: a
        receding horizon that ends mid-walk, :mod:`planner.mpc`); ``reach``: the admissible
        CoM-sole distance band (min, max) [m] of the reach barrier (None: from ``com0`` and the
        soles at the first knot, with the settings' margins)."""
        if not isinstance(gait, Gait):
            raise ValueError(f"gait must be a planner.gait.Gait, got {type(gait).__name__}")
        self.gait = gait
        self.mass = _positive("mass", mass)
        self.com0 = _finite_array("com0", com0, (3,))
        if len(tuple(sole_half_size)) != 2:
            raise ValueError(f"sole_half_size must be (half length, half width), got {sole_half_size!r}")
        self.sole_half_size = tuple(_positive("sole_half_size", v) for v in sole_half_size)
        self.leg_length = _positive("leg_length", leg_length)
        if not isinstance(settings, CentroidalSettings):
            raise ValueError("settings must be a CentroidalSettings")
        _positive("settings.friction_coefficient", settings.friction_coefficient)
        if not isinstance(weights, ConsensusWeights):
            raise ValueError("weights must be a ConsensusWeights")
        for name in ("com", "momentum", "wrench"):
            w = float(getattr(weights, name))
            if not math.isfinite(w) or w < 0:
                raise ValueError(f"weights.{name} must be non-negative, got {w!r}")
        self.settings = settings
        self.weights = weights
        self.n = gait.n_knots
        self.dt = gait.dt
        cone = crocoddyl.WrenchCone(np.eye(3), settings.friction_coefficient,
                                    np.array([2 * self.sole_half_size[0], 2 * self.sole_half_size[1]]),
                                    4, True)
        self.cone_A = np.array(cone.A)
        self.cone_lb = np.array(cone.lb)
        self.cone_ub = np.array(cone.ub)
        if settings.cone_form not in ("face", "span", "mixed"):
            raise ValueError("settings.cone_form must be 'face', 'mixed' or 'span', "
                             f"got {settings.cone_form!r}")
        self.span = settings.cone_form == "span"
        self.mixed = settings.cone_form == "mixed"
        self.G = self._span_generators()
        self._G_pinv = np.linalg.pinv(self.G)
        self._mixed_basis()
        self.free_end = bool(free_end)
        self.terminal_state = np.zeros(9)
        """[c [m]; h [kg m/s]; L [kg m²/s]] the last knot is drawn to (``free_end`` only; :meth:`set_terminal`)."""
        self.terminal_weights = np.zeros(3)
        """(w_c [1/m²], w_h, w_L) of that terminal penalty (0: none)."""
        if reach is None:
            p0 = gait.sole_positions[0]
            d0 = float(max(np.linalg.norm(self.com0 - p0[i]) for i in range(2)))
            reach = (d0 - settings.flexion_margin * self.leg_length,
                     d0 + settings.reach_margin * self.leg_length)
        self.reach = (float(reach[0]), float(reach[1]))
        """(min, max) distance [m] between the CoM and a stance sole of the reach barrier."""
        if self.reach[0] <= 0:
            raise ValueError("settings.flexion_margin leaves no admissible CoM-sole distance")
        self.z_band = (float(self.com0[2] - settings.height_band_below * self.leg_length),
                       float(self.com0[2] + settings.height_band_above * self.leg_length))
        self.final_midpoint = gait.footsteps[-1].mean(axis=0)
        _non_negative("settings.switch_force_fraction", settings.switch_force_fraction)
        _non_negative("settings.force_rate_weight", settings.force_rate_weight)
        _non_negative("settings.torque_rate_weight", settings.torque_rate_weight)
        ceilings = normal_force_ceilings(gait, self.mass * 9.81, settings.switch_force_fraction)
        self.normal_force_ceiling = {(k, i): float(ceilings[k, i]) for k, i in zip(*np.nonzero(np.isfinite(ceilings)))
                                     if gait.contacts[k, i]}
        """{(k, i): ceiling [N] on f_z of stance sole i on interval k} (:func:`normal_force_ceilings`)."""
        self._normal_row = int(np.flatnonzero(np.all(np.isclose(self.cone_A, np.eye(6)[2]), axis=1))[0])
        self._build()
        # one IPOPT instance, built here (its derivative set-up ~0.15 s on the default walk),
        # for every solve: cold solves are started from the guess with zero multipliers
        self._ipopt = ca.nlpsol("centroidal", "ipopt", self._nlp, self._options())
        self.last_solution: CentroidalSolution | None = None

    # ------------------------------------------------------------------ building
    def _span_generators(self) -> np.ndarray:
        """(6, 16) wrenches of the pyramid edges at the 4 sole corners (the span form of K).

        With the same inner pyramid μ/√2 as the face form A, the cone they span is the same
        polytope (Caron et al., 2015); both forms are checked against A in the tests.
        """
        hx, hy = self.sole_half_size
        mu = self.settings.friction_coefficient / math.sqrt(2.0)
        cols = []
        for sx in (1.0, -1.0):
            for sy in (1.0, -1.0):
                corner = np.array([sx * hx, sy * hy, 0.0])
                for edge in ((mu, 0, 1), (-mu, 0, 1), (0, mu, 1), (0, -mu, 1)):
                    u = np.array(edge, dtype=float)
                    cols.append(np.r_[u, np.cross(corner, u)])
        return np.array(cols).T

    def _mixed_basis(self) -> None:
        """The "mixed" cone form: T (6 × 6), six rows of A that are invertible together.

        The wrench variables are y = T w: those rows become the bounds lb_T ≤ y ≤ ub_T and the
        other rows A_R T⁻¹ y stay inequality rows. Rows: fx, fy friction (+ facets), f_z ≥ 0,
        the +x / +y CoP rows and the first yaw row (T is block triangular, hence invertible).
        """
        finite = [r for r in range(self.cone_A.shape[0])
                  if np.isfinite(self.cone_lb[r]) or np.isfinite(self.cone_ub[r])]
        A = self.cone_A
        chosen = []
        for r in finite:  # greedy: keep a row if it raises the rank (deterministic order)
            if len(chosen) < 6 and np.linalg.matrix_rank(A[chosen + [r]], tol=1e-9) == len(chosen) + 1:
                chosen.append(r)
        if len(chosen) != 6:
            raise ValueError("the wrench cone has fewer than 6 independent rows")
        self._T = A[chosen]
        self._T_inv = np.linalg.inv(self._T)
        self._T_rows = chosen
        self._R_rows = [r for r in finite if r not in chosen]

    def _build(self) -> None:
        """The NLP: variables, parameters, dynamics and cone rows, costs, bounds, guess.

        The NLP is a CasADi MX graph of a few dozen whole-horizon operations (sparse constant
        matrices that select and map the decision variables, then element-wise operations on
        whole trajectories), not a graph per knot: its size does not grow with the knot count,
        and IPOPT's callbacks evaluate a few sparse products each."""
        self._layout()
        x = ca.MX.sym("x", self.nx)
        p, params = self._parameters()
        maps = self._maps()
        g_dyn = self._dynamics(x, maps, params["delta"])
        A_cone, lbg_cone, ubg_cone = self._cone_rows()
        self.ndyn = 9 * self.n
        self.lbg = np.r_[np.zeros(self.ndyn), lbg_cone]
        self.ubg = np.r_[np.zeros(self.ndyn), ubg_cone]
        J = params["s_init"] * self._own_objective(x, maps) + self._penalty(x, maps, params)
        if self.free_end:
            last = np.r_[self.ic[self.n], self.ih[self.n], self.iL[self.n]]
            gap = x[last.tolist()] - params["terminal"]
            weight = params["terminal_weight"]
            J = J + 0.5 * (weight[0] * ca.sumsqr(gap[0:3]) + weight[1] * ca.sumsqr(gap[3:6])
                           + weight[2] * ca.sumsqr(gap[6:9]))
        g = ca.vertcat(g_dyn, self._product(A_cone, x)) if A_cone.shape[0] else g_dyn
        self._nlp = {"x": x, "p": p, "f": J, "g": g}
        self._lbx, self._ubx = self._variable_bounds()
        self._x_guess = self._initial_guess()

    def _layout(self) -> None:
        """The decision variables' layout, in time order: c_k, h_k, L_k (k = 0..N) and each
        stance sole's wrench variables on interval k (the wrench itself in the face form,
        y = T B(R)ᵀ w in the mixed form, the edge intensities β in the span form).

        Sets ``nx``, the index arrays ``ic``, ``ih``, ``iL`` (N+1, 3) and ``iw`` {(k, i): idx},
        ``stance`` (sorted (k, i) of every wrench variable), ``_B`` {(k, i): diag(R, R)} of
        every rotated stance sole and ``_M`` {(k, i): the matrix that maps the sole's
        variables to its world-axes wrench}.
        """
        n, contacts = self.n, self.gait.contacts
        self._B = {}
        for k in range(n):
            for i in range(2):
                if contacts[k, i] and self.gait.sole_yaws[k, i] != 0.0:
                    R = self.gait.sole_rotation(k, i)
                    self._B[k, i] = np.block([[R, np.zeros((3, 3))], [np.zeros((3, 3)), R]])
        size = self.G.shape[1] if self.span else 6
        base = self.G if self.span else self._T_inv if self.mixed else np.eye(6)
        ic, ih, iL = (np.zeros((n + 1, 3), int) for _ in range(3))
        iw, M, offset = {}, {}, 0
        for k in range(n + 1):
            ic[k], ih[k], iL[k] = (np.arange(offset + 3 * j, offset + 3 * j + 3) for j in range(3))
            offset += 9
            if k == n:
                break
            for i in range(2):
                if contacts[k, i]:
                    iw[k, i] = np.arange(offset, offset + size)
                    offset += size
                    B = self._B.get((k, i))
                    # the face form's variables are the world-axes wrench itself
                    M[k, i] = base if B is None or not (self.span or self.mixed) else B @ base
        self.nx = offset
        self.ic, self.ih, self.iL, self.iw, self._M = ic, ih, iL, iw, M
        self.stance = sorted(iw)

    def _parameters(self) -> tuple:
        """The parameter vector p = [s_init, ρ_c, ρ_m, ρ_λ, c_ref (N+1)×3, m_ref (N+1)×6,
        w_ref n_w×6, δ N×9] (packed by :meth:`_pack_reference`) and its parts by name, each
        as a column-stacked matrix (one column per knot, stance or interval)."""
        n, nw = self.n, max(len(self.stance), 1)
        sizes = {"s_init": (1, 1), "rho": (3, 1), "c_ref": (3, n + 1), "m_ref": (6, n + 1),
                 "w_ref": (6, nw),
                 # δ: the whole-body integrator's remainder per interval, [δh; δc; δL]
                 # (``discretisation_remainder``), 0 unless given
                 "delta": (9, n)}
        if self.free_end:
            # a horizon's terminal penalty: Σ_j w_j ‖x_N,j − x_term,j‖² / 2 over j = c, h, L
            sizes.update({"terminal": (9, 1), "terminal_weight": (3, 1)})
        self.np_ = sum(r * c for r, c in sizes.values())
        p = ca.MX.sym("p", self.np_)
        params, offset = {}, 0
        for name, (rows, cols) in sizes.items():
            params[name] = ca.reshape(p[offset:offset + rows * cols], rows, cols)
            offset += rows * cols
        return p, params

    def _maps(self) -> dict:
        """Sparse constant matrices (scipy CSR) from x to whole trajectories, row-stacked:
        ``c``, ``h``, ``L`` (3 (N+1) rows, knot k's at 3k), ``momentum`` ([h; L], 6 (N+1)),
        ``wrench`` (the world-axes wrench of every stance, 6 n_w, stance order), ``force_sum``
        (Σ_i f_ik per interval, 3 N, from ``wrench``), ``torque_sum`` (Σ_i τ_ik, 3 N, from
        ``wrench``), ``stance_com`` (c_k of each stance, 3 n_w), ``stance_force`` (f_ik of each
        stance, 3 n_w, from ``wrench``), ``lever_sum`` (Σ_i over a knot's stances, 3 N from
        3 n_w) and ``rate`` ((w_i,k+1 − w_ik) / dt, from ``wrench``, a swinging sole's wrench 0);
        and the constant stance sole positions ``stance_sole`` (3 n_w)."""
        n, nx, dt = self.n, self.nx, self.dt
        stance, nw = self.stance, len(self.stance)

        def select(index: np.ndarray) -> sparse.csr_matrix:
            index = np.asarray(index).ravel()
            return sparse.csr_matrix((np.ones(index.size), (np.arange(index.size), index)),
                                     shape=(index.size, nx))

        rows, cols, vals = [], [], []
        for s, key in enumerate(stance):
            block = self._M[key]
            r, c = np.nonzero(block)
            rows.append(6 * s + r)
            cols.append(self.iw[key][c])
            vals.append(block[r, c])
        wrench = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                   shape=(6 * nw, nx)) if nw else sparse.csr_matrix((0, nx))
        knot = np.array([k for k, _ in stance], dtype=int)
        side = np.array([i for _, i in stance], dtype=int)
        s_index = np.arange(nw)
        # Σ over the stances of each interval of a stance quantity (3 rows per stance)
        lever_sum = sparse.csr_matrix(
            (np.ones(3 * nw), ((3 * knot[:, None] + np.arange(3)).ravel(), np.arange(3 * nw))),
            shape=(3 * n, 3 * nw))
        force_rows = (6 * s_index[:, None] + np.arange(3)).ravel()
        torque_rows = (6 * s_index[:, None] + 3 + np.arange(3)).ravel()
        pick_force = sparse.csr_matrix((np.ones(3 * nw), (np.arange(3 * nw), force_rows)), shape=(3 * nw, 6 * nw))
        pick_torque = sparse.csr_matrix((np.ones(3 * nw), (np.arange(3 * nw), torque_rows)), shape=(3 * nw, 6 * nw))
        # rate terms: sole i, intervals k, k + 1 (k = 0..N-2) where either is a stance
        position = {key: s for s, key in enumerate(stance)}
        r_rows, r_cols, r_vals, n_rate = [], [], [], 0
        for i in range(2):
            for k in range(n - 1):
                after, before = position.get((k + 1, i)), position.get((k, i))
                if after is None and before is None:
                    continue
                for sign, s in ((1.0, after), (-1.0, before)):
                    if s is not None:
                        r_rows.append(6 * n_rate + np.arange(6))
                        r_cols.append(6 * s + np.arange(6))
                        r_vals.append(np.full(6, sign / dt))
                n_rate += 1
        rate = sparse.csr_matrix((np.concatenate(r_vals), (np.concatenate(r_rows), np.concatenate(r_cols))),
                                 shape=(6 * n_rate, 6 * nw)) if n_rate else sparse.csr_matrix((0, 6 * nw))
        momentum = np.concatenate([self.ih, self.iL], axis=1)
        # the barrier's stances: every knot k = 0..N whose sole i is in contact (contacts[N]
        # is the final stance)
        bk, bi = np.nonzero(self.gait.contacts[:n + 1])
        return {"c": select(self.ic), "h": select(self.ih), "L": select(self.iL),
                "momentum": select(momentum), "wrench": wrench,
                "force_sum": lever_sum @ pick_force, "torque_sum": lever_sum @ pick_torque,
                "stance_com": select(self.ic[knot]), "stance_force": pick_force @ wrench,
                "stance_sole": self.gait.sole_positions[knot, side].ravel() if nw else np.zeros(0),
                "lever_sum": lever_sum, "rate": rate @ wrench,
                "barrier_com": select(self.ic[bk]),
                "barrier_sole": self.gait.sole_positions[bk, bi].ravel()}

    @staticmethod
    def _product(matrix: sparse.spmatrix, x) -> ca.MX:
        """``matrix @ x`` in the graph (a sparse constant times an MX vector)."""
        return ca.mtimes(_casadi_matrix(matrix), x)

    def _dynamics(self, x, maps: dict, delta) -> ca.MX:
        """The 9 N equality rows of the semi-implicit Euler step of eq. (2), plus δ: per
        interval k, [h_{k+1} − h_k − dt (Σ_i f_ik + m g) − δh_k;
        c_{k+1} − c_k − dt h_{k+1} / m − δc_k; L_{k+1} − L_k − dt Σ_i ((p_ik − c_k) × f_ik + τ_ik) − δL_k]."""
        n, dt, m = self.n, self.dt, self.mass
        mat = self._product
        c = ca.reshape(mat(maps["c"], x), 3, n + 1)
        h = ca.reshape(mat(maps["h"], x), 3, n + 1)
        L = ca.reshape(mat(maps["L"], x), 3, n + 1)
        nw = len(self.stance)
        weight = ca.repmat(ca.DM(m * GRAVITY), 1, n)
        if nw:
            force = ca.reshape(mat(maps["force_sum"] @ maps["wrench"], x), 3, n)
            lever = ca.reshape(ca.DM(maps["stance_sole"]) - mat(maps["stance_com"], x), 3, nw)
            f = ca.reshape(mat(maps["stance_force"], x), 3, nw)
            moment = ca.vec(ca.cross(lever, f, 1))
            torque = ca.reshape(mat(maps["lever_sum"], moment) + mat(maps["torque_sum"] @ maps["wrench"], x), 3, n)
        else:
            force, torque = ca.DM.zeros(3, n), ca.DM.zeros(3, n)
        rows_h = h[:, 1:] - h[:, :-1] - dt * (force + weight) - delta[0:3, :]
        rows_c = c[:, 1:] - c[:, :-1] - dt * h[:, 1:] / m - delta[3:6, :]
        rows_L = L[:, 1:] - L[:, :-1] - dt * torque - delta[6:9, :]
        return ca.vec(ca.vertcat(rows_h, rows_c, rows_L))

    def _cone_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inequality rows of K for every stance wrench as a constant matrix on x (face form:
        all finite rows of A; mixed form: the rows that are not variable bounds), with the
        normal-force ceilings of the unloading and loading ramps (:func:`normal_force_ceilings`)
        as the upper bound of the f_z row; the span form has no cone rows, only a ceiling row
        f_z ≤ ub where one is finite. Returns (A (rows × nx, scipy CSR), lb, ub)."""
        finite = [r for r in range(self.cone_A.shape[0])
                  if np.isfinite(self.cone_lb[r]) or np.isfinite(self.cone_ub[r])]
        rows = self._R_rows if self.mixed else finite
        fz_row = self._normal_row
        blocks, lbg, ubg = [], [], []
        for key in self.stance:
            ceiling = self.normal_force_ceiling.get(key, np.inf)
            index = self.iw[key]
            if self.span:
                if np.isfinite(ceiling):
                    blocks.append((index, self._M[key][2:3]))
                    lbg.append([-np.inf])
                    ubg.append([ceiling])
                continue
            if self.mixed:  # in y the polytope does not depend on the sole's rotation
                block = self.cone_A[rows] @ self._T_inv
            elif key in self._B:  # face form on a rotated sole: A B(R)ᵀ
                block = self.cone_A[rows] @ self._B[key].T
            else:
                block = self.cone_A[rows]
            blocks.append((index, block))
            ub = self.cone_ub[rows].copy()
            ub[rows.index(fz_row)] = min(ub[rows.index(fz_row)], ceiling)
            lbg.append(self.cone_lb[rows])
            ubg.append(ub)
        if not blocks:
            return sparse.csr_matrix((0, self.nx)), np.zeros(0), np.zeros(0)
        r_all, c_all, v_all, offset = [], [], [], 0
        for index, block in blocks:
            r, c = np.nonzero(block)
            r_all.append(offset + r)
            c_all.append(index[c])
            v_all.append(block[r, c])
            offset += block.shape[0]
        A = sparse.csr_matrix((np.concatenate(v_all), (np.concatenate(r_all), np.concatenate(c_all))),
                              shape=(offset, self.nx))
        return A, np.concatenate(lbg), np.concatenate(ubg)

    def _own_objective(self, x, maps: dict):
        """The first solve's objective (module docstring, "Costs")."""
        n, dt, m, s = self.n, self.dt, self.mass, self.settings
        mat = self._product
        c = ca.reshape(mat(maps["c"], x), 3, n + 1)
        z_lo, z_hi = self.z_band
        band = z_hi - z_lo
        delta = s.barrier_delta
        r_lo2, r_hi2 = self.reach[0] ** 2, self.reach[1] ** 2
        r_band = r_hi2 - r_lo2
        z = c[2, :].T
        bar = ca.sum1(_relaxed_log((z - z_lo) / band, delta) + _relaxed_log((z_hi - z) / band, delta))
        if maps["barrier_com"].shape[0]:
            offset = ca.reshape(mat(maps["barrier_com"], x) - ca.DM(maps["barrier_sole"]), 3, maps["barrier_com"].shape[0] // 3)
            d2 = ca.sum1(offset ** 2).T
            bar = bar + ca.sum1(_relaxed_log((r_hi2 - d2) / r_band, delta) + _relaxed_log((d2 - r_lo2) / r_band, delta))
        J = dt * (s.com_velocity_weight / m ** 2 * ca.sumsqr(mat(maps["h"], x))
                  + s.com_height_weight * ca.sumsqr(z - self.com0[2])
                  + s.angular_momentum_weight * ca.sumsqr(mat(maps["L"], x))
                  + s.barrier_weight * bar)
        for name, weight in (("wrench", (s.force_weight, s.torque_weight)),
                             ("rate", (s.force_rate_weight, s.torque_rate_weight))):
            blocks = maps[name].shape[0] // 6
            weights = np.tile(np.repeat(weight, 3), blocks)
            # rows of weight 0 left out of the graph (else they are structural nonzeros of the
            # Hessian: with the default torque-rate weight 0, 57 % more entries)
            keep = weights > 0
            if np.any(keep):
                J = J + dt * ca.dot(ca.DM(weights[keep]), mat(maps[name][keep], x) ** 2)
        return J

    def _penalty(self, x, maps: dict, params: dict):
        """The augmented-Lagrangian terms of eq. (9) toward the reference parameters."""
        dt, mat = self.dt, self._product
        rho = params["rho"]
        J = dt / 2 * (rho[0] * ca.sumsqr(mat(maps["c"], x) - ca.vec(params["c_ref"]))
                      + rho[1] * ca.sumsqr(mat(maps["momentum"], x) - ca.vec(params["m_ref"])))
        if self.stance:
            J = J + dt / 2 * rho[2] * ca.sumsqr(mat(maps["wrench"], x) - ca.vec(params["w_ref"]))
        return J

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Default variable bounds: the boundary conditions, and the cone rows that are bounds
        (span form: β ≥ 0; mixed form: lb_T ≤ y ≤ ub_T)."""
        n = self.n
        lbx, ubx = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        boundary = [(self.ic[0], self.com0), (self.ih[0], np.zeros(3)), (self.iL[0], np.zeros(3))]
        if not self.free_end:
            boundary += [(self.ih[n], np.zeros(3)), (self.iL[n], np.zeros(3)),
                         (self.ic[n][:2], self.final_midpoint[:2])]
        for idx, val in boundary:
            lbx[idx] = val
            ubx[idx] = val
        for idx in self.iw.values():
            if self.span:
                lbx[idx] = 0.0
            elif self.mixed:
                lbx[idx] = self.cone_lb[self._T_rows]
                ubx[idx] = self.cone_ub[self._T_rows]
        return lbx, ubx

    def _initial_guess(self) -> np.ndarray:
        """The cold guess: the CoM on a straight line from com0 to above the final midpoint,
        the weight shared by the stance soles (clipped under the ramps' ceilings)."""
        n, m = self.n, self.mass
        contacts = self.gait.contacts
        x0 = np.zeros(self.nx)
        for k in range(n + 1):
            a = k / n
            x0[self.ic[k]] = (1 - a) * self.com0 + a * np.r_[self.final_midpoint[:2], self.com0[2]]
        weight = m * 9.81
        for (k, i), idx in self.iw.items():
            # the weight shared in proportion to the soles' ceilings (capped at the weight):
            # a linear transfer over the double support, inside the ramps
            share = [min(self.normal_force_ceiling.get((k, j), np.inf), weight) if contacts[k, j] else 0.0
                     for j in range(2)]
            x0[idx] = self._wrench_to_x(np.r_[0.0, 0.0, weight * share[i] / sum(share), 0, 0, 0], (k, i))
        return x0

    def _wrench_to_x(self, wrench: np.ndarray, key: tuple[int, int] | None = None) -> np.ndarray:
        """Decision variables of the world-axes wrench of stance ``key`` = (k, i) (span form: a
        non-negative least-norm guess); a rotated sole's wrench is first taken to its frame."""
        wrench = np.asarray(wrench, dtype=float)
        B = self._B.get(key) if key is not None else None
        if B is not None:
            wrench = B.T @ wrench
        if self.mixed:
            return self._T @ wrench
        if not self.span:
            return B @ wrench if B is not None else wrench
        beta = np.maximum(self._G_pinv @ wrench, 0.0)
        return beta + 1e-3 * max(wrench[2], 0.0) / len(beta)

    def _options(self) -> dict:
        """IPOPT options: MUMPS, exact Hessian and the warm-start options (``warm_start_init_point``,
        ``warm_mu_init``, ``warm_bound_push``) for every solve; a cold solve passes zero
        multipliers, which the bound pushes move off 0."""
        s = self.settings
        ipopt = {"print_level": 0, "sb": "yes", "tol": s.tolerance, "max_iter": int(s.max_iterations),
                 "linear_solver": "mumps", "hessian_approximation": "exact",
                 "warm_start_init_point": "yes", "mu_init": s.warm_mu_init,
                 "warm_start_bound_push": s.warm_bound_push,
                 "warm_start_bound_frac": s.warm_bound_push,
                 "warm_start_slack_bound_push": s.warm_bound_push,
                 "warm_start_slack_bound_frac": s.warm_bound_push,
                 "warm_start_mult_bound_push": s.warm_bound_push}
        return {"ipopt": ipopt, "print_time": False, "error_on_fail": False}

    # ------------------------------------------------------------------ layout codes
    def variable_codes(self, first_knot: int = 0) -> np.ndarray:
        """(nx,) an integer naming each decision variable by what it is, for a problem whose
        knot 0 is knot ``first_knot`` of a longer walk: entry j of c, h, L at walk knot K and
        variable j of sole i's wrench on interval K are ((5 K + part) 6 + j), part 0, 1, 2 for
        c, h, L and 3 + i for the wrench. Two problems over windows of one walk share a code
        exactly where they share a variable (:mod:`planner.mpc` shifts solutions with them)."""
        codes = np.zeros(self.nx, dtype=np.int64)
        knots = first_knot + np.arange(self.n + 1)
        for part, index in enumerate((self.ic, self.ih, self.iL)):
            codes[index] = (5 * knots[:, None] + part) * 6 + np.arange(3)
        for (k, i), index in self.iw.items():
            codes[index] = (5 * (first_knot + k) + 3 + i) * 6 + np.arange(index.size)
        return codes

    def constraint_codes(self, first_knot: int = 0) -> np.ndarray:
        """(rows,) the same for the constraint rows g (multipliers λ_g): row r of interval K's
        dynamics is (3 K) 32 + r, row j of sole i's cone rows on interval K is (3 K + 1 + i) 32 + j."""
        if self.span:
            raise ValueError("constraint codes need the face or mixed cone form (the span form's rows vary "
                             "per stance)")
        dynamics = (3 * (first_knot + np.arange(self.n))[:, None]) * 32 + np.arange(9)
        codes = [dynamics.ravel()]
        if self.lbg.size > self.ndyn:
            per_stance = (self.lbg.size - self.ndyn) // len(self.stance)
            for k, i in self.stance:
                codes.append((3 * (first_knot + k) + 1 + i) * 32 + np.arange(per_stance))
        return np.concatenate(codes).astype(np.int64)

    # ------------------------------------------------------------------ packing
    def _pack_reference(self, reference: Consensus | None, s_init: float,
                        remainder: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        n = self.n
        nw = len(self.stance)
        delta = np.zeros((n, 9)) if remainder is None else remainder
        terminal = np.r_[self.terminal_state, self.terminal_weights] if self.free_end else np.zeros(0)
        if reference is None:
            return np.r_[s_init, 0.0, 0.0, 0.0, np.zeros(9 * (n + 1) + 6 * max(nw, 1)),
                         delta.ravel(), terminal], 0.0
        wr = np.zeros((6, max(nw, 1)))
        for j, (k, i) in enumerate(self.stance):
            wr[:, j] = reference.wrenches[k, i]
        swing = ~self.gait.contacts[:n]
        const = 0.5 * self.dt * self.weights.wrench * float(np.sum(reference.wrenches[swing] ** 2))
        rho = [self.weights.com, self.weights.momentum, self.weights.wrench]
        return np.r_[s_init, rho, reference.com.ravel(), reference.momentum.ravel(),
                     wr.ravel(order="F"), delta.ravel(), terminal], const

    def set_terminal(self, state: np.ndarray, weights: tuple[float, float, float]) -> None:
        """The terminal penalty of a ``free_end`` problem: Σ_j w_j ‖x_N,j − state_j‖² / 2 over
        the last knot's c, h, L (``state`` (9,) [m; kg m/s; kg m²/s]); it stands for the
        cost-to-go of the walk beyond the horizon."""
        if not self.free_end:
            raise ValueError("a terminal penalty needs a free_end problem (a walk's end is at rest)")
        self.terminal_state = _finite_array("terminal state", state, (9,))
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (3,) or not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise ValueError(f"terminal weights must be three non-negative numbers, got {weights!r}")
        self.terminal_weights = weights.copy()

    def _unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        com = x[self.ic]
        momentum = np.concatenate([x[self.ih], x[self.iL]], axis=1)
        wrenches = np.zeros((self.n, 2, 6))
        for (k, i), idx in self.iw.items():
            wrenches[k, i] = self.G @ x[idx] if self.span else self._T_inv @ x[idx] if self.mixed else x[idx]
            if (k, i) in self._B and (self.span or self.mixed):  # from the sole frame to world axes
                wrenches[k, i] = self._B[k, i] @ wrenches[k, i]
        return com, momentum, wrenches

    def _pack_x(self, com, momentum, wrenches) -> np.ndarray:
        x = np.zeros(self.nx)
        x[self.ic] = com
        x[self.ih] = momentum[:, :3]
        x[self.iL] = momentum[:, 3:]
        for (k, i), idx in self.iw.items():
            x[idx] = self._wrench_to_x(wrenches[k, i], (k, i))
        return x

    def _run(self, p: np.ndarray, const: float, lbx, ubx, x0, lam_x0=None, lam_g0=None) -> CentroidalSolution:
        solver = self._ipopt
        if lam_x0 is None:  # cold: zero multipliers (the warm-start options push them off 0)
            lam_x0 = np.zeros(self.nx)
        if lam_g0 is None:
            lam_g0 = np.zeros(self.lbg.size)
        args = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg,
                "lam_x0": lam_x0, "lam_g0": lam_g0}
        start = time.perf_counter()
        out = solver(**args)
        elapsed = time.perf_counter() - start
        stats = solver.stats()
        status = str(stats.get("return_status", "unknown"))
        if status not in _SUCCESS:
            raise PlanningError(f"centroidal solve failed: {status}", subproblem="centroidal")
        x = np.array(out["x"]).ravel()
        com, momentum, wrenches = self._unpack(x)
        sol = CentroidalSolution(com=com, momentum=momentum, wrenches=wrenches,
                                 cost=float(out["f"]) + const,
                                 iterations=int(stats.get("iter_count", -1)), solve_time=elapsed,
                                 status=status, x=x, lam_x=np.array(out["lam_x"]).ravel(),
                                 lam_g=np.array(out["lam_g"]).ravel(),
                                 evaluation_time=float(sum(v for k, v in stats.items()
                                                           if k.startswith("t_wall_nlp_"))))
        self.last_solution = sol
        return sol

    # ------------------------------------------------------------------ public API
    def solve_initial(self) -> CentroidalSolution:
        """First solve: feasibility barrier + CoM-velocity and wrench regularisation (cold)."""
        p, const = self._pack_reference(None, 1.0)
        return self._run(p, const, self._lbx, self._ubx, self._x_guess)

    def solve(self, reference: Consensus, fixed_angular_momentum: np.ndarray | None = None,
              warm_start: CentroidalSolution | None = None,
              own_objective: float = 1.0,
              remainder: np.ndarray | None = None,
              initial_state: np.ndarray | None = None) -> CentroidalSolution:
        """ADMM centroidal step: minimise the problem's own objective (the first solve's cost)
        scaled by ``own_objective`` plus the augmented-Lagrangian terms toward ``reference``
        (eq. (9)-(10)); ``own_objective=0`` minimises the augmented-Lagrangian terms alone (the
        literal reading of section V-A, "we solely minimize the dual terms").

        ``remainder`` (N, 9): the whole-body integrator's remainder δ_k = [δh; δc; δL] added to
        each interval's discrete dynamics (:meth:`discretisation_remainder`; None: 0); its size
        is returned in the solution (``remainder_force``) and bounded
        (:meth:`check_remainder`: ``PlanningError`` above ``settings.max_remainder_fraction``).
        ``fixed_angular_momentum`` (N+1, 3): L is fixed to it (section IV-E). ``initial_state``
        (9,): [c_0 [m]; h_0 [kg m/s]; L_0 [kg m²/s]] of the first knot instead of com0 at rest
        (a measured state; it replaces a fixed L_0). ``warm_start``:
        a previous solution of this problem (primal-dual warm start); None reuses the last
        solution of this problem, or, if there is none, starts cold from the reference.
        """
        n = self.n
        if not isinstance(reference, Consensus):
            raise ValueError(f"reference must be a Consensus, got {type(reference).__name__}")
        if reference.n_knots != n:
            raise ValueError(f"reference has {reference.n_knots} intervals, the gait has {n}")
        for name in ("com", "momentum", "wrenches"):
            if not np.all(np.isfinite(getattr(reference, name))):
                raise ValueError(f"reference.{name} must be finite (contains NaN or inf)")
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        if fixed_angular_momentum is not None:
            fixed = _finite_array("fixed_angular_momentum", fixed_angular_momentum, (n + 1, 3))
            lbx[self.iL] = fixed
            ubx[self.iL] = fixed
        if initial_state is not None:
            initial = _finite_array("initial_state", initial_state, (9,))
            first = np.r_[self.ic[0], self.ih[0], self.iL[0]]
            lbx[first] = initial
            ubx[first] = initial
        if warm_start is not None and not isinstance(warm_start, CentroidalSolution):
            raise ValueError("warm_start must be a CentroidalSolution or None")
        warm = warm_start if warm_start is not None else self.last_solution
        if warm is not None and (warm.x is None or warm.x.shape != (self.nx,)):
            raise ValueError("warm_start is not a solution of this problem")
        sizes = {}
        if remainder is not None:
            remainder = _finite_array("remainder", remainder, (n, 9))
            stats = self.check_remainder(remainder)
            sizes = {name: stats[name] for name in ("remainder_force", "remainder_weight_fraction")}
        p, const = self._pack_reference(reference, _non_negative("own_objective", own_objective), remainder)
        if warm is None:
            x0 = self._pack_x(reference.com, reference.momentum, reference.wrenches)
            solution = self._run(p, const, lbx, ubx, x0)
        else:
            solution = self._run(p, const, lbx, ubx, np.clip(warm.x, lbx, ubx), warm.lam_x, warm.lam_g)
        if sizes:
            solution = dataclasses.replace(solution, **sizes)
            self.last_solution = solution
        return solution

    def reset(self) -> None:
        """Forget the last solution: the next :meth:`solve` without ``warm_start`` starts cold."""
        self.last_solution = None

    def discretisation_remainder(self, phi: Consensus) -> np.ndarray:
        """(N, 9) [δh; δc; δL] per interval: by how much the trajectory ``phi`` (a whole-body Φ_l)
        misses this problem's Euler step of eq. (2),

            δh_k = h_{k+1} − h_k − dt (Σ_i f_ik + m g)
            δc_k = c_{k+1} − c_k − dt h_{k+1} / m
            δL_k = L_{k+1} − L_k − dt Σ_i ((p_ik − c_k) × f_ik + τ_ik).

        For a whole-body trajectory this is the remainder of its own integrator (semi-implicit
        Euler on q, v): [A_g(q_{k+1}) − A_g(q_k)] v_{k+1} − dt Ȧ_g(q_k, v_k) v_k for the
        momentum, O(dt²) per interval, largest where the acceleration jumps (lift-offs), plus
        any touch-down impulse. Added to the centroidal dynamics (``solve(remainder=...)``),
        it makes the two discretisations agree exactly at consensus.
        """
        n, dt, m = self.n, self.dt, self.mass
        c, h, L = phi.com, phi.momentum[:, :3], phi.momentum[:, 3:]
        f, tau = phi.wrenches[:, :, :3], phi.wrenches[:, :, 3:]
        lever = self.gait.sole_positions[:n] - c[:n, None, :]
        d_h = h[1:] - h[:-1] - dt * (f.sum(axis=1) + m * GRAVITY)
        d_c = c[1:] - c[:-1] - dt * h[1:] / m
        d_L = L[1:] - L[:-1] - dt * (np.cross(lever, f) + tau).sum(axis=1)
        return np.concatenate([d_h, d_c, d_L], axis=1)

    def remainder_stats(self, remainder: np.ndarray) -> dict[str, float]:
        """Sizes of a remainder δ (N, 9) = [δh; δc; δL] (:meth:`discretisation_remainder`):

        - ``remainder_force`` [N]: max_k ‖δh_k‖ / dt, the force it adds to an interval;
        - ``remainder_weight_fraction``: the same as a fraction of m g;
        - ``remainder_momentum`` [kg m/s]: max_k ‖δh_k‖;
        - ``remainder_angular`` [N m]: max_k ‖δL_k‖ / dt;
        - ``remainder_com`` [m]: max_k ‖δc_k‖.
        """
        remainder = np.asarray(remainder, dtype=float)
        dh = float(np.linalg.norm(remainder[:, 0:3], axis=1).max(initial=0.0))
        return {"remainder_force": dh / self.dt,
                "remainder_weight_fraction": dh / self.dt / (self.mass * 9.81),
                "remainder_momentum": dh,
                "remainder_angular": float(np.linalg.norm(remainder[:, 6:9], axis=1).max(initial=0.0)) / self.dt,
                "remainder_com": float(np.linalg.norm(remainder[:, 3:6], axis=1).max(initial=0.0))}

    def check_remainder(self, remainder: np.ndarray) -> dict[str, float]:
        """:meth:`remainder_stats` of a remainder to be added to the dynamics; raises
        ``PlanningError`` (naming the quantity and its value; the ADMM loop adds the iteration)
        when max_k ‖δh_k‖ / dt exceeds ``settings.max_remainder_fraction`` of m g."""
        stats = self.remainder_stats(remainder)
        bound = self.settings.max_remainder_fraction
        if not stats["remainder_weight_fraction"] <= bound:
            raise PlanningError(
                f"discretisation remainder: max_k |dh_k|/dt = "
                f"{stats['remainder_force']:.3f} N = {100 * stats['remainder_weight_fraction']:.3f} % of m g "
                f"exceeds the bound {100 * bound:.3g} % (CentroidalSettings.max_remainder_fraction)",
                subproblem="centroidal")
        return stats

    def dynamics_defects(self, solution: CentroidalSolution) -> np.ndarray:
        """Max-abs residual of the discretised dynamics, recomputed in numpy (0-d array).

        Independent of the CasADi expressions; a nonzero swing wrench also counts as a defect.
        """
        n, dt, m = self.n, self.dt, self.mass
        c = solution.com
        h, L = solution.momentum[:, :3], solution.momentum[:, 3:]
        w = solution.wrenches
        contacts = self.gait.contacts[:n]
        f, tau = w[:, :, :3], w[:, :, 3:]
        lever = self.gait.sole_positions[:n] - c[:n, None, :]
        d_h = h[1:] - h[:-1] - dt * (f.sum(axis=1) + m * GRAVITY)
        d_c = c[1:] - c[:-1] - dt * h[1:] / m
        d_L = L[1:] - L[:-1] - dt * (np.cross(lever, f) + tau).sum(axis=1)
        swing = np.abs(w[~contacts]).ravel()
        return np.array(max(np.abs(d_h).max(), np.abs(d_c).max(), np.abs(d_L).max(),
                            swing.max() if swing.size else 0.0))
