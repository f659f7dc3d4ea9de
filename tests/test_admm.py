"""The ADMM consensus planner (Algorithm 1): convergence, consistency, baselines, failures."""

from __future__ import annotations

import dataclasses

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.admm import (ADMMSettings, ConsensusPlanner, PlannerSettings, balance_penalties, consensus_gaps,
                          gap_tolerances, paper_objective, residuals, tolerances)
from planner.audit import audit
from planner.centroidal import CentroidalSettings
from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError
from planner.gait import GaitParameters
from planner.reference import WalkingReference
from planner.wholebody import WholeBodySettings
from scripts._hrp2 import hrp2_planner_arguments

ITERATION_KEYS = {"primal", "dual", "com", "linear_momentum", "angular_momentum", "force",
                  "time_centroidal", "time_wholebody"}


def make_planner(gait=GaitParameters(), settings=PlannerSettings()) -> ConsensusPlanner:
    return ConsensusPlanner(**hrp2_planner_arguments(), gait=gait, settings=settings)


@pytest.fixture(scope="module")
def planner():
    return make_planner()


@pytest.fixture(scope="module")
def admm(planner):
    return planner.plan("admm")


@pytest.fixture(scope="module")
def admm_20(planner):
    """Twenty ADMM iterations of the default walk, with no stopping test."""
    settings = PlannerSettings(admm=ADMMSettings(stopping_test="none"))
    return ConsensusPlanner(**hrp2_planner_arguments(), settings=settings).plan("admm", max_iterations=20)


def test_residual_falls_fast_then_keeps_falling(admm_20):
    primal = np.array([h.primal for h in admm_20.history])
    assert len(primal) == 20
    # "decrease rapidly over the first three iterations and more slowly after" (section V-B)
    assert primal[0] / primal[3] >= 5.0
    assert np.all(np.diff(primal) < 0.0), primal
    # no floor: with the discretisation correction the residual keeps falling (measured 1/920
    # of iteration 1's at iteration 20; 1/140 without the correction, where it flattens)
    assert primal[19] < primal[0] / 500


def test_discretisation_correction_removes_the_floor(planner, admm, admm_20):
    """Without the correction the residual flattens at the integrators' mismatch."""
    plain = ConsensusPlanner(**hrp2_planner_arguments(), settings=PlannerSettings(
        admm=ADMMSettings(discretisation_correction=False, stopping_test="none")))
    remainder = plain.centroidal.discretisation_remainder(admm.wholebody.consensus)
    assert np.abs(remainder[:, :3]).max() > 1e-3  # [kg m/s] per interval: a real mismatch
    result = plain.plan("admm", max_iterations=20)
    assert result.history[-1].primal > 3 * admm_20.history[19].primal
    # and the corrected centroidal plan satisfies its Euler dynamics plus that remainder
    final = planner.centroidal.discretisation_remainder(admm.centroidal.consensus)
    np.testing.assert_allclose(final, planner.centroidal.discretisation_remainder(
        admm.consensus_history[-2][1]), atol=1e-6)


def test_final_consensus_is_tight(admm):
    residual = admm.centroidal.consensus - admm.wholebody.consensus
    com_gap = np.linalg.norm(residual.com, axis=1).max()
    assert com_gap < 5e-3
    momentum = admm.reference.momentum
    linear_gap = np.linalg.norm(residual.momentum[:, :3], axis=1).max()
    angular_gap = np.linalg.norm(residual.momentum[:, 3:], axis=1).max()
    assert linear_gap < 0.05 * np.linalg.norm(momentum[:, :3], axis=1).max()
    assert angular_gap < 0.05 * np.linalg.norm(momentum[:, 3:], axis=1).max()
    # the record agrees with the solutions
    assert admm.history[-1].com == pytest.approx(com_gap)


def test_meta_records_every_iteration(admm):
    iterations = admm.reference.meta["iterations"]
    assert len(iterations) == len(admm.history)
    for record in iterations:
        assert ITERATION_KEYS <= set(record)
        assert record["time_centroidal"] > 0 and record["time_wholebody"] > 0
    assert admm.reference.meta["robot"]["sha256"] == robot.robot_sha256()


def test_saved_plan_is_dynamically_consistent(admm, tmp_path):
    reference = WalkingReference.load(admm.reference.save(tmp_path / "walk.npz"),
                                      robot_sha256=robot.robot_sha256())
    model = robot.load_pinocchio_model()
    data = model.createData()
    for k in range(reference.n_knots + 1):
        q, v = reference.q[k], reference.v[k]
        np.testing.assert_allclose(pin.centerOfMass(model, data, q), reference.com[k], atol=1e-9)
        np.testing.assert_allclose(pin.computeCentroidalMomentum(model, data, q, v).vector,
                                   reference.momentum[k], atol=1e-9)
    cone = crocoddyl.WrenchCone(np.eye(3), WholeBodySettings().friction_coefficient,
                                2 * np.array(robot.SOLE_HALF_SIZE), 4, True)
    hx, hy = robot.SOLE_HALF_SIZE
    for wrenches, tolerance in ((reference.centroidal_wrenches, 1e-6), (reference.wrenches, 1e-2)):
        for k in range(reference.n_knots):
            for side in range(2):
                w = wrenches[k, side]
                if not reference.contacts[k, side]:
                    assert np.all(w == 0.0)
                    continue
                Aw = cone.A @ w
                scale = max(w[2], 1.0)
                assert np.all(Aw >= cone.lb - tolerance * scale)
                assert np.all(Aw <= cone.ub + tolerance * scale)
                assert w[2] > 0
                cop = np.array([-w[4] / w[2], w[3] / w[2]])
                assert abs(cop[0]) <= hx * (1 + tolerance) and abs(cop[1]) <= hy * (1 + tolerance)


def test_centroidal_step_tracks_the_whole_body_angular_momentum(monkeypatch):
    """Section IV-E: L in the centroidal step is the AM part of Φ_l − Φ_d, so the angular part
    of the momentum residual to its target is zero after that step."""
    planner = make_planner()
    seen = []
    solve = planner.centroidal.solve

    def spy(reference, fixed_angular_momentum=None, **kwargs):
        solution = solve(reference, fixed_angular_momentum=fixed_angular_momentum, **kwargs)
        seen.append((reference, fixed_angular_momentum, solution))
        return solution

    monkeypatch.setattr(planner.centroidal, "solve", spy)
    planner.plan("admm", max_iterations=3)
    assert len(seen) == 2
    for target, fixed, solution in seen:
        np.testing.assert_array_equal(fixed, target.momentum[:, 3:])
        np.testing.assert_array_equal(solution.momentum[:, 3:], target.momentum[:, 3:])


def test_admm_beats_both_baselines(planner, admm):
    final = {"admm": admm.history[-1].primal}
    for method in ("hierarchical", "feedback"):
        result = planner.plan(method)
        final[method] = result.history[-1].primal
        assert result.reference.meta["method"] == method
    assert final["admm"] < final["hierarchical"], final
    assert final["admm"] < final["feedback"], final


def test_planning_is_deterministic(planner, admm):
    again = planner.plan("admm")
    fresh = make_planner().plan("admm")
    for other in (again, fresh):
        for key in ("q", "v", "tau", "wrenches", "centroidal_com", "centroidal_momentum",
                    "centroidal_wrenches"):
            np.testing.assert_allclose(getattr(other.reference, key), getattr(admm.reference, key),
                                       rtol=0, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("gait", [
    GaitParameters(n_steps=4, step_length=0.30),
    GaitParameters(step_length=0.50, single_support=0.6, double_support=0.1),
], ids=["4x0.30m", "3x0.50m-fast"])
def test_admm_beats_baselines_on_other_walks(gait):
    planner = make_planner(gait)
    admm = planner.plan("admm")
    primal = [h.primal for h in admm.history]
    assert primal[-1] < primal[0]
    for method in ("hierarchical", "feedback"):
        assert admm.history[-1].primal < planner.plan(method).history[-1].primal


def test_unknown_method_and_bad_iterations(planner):
    with pytest.raises(ValueError, match="method"):
        planner.plan("gradient")
    with pytest.raises(ValueError, match="max_iterations"):
        planner.plan("admm", max_iterations=0)


def test_bad_sole_frame_is_refused():
    with pytest.raises(ValueError, match="no sole frame"):
        ConsensusPlanner(robot.load_pinocchio_model(), "LEFT_FOOT", robot.RIGHT_SOLE,
                         robot.half_sitting_configuration(), sole_half_size=robot.SOLE_HALF_SIZE)


def test_sole_size_is_the_planners_argument_only():
    """The soles' size has one source: the planner's argument (no default), which both
    problems' cones and the reference's meta use."""
    arguments = hrp2_planner_arguments()
    del arguments["sole_half_size"]
    with pytest.raises(TypeError, match="sole_half_size"):
        ConsensusPlanner(**arguments)
    with pytest.raises(ValueError, match="sole_half_size"):
        ConsensusPlanner(**arguments, sole_half_size=(0.1, -0.05))
    planner = ConsensusPlanner(**arguments, sole_half_size=(0.1, 0.05))
    assert planner.wholebody.settings.sole_half_size == (0.1, 0.05)
    assert planner.centroidal.sole_half_size == (0.1, 0.05)
    # the centroidal cone's CoP rows are those of a 0.2 x 0.1 m sole: |τ_x| ≤ 0.05 f_z
    w = np.array([0.0, 0.0, 100.0, 5.0, 0.0, 0.0])  # CoP 5 cm sideways: on the edge
    A, ub = planner.centroidal.cone_A, planner.centroidal.cone_ub
    assert np.max(A @ w - ub) == pytest.approx(0.0, abs=1e-9)


def test_subproblem_failure_names_subproblem_and_iteration():
    settings = PlannerSettings(centroidal=CentroidalSettings(max_iterations=1))
    with pytest.raises(PlanningError) as info:
        make_planner(settings=settings).plan("admm", max_iterations=2)
    assert info.value.subproblem == "centroidal"
    assert info.value.iteration == 1
    assert "centroidal" in str(info.value)


def test_failure_in_the_loop_carries_the_history(monkeypatch):
    planner = make_planner()
    calls = {"n": 0}
    solve = planner.wholebody.solve

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise PlanningError("whole-body solve did not converge: injected", subproblem="wholebody")
        return solve(*args, **kwargs)

    monkeypatch.setattr(planner.wholebody, "solve", failing)
    with pytest.raises(PlanningError) as info:
        planner.plan("admm", max_iterations=4)
    assert info.value.subproblem == "wholebody"
    assert info.value.iteration == 3
    assert [h["iteration"] for h in info.value.history] == [1, 2]


def test_plan_script_writes_nothing_on_failure(tmp_path, monkeypatch):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("plan_script", Path(__file__).parents[1] / "scripts" / "plan.py")
    plan_script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(plan_script)
    failing = PlannerSettings(wholebody=dataclasses.replace(WholeBodySettings(), max_iterations=1))
    from envs.robots import Robot  # the robot's settings, with the flags' ADMM ones: FDDP fails

    def failing_settings(self, admm=None, **others):
        return dataclasses.replace(failing, admm=dataclasses.replace(failing.admm, **(admm or {})))
    monkeypatch.setattr(Robot, "planner_settings", failing_settings)
    out = tmp_path / "walk.npz"
    assert plan_script.main(["--out", str(out), "--max-admm-iterations", "2"]) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
    # and a bad parameter is a clear error, before any solve
    assert plan_script.main(["--out", str(out), "--dt", "0.03"]) == 2
    assert not out.exists()


def test_boyd_stopping_test_stops_the_loop_and_says_why():
    """With loose tolerances the loop stops early, at the first iteration whose residuals are
    both under their recorded thresholds; the reference says why it stopped."""
    settings = PlannerSettings(admm=ADMMSettings(stopping_test="boyd", absolute_tolerance=1e-3,
                                                 relative_tolerance=1e-2))
    result = make_planner(settings=settings).plan("admm")
    last = result.history[-1]
    assert len(result.history) < settings.admm.max_iterations
    assert last.primal <= last.primal_tolerance and last.dual <= last.dual_tolerance
    for record in result.history[1:-1]:
        assert record.primal > record.primal_tolerance or record.dual > record.dual_tolerance
    assert result.reference.meta["stop_reason"].startswith(f"converged: Boyd's test met at iteration {last.iteration}")


def test_physical_stopping_test_stops_at_the_first_iteration_under_every_tolerance(planner, admm):
    """The default test: the loop stops at the first iteration whose primal and dual gaps, each
    recomputed here from the consensus history in its own unit, are all under the tolerances of
    ``ADMMSettings`` (the momentum ones 0.2 % of the walk's peaks, the dual wrench one 0.2 % of
    m g); every earlier iteration has a gap over its tolerance; the reference says why it
    stopped, within 20 iterations."""
    settings = ADMMSettings()
    weight = planner.mass * 9.81
    history = admm.consensus_history
    met = []
    for k in range(1, len(history)):
        (phi_c, phi_l), (_, previous) = history[k], history[k - 1]
        record = admm.history[k]
        primal = np.array([np.linalg.norm(phi_c.com - phi_l.com, axis=1).max(),
                           np.linalg.norm(phi_c.momentum[:, :3] - phi_l.momentum[:, :3], axis=1).max(),
                           np.linalg.norm(phi_c.momentum[:, 3:] - phi_l.momentum[:, 3:], axis=1).max(),
                           np.abs(phi_c.wrenches - phi_l.wrenches).max()])
        dual = np.array([np.linalg.norm(phi_l.com - previous.com, axis=1).max(),
                         np.linalg.norm(phi_l.momentum[:, :3] - previous.momentum[:, :3], axis=1).max(),
                         np.linalg.norm(phi_l.momentum[:, 3:] - previous.momentum[:, 3:], axis=1).max(),
                         np.abs(phi_l.wrenches - previous.wrenches).max()])
        peaks = np.array([np.linalg.norm(phi_l.momentum[:, :3], axis=1).max(),
                          np.linalg.norm(phi_l.momentum[:, 3:], axis=1).max()])
        primal_tolerance = np.r_[5e-5, 2e-3 * peaks, 0.05]
        dual_tolerance = np.r_[5e-5, 2e-3 * peaks, 2e-3 * weight]
        np.testing.assert_allclose(record.primal_gaps(), primal, rtol=1e-12)
        np.testing.assert_allclose(record.dual_gaps(), dual, rtol=1e-12)
        np.testing.assert_allclose(record.primal_gap_tolerances(), primal_tolerance, rtol=1e-12)
        np.testing.assert_allclose(record.dual_gap_tolerances(), dual_tolerance, rtol=1e-12)
        met.append(bool(np.all(primal <= primal_tolerance) and np.all(dual <= dual_tolerance)))
    assert met[-1] and not any(met[:-1]), met
    assert len(admm.history) <= 20
    last = admm.history[-1]
    assert admm.reference.meta["stop_reason"].startswith(
        f"converged: every consensus gap under its tolerance at iteration {last.iteration}")
    assert settings.com_tolerance == 5e-5 and settings.wrench_tolerance == 0.05
    # and the record's gaps are the ones in the reference's meta
    assert admm.reference.meta["iterations"][-1]["dual_wrench"] == last.dual_wrench


def test_consensus_gaps_and_their_tolerances_by_hand():
    """Gaps: the largest CoM distance [m], linear and angular momentum norms and the largest
    wrench entry; tolerances: the momentum ones a fraction of the peaks of Φ_l."""
    x = Consensus.zeros(2)
    x.com[1] = (0.0, 3e-5, 4e-5)         # 5e-5 m
    x.momentum[2, :3] = (0.0, 0.3, 0.4)   # 0.5 kg m/s
    x.momentum[0, 3:] = (0.06, 0.0, 0.08)  # 0.1 kg m²/s
    x.wrenches[1, 0] = (0.0, 0.0, -0.7, 0.2, 0.0, 0.0)
    np.testing.assert_allclose(consensus_gaps(x), [5e-5, 0.5, 0.1, 0.7], rtol=1e-12)
    phi_l = Consensus.zeros(2)
    phi_l.momentum[1, :3] = (30.0, 40.0, 0.0)  # peak 50 kg m/s
    phi_l.momentum[2, 3:] = (0.0, 2.0, 0.0)    # peak 2 kg m²/s
    settings = ADMMSettings(com_tolerance=1e-4, momentum_tolerance=0.01, wrench_tolerance=0.2,
                            dual_com_tolerance=2e-4, dual_wrench_tolerance=0.001)
    primal, dual = gap_tolerances(settings, phi_l, weight=500.0)
    np.testing.assert_allclose(primal, [1e-4, 0.5, 0.02, 0.2], rtol=1e-12)
    np.testing.assert_allclose(dual, [2e-4, 0.5, 0.02, 0.5], rtol=1e-12)


def test_an_unknown_stopping_test_is_refused(planner):
    bad = ConsensusPlanner(**hrp2_planner_arguments(), settings=PlannerSettings(
        admm=ADMMSettings(stopping_test="never")))
    with pytest.raises(ValueError, match="stopping_test"):
        bad.plan("admm")


# ---------------------------------------------------------------------- residuals and Boyd's test
DT = 0.5
RHO = ConsensusWeights(com=1.0, momentum=1e-2, wrench=1e-4)


def _one_interval(com=0.0, momentum=0.0, wrench=0.0) -> Consensus:
    """A consensus trajectory of one interval (two knots) filled with the given values."""
    return Consensus(np.full((2, 3), float(com)), np.full((2, 6), float(momentum)),
                     np.full((1, 2, 6), float(wrench)))


def test_consensus_norms_weigh_each_part_by_its_own_penalty():
    """Hand computation: a CoM entry of 3 m, a momentum entry of 4 kg m/s and a wrench entry
    of 100 N, alone in their parts, over dt = 0.5 s: sqrt(0.5 ρ x²) each."""
    x = Consensus.zeros(1)
    x.com[1, 2] = 3.0
    x.momentum[0, 4] = 4.0
    x.wrenches[0, 1, 2] = 100.0
    expected = [np.sqrt(0.5 * 1.0 * 9.0), np.sqrt(0.5 * 1e-2 * 16.0), np.sqrt(0.5 * 1e-4 * 1e4)]
    np.testing.assert_allclose(x.part_norms(RHO, DT), expected, rtol=1e-12)
    assert x.scaled_norm(RHO, DT) == pytest.approx(np.sqrt(0.5 * (9.0 + 0.16 + 1.0)), rel=1e-12)
    # the momentum weighted with ρ_c instead of ρ_m, or the wrench with ρ_m, gives another norm
    assert x.part_norms(RHO, DT)[1] != pytest.approx(np.sqrt(0.5 * 1.0 * 16.0))
    assert x.part_norms(RHO, DT)[2] != pytest.approx(np.sqrt(0.5 * 1e-2 * 1e4))


def test_consensus_arithmetic_shapes_stats_and_copy_by_hand():
    """Φ sums and differences part by part, refuses a wrong shape in any part (naming the
    shapes), reports the max and RMS of each part's pointwise norm in physical units, and
    copies deeply."""
    a, b = Consensus.zeros(2), Consensus.zeros(2)
    a.com[0] = (3.0, 4.0, 0.0)  # |c_0| = 5 m
    a.momentum[1, :3] = (0.0, 6.0, 8.0)  # |h_1| = 10 kg m/s
    a.momentum[2, 3:] = (1.0, 2.0, 2.0)  # |L_2| = 3 kg m^2/s
    a.wrenches[1, 0, :3] = (0.0, 0.0, 12.0)  # 12 N on the left sole at interval 1
    a.wrenches[0, 1, 3:] = (1.0, 2.0, 2.0)  # 3 N m on the right sole at interval 0
    b.com[:] = 1.0
    b.momentum[:] = 2.0
    b.wrenches[:] = -1.0
    total, diff = a + b, a - b
    for name in ("com", "momentum", "wrenches"):
        np.testing.assert_array_equal(getattr(total, name), getattr(a, name) + getattr(b, name))
        np.testing.assert_array_equal(getattr(diff, name), getattr(a, name) - getattr(b, name))
    stats = a.stats()
    assert stats == pytest.approx({
        "com_max": 5.0, "com_rms": np.sqrt(25.0 / 3),
        "linear_momentum_max": 10.0, "linear_momentum_rms": np.sqrt(100.0 / 3),
        "angular_momentum_max": 3.0, "angular_momentum_rms": np.sqrt(9.0 / 3),
        "force_max": 12.0, "force_rms": np.sqrt(144.0 / 4),
        "torque_max": 3.0, "torque_rms": np.sqrt(9.0 / 4)}, rel=1e-12)
    c = a.copy()
    c.com[0, 0] = c.momentum[1, 1] = c.wrenches[1, 0, 2] = -7.0
    assert a.com[0, 0] == 3.0 and a.momentum[1, 1] == 6.0 and a.wrenches[1, 0, 2] == 12.0
    assert a.n_knots == 2
    for bad in (dict(com=np.zeros((3, 2))), dict(momentum=np.zeros((3, 5))),
                dict(wrenches=np.zeros((2, 1, 6))), dict(wrenches=np.zeros((3, 2, 6)))):
        parts = {"com": np.zeros((3, 3)), "momentum": np.zeros((3, 6)),
                 "wrenches": np.zeros((2, 2, 6)), **bad}
        with pytest.raises(ValueError, match=r"consensus shapes must be .*got \("):
            Consensus(**parts)


def test_residuals_are_boyds_in_the_scaled_variables():
    """r = ‖Φ_c − Φ_l‖, s = ‖σ (Φ_l − Φ_l_previous)‖, per part, by hand."""
    phi_c, phi_l, previous = _one_interval(2.0, 1.0, 10.0), _one_interval(1.0, 1.0, 7.0), _one_interval(1.0, 3.0, 7.0)
    out = residuals(phi_c, phi_l, previous, RHO, DT, sigma=(1.0, 0.5, 4.0))
    # primal parts: CoM 1 m in 6 entries, momentum 0, wrench 3 N in 12 entries
    np.testing.assert_allclose(out["primal"], [np.sqrt(0.5 * 6), 0.0, np.sqrt(0.5 * 1e-4 * 12 * 9)], rtol=1e-12)
    # dual parts: CoM 0, momentum 0.5 * (-2) in 12 entries, wrench 0
    np.testing.assert_allclose(out["dual"], [0.0, np.sqrt(0.5 * 1e-2 * 12 * 1.0), 0.0], rtol=1e-12)
    assert np.all(np.isnan(residuals(phi_c, phi_l, None, RHO, DT)["dual"]))


def test_boyd_tolerances_by_hand():
    """ε_pri = √p ε_abs + ε_rel max(‖Φ_c‖, ‖Φ_l‖), ε_dual = √p ε_abs + ε_rel ‖σ Φ_d‖, p the
    number of consensus entries (the textbook scaling): 6 CoM, 12 momentum and 12 wrench entries."""
    phi_c, phi_l, phi_d = _one_interval(2.0, 0.0, 0.0), _one_interval(1.0, 10.0, 0.0), _one_interval(0.0, 0.0, 50.0)
    root_p = np.sqrt(6 + 12 + 12)
    norm_c = np.sqrt(0.5 * 6 * 4.0)                    # 2 m in 6 CoM entries
    norm_l = np.sqrt(0.5 * (6 * 1.0 + 1e-2 * 12 * 100.0))  # 1 m, 10 kg m/s
    norm_d = np.sqrt(0.5 * 1e-4 * 12 * (3 * 50.0) ** 2)    # σ_λ = 3 on 50 N
    eps_pri, eps_dual = tolerances(phi_c, phi_l, phi_d, RHO, DT, 1e-4, 1e-3, sigma=(1.0, 1.0, 3.0))
    assert eps_pri == pytest.approx(root_p * 1e-4 + 1e-3 * max(norm_c, norm_l), rel=1e-12)
    assert eps_dual == pytest.approx(root_p * 1e-4 + 1e-3 * norm_d, rel=1e-12)


def test_recorded_residuals_and_tolerances_match_a_numpy_recomputation(planner, admm):
    """The loop's records, recomputed from the consensus history alone (Φ_d rebuilt from
    lines 3 and 7 of Algorithm 1), with the norms written out in numpy."""
    dt, w = planner.gait.dt, ADMMSettings().weights

    def norm(com, momentum, wrenches):
        return np.sqrt(dt * (w.com * np.sum(com ** 2) + w.momentum * np.sum(momentum ** 2)
                             + w.wrench * np.sum(wrenches ** 2)))

    n = planner.gait.n_knots
    root_p = np.sqrt(3 * (n + 1) + 6 * (n + 1) + 12 * n)
    history = admm.consensus_history
    dual_c = history[0][0].com - history[0][1].com
    dual_m = history[0][0].momentum - history[0][1].momentum
    dual_w = history[0][0].wrenches - history[0][1].wrenches
    for k in range(1, len(history)):
        (phi_c, phi_l), (_, previous) = history[k], history[k - 1]
        record = admm.history[k]
        dual_c = dual_c + phi_c.com - phi_l.com
        dual_m = dual_m + phi_c.momentum - phi_l.momentum
        dual_w = dual_w + phi_c.wrenches - phi_l.wrenches
        primal = norm(phi_c.com - phi_l.com, phi_c.momentum - phi_l.momentum, phi_c.wrenches - phi_l.wrenches)
        dual = norm(phi_l.com - previous.com, phi_l.momentum - previous.momentum, phi_l.wrenches - previous.wrenches)
        assert record.primal == pytest.approx(primal, rel=1e-9)
        assert record.dual == pytest.approx(dual, rel=1e-9)
        eps_pri = root_p * 1e-4 + 1e-3 * max(norm(phi_c.com, phi_c.momentum, phi_c.wrenches),
                                             norm(phi_l.com, phi_l.momentum, phi_l.wrenches))
        assert record.primal_tolerance == pytest.approx(eps_pri, rel=1e-9)
        assert record.dual_tolerance == pytest.approx(root_p * 1e-4 + 1e-3 * norm(dual_c, dual_m, dual_w), rel=1e-9)
        assert (record.rho_com, record.rho_momentum, record.rho_wrench) == (w.com, w.momentum, w.wrench)


def test_residual_balancing_keeps_the_unscaled_dual():
    """Boyd's rule, per part: the CoM primal 20 times its dual doubles ρ_c, the wrench dual 20
    times its primal halves ρ_λ, the momentum (ratio 1) is left; y = ρ Φ_d is unchanged."""
    phi_d = _one_interval(0.3, -2.0, 40.0)
    penalty, scaled = balance_penalties(RHO, phi_d, np.array([2.0, 1.0, 0.05]), np.array([0.1, 1.0, 1.0]),
                                        ratio=10.0, factor=2.0)
    assert (penalty.com, penalty.momentum, penalty.wrench) == (2.0, 1e-2, 5e-5)
    np.testing.assert_allclose(penalty.com * scaled.com, RHO.com * phi_d.com)
    np.testing.assert_allclose(penalty.momentum * scaled.momentum, RHO.momentum * phi_d.momentum)
    np.testing.assert_allclose(penalty.wrench * scaled.wrenches, RHO.wrench * phi_d.wrenches)
    same, unchanged = balance_penalties(RHO, phi_d, np.ones(3), np.ones(3), ratio=10.0, factor=2.0)
    assert same == RHO and unchanged is phi_d


# ---------------------------------------------------------------------- baselines and objective (3a)
KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")


def _physics_bounds_met(report) -> dict[str, bool]:
    """The bounds of tests/test_walk_physics.py."""
    return {"knees": report.min_knee_flexion >= 0.3, "com_height": report.com_height_peak_to_peak < 0.03,
            "drift": report.stance_sole_drift < 5e-4, "touchdown": report.touchdown_speed < 0.15,
            "rest": report.final_rest < 1e-2}


@pytest.fixture(scope="module")
def hierarchical(planner):
    return planner.plan("hierarchical")


def test_hierarchical_plan_holds_the_com_height_and_passes_the_physics_bounds(planner, hierarchical):
    """The baseline's standalone centroidal plan holds the CoM height, its tracked walk meets the
    bounds ADMM's walk meets (recomputed from the saved q, v); the ADMM's own first centroidal
    plan (CoM-height weight 1) would not."""
    report = audit(planner.model, hierarchical.reference, robot.SOLE_FRAMES, KNEES,
                   sole_half_size=robot.SOLE_HALF_SIZE)
    assert all(_physics_bounds_met(report).values()), report
    assert np.ptp(hierarchical.reference.centroidal_com[:, 2]) < 0.03
    assert np.ptp(planner.centroidal.solve_initial().com[:, 2]) > 0.03
    assert hierarchical.reference.meta["method"] == "hierarchical" and len(hierarchical.history) == 1
    # strong tracking: the whole-body CoM is within a few millimetres of the plan's
    assert report.com_gap < 5e-3


def test_feedback_tracks_with_the_strong_weights(monkeypatch):
    """Every whole-body solve of ``feedback`` uses ADMMSettings.hierarchical_weights; ADMM's use ρ."""
    planner = make_planner()
    seen = {}
    solve = planner.wholebody.solve

    def spy(reference, weights=None, **kwargs):
        seen.setdefault(method, []).append(weights)
        return solve(reference, weights, **kwargs)

    monkeypatch.setattr(planner.wholebody, "solve", spy)
    results = {}
    for method in ("feedback", "admm"):
        results[method] = planner.plan(method, max_iterations=3)
    # three iterations' steps, then the last one again with the cone barriers on
    # (ADMMSettings.final_cone_iterations), at the iteration limit
    assert seen["feedback"] == [ADMMSettings().hierarchical_weights] * 4
    assert seen["admm"] == [ADMMSettings().weights] * 4
    # tracked strongly, the whole-body CoM stays within a few millimetres of the centroidal one
    assert results["feedback"].history[-1].com < 5e-3


def test_paper_objective_is_the_subproblems_own_costs(planner):
    """(3a) on ADMM's iteration 1: l_c is the first centroidal solve's own (IPOPT) cost, and
    the whole-body solve's cost minus l_l is its tracking terms, written out by hand:
    Σ_k dt ρ/2 ‖Φ_c − Φ_l‖² over the knots (CoM, momentum) and intervals (wrenches)."""
    first = planner.plan("first_iteration")
    objective = paper_objective(planner, first)
    assert objective["centroidal"] == pytest.approx(first.centroidal.cost, rel=1e-9)
    r = first.centroidal.consensus - first.wholebody.consensus
    w, dt = ADMMSettings().weights, planner.gait.dt
    tracking = dt / 2 * (w.com * np.sum(r.com ** 2) + w.momentum * np.sum(r.momentum ** 2)
                         + w.wrench * np.sum(r.wrenches ** 2))
    assert first.wholebody.cost - objective["wholebody"] == pytest.approx(tracking, rel=1e-6)
    assert objective["total"] == pytest.approx(objective["centroidal"] + objective["wholebody"])
    assert objective["admm_fixed_point"] == pytest.approx(0.01 * objective["centroidal"] + objective["wholebody"])


def test_admm_trades_objective_3a_for_its_own_fixed_point(planner, admm, hierarchical):
    """ADMM's steps minimise 0.01 l_c + l_l: on that objective it beats the hierarchical plan,
    on the unscaled (3a) it does not (the trade the README reports)."""
    ours, theirs = paper_objective(planner, admm), paper_objective(planner, hierarchical)
    assert ours["admm_fixed_point"] < theirs["admm_fixed_point"]
    assert ours["wholebody"] < theirs["wholebody"]
    assert ours["total"] > theirs["total"]


@pytest.mark.slow
@pytest.mark.parametrize("gait", [
    pytest.param(GaitParameters(step_length=0.8), marks=pytest.mark.xfail(
        strict=True, raises=(PlanningError, AssertionError), reason=(
            "goal not met: the strong-tracking whole-body solve sits at the edge of FDDP's "
            "100-iteration cap under the joint and torque barriers, and which side of it depends "
            "on the machine's floating-point rounding: no plan on one machine (PlanningError), on "
            "another (AVX-512 EPYC) a plan with the knees at 0.14 rad (bound 0.3) and 2.9 mm of "
            "stance drift (bound 0.5 mm)")), id="step0.8"),
    pytest.param(GaitParameters(n_steps=4, step_length=0.30), id="4x0.30m"),
    pytest.param(GaitParameters(step_length=0.50, single_support=0.6, double_support=0.1),
                 marks=pytest.mark.xfail(strict=True, raises=AssertionError,
                                         reason="goal not met: stance drift 0.82 mm"),
                 id="3x0.50m-fast"),
    pytest.param(GaitParameters(n_steps=6, turn=15.0, step_width=0.20), id="turn90"),
])
def test_hierarchical_passes_the_physics_bounds_on_other_walks(gait):
    """The hierarchical baseline's walk against the same bounds on the other walks (misses are
    strict xfails with the measured figure: they fail as soon as the goal is met)."""
    planner = make_planner(gait)
    report = audit(planner.model, planner.plan("hierarchical").reference, robot.SOLE_FRAMES, KNEES,
                   sole_half_size=robot.SOLE_HALF_SIZE)
    assert all(_physics_bounds_met(report).values()), report


def test_last_whole_body_step_has_every_cone_barrier_on(monkeypatch):
    """The ADMM steps relax the whole-body cone barriers (section IV-F); the step of the last
    iteration is taken again from the iterate before it with every barrier on, and that is the
    plan: its whole-body wrenches lie in their cones (audited), its record replaces the
    iteration's, and without that step the same plan's wrenches leave the cones."""
    planner = make_planner(GaitParameters(step_length=0.8))
    statuses = []
    set_cones = planner.wholebody.set_cones

    def spy(active, keep_near_switches=0):
        statuses.append(bool(active))
        set_cones(active, keep_near_switches)

    monkeypatch.setattr(planner.wholebody, "set_cones", spy)
    result = planner.plan("admm")
    n = len(result.history)
    # on in the first solve, off in each ADMM step, on in the last step again
    assert statuses == [True] + [False] * (n - 1) + [True]
    report = audit(planner.model, result.reference, robot.SOLE_FRAMES, ("RLEG_JOINT3", "LLEG_JOINT3"),
                   sole_half_size=planner.sole_half_size)
    # the bound of tests/test_walk_physics.py (the audit measures in the soles' frames as q
    # places them, a little off the footsteps' the barriers use)
    assert report.cone_violation < 1e-2
    assert result.history[-1].physical_test_met()
    np.testing.assert_array_equal(result.reference.wrenches, result.wholebody.wrenches)
    relaxed = make_planner(GaitParameters(step_length=0.8), PlannerSettings(
        admm=ADMMSettings(final_cone_iterations=0))).plan("admm")
    worse = audit(planner.model, relaxed.reference, robot.SOLE_FRAMES, ("RLEG_JOINT3", "LLEG_JOINT3"),
                  sole_half_size=planner.sole_half_size)
    assert worse.cone_violation > max(1e-2, 10 * report.cone_violation)
