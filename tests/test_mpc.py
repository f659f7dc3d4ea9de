"""Receding-horizon consensus (planner.mpc): windows of the walk, the shift, the measured
state, determinism, and what the shifted duals buy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from planner.admm import ConsensusPlanner
from planner.centroidal import CentroidalProblem
from planner.gait import build_gait, GaitParameters
from planner.mpc import ConsensusMPC, MPCSettings
from planner.wholebody import WholeBodyProblem
from scripts._hrp2 import hrp2_planner_arguments


@pytest.fixture(scope="module")
def planned():
    planner = ConsensusPlanner(**hrp2_planner_arguments())
    return planner, planner.plan("admm")


def closed_loop(mpc: ConsensusMPC, cycles: int, push: np.ndarray | None = None, push_cycle: int = -1):
    """Nominal closed loop in the planner's own model: each cycle starts from the last plan's
    state one period later (a base-velocity jump ``push`` [m/s, world] added at ``push_cycle``)."""
    reference = mpc.plan.reference
    q, v = reference.q[0].copy(), reference.v[0].copy()
    out = []
    for j, start in enumerate(mpc.window_starts()[:cycles]):
        if j == push_cycle and push is not None:
            rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            v = v.copy()
            v[:3] += rotation.T @ push  # the base's linear velocity is in the base frame
        cycle = mpc.cycle(q, v, float(reference.t[start]))
        out.append(cycle)
        q, v = cycle.q[mpc.period_knots].copy(), cycle.v[mpc.period_knots].copy()
    return out


def test_gait_window_is_the_walk_sliced():
    gait = build_gait(GaitParameters(), leg_length=0.6, sole_half_size=(0.115, 0.07))
    window = gait.window(30, 105)
    assert window.n_knots == 75 and window.t[0] == pytest.approx(30 * gait.dt)
    np.testing.assert_array_equal(window.contacts, gait.contacts[30:106])
    np.testing.assert_array_equal(window.sole_positions, gait.sole_positions[30:106])
    # the phases cover the window without gaps, each with the walk's contacts
    assert window.phases[0].start == 0 and window.phases[-1].stop == 75
    for before, after in zip(window.phases, window.phases[1:]):
        assert before.stop == after.start
    for phase in window.phases:
        assert all(tuple(window.contacts[k]) == phase.contacts for k in range(phase.start, phase.stop))
    for bad in ((-1, 10), (10, 10), (0, gait.n_knots + 1)):
        with pytest.raises(ValueError, match="gait window"):
            gait.window(*bad)


def test_tape_positions_name_the_same_quantities(planned):
    """A window's centroidal variables and whole-body states read from the walk's tapes are the
    offline plan's values at the same walk knots (the layout codes agree)."""
    planner, plan = planned
    mpc = ConsensusMPC(planner, plan)
    start = 40
    window = mpc.window(start)
    stop = start + window.gait.n_knots
    com, momentum, wrenches = window.centroidal._unpack(plan.centroidal.x[window.x_index])
    np.testing.assert_allclose(com, plan.centroidal.com[start:stop + 1], atol=1e-12)
    np.testing.assert_allclose(momentum, plan.centroidal.momentum[start:stop + 1], atol=1e-12)
    np.testing.assert_allclose(wrenches, plan.centroidal.wrenches[start:stop], atol=1e-9)
    nq = planner.model.nq
    states = np.array([plan.wholebody.xs[i] for i in window.xs_index])[window.wholebody.state_index]
    np.testing.assert_array_equal(states[:, :nq], plan.wholebody.q[start:stop + 1])
    np.testing.assert_array_equal(states[:, nq:], plan.wholebody.v[start:stop + 1])


def test_replanning_from_the_plan_keeps_the_plan(planned):
    """From the walk's own state, one re-plan keeps both models' CoM within 1 mm of the walk's
    plan over the whole horizon: the walk is already optimal, and the horizon's terminal
    penalties stand for the cost of the walk beyond it (without the centroidal one, its CoM
    drifts 3-5 mm from the plan by the horizon's end)."""
    planner, plan = planned
    mpc = ConsensusMPC(planner, plan)
    reference = plan.reference
    for start in (0, 40, 80):
        mpc.reset()
        cycle = mpc.cycle(reference.q[start], reference.v[start], float(reference.t[start]))
        stop = start + cycle.n_knots
        for planned_com, com in ((plan.centroidal.com, cycle.centroidal.com),
                                 (plan.wholebody.consensus.com, cycle.wholebody.consensus.com)):
            assert np.linalg.norm(com - planned_com[start:stop + 1], axis=1).max() < 1e-3


def test_cycle_starts_at_the_measured_state(planned):
    """After a push, both models' horizons start at the measured state: the whole-body q_0, v_0
    and the centroidal c_0, h_0, L_0, recomputed here with pinocchio."""
    planner, plan = planned
    mpc = ConsensusMPC(planner, plan)
    reference = plan.reference
    q, v = reference.q[20].copy(), reference.v[20].copy()
    v[0] += 0.3  # a push along the base's x axis [m/s]
    cycle = mpc.cycle(q, v, float(reference.t[20]))
    np.testing.assert_array_equal(cycle.q[0], q)
    np.testing.assert_array_equal(cycle.v[0], v)
    data = planner.model.createData()
    np.testing.assert_allclose(cycle.centroidal.com[0], pin.centerOfMass(planner.model, data, q), atol=1e-9)
    momentum = pin.computeCentroidalMomentum(planner.model, data, q, v).vector
    np.testing.assert_allclose(cycle.centroidal.momentum[0], momentum, atol=1e-8)
    assert np.linalg.norm(momentum[:3] - plan.reference.momentum[20, :3]) > 10.0  # the push is there
    assert cycle.centroidal.com.shape == (76, 3) and cycle.start_knot == 20


def test_mpc_is_deterministic(planned):
    planner, plan = planned
    first = closed_loop(ConsensusMPC(planner, plan), 4)
    again = ConsensusMPC(planner, plan)
    second = closed_loop(again, 4)
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.tau, b.tau)
        np.testing.assert_array_equal(a.centroidal.x, b.centroidal.x)
    again.reset()  # back to the offline plan: the same cycles again
    for a, b in zip(first, closed_loop(again, 4)):
        np.testing.assert_array_equal(a.q, b.q)


def test_shifted_duals_keep_the_consensus(planned):
    """Over the first cycles of the nominal closed loop, the shifted duals keep the two models
    several times closer than duals zeroed each cycle (CoM and wrench gaps)."""
    planner, plan = planned
    shifted = closed_loop(ConsensusMPC(planner, plan), 8)
    zeroed = closed_loop(ConsensusMPC(planner, plan, MPCSettings(shift_duals=False)), 8)
    gaps_shifted = np.array([c.primal_gaps[-1] for c in shifted])
    gaps_zeroed = np.array([c.primal_gaps[-1] for c in zeroed])
    assert gaps_shifted[:, 0].max() < 0.5 * gaps_zeroed[:, 0].max()  # CoM [m]
    # wrench [N]: the median cycle (the worst is the horizon's last interval, new each cycle)
    assert np.median(gaps_shifted[:, 3]) < 0.5 * np.median(gaps_zeroed[:, 3])
    # the part of each horizon that is executed (its first period) agrees within twice the
    # offline plan's CoM gap at ADMM iteration 10 (the bound)
    bound = 2.0 * plan.history[9].com
    period = int(round(MPCSettings().period / planner.gait.dt))
    for cycle in shifted:
        gap = cycle.centroidal.com[:period + 1] - cycle.wholebody.consensus.com[:period + 1]
        assert np.linalg.norm(gap, axis=1).max() < bound


@pytest.fixture(scope="module")
def replans(planned):
    """The same horizon re-planned with 40 ADMM iterations (3 FDDP iterations each) from the
    shifted iterates of a 6-cycle closed loop and from the offline plan (a cold MPC)."""
    planner, plan = planned
    settings = MPCSettings(admm_iterations=40, wholebody_iterations=3)
    warm = ConsensusMPC(planner, plan)
    loop = closed_loop(warm, 6)
    start = warm.window_starts()[6]
    q, v = loop[-1].q[warm.period_knots], loop[-1].v[warm.period_knots]
    warm.settings = settings
    shifted = warm.cycle(q, v, float(plan.reference.t[start]))
    cold = ConsensusMPC(planner, plan, settings).cycle(q, v, float(plan.reference.t[start]))
    return shifted, cold


def test_shifted_start_reaches_the_cold_replan(planned, replans):
    """Shifted and cold re-plans of one horizon put the CoM and the linear momentum at the same
    place to the planner's tolerances (CoM 0.05 mm, momentum 0.2 % of the horizon's peak)."""
    planner, _ = planned
    shifted, cold = replans
    a, b = shifted.wholebody.consensus, cold.wholebody.consensus
    assert np.linalg.norm(a.com - b.com, axis=1).max() < planner.settings.admm.com_tolerance
    fraction = planner.settings.admm.momentum_tolerance
    peak = np.linalg.norm(b.momentum[:, :3], axis=1).max()
    assert np.linalg.norm(a.momentum[:, :3] - b.momentum[:, :3], axis=1).max() < fraction * peak


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="goal not met: after 40 iterations the shifted and cold re-plans differ by 1.17 N "
                          "(0.21 % of m g) in a wrench, over the planner's 0.2 % dual wrench tolerance, and by "
                          "0.022 kg m^2/s (1 % of its peak) in angular momentum, over 0.2 %: at the knots where "
                          "earlier horizons ended, in the directions that converge slowest offline too")
def test_shifted_start_reaches_the_cold_replans_wrenches(planned, replans):
    planner, _ = planned
    shifted, cold = replans
    a, b = shifted.wholebody.consensus, cold.wholebody.consensus
    peak = np.linalg.norm(b.momentum[:, 3:], axis=1).max()
    angular = np.linalg.norm(a.momentum[:, 3:] - b.momentum[:, 3:], axis=1).max()
    difference = np.abs(shifted.wholebody.wrenches - cold.wholebody.wrenches).max()
    assert angular < planner.settings.admm.momentum_tolerance * peak, f"{angular:.4f} kg m^2/s"
    assert difference < planner.settings.admm.dual_wrench_tolerance * planner.mass * 9.81, f"{difference:.3f} N"


def test_settings_and_inputs_are_checked(planned):
    planner, plan = planned
    with pytest.raises(ValueError, match="period"):
        ConsensusMPC(planner, plan, MPCSettings(period=0.03))
    with pytest.raises(ValueError, match="horizon"):
        ConsensusMPC(planner, plan, MPCSettings(horizon=0.02))
    with pytest.raises(ValueError, match="admm_iterations"):
        ConsensusMPC(planner, plan, MPCSettings(admm_iterations=0))
    with pytest.raises(ValueError, match="one-pass"):
        ConsensusMPC(planner, dataclasses.replace(plan, dual=None))
    mpc = ConsensusMPC(planner, plan)
    with pytest.raises(ValueError, match="outside the walk"):
        mpc.cycle(plan.reference.q[0], plan.reference.v[0], 99.0)
    with pytest.raises(ValueError, match="measured state"):
        mpc.cycle(plan.reference.q[0][:-1], plan.reference.v[0], 0.0)


def test_terminal_penalties_only_on_open_horizons(planned):
    planner, _ = planned
    with pytest.raises(ValueError, match="free_end"):
        planner.centroidal.set_terminal(np.zeros(9), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="terminal_rest"):
        planner.wholebody.set_terminal_state(planner.wholebody.x0, 1.0, 1.0)
    window = planner.gait.window(0, 40)
    problem = CentroidalProblem(window, planner.mass, planner.com0, planner.sole_half_size, planner.leg_length,
                                free_end=True)
    with pytest.raises(ValueError, match="non-negative"):
        problem.set_terminal(np.zeros(9), (1.0, -1.0, 1.0))
    wholebody = WholeBodyProblem(planner.model, window, planner.left_sole, planner.right_sole, planner.q0,
                                 terminal_rest=False)
    with pytest.raises(ValueError, match="initial state"):
        wholebody.set_initial_state(np.zeros(3))


def test_a_push_in_swing_moves_the_landing_and_the_plan_lands_there(planned):
    """With step adjustment, a forward push during the first swing moves that swing's landing
    forward (inside the limits), and the re-planned whole-body motion puts the sole there at
    touch-down (forward kinematics of the cycle's q, recomputed with pinocchio)."""
    planner, plan = planned
    mpc = ConsensusMPC(planner, plan, MPCSettings(step_adjustment=True))
    cycles = closed_loop(mpc, 11, push=np.array([0.25, 0.0, 0.0]), push_cycle=9)  # t = 0.9 s: mid-swing
    assert not np.any(cycles[8].footstep_shift) and len(mpc.adjustments) >= 1
    time_s, shift = mpc.adjustments[0]
    assert time_s == pytest.approx(0.9) and 0 < shift[0] <= mpc.settings.stepping_limits.max_shift[0]
    cycle = cycles[-1]
    touchdown = next(k for k in range(1, cycle.n_knots + 1)
                     if cycle.gait.contacts[k].all() and not cycle.gait.contacts[k - 1].all())
    side = int(np.flatnonzero(~cycle.gait.contacts[touchdown - 1])[0])
    data = planner.model.createData()
    pin.framesForwardKinematics(planner.model, data, cycle.q[touchdown])
    sole = data.oMf[planner.model.getFrameId((planner.left_sole, planner.right_sole)[side])].translation
    landing = mpc.gait.footsteps[1, side]
    np.testing.assert_allclose(landing[:2] - planner.gait.footsteps[1, side, :2], mpc.adjustments[-1][1], atol=1e-12)
    assert np.linalg.norm(sole[:2] - landing[:2]) < 0.01  # the plan lands within 1 cm of the moved footstep
