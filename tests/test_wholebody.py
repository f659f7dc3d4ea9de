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
    left = data.oMf[model.getFrameId(LEFT_SOLE)].translation
    right = data.oMf[model.getFrameId(RIGHT_SOLE)].translation
    # the walk starts where q0 stands the soles (as the planner builds a straight walk)
    return model, q0, build_gait(start=0.5 * (left + right), initial_width=abs(left[1] - right[1]))


def _centroidal_plan(model, q0, gait):
    """The first centroidal solve of the gait: the reference a whole-body solve tracks."""
    from planner.admm import _leg_length
    from planner.centroidal import CentroidalProblem
    data = model.createData()
    problem = CentroidalProblem(gait, pin.computeTotalMass(model), pin.centerOfMass(model, data, q0),
                                SOLE_HALF_SIZE, _leg_length(model, data, RIGHT_SOLE))
    return problem.solve_initial().consensus


@pytest.fixture(scope="module")
def walk_reference():
    model, q0, gait = _setup()
    return _centroidal_plan(model, q0, gait)


@pytest.fixture(scope="module")
def walk(walk_reference):
    """A cold whole-body solve tracking the centroidal plan with the ADMM penalties (ADMM's
    line 2), from the kinematic fit of its CoM."""
    model, q0, gait = _setup()
    problem = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0,
                               WholeBodySettings(sole_half_size=SOLE_HALF_SIZE))
    solution = problem.solve(walk_reference)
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
    r = problem.running_data(k).differential.costs.costs[name].residual.r
    np.testing.assert_allclose(r, sol.wrenches[k, side] - ref.wrenches[k, side], atol=1e-9)
    problem.set_reference(None)


def test_warm_resolve_is_cheaper_and_com_reference_pulls(walk, walk_reference):
    problem, cold = walk
    warm = problem.solve(walk_reference, warm_start=cold)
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
    problem.set_reference(walk_reference, ConsensusWeights())


def test_zero_weight_tracking_terms_are_off_and_come_back(walk):
    problem, sol = walk
    knot = problem._knots[90]
    problem.set_reference(None)
    assert not knot.costs.costs["com_track"].active and not knot.costs.costs["momentum_track"].active
    problem.set_reference(sol.consensus, ConsensusWeights())
    assert knot.costs.costs["com_track"].active and knot.costs.costs["momentum_track"].active
    # at its own consensus the tracking terms cost nothing: same total as with them off
    problem.problem.calc(sol.xs, sol.us)
    on = problem.running_data(90).cost
    problem.set_reference(None)
    problem.problem.calc(sol.xs, sol.us)
    off = problem.running_data(90).cost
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


def test_touchdowns_are_impacts_that_stop_both_soles(walk):
    """An impulse node at each touch-down: the velocity jumps (v⁻ → v), the soles in contact
    after it are at rest, and the impulse is recomputed from pinocchio's impulse dynamics."""
    problem, sol = walk
    model, data = problem.model, problem.model.createData()
    touchdowns = problem.gait.touchdown_knots()
    assert len(problem.impulse_index) == len({k for k, _ in touchdowns}) > 0
    for k, _ in touchdowns:
        q, v_minus, v_plus = sol.q[k], sol.v_pre_impact[k], sol.v[k]
        pin.forwardKinematics(model, data, q, v_plus)
        pin.updateFramePlacements(model, data)
        for side in (0, 1):
            if problem.gait.contacts[k, side]:
                twist = pin.getFrameVelocity(model, data, problem.sole_ids[side], pin.LOCAL_WORLD_ALIGNED)
                assert np.linalg.norm(twist.vector) < 1e-8
        # M (v⁺ − v⁻) = Σ J_iᵀ Λ_i (an impulse changes the momentum, not the configuration)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        rhs = np.zeros(model.nv)
        for side in (0, 1):
            if problem.gait.contacts[k, side]:
                J = pin.getFrameJacobian(model, data, problem.sole_ids[side], pin.LOCAL_WORLD_ALIGNED)
                rhs += J.T @ sol.impulses[k, side]
        np.testing.assert_allclose(M @ (v_plus - v_minus), rhs, atol=1e-6)
    # soft landing: the impulses are small (the sole arrives nearly at rest)
    assert np.abs(sol.impulses).max() < 0.1  # [N s]; m g dt = 11.4 N s


def test_stance_soles_are_held_on_their_footsteps(walk):
    """The contact placement reference is the footstep: with the Baumgarte position gain a
    stance sole stays within 0.5 mm of its footstep (recomputed with pinocchio)."""
    problem, sol = walk
    model, data = problem.model, problem.model.createData()
    worst = 0.0
    for k in range(problem.gait.n_knots + 1):
        pin.framesForwardKinematics(model, data, sol.q[k])
        for side in (0, 1):
            if problem.gait.contacts[k, side]:
                worst = max(worst, np.linalg.norm(data.oMf[problem.sole_ids[side]].translation
                                                  - problem.gait.sole_positions[k, side]))
    assert worst < 5e-4


class _CountIterations(crocoddyl.CallbackAbstract):
    """Counts FDDP's iterations (Crocoddyl calls a callback once at the end of each)."""

    def __init__(self):
        crocoddyl.CallbackAbstract.__init__(self)
        self.count = 0

    def __call__(self, solver):
        self.count += 1


def test_iteration_count_is_crocoddyls_callback_count(walk_reference):
    """``iterations`` counts FDDP's iterations: one per callback, whether the solve converged
    (Crocoddyl's ``iter`` is then the 0-based index of its last iteration) or stopped at its
    limit (``iter`` is then the limit); and the wrenches of every returned iterate, read from
    the solver's last rollout, are those of the iterate itself."""
    model, q0, gait = _setup()
    problem = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0,
                               WholeBodySettings(sole_half_size=SOLE_HALF_SIZE))
    counter = _CountIterations()
    problem.solver.setCallbacks([counter])
    for limit, warm in ((3, None), (100, "last"), (2, "last")):
        counter.count = 0
        if warm is None:
            problem.reset()
        solution = problem.solve(walk_reference, max_iterations=limit, require_convergence=False)
        assert solution.iterations == counter.count
        assert solution.iterations <= limit
        extracted = solution.wrenches.copy()
        problem.problem.calc(list(solution.xs), list(solution.us))
        for k in range(gait.n_knots):
            contacts = problem.running_data(k).differential.multibody.contacts.contacts
            for side, name in enumerate(problem._contact_names[k]):
                if name is not None:
                    np.testing.assert_array_equal(extracted[k, side], contacts[name].f.vector)
    assert solution.converged and solution.iterations >= 1


def test_wrenches_after_a_rejected_line_search_are_the_iterates(walk_reference):
    """When FDDP rejects every step length of its last iteration, the problem's datas hold the
    rejected trial rollout, not the returned iterate: the extracted wrenches must still be the
    iterate's own (a fresh ``calc`` of the returned ``xs``, ``us``). Every step is forced to be
    rejected with Armijo's threshold at 1 (the actual decrease must reach the predicted one)
    and an unreachable threshold for infeasible iterates."""
    model, q0, gait = _setup()
    problem = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0,
                               WholeBodySettings(sole_half_size=SOLE_HALF_SIZE))
    start = problem.solve(walk_reference, max_iterations=3, require_convergence=False)
    problem.solver.th_acceptStep = 1.0
    problem.solver.th_acceptNegStep = 1e12
    solution = problem.solve(walk_reference, max_iterations=1, require_convergence=False)
    assert problem.solver.stepLength == min(problem.solver.alphas)  # every length rejected
    np.testing.assert_array_equal(np.array(solution.xs), np.array(start.xs))  # iterate unmoved
    problem.problem.calc(list(solution.xs), list(solution.us))
    fresh = _data_wrenches(problem, gait)
    assert np.abs(fresh - solution.wrenches).max() == 0.0
    np.testing.assert_array_equal(solution.wrenches, start.wrenches)


def _data_wrenches(problem: WholeBodyProblem, gait) -> np.ndarray:
    """(N, 2, 6) contact wrenches held in the problem's running datas now."""
    out = np.zeros((gait.n_knots, 2, 6))
    for k in range(gait.n_knots):
        contacts = problem.running_data(k).differential.multibody.contacts.contacts
        for side, name in enumerate(problem._contact_names[k]):
            if name is not None:
                out[k, side] = contacts[name].f.vector
    return out
