"""The ADMM consensus planner (Algorithm 1): convergence, consistency, baselines, failures."""

from __future__ import annotations

import dataclasses

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.admm import ADMMSettings, ConsensusPlanner, PlannerSettings
from planner.centroidal import CentroidalSettings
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


def test_residual_falls_fast_then_keeps_falling(admm):
    primal = np.array([h.primal for h in admm.history])
    assert len(primal) >= 20
    # "decrease rapidly over the first three iterations and more slowly after" (section V-B)
    assert primal[0] / primal[3] >= 5.0
    assert np.all(np.diff(primal) < 0.0), primal
    # no floor: with the discretisation correction the residual keeps falling (measured 1/920
    # of iteration 1's at iteration 20; 1/140 without the correction, where it flattens)
    assert primal[19] < primal[0] / 500


def test_discretisation_correction_removes_the_floor(planner, admm):
    """Without the correction the residual flattens at the integrators' mismatch."""
    plain = ConsensusPlanner(**hrp2_planner_arguments(), settings=PlannerSettings(
        admm=ADMMSettings(discretisation_correction=False)))
    remainder = plain.centroidal.discretisation_remainder(admm.wholebody.consensus)
    assert np.abs(remainder[:, :3]).max() > 1e-3  # [kg m/s] per interval: a real mismatch
    result = plain.plan("admm", max_iterations=20)
    assert result.history[-1].primal > 3 * admm.history[19].primal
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
                         robot.half_sitting_configuration())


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
    monkeypatch.setattr(plan_script, "PlannerSettings", lambda admm: dataclasses.replace(failing, admm=admm))
    out = tmp_path / "walk.npz"
    assert plan_script.main(["--out", str(out), "--max-iters", "2"]) == 1
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
    # and a bad parameter is a clear error, before any solve
    assert plan_script.main(["--out", str(out), "--dt", "0.03"]) == 2
    assert not out.exists()


def test_boyd_stopping_test_stops_the_loop_and_says_why():
    """With loose tolerances the loop stops early, at the first iteration whose residuals are
    both under their recorded thresholds; the reference says why it stopped."""
    settings = PlannerSettings(admm=ADMMSettings(absolute_tolerance=1e-2, relative_tolerance=1e-2))
    result = make_planner(settings=settings).plan("admm")
    last = result.history[-1]
    assert len(result.history) < settings.admm.max_iterations
    assert last.primal <= last.primal_tolerance and last.dual <= last.dual_tolerance
    for record in result.history[1:-1]:
        assert record.primal > record.primal_tolerance or record.dual > record.dual_tolerance
    assert result.reference.meta["stop_reason"].startswith(f"converged: Boyd's test met at iteration {last.iteration}")
