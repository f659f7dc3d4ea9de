"""Receding-horizon consensus: re-plan the next seconds of a walk from a measured state.

The paper computes its consensus once, offline (Algorithm 1). :class:`ConsensusMPC` keeps it
across re-plans. Each cycle, from the measured state (q, v) at walk time t:

1. the horizon is the window of the walk's knots a..b, a = the knot at t, b = a + H (or the
   walk's last knot): its contact schedule, sole placements and swing paths are the walk's
   (:meth:`planner.gait.Gait.window`);
2. the centroidal and whole-body problems of that window are built once per walk and window
   start (:meth:`ConsensusMPC.prepare`) and reused: the measured state enters as the
   centroidal problem's first-knot bounds and the whole-body problem's x_0;
3. every iterate is **shifted**: the centroidal primal and dual values (x, λ_x, λ_g), the
   whole-body (xs, us), the consensus trajectories Φ_c, Φ_l and the scaled dual Φ_d are kept
   on tapes over the whole walk, indexed by what each entry is (the layout codes of
   :meth:`CentroidalProblem.variable_codes` and :meth:`WholeBodyProblem.node_codes`). A cycle
   reads its window from the tapes and writes it back, so the knots the last cycle planned
   start from its solution and the knots it did not reach (the tail) from the offline plan;
4. K ADMM iterations (Algorithm 1, lines 5-7) run on the window, each with capped FDDP
   iterations and a warm IPOPT solve.

The shifted duals. Φ_d is the running sum of the primal gaps (line 7): at ADMM's fixed point
it is what makes the two models' optimality conditions agree (y = ρ Φ_d is the multiplier of
the consensus constraint (3b)-(3d)). Starting each cycle from Φ_d = 0 throws that away: the
first centroidal step then tracks the whole-body output itself, and the residual has to be
rebuilt by the next iterations (``MPCSettings.shift_duals`` = False, for comparison).

Frames and units are the planner's (:mod:`planner.centroidal`, :mod:`planner.wholebody`):
world frame, SI units, the pinocchio convention for q (quaternion x, y, z, w) and v (base
twist in the base frame).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from planner.admm import ConsensusPlanner, PlanResult, consensus_gaps
from planner.centroidal import CentroidalProblem, CentroidalSolution
from planner.consensus import Consensus
from planner.errors import PlanningError
from planner.gait import Gait
from planner.stepping import GRAVITY, SteppingLimits, adjusted_gait
from planner.wholebody import WholeBodyProblem, WholeBodySolution


@dataclass(frozen=True)
class MPCSettings:
    """Settings of the receding horizon (the planner's own settings hold everything else)."""

    horizon: float | None = None
    """Length of the horizon [s]; None: one and a half step periods (single plus double
    support), the next step and a half that the issue asks for (1.5 s, 75 knots, on the
    default walk). Shortened at the walk's end."""
    period: float = 0.1
    """Time between two re-plans [s] (10 Hz), a whole number of knots: the window starts of
    :meth:`ConsensusMPC.prepare` are its multiples."""
    admm_iterations: int = 1
    """K, ADMM iterations a cycle (Algorithm 1, lines 5-7)."""
    wholebody_iterations: int = 1
    """FDDP iterations of each whole-body step (sobec's and simple-mpc's MPCs run 1-2)."""
    centroidal_terminal_weights: tuple[float, float, float] = (1e3, 10.0, 10.0)
    """(w_c [1/m²], w_h [s²/(kg m)²], w_L [s²/(kg m²)²]) of the centroidal horizon's terminal
    penalty toward the tape's Φ_c at its last knot (:meth:`CentroidalProblem.set_terminal`),
    the cost-to-go of the walk beyond the horizon (chosen here). Without it the free end lets
    the plan slow the CoM (its own CoM-velocity cost) and drift from the walk by 8 mm over
    1.5 s, as the walk's terminal condition (at rest over the final footsteps) is out of reach."""
    wholebody_terminal_weights: tuple[float, float] = (1e2, 1.0)
    """(w_q, w_v) of the whole-body horizon's terminal penalty toward the tape's state at its
    last knot (:meth:`WholeBodyProblem.set_terminal_state`; chosen here)."""
    step_adjustment: bool = False
    """Move the next footstep by the capture-point rule when the measured state leaves what
    the planned footsteps can catch (:mod:`planner.stepping`, with ``stepping_limits``); the
    horizons' problems are then built again for the moved footsteps, one per cycle as they
    are needed."""
    stepping_limits: SteppingLimits = SteppingLimits()
    """When and how far a footstep moves."""
    shift_duals: bool = True
    """Start each cycle from the shifted scaled dual Φ_d (the last cycle's, the offline plan's
    on the tail). False: from Φ_d = 0 (for comparison; see the module docstring)."""


@dataclass
class MPCCycle:
    """One re-plan: the horizon's plan and what it cost."""

    start_knot: int
    """a: the walk knot of the measured state (the window is knots a..a + n_knots)."""
    footstep_shift: np.ndarray = field(repr=False)
    """(2,) where this cycle put the swinging foot's landing, from the walk's footstep [m,
    world] (zeros: not moved by this cycle)."""
    gait: Gait = field(repr=False)
    """The window's gait (absolute times)."""
    centroidal: CentroidalSolution = field(repr=False)
    wholebody: WholeBodySolution = field(repr=False)
    primal_gaps: np.ndarray = field(repr=False)
    """(K, 4) :func:`planner.admm.consensus_gaps` of Φ_c − Φ_l after each ADMM iteration
    [m, kg m/s, kg m²/s, N], in the order of ``planner.admm.GAP_PARTS``."""
    dual_gaps: np.ndarray = field(repr=False)
    """(K, 4) the same of Φ_lᵏ − Φ_lᵏ⁻¹ (the first against the shifted Φ_l)."""
    iterations_centroidal: list[int]
    iterations_wholebody: list[int]
    time_centroidal: float
    """Wall time of the IPOPT calls [s]."""
    time_wholebody: float
    """Wall time of the FDDP calls [s]."""
    wall_time: float
    """Wall time of the whole cycle [s] (shift, both subproblems, extraction, dual update)."""
    cpu_time: float
    """CPU time of this process over the cycle [s]."""

    @property
    def n_knots(self) -> int:
        return self.gait.n_knots

    @property
    def q(self) -> np.ndarray:
        return self.wholebody.q

    @property
    def v(self) -> np.ndarray:
        return self.wholebody.v

    @property
    def tau(self) -> np.ndarray:
        return self.wholebody.tau

    @property
    def wrenches(self) -> np.ndarray:
        return self.wholebody.wrenches


@dataclass
class _Window:
    """The problems of one window start and where their entries sit on the tapes."""

    start: int
    gait: Gait
    centroidal: CentroidalProblem
    wholebody: WholeBodyProblem
    x_index: np.ndarray   # centroidal variables -> tape positions
    g_index: np.ndarray   # centroidal constraint rows -> tape positions
    xs_index: np.ndarray  # whole-body states -> tape positions
    us_index: np.ndarray  # whole-body controls -> tape positions


def _positions(codes: np.ndarray, tape_codes: np.ndarray, what: str) -> np.ndarray:
    """Positions on a tape (whose entries are named by ``tape_codes``) of entries ``codes``."""
    order = np.argsort(tape_codes)
    found = np.searchsorted(tape_codes, codes, sorter=order)
    found = np.minimum(found, len(order) - 1)
    positions = order[found]
    missing = tape_codes[positions] != codes
    if np.any(missing):
        raise ValueError(f"{int(missing.sum())} {what} of the window are not on the walk's tape")
    return positions


def _window_consensus(phi: Consensus, start: int, stop: int) -> Consensus:
    return Consensus(phi.com[start:stop + 1].copy(), phi.momentum[start:stop + 1].copy(),
                     phi.wrenches[start:stop].copy())


def _write_consensus(tape: Consensus, start: int, phi: Consensus) -> None:
    n = phi.n_knots
    tape.com[start:start + n + 1] = phi.com
    tape.momentum[start:start + n + 1] = phi.momentum
    tape.wrenches[start:start + n] = phi.wrenches


class ConsensusMPC:
    """Receding-horizon ADMM consensus over a planned walk (see the module docstring).

    ``planner`` is the walk's :class:`~planner.admm.ConsensusPlanner` and ``plan`` its ADMM
    plan (:meth:`ConsensusPlanner.plan`, which holds the final scaled dual): the tapes start
    from it, and it fills every horizon's tail. Deterministic: the same measured states in the
    same order give the same plans (:meth:`reset` goes back to the offline plan).
    """

    def __init__(self, planner: ConsensusPlanner, plan: PlanResult, settings: MPCSettings = MPCSettings()):
        if plan.dual is None:
            raise ValueError("the MPC starts from an ADMM plan (PlanResult.dual is None: a one-pass method's plan)")
        gait = planner.gait
        if plan.centroidal.x is None or plan.centroidal.x.shape != (planner.centroidal.nx,) \
                or len(plan.wholebody.xs) != planner.wholebody.problem.T + 1:
            raise ValueError("plan was not planned by this planner (its solutions do not match the problems)")
        if planner.settings.admm.residual_balancing:
            raise ValueError("the MPC keeps the penalties ρ⁰ fixed: plan with residual_balancing=False")
        self.planner, self.plan, self.gait, self.settings = planner, plan, gait, settings
        self.dt = gait.dt
        step_period = gait.parameters.single_support + gait.parameters.double_support
        horizon = 1.5 * step_period if settings.horizon is None else float(settings.horizon)
        self.horizon_knots = int(round(horizon / self.dt))
        self.period_knots = int(round(settings.period / self.dt))
        if not self.horizon_knots >= 2:
            raise ValueError(f"MPCSettings.horizon = {horizon} s is under two knots of {self.dt} s")
        if not (self.period_knots >= 1 and abs(self.period_knots * self.dt - settings.period) < 1e-9):
            raise ValueError(f"MPCSettings.period = {settings.period} s must be a whole number >= 1 of knots "
                             f"of {self.dt} s")
        if not self.period_knots < self.horizon_knots:
            raise ValueError(f"MPCSettings.period ({settings.period} s) must be shorter than the horizon ({horizon} s)")
        for name in ("admm_iterations", "wholebody_iterations"):
            value = getattr(settings, name)
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"MPCSettings.{name} must be an integer >= 1, got {value!r}")
        self._tape_x_codes = planner.centroidal.variable_codes(0)
        self._tape_g_codes = planner.centroidal.constraint_codes(0)
        self._tape_xs_codes, self._tape_us_codes = planner.wholebody.node_codes(0)
        self._windows: dict[int, _Window] = {}
        self._walk_windows = self._windows  # those of the walk's own footsteps, kept across resets
        self._data = planner.model.createData()
        self.reset()

    # ------------------------------------------------------------------ tapes
    def reset(self) -> None:
        """Back to the offline plan: every tape (the peer's too) holds the plan's values again."""
        plan = self.plan
        self._x = plan.centroidal.x.copy()
        self._lam_x = plan.centroidal.lam_x.copy()
        self._lam_g = plan.centroidal.lam_g.copy()
        self._xs = [np.array(x) for x in plan.wholebody.xs]
        self._us = [np.array(u) for u in plan.wholebody.us]
        self._phi_c = plan.centroidal.consensus
        self._phi_l = plan.wholebody.consensus.copy()
        self._phi_d = plan.dual.copy()
        # the whole-body integrator's remainder δ per interval (the defect correction of the
        # centroidal step, ADMMSettings.discretisation_correction), of the latest whole-body
        # solution that covered the interval: a shifted Φ_l joins two solutions at the last
        # window's end, and its remainder there would be that jump, not the integrator's
        self._remainder = self.planner.centroidal.discretisation_remainder(plan.wholebody.consensus)
        # the whole-body-only peer's own tapes (wholebody_only_cycle)
        self._peer_xs = [np.array(x) for x in plan.wholebody.xs]
        self._peer_us = [np.array(u) for u in plan.wholebody.us]
        # the walk's own footsteps again (a step adjustment's gait and its windows are dropped)
        self.gait = self.planner.gait
        self._windows = self._walk_windows
        self.adjustments: list[tuple[float, np.ndarray]] = []
        """(walk time [s], landing from the walk's footstep (2,) [m]) of every step adjustment since
        the reset."""

    # ------------------------------------------------------------------ windows
    def knot(self, time_s: float) -> int:
        """The walk knot at walk time ``time_s`` [s] (nearest; the last start is N − 2)."""
        if not np.isfinite(time_s) or time_s < -0.5 * self.dt or time_s > self.gait.duration + 0.5 * self.dt:
            raise ValueError(f"walk time {time_s} s is outside the walk [0, {self.gait.duration:.2f}] s")
        return int(min(max(int(round(time_s / self.dt)), 0), self.gait.n_knots - 2))

    def window(self, start: int) -> _Window:
        """The problems of the window that starts at walk knot ``start`` (built on first use)."""
        built = self._windows.get(start)
        if built is not None:
            return built
        planner, n = self.planner, self.gait.n_knots
        stop = min(start + self.horizon_knots, n)
        gait = self.gait.window(start, stop)
        ends_walk = stop == n
        centroidal = CentroidalProblem(gait, planner.mass, planner.com0, planner.sole_half_size,
                                       planner.leg_length, planner.settings.centroidal,
                                       planner.settings.admm.weights, free_end=not ends_walk,
                                       reach=planner.centroidal.reach)
        wholebody = WholeBodyProblem(planner.model, gait, planner.left_sole, planner.right_sole, planner.q0,
                                     planner.settings.wholebody, planner.settings.admm.weights,
                                     terminal_rest=ends_walk)
        xs_codes, us_codes = wholebody.node_codes(start)
        built = _Window(start, gait, centroidal, wholebody,
                        _positions(centroidal.variable_codes(start), self._tape_x_codes, "centroidal variables"),
                        _positions(centroidal.constraint_codes(start), self._tape_g_codes, "centroidal rows"),
                        _positions(xs_codes, self._tape_xs_codes, "whole-body states"),
                        _positions(us_codes, self._tape_us_codes, "whole-body controls"))
        self._windows[start] = built
        return built

    def window_starts(self) -> list[int]:
        """The window starts of a walk re-planned every ``period`` from its start."""
        return list(range(0, self.gait.n_knots - 1, self.period_knots))

    def prepare(self, starts: list[int] | None = None, progress=None) -> float:
        """Build the windows of ``starts`` (default :meth:`window_starts`) ahead of the cycles;
        returns the wall time it took [s]. ``progress``: an iterable wrapper (e.g. tqdm)."""
        starts = self.window_starts() if starts is None else list(starts)
        began = time.perf_counter()
        for start in (starts if progress is None else progress(starts)):
            self.window(int(start))
        return time.perf_counter() - began

    # ------------------------------------------------------------------ one cycle
    def measured_centroidal_state(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(9,) [c [m]; m ċ [kg m/s]; L [kg m²/s]] of the measured state (world frame)."""
        model, data = self.planner.model, self._data
        com = pin.centerOfMass(model, data, q, False).copy()
        momentum = pin.computeCentroidalMomentum(model, data, q, v).vector.copy()
        return np.r_[com, momentum]

    def cycle(self, q: np.ndarray, v: np.ndarray, time_s: float) -> MPCCycle:
        """Re-plan the horizon from the measured state (``q`` (nq,), ``v`` (nv,), pinocchio
        convention) at walk time ``time_s`` [s]. Raises :class:`PlanningError` when a
        subproblem fails (the tapes then keep the last cycle's values)."""
        model = self.planner.model
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        if q.shape != (model.nq,) or v.shape != (model.nv,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise ValueError(f"the measured state must be finite q ({model.nq},) and v ({model.nv},), "
                             f"got {q.shape} and {v.shape}")
        wall0, cpu0 = time.perf_counter(), time.process_time()
        start = self.knot(time_s)
        initial = self.measured_centroidal_state(q, v)
        shift = np.zeros(2)
        if self.settings.step_adjustment:
            mass = self.planner.mass
            offline = self.plan.wholebody.consensus  # the walk's plan: what the moves are measured from
            moved = adjusted_gait(self.gait, self.planner.gait, start, initial[:3], initial[3:6] / mass,
                                  offline.com[start], offline.momentum[start, :3] / mass,
                                  self.planner.sole_half_size, self.settings.stepping_limits)
            if moved is not None:
                self.gait, shift = moved
                self._windows = {}  # the horizons of the moved footsteps, built as they are needed
                self.adjustments.append((float(time_s), shift.copy()))
        w = self.window(start)
        stop = start + w.gait.n_knots
        admm, settings = self.planner.settings.admm, self.settings
        # the shift: this window's entries of every tape
        centroidal_warm = CentroidalSolution(
            com=np.zeros(0), momentum=np.zeros(0), wrenches=np.zeros(0), cost=np.nan, iterations=0,
            solve_time=0.0, status="shifted", x=self._x[w.x_index], lam_x=self._lam_x[w.x_index],
            lam_g=self._lam_g[w.g_index])
        xs = [self._xs[i] for i in w.xs_index]
        us = [self._us[i] for i in w.us_index]
        measured = np.r_[q, v]
        xs[0] = measured
        phi_l = _window_consensus(self._phi_l, start, stop)
        phi_d = (_window_consensus(self._phi_d, start, stop) if settings.shift_duals
                 else Consensus.zeros(w.gait.n_knots))
        w.wholebody.set_initial_state(measured)
        if stop < self.gait.n_knots:  # the cost-to-go stand-ins, toward the tapes' last knot
            w.centroidal.set_terminal(np.r_[self._phi_c.com[stop], self._phi_c.momentum[stop]],
                                      settings.centroidal_terminal_weights)
            w.wholebody.set_terminal_state(self._xs[w.xs_index[-1]], *settings.wholebody_terminal_weights)
        keep = admm.relax_wholebody_cones
        w.wholebody.set_cones(keep is None, keep or 0)
        primal_gaps, dual_gaps, it_c, it_l = [], [], [], []
        time_c = time_l = 0.0
        d_l = None
        try:
            for _ in range(settings.admm_iterations):
                target_c = phi_l - phi_d  # line 5
                fixed = target_c.momentum[:, 3:] if admm.fix_angular_momentum else None
                remainder = (self._remainder_of(w, phi_l, start, stop) if d_l is not None
                             else self._remainder[start:stop]) if admm.discretisation_correction else None
                d_c = w.centroidal.solve(target_c, fixed, warm_start=centroidal_warm,
                                         own_objective=admm.centroidal_objective_scale, remainder=remainder,
                                         initial_state=initial)
                centroidal_warm = d_c
                phi_c = d_c.consensus
                target_l = phi_c + phi_d  # line 6
                d_l = w.wholebody.solve(target_l, admm.weights, max_iterations=settings.wholebody_iterations,
                                        require_convergence=False,
                                        initial_guess=(xs, us) if d_l is None else None)
                phi_l_before, phi_l = phi_l, d_l.consensus
                phi_d = phi_d + phi_c - phi_l  # line 7
                primal_gaps.append(consensus_gaps(phi_c - phi_l))
                dual_gaps.append(consensus_gaps(phi_l - phi_l_before))
                it_c.append(int(d_c.iterations))
                it_l.append(int(d_l.iterations))
                time_c += d_c.solve_time
                time_l += d_l.solve_time
        except PlanningError as exc:
            raise PlanningError(f"MPC cycle at t = {time_s:.3f} s (knot {start}) failed: {exc}",
                                subproblem=exc.subproblem) from exc
        # write the window back onto the tapes
        self._x[w.x_index] = d_c.x
        self._lam_x[w.x_index] = d_c.lam_x
        self._lam_g[w.g_index] = d_c.lam_g
        for i, x in zip(w.xs_index, d_l.xs):
            self._xs[i] = x
        for i, u in zip(w.us_index, d_l.us):
            self._us[i] = u
        _write_consensus(self._phi_c, start, phi_c)
        _write_consensus(self._phi_l, start, phi_l)
        _write_consensus(self._phi_d, start, phi_d)
        self._remainder[start:stop] = self._remainder_of(w, phi_l, start, stop)
        return MPCCycle(start, shift, w.gait, d_c, d_l, np.array(primal_gaps), np.array(dual_gaps), it_c, it_l,
                        time_c, time_l, time.perf_counter() - wall0, time.process_time() - cpu0)

    def _remainder_of(self, w: _Window, phi_l: Consensus, start: int, stop: int) -> np.ndarray:
        """The integrator remainder of the whole-body iterate ``phi_l``, or the tape's where it
        is over ``CentroidalSettings.max_remainder_fraction`` of m g: after a push, one FDDP
        iteration from the measured state leaves dynamics gaps that are not the integrator's
        (63 % of m g after a 0.25 m/s jump), and the defect correction would carry them."""
        remainder = w.centroidal.discretisation_remainder(phi_l)
        bound = self.planner.settings.centroidal.max_remainder_fraction
        force = np.linalg.norm(remainder[:, 0:3], axis=1) / self.dt
        over = force > bound * self.planner.mass * GRAVITY
        remainder[over] = self._remainder[start:stop][over]
        return remainder

    # ------------------------------------------------------------------ peer
    def wholebody_only_cycle(self, q: np.ndarray, v: np.ndarray, time_s: float,
                             iterations: int = 1) -> WholeBodySolution:
        """A whole-body-only MPC cycle on the same window, for comparison (as sobec's MPC): the
        whole-body problem alone tracks the offline plan's CoM, momentum and wrenches with the
        ``hierarchical`` baseline's weights, ``iterations`` FDDP iterations from its own
        shifted last solution (the offline plan on the tail). It keeps its own tapes."""
        start = self.knot(time_s)
        w = self.window(start)
        stop = start + w.gait.n_knots
        xs = [self._peer_xs[i] for i in w.xs_index]
        us = [self._peer_us[i] for i in w.us_index]
        measured = np.r_[np.asarray(q, dtype=float), np.asarray(v, dtype=float)]
        xs[0] = measured
        w.wholebody.set_initial_state(measured)
        if stop < self.gait.n_knots:
            w.wholebody.set_terminal_state(self._peer_xs[w.xs_index[-1]], *self.settings.wholebody_terminal_weights)
        keep = self.planner.settings.admm.relax_wholebody_cones
        w.wholebody.set_cones(keep is None, keep or 0)
        target = _window_consensus(self.plan.wholebody.consensus, start, stop)
        solution = w.wholebody.solve(target, self.planner.settings.admm.hierarchical_weights,
                                     max_iterations=int(iterations), require_convergence=False,
                                     initial_guess=(xs, us))
        for i, x in zip(w.xs_index, solution.xs):
            self._peer_xs[i] = x
        for i, u in zip(w.us_index, solution.us):
            self._peer_us[i] = u
        return solution

