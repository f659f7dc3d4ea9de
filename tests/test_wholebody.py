"""The whole-body OCP on the default HRP-2 walk (one cold solve shared by the module)."""

from __future__ import annotations

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from envs.robot import LEFT_SOLE, RIGHT_SOLE, SOLE_HALF_SIZE, half_sitting_configuration, \
    load_pinocchio_model
from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import build_gait
from planner.wholebody import WholeBodyProblem, WholeBodySettings


def _setup():
    model = load_pinocchio_model()
    q0 = half_sitting_configuration()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    start = 0.5 * (data.oMf[model.getFrameId(LEFT_SOLE)].translation
                   + data.oMf[model.getFrameId(RIGHT_SOLE)].translation)
    return model, q0, build_gait(start=start)


@pytest.fixture(scope="module")
def walk():
    model, q0, gait = _setup()
    problem = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0,
                               WholeBodySettings(sole_half_size=SOLE_HALF_SIZE))
    solution = problem.solve()
    return problem, solution


def test_cold_solve_converges_on_the_grid(walk):
    problem, sol = walk
    n = problem.gait.n_knots
    assert sol.converged
    assert sol.q.shape == (n + 1, problem.model.nq) and sol.v.shape == (n + 1, problem.model.nv)
    assert sol.tau.shape == (n, 12) and sol.wrenches.shape == (n, 2, 6)
    assert problem.dynamics_defects(sol) < 1e-6
    np.testing.assert_allclose(sol.q[0], problem.q0)
    # swinging soles carry no wrench
    swing = ~problem.gait.contacts[:-1]
    assert np.all(sol.wrenches[swing] == 0.0)


def test_swing_soles_land_on_footsteps_at_rest(walk):
    problem, sol = walk
    model, data = problem.model, problem.model.createData()
    events = problem.gait.touchdown_knots()
    assert len(events) == 3
    for j, (k, side) in enumerate(events):
        pin.forwardKinematics(model, data, sol.q[k], sol.v[k])
        pin.updateFramePlacements(model, data)
        fid = problem.sole_ids[side]
        step = problem.gait.footsteps[j + 1, side]
        assert np.linalg.norm(data.oMf[fid].translation - step) < 1e-3
        assert np.linalg.norm(data.oMf[fid].rotation - np.eye(3)) < 1e-2
        twist = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
        assert np.linalg.norm(twist) < 1e-2  # measured ~2e-4


def test_floating_base_rows_balance(walk):
    problem, sol = walk
    residual = problem.floating_base_residual(sol)
    assert residual.shape == (problem.gait.n_knots, 6)
    # measured ~6e-13 N; m g = 569 N
    assert np.abs(residual).max() < 1e-6


def test_stance_wrenches_in_cone(walk):
    problem, sol = walk
    cone = crocoddyl.WrenchCone(np.eye(3), problem.settings.friction_coefficient,
                                2 * np.array(SOLE_HALF_SIZE), 4, True)
    worst = 0.0
    for k in range(problem.gait.n_knots):
        for side in (0, 1):
            if problem.gait.contacts[k, side]:
                r = cone.A @ sol.wrenches[k, side]
                worst = max(worst, np.max(r - cone.ub), np.max(cone.lb - r))
                assert sol.wrenches[k, side, 2] > 0.0
    assert worst < 1e-2  # [N or N m]; measured ~4e-4


def test_consensus_is_recomputed_from_q_v(walk):
    problem, sol = walk
    model, data = problem.model, problem.model.createData()
    for k in (0, 40, 100, problem.gait.n_knots):
        np.testing.assert_allclose(sol.consensus.com[k], pin.centerOfMass(model, data, sol.q[k]),
                                   atol=1e-12)
        h = pin.computeCentroidalMomentum(model, data, sol.q[k], sol.v[k]).vector
        np.testing.assert_allclose(sol.consensus.momentum[k], h, atol=1e-10)
    assert sol.consensus.wrenches is sol.wrenches or np.array_equal(sol.consensus.wrenches, sol.wrenches)


def test_wrench_tracking_residual_is_lwa_wrench_minus_reference(walk):
    """ResidualModelContactForce in LOCAL_WORLD_ALIGNED: r = λ (world-aligned, at the sole) − ref."""
    problem, sol = walk
    ref = sol.consensus.copy()
    ref.wrenches[:] += np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
    problem.set_reference(ref)
    problem.problem.calc(sol.xs, sol.us)
    k = 90  # a single-support knot
    side = 0 if problem.gait.contacts[k, 0] else 1
    name = ("left", "right")[side] + "_wrench_track"
    r = problem.problem.runningDatas[k].differential.costs.costs[name].residual.r
    np.testing.assert_allclose(r, sol.wrenches[k, side] - ref.wrenches[k, side], atol=1e-9)
    problem.set_reference(None)


def test_warm_resolve_is_cheaper_and_com_reference_pulls(walk):
    problem, cold = walk
    warm = problem.solve(warm_start=cold)
    assert warm.iterations < cold.iterations
    # pull the CoM 3 cm down everywhere with a stiff ρ_c
    ref = cold.consensus.copy()
    ref.com[:, 2] -= 0.03
    weights = ConsensusWeights(com=1e4, momentum=0.0, wrench=0.0)
    pulled = problem.solve(ref, weights, warm_start=cold, max_iterations=30,
                           require_convergence=False)
    before = np.abs(cold.consensus.com[1:, 2] - ref.com[1:, 2]).mean()
    after = np.abs(pulled.consensus.com[1:, 2] - ref.com[1:, 2]).mean()
    assert after < 0.5 * before
    problem.set_reference(None, ConsensusWeights())


def test_zero_weight_tracking_terms_are_off_and_come_back(walk):
    problem, sol = walk
    knot = problem._knots[90]
    problem.set_reference(None)
    assert not knot.costs.costs["com_track"].active and not knot.costs.costs["momentum_track"].active
    problem.set_reference(sol.consensus, ConsensusWeights())
    assert knot.costs.costs["com_track"].active and knot.costs.costs["momentum_track"].active
    # at its own consensus the tracking terms cost nothing: same total as with them off
    problem.problem.calc(sol.xs, sol.us)
    on = problem.problem.runningDatas[90].cost
    problem.set_reference(None)
    problem.problem.calc(sol.xs, sol.us)
    off = problem.problem.runningDatas[90].cost
    assert on == pytest.approx(off, rel=1e-9, abs=1e-12)


def test_non_convergence_raises():
    model, q0, gait = _setup()
    problem = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0)
    with pytest.raises(PlanningError) as info:
        problem.solve(max_iterations=2)
    assert info.value.subproblem == "wholebody"
    partial = problem.solve(max_iterations=2, warm_start=None, require_convergence=False)
    assert not partial.converged and partial.iterations <= 2
    with pytest.raises(ValueError):
        problem.set_reference(Consensus.zeros(gait.n_knots - 1))


def test_smooth_cone_barrier_derivatives_and_limits():
    """The opt-in C² cone barrier: exact gradient/Hessian, ≈ ½ d² outside, ≈ 0 deep inside."""
    from planner.wholebody import _SmoothBarrier
    cone = crocoddyl.WrenchCone(np.eye(3), 0.7, 2 * np.array(SOLE_HALF_SIZE), 4, True)
    act = _SmoothBarrier(cone.lb, cone.ub, 1.0)
    data = act.createData()
    rng = np.random.default_rng(0)
    r = rng.normal(scale=3.0, size=17)
    act.calc(data, r)
    act.calcDiff(data, r)
    grad, hess = np.array(data.Ar), np.array(data.Arr)
    eps = 1e-6
    for i in range(17):
        e = np.zeros(17)
        e[i] = eps
        act.calc(data, r + e)
        up = data.a_value
        act.calcDiff(data, r + e)
        g_up = np.array(data.Ar)
        act.calc(data, r - e)
        down = data.a_value
        assert (up - down) / (2 * eps) == pytest.approx(grad[i], rel=1e-5, abs=1e-7)
        np.testing.assert_allclose((g_up - grad)[i] / eps, hess[i, i], rtol=1e-4, atol=1e-5)
    # a wrench well inside the cone costs ~0; a violation d costs ~½ d²
    inside = np.array([0.0, 0.0, 300.0, 0.0, 0.0, 0.0])
    act.calc(data, cone.A @ inside)
    assert data.a_value < 1e-12
    outside = inside.copy()
    outside[2] = -20.0
    act.calc(data, cone.A @ outside)
    quad = crocoddyl.ActivationModelQuadraticBarrier(crocoddyl.ActivationBounds(cone.lb, cone.ub))
    qd = quad.createData()
    quad.calc(qd, cone.A @ outside)
    assert data.a_value == pytest.approx(qd.a_value, rel=1e-2)
