"""The gait: contact sequence, time grid and footsteps; bad parameters fail before any solve."""

import math

import numpy as np
import pytest

from planner.gait import LEFT, RIGHT, GaitParameters, build_gait


def test_default_walk_is_the_papers():
    gait = build_gait()
    p = gait.parameters
    assert (p.n_steps, p.step_length) == (3, 0.40)
    assert gait.n_knots == round(gait.duration / p.dt)
    np.testing.assert_allclose(np.diff(gait.t), p.dt)
    # starts and ends with both feet side by side
    assert gait.contacts[0].all() and gait.contacts[-1].all()
    for steps in (gait.footsteps[0], gait.footsteps[-1]):
        assert steps[LEFT, 0] == pytest.approx(steps[RIGHT, 0])
        assert steps[LEFT, 1] - steps[RIGHT, 1] == pytest.approx(p.step_width)
    # half step first, full steps after, the last closes the stance
    dx = np.diff(gait.footsteps[:, :, 0], axis=0)
    moved = [float(d[np.abs(d) > 0][0]) for d in dx]
    assert moved == pytest.approx([0.2, 0.4, 0.2])
    # exactly one sole swings at a time, right first
    single = ~gait.contacts.all(axis=1)
    assert not (~gait.contacts).all(axis=1).any()
    first_swing = np.argmax(single)
    assert not gait.contacts[first_swing, RIGHT]
    assert len(gait.touchdown_knots()) == p.n_steps


def test_sole_positions_follow_the_contacts():
    gait = build_gait(GaitParameters(n_steps=4, step_length=0.3))
    for k in range(gait.n_knots + 1):
        for side in (LEFT, RIGHT):
            z = gait.sole_positions[k, side, 2]
            if gait.contacts[k, side]:
                assert z == 0.0
            else:
                assert 0.0 <= z <= gait.parameters.step_height + 1e-12
    assert gait.sole_positions[:, :, 2].max() == pytest.approx(gait.parameters.step_height, rel=0.05)
    # stance soles never move
    for k in range(gait.n_knots):
        for side in (LEFT, RIGHT):
            if gait.contacts[k, side] and gait.contacts[k + 1, side]:
                np.testing.assert_array_equal(gait.sole_positions[k, side], gait.sole_positions[k + 1, side])


@pytest.mark.parametrize("name,value", [
    ("single_support", 0.0), ("double_support", -0.1), ("dt", math.nan), ("dt", 0.0),
    ("step_height", -0.01), ("step_length", math.inf), ("single_support", 0.81),
    ("n_steps", 0), ("step_width", 0.0),
])
def test_invalid_parameters_name_themselves(name, value):
    with pytest.raises(ValueError, match=name):
        build_gait(GaitParameters().replace(**{name: value}))


def test_step_beyond_reach_is_refused():
    with pytest.raises(ValueError, match="step_length"):
        build_gait(GaitParameters(step_length=1.5), leg_length=0.705)
    build_gait(GaitParameters(step_length=0.6), leg_length=0.705)


def test_builder_is_pure():
    params = GaitParameters(n_steps=2)
    a, b = build_gait(params), build_gait(params)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    np.testing.assert_array_equal(a.sole_positions, b.sole_positions)
    assert params == GaitParameters(n_steps=2)


def test_swing_starts_and_ends_at_rest():
    """The swing time law has zero velocity at lift-off and touch-down, and the gait's sole
    velocities are the finite differences of its sole positions."""
    from planner.gait import swing_profile
    for s in (0.0, 1.0):
        sigma, dsigma, zeta, dzeta = swing_profile(s)
        assert dsigma == 0.0 and dzeta == 0.0 and zeta == 0.0
        assert sigma == s
    assert swing_profile(0.5)[2] == pytest.approx(1.0)
    gait = build_gait(GaitParameters())
    dt = gait.dt
    fd = (gait.sole_positions[2:] - gait.sole_positions[:-2]) / (2 * dt)
    swing = ~gait.contacts[1:-1]
    np.testing.assert_allclose(fd[swing], gait.sole_velocities[1:-1][swing], atol=1e-2)
    assert np.all(gait.sole_velocities[gait.contacts] == 0.0)
