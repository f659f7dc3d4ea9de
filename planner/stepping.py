"""Step adjustment: move the next footstep where the measured capture point says the robot
will need it (the divergent component of motion of the linear inverted pendulum).

With the CoM at height z above the ground and ω = sqrt(g / z), the capture point (DCM) is
ξ = c_xy + ċ_xy / ω [m, world]. Under the pendulum's dynamics an error e = ξ − ξ_plan between
the measured and the planned capture point grows as e(t') = e exp(ω (t' − t)) while the
support does not move: to keep the walk's plan catchable, the next footstep lands shifted by
e(T), T its touch-down time (Englsberger et al. 2015; Khadiv et al. 2020 use the same
offset rule). The stance sole's centre of pressure holds part of the error: moved by d (at most
``SteppingLimits.ankle_share`` of the sole's half size per axis), the error grows as
(e − d) exp(ω (t' − t)) + d, so the landing moves by the excess (e − d) exp(ω (T − t)) (the
new stance sole holds d again), and an error the ankle holds moves nothing.

:func:`adjusted_gait` applies it during a swing, against the walk's own plan: the swinging
foot lands at its planned footstep plus e(T), and it keeps that place until its next step,
which leaves from there to the walk's own footstep (the walk's goal is kept; only a push during
the last step moves a final footstep). Each re-plan computes the landing afresh from the
walk's footstep (the moves do not accumulate). The move is made only while the foot swings
(in double support the centre of pressure still has the whole support to act), when the
capture-point error is over ``SteppingLimits.threshold``; it is bounded per axis
(``max_shift``), refused too close to the touch-down, and scaled down until the two soles'
rectangles stay apart (:func:`planner.gait.sole_clearance`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.gait import Gait, gait_from_phases, sole_clearance

GRAVITY = 9.81
"""[m/s²]."""


@dataclass(frozen=True)
class SteppingLimits:
    """When and how far a footstep moves (chosen here for HRP-2's legs; lengths in metres)."""

    threshold: float = 0.01
    """Smallest capture-point error |ξ − ξ_plan| that moves a footstep [m]: the walk's own
    tracking error stays under it; a 100 N, 0.1 s push on HRP-2 makes ~5 cm."""
    min_change: float = 0.02
    """Smallest change of the landing from the one already planned [m]: smaller changes keep
    the horizons' problems (a move rebuilds them)."""
    max_shift: tuple[float, float] = (0.15, 0.12)
    """Largest move of a footstep from the walk's, (x, y) in the world frame [m]: a sixth and
    a fifth of HRP-2's leg length."""
    min_time_to_touchdown: float = 0.1
    """No move when the swing lands sooner than this [s] (the swing cannot follow)."""
    min_clearance: float = 0.02
    """Smallest gap between the soles' rectangles at any knot from now on [m]; the move is
    scaled down to keep it."""
    ankle_share: float = 0.25
    """Share of the stance sole's half size (per axis) by which its centre of pressure may
    move to hold a capture-point error without a step (0: every error is stepped for, also
    one the ankles would have held; chosen here on the default walk's pushes, docs/env.md)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.ankle_share, (int, float)) and 0.0 <= self.ankle_share <= 1.0):
            raise ValueError(f"SteppingLimits.ankle_share must be in [0, 1], got {self.ankle_share!r}")


def capture_point(com: np.ndarray, com_velocity: np.ndarray, height: float) -> np.ndarray:
    """(2,) ξ = c_xy + ċ_xy / ω with ω = sqrt(g / height) [m, world]."""
    omega = math.sqrt(GRAVITY / height)
    return np.asarray(com, dtype=float)[:2] + np.asarray(com_velocity, dtype=float)[:2] / omega


def current_swing(gait: Gait, knot: int) -> tuple[int, int, int] | None:
    """(step index j, side, touch-down knot) of the swing in progress at ``knot`` (it lands on
    footsteps[j + 1, side]), or None in double support."""
    j = 0
    for phase in gait.phases:
        side = phase.swing_side
        if side is None:
            continue
        if phase.start <= knot < phase.stop:
            return j, side, phase.stop
        j += 1
    return None


def adjusted_gait(gait: Gait, walk: Gait, knot: int, measured_com: np.ndarray, measured_velocity: np.ndarray,
                  planned_com: np.ndarray, planned_velocity: np.ndarray,
                  sole_half_size: tuple[float, float],
                  limits: SteppingLimits = SteppingLimits()) -> tuple[Gait, np.ndarray] | None:
    """``gait`` (the walk's footsteps with the moves so far) with the landing of the swing in
    progress at walk knot ``knot`` set to the walk's own footstep plus the capture-point move
    (module docstring), and that move (2,) [m]; None when no change is due. ``walk`` is the
    walk's own gait (its footsteps are what the moves are measured from); ``measured_*`` and
    ``planned_*`` (the walk's plan at ``knot``) are the CoM [m] and its velocity [m/s]."""
    swing = current_swing(gait, knot)
    if swing is None:
        return None
    j, side, touchdown = swing
    remaining = (touchdown - knot) * gait.dt
    if remaining < limits.min_time_to_touchdown:
        return None
    height = float(measured_com[2] - gait.sole_positions[knot, 1 - side, 2])
    if not height > 0:
        return None
    error = (capture_point(measured_com, measured_velocity, height)
             - capture_point(planned_com, planned_velocity, height))
    # the stance sole's centre of pressure holds up to ankle_share of its half size: with it
    # moved by d, the error grows as (e - d) exp(ω t) + d, and the landing moves by the excess
    # (the new stance sole holds d again)
    reach = limits.ankle_share * np.asarray(sole_half_size, dtype=float)
    error = error - np.clip(error, -reach, reach)
    if np.linalg.norm(error) < limits.threshold:
        return None
    shift = np.clip(error * math.exp(math.sqrt(GRAVITY / height) * remaining),
                    -np.asarray(limits.max_shift), np.asarray(limits.max_shift))
    planned = np.asarray(walk.footsteps[j + 1, side], dtype=float)
    current = np.asarray(gait.footsteps[j + 1, side], dtype=float)
    for scale in (1.0, 0.75, 0.5, 0.25):
        landing = planned.copy()
        landing[:2] += scale * shift
        if np.linalg.norm(landing[:2] - current[:2]) < limits.min_change:
            return None
        footsteps = np.array(gait.footsteps, dtype=float)
        j_end = j + 1
        # the foot stays where it lands until it swings again
        while j_end < len(footsteps) and np.allclose(gait.footsteps[j_end, side], current):
            footsteps[j_end, side] = landing
            j_end += 1
        moved = gait_from_phases(gait.parameters, gait.phases, footsteps, gait.footstep_yaws)
        if sole_clearance(moved, sole_half_size)[knot:].min() >= limits.min_clearance:
            return moved, landing[:2] - planned[:2]
    return None
