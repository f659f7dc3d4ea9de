"""Walking gait: the contact sequence, the time grid and the footstep placements.

The gait is what the paper calls the set of contact phases S with their timings Δt_s
(section II-B): it is fixed before either optimal-control problem is solved.

Glossary (units, frames)
- ``dt`` [s]: the time step shared by the centroidal and whole-body problems.
- knot k, k = 0..N, at time ``t[k] = k * dt``; interval k is [t[k], t[k+1]].
- ``contacts[k]`` (bool, order [left, right]): which soles are in contact during
  interval k (for k = N: at the final knot).
- ``sole_positions[k, i]`` [m, world frame]: the nominal position of sole i at knot k:
  its footstep while in stance, a swing arc while swinging (see :func:`swing_profile`);
  ``sole_velocities[k, i]`` [m/s, world frame] its time derivative.
- ``footsteps[j, i]`` [m, world frame]: where sole i stands after j steps, j = 0..n_steps.

The walk starts and ends with the feet side by side: the first step is a half step
(the swing foot moves ``step_length / 2``), the middle steps move a swing foot by
``step_length`` (so the soles are ``step_length / 2`` apart in x at each double support)
and the last step brings the trailing foot beside the leading one. The right foot
swings first, as in Crocoddyl's biped examples.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

LEFT, RIGHT = 0, 1
SIDE_NAMES = ("left", "right")


@dataclass(frozen=True)
class GaitParameters:
    """Walking parameters. Defaults: the paper's walk, 3 steps of 0.40 m (section V)."""

    n_steps: int = 3
    """Number of swing phases (steps)."""
    step_length: float = 0.40
    """Forward displacement of a swing foot in the middle steps [m]; first and last are halves."""
    step_width: float = 0.12
    """Lateral distance between the two sole centres [m] (HRP-2: hips 0.06 m off the waist centre)."""
    step_height: float = 0.05
    """Apex height of the swing sole above the ground [m]."""
    single_support: float = 0.80
    """Duration of each single-support (swing) phase [s]."""
    double_support: float = 0.20
    """Duration of each double-support phase between two steps [s]."""
    initial_double_support: float = 0.50
    """Double support before the first step [s]: time for the CoM to shift over the stance foot."""
    final_double_support: float = 0.50
    """Double support after the last step [s]: time for the CoM to come to rest."""
    dt: float = 0.02
    """Time step of both problems [s]."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def replace(self, **changes) -> "GaitParameters":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Phase:
    """One contact phase: knots ``start`` (inclusive) to ``stop`` (exclusive) of the grid."""

    start: int
    stop: int
    contacts: tuple[bool, bool]
    """[left, right] in contact during the phase."""

    @property
    def swing_side(self) -> int | None:
        if all(self.contacts):
            return None
        return LEFT if not self.contacts[LEFT] else RIGHT


@dataclass(frozen=True)
class Gait:
    """A gait made by :func:`build_gait`: the common time grid of both problems."""

    parameters: GaitParameters
    t: np.ndarray
    """(N+1,) knot times [s]."""
    contacts: np.ndarray
    """(N+1, 2) bool, [left, right] in contact on interval k (at knot N: the final stance)."""
    sole_positions: np.ndarray
    """(N+1, 2, 3) nominal sole positions [m, world], [left, right]."""
    sole_velocities: np.ndarray
    """(N+1, 2, 3) their time derivative [m/s, world] (0 in stance, at lift-off and touch-down)."""
    footsteps: np.ndarray
    """(n_steps+1, 2, 3) sole positions [m, world] after each step, [left, right]."""
    phases: tuple[Phase, ...] = field(repr=False)

    @property
    def n_knots(self) -> int:
        """N, the number of intervals."""
        return len(self.t) - 1

    @property
    def dt(self) -> float:
        return self.parameters.dt

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def touchdown_knots(self) -> list[tuple[int, int]]:
        """(knot, side) pairs where a swing sole touches down: contact at k, not at k-1."""
        events = []
        for k in range(1, self.n_knots + 1):
            for side in (LEFT, RIGHT):
                if self.contacts[k, side] and not self.contacts[k - 1, side]:
                    events.append((k, side))
        return events


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"gait parameter {name!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"gait parameter {name!r} must be finite, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = "non-negative" if allow_zero else "positive"
        raise ValueError(f"gait parameter {name!r} must be {bound}, got {value!r}")


def _knots(name: str, duration: float, dt: float) -> int:
    n = duration / dt
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        raise ValueError(
            f"gait parameter {name!r} = {duration} s is not a whole number of time steps dt = {dt} s"
        )
    return int(round(n))


def validate(params: GaitParameters, leg_length: float | None = None) -> None:
    """Raise ``ValueError`` naming the first invalid parameter of ``params``.

    ``leg_length`` [m], hip-to-sole distance of the straight leg, bounds the step length:
    the soles may be at most ``0.9 * leg_length`` apart in x at double support
    (with the hips midway, each leg then makes at most ~27 degrees with the vertical
    at a CoM height of ~0.85 leg length).
    """
    if not isinstance(params.n_steps, (int, np.integer)) or isinstance(params.n_steps, bool):
        raise ValueError(f"gait parameter 'n_steps' must be an integer, got {params.n_steps!r}")
    if params.n_steps < 1:
        raise ValueError(f"gait parameter 'n_steps' must be at least 1, got {params.n_steps}")
    _check_positive("step_length", params.step_length, allow_zero=True)
    _check_positive("step_width", params.step_width)
    _check_positive("step_height", params.step_height)
    for name in ("single_support", "double_support", "initial_double_support",
                 "final_double_support", "dt"):
        _check_positive(name, getattr(params, name))
    for name in ("single_support", "double_support", "initial_double_support",
                 "final_double_support"):
        _knots(name, getattr(params, name), params.dt)
    if leg_length is not None:
        separation = params.step_length / 2
        if separation > 0.9 * leg_length:
            raise ValueError(
                f"gait parameter 'step_length' = {params.step_length} m puts the soles "
                f"{separation:.3f} m apart, more than the legs reach "
                f"(0.9 x leg length {leg_length:.3f} m)"
            )
        if params.step_width > leg_length:
            raise ValueError(
                f"gait parameter 'step_width' = {params.step_width} m exceeds the leg length "
                f"{leg_length:.3f} m"
            )
        if params.step_height > 0.5 * leg_length:
            raise ValueError(
                f"gait parameter 'step_height' = {params.step_height} m exceeds half the leg "
                f"length {leg_length:.3f} m"
            )


def footstep_plan(params: GaitParameters, start: np.ndarray | None = None) -> np.ndarray:
    """(n_steps+1, 2, 3) sole positions after each step; ``start`` is the midpoint of the soles."""
    origin = np.zeros(3) if start is None else np.asarray(start, dtype=float)
    feet = np.array([[0.0, params.step_width / 2, 0.0], [0.0, -params.step_width / 2, 0.0]]) + origin
    plan = [feet.copy()]
    for j in range(params.n_steps):
        side = RIGHT if j % 2 == 0 else LEFT
        other = 1 - side
        if j == params.n_steps - 1:
            # last step: beside the leading foot
            target_x = feet[other, 0]
        else:
            # half a step ahead of the stance foot: a half step first, full steps after
            target_x = feet[other, 0] + params.step_length / 2
        feet[side, 0] = target_x
        plan.append(feet.copy())
    return np.array(plan)


def build_gait(params: GaitParameters = GaitParameters(), leg_length: float | None = None,
               start: np.ndarray | None = None) -> Gait:
    """Build the phase sequence, the time grid and the footsteps of a walk.

    Raises ``ValueError`` naming the parameter when ``params`` is invalid.
    """
    validate(params, leg_length)
    dt = params.dt
    n_init = _knots("initial_double_support", params.initial_double_support, dt)
    n_ss = _knots("single_support", params.single_support, dt)
    n_ds = _knots("double_support", params.double_support, dt)
    n_final = _knots("final_double_support", params.final_double_support, dt)
    steps = footstep_plan(params, start)

    phases: list[Phase] = []
    k = 0
    phases.append(Phase(k, k + n_init, (True, True)))
    k += n_init
    for j in range(params.n_steps):
        side = RIGHT if j % 2 == 0 else LEFT
        contacts = (True, False) if side == RIGHT else (False, True)
        phases.append(Phase(k, k + n_ss, contacts))
        k += n_ss
        n = n_final if j == params.n_steps - 1 else n_ds
        phases.append(Phase(k, k + n, (True, True)))
        k += n
    return gait_from_phases(params, phases, steps)


def swing_profile(s: float) -> tuple[float, float, float, float]:
    """Time law of a swing at phase s ∈ [0, 1]: (σ, σ', ζ, ζ') with σ, ζ and their s-derivatives.

    The sole moves along the straight line between its footsteps as σ(s) = 10s³ − 15s⁴ + 6s⁵
    (minimum jerk) and rises by ``step_height`` ζ(s), ζ(s) = 64 s³ (1 − s)³ (apex 1 at
    s = ½). Both start and end with zero velocity and acceleration: the sole leaves the
    ground and lands on it slowly (a soft touch-down), as a real swing foot does.
    """
    sigma = s ** 3 * (10 - 15 * s + 6 * s ** 2)
    dsigma = 30 * s ** 2 * (1 - s) ** 2
    zeta = 64 * s ** 3 * (1 - s) ** 3
    dzeta = 192 * s ** 2 * (1 - s) ** 2 * (1 - 2 * s)
    return sigma, dsigma, zeta, dzeta


def gait_from_phases(params: GaitParameters, phases: list[Phase] | tuple[Phase, ...],
                     footsteps: np.ndarray) -> Gait:
    """A gait from consecutive ``phases`` and the ``footsteps`` after each swing phase.

    Contacts follow the phases; a stance sole stays on its footstep; a swinging sole follows
    :func:`swing_profile` with a ``params.step_height`` apex, leaving at the phase's first
    knot and landing at its stop knot.
    """
    n_knots = phases[-1].stop
    contacts = np.ones((n_knots + 1, 2), dtype=bool)
    sole_positions = np.zeros((n_knots + 1, 2, 3))
    sole_velocities = np.zeros((n_knots + 1, 2, 3))
    step_index = 0
    for phase in phases:
        side = phase.swing_side
        duration = (phase.stop - phase.start) * params.dt
        for kk in range(phase.start, phase.stop):
            contacts[kk] = phase.contacts
            sole_positions[kk] = footsteps[step_index]
            if side is not None:
                sigma, dsigma, zeta, dzeta = swing_profile((kk - phase.start) / (phase.stop - phase.start))
                p0, p1 = footsteps[step_index, side], footsteps[step_index + 1, side]
                sole_positions[kk, side] = p0 + sigma * (p1 - p0)
                sole_positions[kk, side, 2] = p0[2] + sigma * (p1[2] - p0[2]) + params.step_height * zeta
                sole_velocities[kk, side] = dsigma * (p1 - p0) / duration
                sole_velocities[kk, side, 2] += params.step_height * dzeta / duration
        if side is not None:
            step_index += 1
    contacts[n_knots] = (True, True)
    sole_positions[n_knots] = footsteps[-1]
    t = params.dt * np.arange(n_knots + 1)
    return Gait(params, t, contacts, sole_positions, sole_velocities, np.asarray(footsteps), tuple(phases))
