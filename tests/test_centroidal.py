"""The centroidal OCP: dynamics, contact polytope, boundary conditions, ADMM re-solves."""

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.centroidal import GRAVITY, CentroidalProblem, CentroidalSettings
from planner.consensus import Consensus
from planner.errors import PlanningError
from planner.gait import GaitParameters, build_gait

MASS = 58.0


@pytest.fixture(scope="module")
def hrp2():
    model = robot.load_pinocchio_model()
    data = model.createData()
    com0 = pin.centerOfMass(model, data, robot.half_sitting_configuration()).copy()
    return {"mass": pin.computeTotalMass(model), "com0": com0, "leg_length": robot.leg_length(model)}


@pytest.fixture(scope="module")
def problem(hrp2):
    return CentroidalProblem(build_gait(), hrp2["mass"], hrp2["com0"], robot.SOLE_HALF_SIZE,
                             hrp2["leg_length"])


@pytest.fixture(scope="module")
def initial(problem):
    return problem.solve_initial()


def numpy_defects(gait, sol, mass):
    """The semi-implicit Euler centroidal dynamics, written out once more."""
    worst = 0.0
    for k in range(gait.n_knots):
        f = sol.wrenches[k, :, :3]
        tau = sol.wrenches[k, :, 3:]
        c, h, L = sol.com[k], sol.momentum[k, :3], sol.momentum[k, 3:]
        h1 = h + gait.dt * (f[0] + f[1] + mass * GRAVITY)
        c1 = c + gait.dt * h1 / mass
        L1 = L + gait.dt * sum(np.cross(gait.sole_positions[k, i] - c, f[i]) + tau[i] for i in range(2))
        worst = max(worst, np.abs(h1 - sol.momentum[k + 1, :3]).max(),
                    np.abs(c1 - sol.com[k + 1]).max(), np.abs(L1 - sol.momentum[k + 1, 3:]).max())
    return worst


def test_initial_solve_is_dynamically_consistent(problem, initial, hrp2):
    gait = problem.gait
    n = gait.n_knots
    assert initial.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert initial.com.shape == (n + 1, 3) and initial.momentum.shape == (n + 1, 6)
    assert initial.wrenches.shape == (n, 2, 6)
    assert numpy_defects(gait, initial, hrp2["mass"]) < 1e-6
    assert problem.dynamics_defects(initial) < 1e-6
    # starts at rest at com0, ends at rest over the final support
    np.testing.assert_allclose(initial.com[0], hrp2["com0"], atol=1e-9)
    np.testing.assert_allclose(initial.momentum[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(initial.momentum[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(initial.com[-1, :2], gait.footsteps[-1].mean(axis=0)[:2], atol=1e-9)
    # walks forward at a sensible height
    assert initial.com[-1, 0] - initial.com[0, 0] > 0.35
    # with L regularised to ~0 the CoM first eases back (5.4 mm measured) while it shifts
    # over the stance foot, then only moves forward
    assert initial.com[:, 0].min() > initial.com[0, 0] - 1e-2
    turn = int(np.argmin(initial.com[:, 0]))
    assert turn < 30 and np.all(np.diff(initial.com[turn:, 0]) > -1e-6)
    assert np.abs(initial.momentum[:, 3:]).max() < 5.0  # [kg m²/s]: regularised (IV-E)
    assert 0.60 < initial.com[:, 2].min() and initial.com[:, 2].max() < 0.75
    assert np.isfinite(initial.cost) and initial.iterations > 0 and initial.solve_time > 0


def test_initial_wrenches_are_in_the_contact_polytope(problem, initial):
    gait = problem.gait
    hx, hy = robot.SOLE_HALF_SIZE
    cone = crocoddyl.WrenchCone(np.eye(3), 0.7, np.array([2 * hx, 2 * hy]), 4, True)
    A, lb, ub = np.array(cone.A), np.array(cone.lb), np.array(cone.ub)
    for k in range(gait.n_knots):
        for i in range(2):
            w = initial.wrenches[k, i]
            if not gait.contacts[k, i]:
                assert np.all(w == 0.0)
                continue
            Aw = A @ w
            assert np.all(Aw >= lb - 1e-6) and np.all(Aw <= ub + 1e-6)
            fz = w[2]
            assert fz >= -1e-9
            if fz > 1.0:
                cop = np.array([-w[4] / fz, w[3] / fz])
                assert abs(cop[0]) <= hx + 1e-6 and abs(cop[1]) <= hy + 1e-6
    # the stance soles carry the robot's weight on average
    mean_fz = initial.wrenches[:, :, 2].sum(axis=1).mean()
    assert mean_fz == pytest.approx(MASS * 9.81, rel=0.05)


def test_warm_resolve_on_its_own_consensus_reproduces_it(problem, initial):
    reference = initial.consensus
    assert isinstance(reference, Consensus)
    warm = problem.solve(reference, warm_start=initial, own_objective=0.0)
    assert np.abs(warm.com - initial.com).max() < 1e-5
    assert np.abs(warm.momentum - initial.momentum).max() < 1e-3
    assert np.abs(warm.wrenches - initial.wrenches).max() < 1e-1
    # the penalty left is that of the interior point's distance to the active normal-force
    # ceilings (weakly active, with a multiplier of the order of ρ_λ: IPOPT stops ~0.05 N
    # inside them, and the force-rate cost spreads that to the neighbouring knots): below
    # the penalty of the 0.1 N wrench tolerance above at every ceiling knot
    ceiling_knots = len(problem.normal_force_ceiling)
    assert warm.cost < 0.5 * problem.dt * problem.weights.wrench * 0.1 ** 2 * ceiling_knots
    problem.reset()
    cold = problem.solve(reference, own_objective=0.0)  # no previous solution: cold, from the reference
    assert np.abs(cold.com - initial.com).max() < 1e-5
    # the cold start (primal guess packed from the reference, zero multipliers) goes through the
    # same IPOPT instance as warm starts: from its own optimum it is as cheap as a warm start
    # (2-4 IPOPT iterations: the weakly active normal-force ceilings cost up to 2 of them)
    assert cold.iterations <= 4 and warm.iterations <= 4
    again = problem.solve(reference, own_objective=0.0)  # reuses the last solution
    assert again.iterations <= 2


def test_perturbed_reference_pulls_the_solution(problem, initial):
    reference = initial.consensus
    reference.com[:, 2] += 0.02
    sol = problem.solve(reference, warm_start=initial, own_objective=0.0)
    assert problem.dynamics_defects(sol) < 1e-6
    before = np.linalg.norm(initial.com - reference.com)
    after = np.linalg.norm(sol.com - reference.com)
    # the paper's ρ make a CoM offset cheap next to the wrench change it needs: a partial pull
    assert after < 0.95 * before
    assert sol.com[1:, 2].mean() > initial.com[1:, 2].mean() + 1e-3
    # and the augmented-Lagrangian cost is below that of the unperturbed solution
    dt, w = problem.dt, problem.weights
    r = initial.consensus - reference
    old = dt / 2 * (w.com * np.sum(r.com ** 2) + w.momentum * np.sum(r.momentum ** 2)
                    + w.wrench * np.sum(r.wrenches ** 2))
    assert sol.cost < old


def test_fixed_angular_momentum_is_returned_exactly(problem, initial):
    gait = problem.gait
    s = np.sin(np.pi * gait.t / gait.duration)[:, None]
    fixed = 0.5 * initial.momentum[:, 3:] + s * np.array([0.3, -0.5, 0.1])
    reference = initial.consensus
    reference.momentum[:, 3:] = fixed
    sol = problem.solve(reference, fixed_angular_momentum=fixed, warm_start=initial)
    np.testing.assert_array_equal(sol.momentum[:, 3:], fixed)
    assert problem.dynamics_defects(sol) < 1e-6
    # the angular part of the momentum residual vanishes
    assert np.abs((sol.consensus - reference).momentum[:, 3:]).max() == 0.0


def test_invalid_inputs_raise(problem, initial, hrp2):
    gait = problem.gait
    with pytest.raises(ValueError, match="mass"):
        CentroidalProblem(gait, 0.0, hrp2["com0"], robot.SOLE_HALF_SIZE, hrp2["leg_length"])
    with pytest.raises(ValueError, match="com0"):
        CentroidalProblem(gait, MASS, np.zeros(2), robot.SOLE_HALF_SIZE, hrp2["leg_length"])
    with pytest.raises(ValueError, match="leg_length"):
        CentroidalProblem(gait, MASS, hrp2["com0"], robot.SOLE_HALF_SIZE, -1.0)
    bad = initial.consensus
    bad.com[3, 1] = np.nan
    with pytest.raises(ValueError, match="reference.com"):
        problem.solve(bad)
    with pytest.raises(ValueError, match="intervals"):
        problem.solve(Consensus.zeros(gait.n_knots - 1))
    with pytest.raises(ValueError, match="fixed_angular_momentum"):
        problem.solve(initial.consensus, fixed_angular_momentum=np.zeros((gait.n_knots, 3)))


def test_failed_solve_raises_planning_error(hrp2):
    gait = build_gait(GaitParameters(n_steps=1, dt=0.05))
    small = CentroidalProblem(gait, hrp2["mass"], hrp2["com0"], robot.SOLE_HALF_SIZE,
                              hrp2["leg_length"], CentroidalSettings(max_iterations=1))
    with pytest.raises(PlanningError, match="centroidal solve failed") as info:
        small.solve_initial()
    assert info.value.subproblem == "centroidal"
    assert "Maximum_Iterations_Exceeded" in str(info.value)  # IPOPT's status, named


def test_span_form_generators_lie_in_the_face_form_cone(problem):
    # the optional span form (settings.cone_form="span") uses G β, β ≥ 0: every edge of it
    # satisfies the face form A g ≤ 0 (the lower bounds, 0 for f_z, hold too)
    A, lb, ub = problem.cone_A, problem.cone_lb, problem.cone_ub
    Ag = A @ problem.G
    assert problem.G.shape == (6, 16)
    assert np.all(Ag <= ub[:, None] + 1e-12) and np.all(Ag >= lb[:, None] - 1e-12)


def test_mixed_form_splits_the_face_rows_into_bounds_and_rows(problem):
    # the default cone_form="mixed": y = T w, T six independent rows of A (variable bounds),
    # the other rows stay inequality rows; together they are exactly the finite rows of A
    A, lb, ub = problem.cone_A, problem.cone_lb, problem.cone_ub
    finite = [r for r in range(A.shape[0]) if np.isfinite(lb[r]) or np.isfinite(ub[r])]
    assert problem.settings.cone_form == "mixed"
    assert sorted(problem._T_rows + problem._R_rows) == finite and len(problem._T_rows) == 6
    np.testing.assert_allclose(problem._T, A[problem._T_rows])
    assert np.linalg.cond(problem._T) < 1e3
    w = np.random.default_rng(0).normal(size=6)
    np.testing.assert_allclose(problem._unpack(problem._pack_x(
        np.zeros((problem.n + 1, 3)), np.zeros((problem.n + 1, 6)),
        np.broadcast_to(w, (problem.n, 2, 6))))[2][problem.stance[0]], w, atol=1e-12)


def test_normal_force_ceilings_at_lift_offs_and_touch_downs(problem, initial, hrp2):
    """f_z ≤ ε m g on a sole's last stance interval before each lift-off and its first after
    each touch-down, and the force-rate cost spreads each transfer over the double support."""
    gait, weight = problem.gait, hrp2["mass"] * 9.81
    eps = problem.settings.switch_force_fraction
    expected = {(k, side) for k, side in gait.touchdown_knots() if k < gait.n_knots}
    for k in range(gait.n_knots):
        for side in (0, 1):
            if gait.contacts[k, side] and not gait.contacts[k + 1, side]:
                expected.add((k, side))
    assert set(problem.normal_force_ceiling) == expected and len(expected) == 6
    for key in expected:
        assert problem.normal_force_ceiling[key] == pytest.approx(eps * weight)
        assert initial.wrenches[key][2] <= eps * weight + 1e-6
    # the largest change of a sole's normal force between intervals (a swinging sole's is 0)
    # is a fraction of the weight, not the whole of its share in one knot
    fz = initial.wrenches[:, :, 2]
    assert np.abs(np.diff(fz, axis=0)).max() < 0.25 * weight


def _numpy_objective(problem, com, momentum, wrenches, s_init, rho, reference, with_penalty):
    """The objective of the module docstring ("Costs"), written out once more knot by knot."""
    s, dt, m, gait = problem.settings, problem.dt, problem.mass, problem.gait
    z_lo, z_hi = problem.z_band
    r_lo2, r_hi2 = problem.reach[0] ** 2, problem.reach[1] ** 2

    def beta(value):
        delta = s.barrier_delta
        return -np.log(value) if value >= delta else 0.5 * (((value - 2 * delta) / delta) ** 2 - 1) - np.log(delta)

    own = 0.0
    for k in range(problem.n + 1):
        c = com[k]
        bar = beta((c[2] - z_lo) / (z_hi - z_lo)) + beta((z_hi - c[2]) / (z_hi - z_lo))
        for i in range(2):
            if gait.contacts[k, i]:
                d2 = float(np.sum((c - gait.sole_positions[k, i]) ** 2))
                bar += beta((r_hi2 - d2) / (r_hi2 - r_lo2)) + beta((d2 - r_lo2) / (r_hi2 - r_lo2))
        own += dt * (s.com_velocity_weight * np.sum((momentum[k, :3] / m) ** 2)
                     + s.com_height_weight * (c[2] - problem.com0[2]) ** 2
                     + s.angular_momentum_weight * np.sum(momentum[k, 3:] ** 2) + s.barrier_weight * bar)
    for k in range(problem.n):
        for i in range(2):
            if gait.contacts[k, i]:
                own += dt * (s.force_weight * np.sum(wrenches[k, i, :3] ** 2)
                             + s.torque_weight * np.sum(wrenches[k, i, 3:] ** 2))
    for k in range(problem.n - 1):
        for i in range(2):
            rate = (wrenches[k + 1, i] - wrenches[k, i]) / dt
            own += dt * (s.force_rate_weight * np.sum(rate[:3] ** 2) + s.torque_rate_weight * np.sum(rate[3:] ** 2))
    penalty = 0.0
    if with_penalty:
        penalty = dt / 2 * (rho[0] * np.sum((com - reference.com) ** 2)
                            + rho[1] * np.sum((momentum - reference.momentum) ** 2))
        # every sole, a swinging one's wrench being 0 (the NLP leaves that constant out of
        # its graph and adds it to the cost it reports)
        penalty += dt / 2 * rho[2] * np.sum((wrenches - reference.wrenches) ** 2)
    return s_init * own + penalty


@pytest.mark.parametrize("form", ["mixed", "face", "span"])
def test_nlp_is_the_documented_problem(hrp2, form):
    """The NLP's objective and constraints, evaluated at random points of a turning walk (rotated
    soles) and random references, equal the module docstring's objective and the Euler
    dynamics written out in numpy, in every cone form; and its constraint rows are the dynamics
    defects then K's rows."""
    import casadi as ca

    gait = build_gait(GaitParameters(n_steps=2, turn=10.0))
    problem = CentroidalProblem(gait, hrp2["mass"], hrp2["com0"], robot.SOLE_HALF_SIZE, hrp2["leg_length"],
                                CentroidalSettings(cone_form=form, torque_rate_weight=1e-7))
    nlp = problem._nlp
    evaluate = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    rng = np.random.default_rng(3)
    n = problem.n
    for trial in range(3):
        x = problem._x_guess + rng.normal(scale=(0.02 if trial else 0.3), size=problem.nx)
        com, momentum, wrenches = problem._unpack(x)
        reference = Consensus(com + rng.normal(scale=0.01, size=com.shape),
                              momentum + rng.normal(size=momentum.shape),
                              wrenches + rng.normal(scale=10.0, size=wrenches.shape))
        remainder = rng.normal(scale=1e-3, size=(n, 9))
        for s_init, with_reference in ((1.0, False), (0.01, True)):
            p, const = problem._pack_reference(reference if with_reference else None, s_init, remainder)
            f, g = (np.array(v).ravel() for v in evaluate(x, p))
            rho = (problem.weights.com, problem.weights.momentum, problem.weights.wrench)
            expected = _numpy_objective(problem, com, momentum, wrenches, s_init, rho, reference, with_reference)
            assert f[0] + const == pytest.approx(expected, rel=1e-10)
            # the dynamics rows: the defects of the Euler step of eq. (2) minus the remainder
            phi = Consensus(com, momentum, wrenches)
            defects = problem.discretisation_remainder(phi) - remainder
            np.testing.assert_allclose(g[:9 * n].reshape(n, 9), defects, atol=1e-10)
    assert g.size == problem.lbg.size
