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
- ``sole_yaws[k, i]``, ``footstep_yaws[j, i]`` [rad, about the world z axis, positive to the
  left]: the heading of sole i (the soles stay flat: the sole frame's rotation is R_z(yaw));
  ``sole_yaw_rates[k, i]`` [rad/s] the heading's time derivative.

The walk starts and ends with the feet side by side: the first step is a half step
(the swing foot moves ``step_length / 2``), the middle steps move a swing foot by
``step_length`` (so the soles are ``step_length / 2`` apart in x at each double support)
and the last step brings the trailing foot beside the leading one. The right foot
swings first, as in Crocoddyl's biped examples, unless the walk turns or steps sideways
(then the foot on that side leads: see below).

Turning and sideways walks (``turn`` [deg/step], ``lateral`` [m/step], both positive to the
left; :func:`footstep_plan`). The walk ends with both feet side by side, facing
Θ = ``n_steps · turn`` from the start and displaced Y = ``n_steps · lateral`` to the side.

- **The path.** Footstep j (j = 1..n) is placed on a path frame G_j = (g_j, φ_j): heading
  φ_j = Θ · min(j, n−1)/(n−1), position g_j = g_{j−1} + R_z(½(φ_{j−1} + φ_j)) [ℓ_j, 0, 0]
  with ℓ_j = step_length/2 for j < n and 0 for the last step (G_n = G_{n−1}: the last step
  brings the trailing foot beside the leading one). With turn = 0 this is the straight walk
  above; with a turn, the path is a polygon inscribed in a circular arc, and a turn on the spot
  (step_length 0) rotates the feet about the midpoint of the soles.
- **The sole** of side i lands at g_j + R_z(φ_j) [0, ±step_width/2 + b_j, 0] with heading φ_j
  (+ for the left sole), b_j the stance's sideways position on the path. Sideways steps open
  and close: a step of the foot on the side of motion opens the stance (b_j = b_{j−1} + s,
  the soles ``step_width + s`` apart), a step of the other foot closes it (b_j = b_{j−1}, the
  soles ``step_width`` apart), and the last step closes; s = Y / (number of opening steps among
  the first n−1), so the soles are never closer than ``step_width`` and the walk ends Y to
  the side. The soles start where the robot stands (``initial_width`` apart, see
  :func:`footstep_poses`), so the first step of each foot also takes it to ``step_width``.
- **The leading foot** is the one on the side of the turn (of the sideways motion when there
  is no turn): for a left turn the left foot swings first and turns outward (toe out),
  instead of the right foot turning into the left one.
- **The swing** moves the sole along the straight segment between its footsteps with the
  minimum-jerk law σ(s) of :func:`swing_profile` and turns its heading with the same law,
  yaw(s) = φ_start + σ(s) (φ_end − φ_start): the sole leaves and lands flat, at rest, and
  with zero yaw rate.

:func:`build_gait` (given ``sole_half_size``) rejects every walk, straight ones included,
whose soles' rectangles would intersect in plan view at any knot (:func:`sole_clearance`: at a
footstep or at any knot of a swing, a lifted sole counted as on the ground). At the default
``step_width`` (0.20 m) the HRP-2 model's 0.23 × 0.14 m soles stay 6 cm apart on straight and
sideways walks (up to ±5 cm a step), 1.9 cm at the closest knot of a 90° turn in 6 steps of
0.40 m, at least 1.4 cm on any turn of up to ±15° a step with steps of up to 0.40 m in 4 or
more steps, and 0.7 cm in 3 (the feet are then 22.5° apart at double support). Longer turning
steps cut closer (a swing sole moves straight between turned footsteps: 3 steps of 0.50 m at
15° are refused), as does a 15° turn on the spot in 2 steps (the feet 30° apart).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

LEFT, RIGHT = 0, 1
SIDE_NAMES = ("left", "right")


def yaw_rotation(yaw: float) -> np.ndarray:
    """R_z(yaw) (3, 3), yaw [rad] about the world z axis."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def leading_side(params: "GaitParameters") -> int:
    """The side that swings first: the side of the turn, else of the sideways motion, else
    the right foot (as in Crocoddyl's biped examples)."""
    if params.turn != 0:
        return LEFT if params.turn > 0 else RIGHT
    if params.lateral != 0:
        return LEFT if params.lateral > 0 else RIGHT
    return RIGHT


def swing_side(params: "GaitParameters", j: int) -> int:
    """The side that swings in step j (0-based): alternating from :func:`leading_side`."""
    first = leading_side(params)
    return first if j % 2 == 0 else 1 - first


@dataclass(frozen=True)
class GaitParameters:
    """Walking parameters. Defaults: the paper's walk, 3 steps of 0.40 m (section V)."""

    n_steps: int = 3
    """Number of swing phases (steps)."""
    step_length: float = 0.40
    """Forward displacement of a swing foot in the middle steps [m]; first and last are halves."""
    step_width: float = 0.20
    """Lateral distance between the two sole centres [m]. The HRP-2 model stands its soles
    0.19 m apart in half-sitting (hips 0.06 m and knees 0.095 m off the waist centre,
    ``envs/assets/hrp2_legs.xml``); at 0.20 m its 0.23 × 0.14 m soles stay 1.9 cm apart at the
    closest knot of a 90° turn in 6 steps (9 mm at 0.19 m) and 6 cm apart on sideways steps
    of ±5 cm (see the module docstring for other turns)."""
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
    turn: float = 0.0
    """Heading change per step [deg], positive to the left: the walk ends facing
    ``n_steps * turn`` (see the module docstring for the footsteps in between)."""
    lateral: float = 0.0
    """Sideways displacement per step [m], positive to the left: the walk ends
    ``n_steps * lateral`` to the side, in the start frame rotated with the path."""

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
    sole_yaws: np.ndarray | None = None
    """(N+1, 2) nominal sole headings [rad, about world z, + left], [left, right]."""
    sole_yaw_rates: np.ndarray | None = None
    """(N+1, 2) their time derivative [rad/s]."""
    footstep_yaws: np.ndarray | None = None
    """(n_steps+1, 2) sole headings [rad] after each step, [left, right]."""

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.sole_yaws is None:
            object.__setattr__(self, "sole_yaws", np.zeros((n, 2)))
        if self.sole_yaw_rates is None:
            object.__setattr__(self, "sole_yaw_rates", np.zeros((n, 2)))
        if self.footstep_yaws is None:
            object.__setattr__(self, "footstep_yaws", np.zeros(np.shape(self.footsteps)[:2]))

    @property
    def turns(self) -> bool:
        """Whether any sole heading is nonzero (straight walks keep identity sole rotations)."""
        return bool(np.any(self.sole_yaws != 0.0))

    def sole_rotation(self, k: int, side: int) -> np.ndarray:
        """(3, 3) rotation of sole ``side``'s frame at knot k, world from sole: R_z(yaw)."""
        return yaw_rotation(float(self.sole_yaws[k, side]))

    def sole_rotations(self) -> np.ndarray:
        """(N+1, 2, 3, 3) every knot's sole rotations, world from sole."""
        c, s = np.cos(self.sole_yaws), np.sin(self.sole_yaws)
        R = np.zeros(self.sole_yaws.shape + (3, 3))
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
        R[..., 2, 2] = 1.0
        return R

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

    def window(self, start: int, stop: int) -> "Gait":
        """The gait of knots ``start``..``stop`` (a receding horizon of :mod:`planner.mpc`): the
        same arrays sliced to those knots, times kept absolute (``t[0]`` = ``start`` dt), the
        phases cut to the window and counted from its first knot, the footsteps and their
        headings those of the whole walk. Knot ``stop`` keeps the walk's contacts there (a
        sole swinging at the window's end is swinging at its last knot)."""
        n = self.n_knots
        if not (isinstance(start, (int, np.integer)) and isinstance(stop, (int, np.integer))
                and 0 <= start < stop <= n):
            raise ValueError(f"a gait window needs 0 <= start < stop <= {n} knots, got {start}..{stop}")
        start, stop = int(start), int(stop)
        phases = tuple(Phase(max(p.start, start) - start, min(p.stop, stop) - start, p.contacts)
                       for p in self.phases if p.stop > start and p.start < stop)
        window = slice(start, stop + 1)
        return Gait(self.parameters, self.t[window].copy(), self.contacts[window].copy(),
                    self.sole_positions[window].copy(), self.sole_velocities[window].copy(),
                    self.footsteps.copy(), phases, self.sole_yaws[window].copy(),
                    self.sole_yaw_rates[window].copy(), self.footstep_yaws.copy())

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


def _check_number(name: str, value: float) -> None:
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"gait parameter {name!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"gait parameter {name!r} must be finite, got {value!r}")


MAX_HEADING_DIFFERENCE = 30.0
"""Largest heading difference between the two feet at a double support [deg]: the inner range
of HRP-2's hip yaw (0.524 rad, ``envs/assets/hrp2_legs.xml``), a limit chosen here."""


def _opening_steps(params: GaitParameters) -> list[int]:
    """Steps (0-based) that open the stance sideways: those of the foot on the side of the
    sideways motion among the first n−1 steps (the last step closes)."""
    if params.lateral == 0:
        return []
    motion = LEFT if params.lateral > 0 else RIGHT
    return [j for j in range(params.n_steps - 1) if swing_side(params, j) == motion]


def validate(params: GaitParameters, leg_length: float | None = None) -> None:
    """Raise ``ValueError`` naming the first invalid parameter of ``params``.

    ``leg_length`` [m], hip-to-sole distance of the straight leg, bounds the step length:
    the soles may be at most ``0.9 * leg_length`` apart at double support
    (with the hips midway, each leg then makes at most ~27 degrees with the vertical
    at a CoM height of ~0.85 leg length), and the sideways opening of a sideways walk:
    ``step_width`` plus the opening at most ``0.5 * leg_length`` (each leg abducted by at most
    ~11 degrees on HRP-2). Turning walks need at least 2 steps and a heading difference
    between the feet of at most :data:`MAX_HEADING_DIFFERENCE`. The soles' clearance is
    checked by :func:`build_gait` (it needs the swing knots).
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
    _check_number("turn", params.turn)
    _check_number("lateral", params.lateral)
    n = params.n_steps
    if params.turn != 0:
        if n < 2:
            raise ValueError(f"gait parameter 'turn' = {params.turn} deg needs n_steps >= 2 "
                             f"(both feet must end facing the new heading), got n_steps = {n}")
        difference = n * abs(params.turn) / (n - 1)
        if difference > MAX_HEADING_DIFFERENCE + 1e-9:
            raise ValueError(
                f"gait parameter 'turn' = {params.turn} deg per step turns the feet "
                f"{difference:.1f} deg apart at double support ({n} steps), more than the hips "
                f"turn ({MAX_HEADING_DIFFERENCE:.0f} deg)")
    if params.lateral != 0 and not _opening_steps(params):
        raise ValueError(
            f"gait parameter 'lateral' = {params.lateral} m needs a step of the "
            f"{'left' if params.lateral > 0 else 'right'} foot before the last one: n_steps = {n} "
            "is too few")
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
        opening = _lateral_opening(params)
        if params.step_width + abs(opening) > 0.5 * leg_length:
            raise ValueError(
                f"gait parameter 'lateral' = {params.lateral} m per step opens the stance to "
                f"{params.step_width + abs(opening):.3f} m ({n} steps), more than the legs reach "
                f"sideways (0.5 x leg length {leg_length:.3f} m)")


def _lateral_opening(params: GaitParameters) -> float:
    """s [m]: the sideways opening of each opening step (0 for walks without ``lateral``)."""
    opens = _opening_steps(params)
    return params.n_steps * params.lateral / len(opens) if opens else 0.0


def footstep_plan(params: GaitParameters, start: np.ndarray | None = None,
                  initial_width: float | None = None) -> np.ndarray:
    """(n_steps+1, 2, 3) sole positions after each step; ``start`` is the midpoint of the soles.

    See :func:`footstep_poses` for the headings and ``initial_width``; the module docstring
    for the geometry.
    """
    return footstep_poses(params, start, initial_width)[0]


def footstep_poses(params: GaitParameters, start: np.ndarray | None = None,
                   initial_width: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Footsteps (n_steps+1, 2, 3) [m, world] and their headings (n_steps+1, 2) [rad] after
    each step, [left, right]; ``start`` is the midpoint of the soles (heading 0).

    ``initial_width`` [m]: the lateral distance of the soles where the robot stands before the
    walk (default ``step_width``); the first step of each foot then moves it to the walk's
    ``step_width``.
    """
    n = params.n_steps
    origin = np.zeros(3) if start is None else np.asarray(start, dtype=float)
    half = params.step_width / 2
    half0 = half if initial_width is None else initial_width / 2
    g = origin.copy()          # path frame position [m, world]
    phi = 0.0                  # path frame heading [rad]
    base = 0.0                 # sideways position of the stance on the path frame [m]
    total = math.radians(n * params.turn)
    opens = set(_opening_steps(params))
    opening = _lateral_opening(params)
    feet = np.array([[0.0, half0, 0.0], [0.0, -half0, 0.0]]) + origin
    yaws = np.zeros(2)
    plan, plan_yaws = [feet.copy()], [yaws.copy()]
    for j in range(n):
        side = swing_side(params, j)
        if j < n - 1:
            # half a step ahead of the stance foot along the path, the heading a share further
            phi_new = total * (j + 1) / (n - 1) if params.turn != 0 else 0.0
            g = g + yaw_rotation(0.5 * (phi + phi_new)) @ np.array([params.step_length / 2, 0.0, 0.0])
            phi = phi_new
        # (the last step: beside the leading foot, on the same path frame)
        if j in opens:  # the foot on the side of the sideways motion opens the stance
            base += opening
        sign = 1.0 if side == LEFT else -1.0
        feet[side] = g + yaw_rotation(phi) @ np.array([0.0, sign * half + base, 0.0])
        yaws[side] = phi
        plan.append(feet.copy())
        plan_yaws.append(yaws.copy())
    return np.array(plan), np.array(plan_yaws)


def _rectangle_gap(p0: np.ndarray, yaw0: float, p1: np.ndarray, yaw1: float,
                   half_size: tuple[float, float]) -> float:
    """Separating-axis gap [m] between two equal rectangles (centres p, headings yaw, half
    size (hx, hy)) in the ground plane: positive when they are apart (a lower bound of
    their distance), negative when they overlap (minus the smallest penetration)."""
    hx, hy = half_size
    axes = []
    for yaw in (yaw0, yaw1):
        c, s = math.cos(yaw), math.sin(yaw)
        axes += [np.array([c, s]), np.array([-s, c])]
    d = np.asarray(p1[:2], dtype=float) - np.asarray(p0[:2], dtype=float)
    gap = -np.inf
    for a in axes:
        r = 0.0
        for yaw in (yaw0, yaw1):
            c, s = math.cos(yaw), math.sin(yaw)
            r += hx * abs(a @ np.array([c, s])) + hy * abs(a @ np.array([-s, c]))
        gap = max(gap, abs(a @ d) - r)
    return float(gap)


def sole_clearance(gait: "Gait", half_size: tuple[float, float]) -> np.ndarray:
    """(N+1,) separating-axis gap [m] between the two soles' rectangles (``half_size`` =
    (half length, half width)) at every knot, swing knots included (in plan view:
    conservative, a lifted sole counts as on the ground)."""
    return np.array([_rectangle_gap(gait.sole_positions[k, LEFT], gait.sole_yaws[k, LEFT],
                                    gait.sole_positions[k, RIGHT], gait.sole_yaws[k, RIGHT], half_size)
                     for k in range(gait.n_knots + 1)])


def build_gait(params: GaitParameters = GaitParameters(), leg_length: float | None = None,
               start: np.ndarray | None = None,
               sole_half_size: tuple[float, float] | None = None,
               initial_width: float | None = None) -> Gait:
    """Build the phase sequence, the time grid and the footsteps of a walk.

    ``start`` [m, world]: the midpoint of the soles before the walk; ``initial_width`` [m] their
    lateral distance there (default ``params.step_width``; see :func:`footstep_poses`).

    Raises ``ValueError`` naming the parameter when ``params`` is invalid; with
    ``sole_half_size`` [m] (half length, half width), also when the soles' rectangles would
    intersect in plan view at any knot (:func:`sole_clearance`), naming ``turn`` or
    ``lateral`` when the walk turns or steps sideways, else ``step_width``.
    """
    validate(params, leg_length)
    dt = params.dt
    n_init = _knots("initial_double_support", params.initial_double_support, dt)
    n_ss = _knots("single_support", params.single_support, dt)
    n_ds = _knots("double_support", params.double_support, dt)
    n_final = _knots("final_double_support", params.final_double_support, dt)
    steps, yaws = footstep_poses(params, start, initial_width)

    phases: list[Phase] = []
    k = 0
    phases.append(Phase(k, k + n_init, (True, True)))
    k += n_init
    for j in range(params.n_steps):
        side = swing_side(params, j)
        contacts = (True, False) if side == RIGHT else (False, True)
        phases.append(Phase(k, k + n_ss, contacts))
        k += n_ss
        n = n_final if j == params.n_steps - 1 else n_ds
        phases.append(Phase(k, k + n, (True, True)))
        k += n
    gait = gait_from_phases(params, phases, steps, yaws)
    if sole_half_size is not None:
        gap = sole_clearance(gait, sole_half_size)
        k = int(np.argmin(gap))
        if gap[k] <= 0:
            name = "turn" if params.turn != 0 else "lateral" if params.lateral != 0 else "step_width"
            raise ValueError(
                f"gait parameter {name!r} = {getattr(params, name)} makes the soles intersect at "
                f"t = {gait.t[k]:.2f} s (overlap {-gap[k] * 1000:.1f} mm with step_width "
                f"{params.step_width} m and soles {2 * sole_half_size[0]:.3f} x "
                f"{2 * sole_half_size[1]:.3f} m): widen 'step_width'")
    return gait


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
                     footsteps: np.ndarray, footstep_yaws: np.ndarray | None = None) -> Gait:
    """A gait from consecutive ``phases`` and the ``footsteps`` after each swing phase.

    Contacts follow the phases; a stance sole stays on its footstep (and its heading in
    ``footstep_yaws`` [rad], (S+1, 2), zero when not given); a swinging sole follows
    :func:`swing_profile` with a ``params.step_height`` apex, leaving at the phase's first
    knot and landing at its stop knot, its heading turning with the same law σ.
    """
    n_knots = phases[-1].stop
    footsteps = np.asarray(footsteps)
    footstep_yaws = (np.zeros(footsteps.shape[:2]) if footstep_yaws is None
                     else np.asarray(footstep_yaws, dtype=float))
    contacts = np.ones((n_knots + 1, 2), dtype=bool)
    sole_positions = np.zeros((n_knots + 1, 2, 3))
    sole_velocities = np.zeros((n_knots + 1, 2, 3))
    sole_yaws = np.zeros((n_knots + 1, 2))
    sole_yaw_rates = np.zeros((n_knots + 1, 2))
    step_index = 0
    for phase in phases:
        side = phase.swing_side
        duration = (phase.stop - phase.start) * params.dt
        for kk in range(phase.start, phase.stop):
            contacts[kk] = phase.contacts
            sole_positions[kk] = footsteps[step_index]
            sole_yaws[kk] = footstep_yaws[step_index]
            if side is not None:
                sigma, dsigma, zeta, dzeta = swing_profile((kk - phase.start) / (phase.stop - phase.start))
                p0, p1 = footsteps[step_index, side], footsteps[step_index + 1, side]
                sole_positions[kk, side] = p0 + sigma * (p1 - p0)
                sole_positions[kk, side, 2] = p0[2] + sigma * (p1[2] - p0[2]) + params.step_height * zeta
                sole_velocities[kk, side] = dsigma * (p1 - p0) / duration
                sole_velocities[kk, side, 2] += params.step_height * dzeta / duration
                y0, y1 = footstep_yaws[step_index, side], footstep_yaws[step_index + 1, side]
                sole_yaws[kk, side] = y0 + sigma * (y1 - y0)
                sole_yaw_rates[kk, side] = dsigma * (y1 - y0) / duration
        if side is not None:
            step_index += 1
    contacts[n_knots] = (True, True)
    sole_positions[n_knots] = footsteps[-1]
    sole_yaws[n_knots] = footstep_yaws[-1]
    t = params.dt * np.arange(n_knots + 1)
    return Gait(params, t, contacts, sole_positions, sole_velocities, footsteps, tuple(phases),
                sole_yaws, sole_yaw_rates, footstep_yaws)
