"""Step adjustment (planner.stepping): the capture-point rule, its limits, and the walk's goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.gait import GaitParameters, build_gait, sole_clearance
from planner.stepping import GRAVITY, SteppingLimits, adjusted_gait, capture_point, current_swing

HALF_SIZE = (0.115, 0.07)
HEIGHT = 0.8
PENDULUM = SteppingLimits(ankle_share=0.0)
"""The pendulum's rule alone: every capture-point error is stepped for."""


@pytest.fixture(scope="module")
def walk():
    return build_gait(GaitParameters(), leg_length=0.6, sole_half_size=HALF_SIZE)


def pushed(walk, knot: int, velocity_error: np.ndarray, gait=None, limits=PENDULUM):
    """The adjustment after a CoM velocity error ``velocity_error`` [m/s] at ``knot``."""
    com = np.r_[walk.sole_positions[knot].mean(axis=0)[:2], HEIGHT]
    return adjusted_gait(walk if gait is None else gait, walk, knot, com, np.r_[velocity_error, 0.0],
                         com, np.zeros(3), HALF_SIZE, limits)


def swing_knot(walk, step: int, fraction: float) -> int:
    phases = [p for p in walk.phases if p.swing_side is not None]
    phase = phases[step]
    return int(phase.start + fraction * (phase.stop - phase.start))


def test_capture_point_is_the_pendulum_s():
    omega = math.sqrt(GRAVITY / HEIGHT)
    np.testing.assert_allclose(capture_point([0.1, 0.2, HEIGHT], [0.35, -0.7, 0.0], HEIGHT),
                               [0.1 + 0.35 / omega, 0.2 - 0.7 / omega])


def test_no_move_in_double_support_or_under_the_threshold(walk):
    assert current_swing(walk, 5) is None
    assert pushed(walk, 5, np.array([0.5, 0.0])) is None  # the initial double support
    knot = swing_knot(walk, 0, 0.3)
    small = 0.5 * SteppingLimits().threshold * math.sqrt(GRAVITY / HEIGHT)  # half the threshold's error
    assert pushed(walk, knot, np.array([small, 0.0])) is None
    late = walk.phases[1].stop - 2  # 40 ms before touch-down
    assert pushed(walk, late, np.array([0.5, 0.0])) is None


def test_forward_push_moves_the_landing_by_the_grown_error_within_bounds(walk):
    knot = swing_knot(walk, 1, 0.5)
    j, side, touchdown = current_swing(walk, knot)
    error = 0.08 / math.sqrt(GRAVITY / HEIGHT)  # a 0.08 m/s error: 2.5 cm of capture point
    moved, shift = pushed(walk, knot, np.array([0.08, 0.0]))
    expected = error * math.exp(math.sqrt(GRAVITY / HEIGHT) * (touchdown - knot) * walk.dt)
    assert shift[0] == pytest.approx(min(expected, SteppingLimits().max_shift[0]))
    assert shift[1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(moved.footsteps[j + 1, side, :2], walk.footsteps[j + 1, side, :2] + shift)
    # a hard push saturates at the bound
    _, big = pushed(walk, knot, np.array([2.0, 0.0]))
    assert big[0] == pytest.approx(SteppingLimits().max_shift[0])


def test_the_stance_sole_holds_its_share_of_the_error(walk):
    """With ``ankle_share`` a, a capture-point error inside a times the sole's half size (per
    axis) moves nothing; a larger one moves the landing by its excess, grown to the touch-down."""
    limits = SteppingLimits(ankle_share=0.5)
    omega = math.sqrt(GRAVITY / HEIGHT)
    knot = swing_knot(walk, 1, 0.5)
    _, _, touchdown = current_swing(walk, knot)
    held = np.array([0.5 * HALF_SIZE[0], 0.5 * HALF_SIZE[1]])
    assert pushed(walk, knot, 0.9 * held * omega, limits=limits) is None
    assert pushed(walk, knot, 0.9 * held * omega, limits=PENDULUM) is not None  # stepped for without it
    error = 1.4 * held[0]
    _, shift = pushed(walk, knot, np.array([error * omega, 0.0]), limits=limits)
    expected = (error - held[0]) * math.exp(omega * (touchdown - knot) * walk.dt)
    assert limits.min_change < expected < limits.max_shift[0]
    assert shift[0] == pytest.approx(expected) and shift[1] == pytest.approx(0.0, abs=1e-12)
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="ankle_share"):
            SteppingLimits(ankle_share=bad)


def test_the_walk_s_goal_and_other_steps_are_kept(walk):
    knot = swing_knot(walk, 0, 0.4)
    j, side, _ = current_swing(walk, knot)
    moved, shift = pushed(walk, knot, np.array([0.1, -0.1]))
    # the other foot's footsteps and every later landing of this foot are the walk's
    np.testing.assert_array_equal(moved.footsteps[:, 1 - side], walk.footsteps[:, 1 - side])
    np.testing.assert_array_equal(moved.footsteps[-1], walk.footsteps[-1])
    # the moved foot stays at its new place until it swings again
    stays = [jj for jj in range(j + 1, len(walk.footsteps))
             if np.allclose(walk.footsteps[jj, side], walk.footsteps[j + 1, side])]
    for jj in stays:
        np.testing.assert_allclose(moved.footsteps[jj, side, :2], walk.footsteps[j + 1, side, :2] + shift)
    # the swing lands there: the sole's path at touch-down
    touchdown = current_swing(walk, knot)[2]
    np.testing.assert_allclose(moved.sole_positions[touchdown, side, :2], walk.footsteps[j + 1, side, :2] + shift)


def test_moves_do_not_accumulate_and_keep_the_soles_apart(walk):
    knot = swing_knot(walk, 0, 0.3)
    omega = math.sqrt(GRAVITY / HEIGHT)
    first, shift = pushed(walk, knot, np.array([0.06, 0.0]))
    # the same error one cycle later, from the moved gait: the landing is computed afresh from
    # the walk's footstep (the error grown over the shorter time left), not added to the first
    j, side, touchdown = current_swing(walk, knot)
    again, fresh = pushed(walk, knot + 5, np.array([0.06, 0.0]), gait=first)
    expected = 0.06 / omega * math.exp(omega * (touchdown - knot - 5) * walk.dt)
    assert fresh[0] == pytest.approx(expected) and fresh[0] < shift[0]
    np.testing.assert_allclose(again.footsteps[j + 1, side, :2], walk.footsteps[j + 1, side, :2] + fresh)
    # a push toward the stance foot (the right foot swings, pushed left) is scaled down until
    # the rectangles stay apart
    assert side == 1
    gait, move = pushed(walk, knot, np.array([0.0, 2.0]))
    assert sole_clearance(gait, HALF_SIZE)[knot:].min() >= SteppingLimits().min_clearance
    assert 0 < move[1] < SteppingLimits().max_shift[1]
