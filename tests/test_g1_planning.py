"""Planner settings that transfer between robots, and Unitree G1's legs planned with them.

The planner's defaults are the paper's, for HRP-2 (58 kg). ``Robot.planner_settings()`` scales
what must scale with the robot (``Robot.scaled_planner_settings``: the centroidal force
regularisation keeps w_f (m g)², HRP-2's value in units of the robot's weight). One robot has a
value of its own: G1's whole-body iteration limit is 200, for the first solve of the longest
walks of the whole distribution (117-161 FDDP iterations; a slow test plans one). G1 (33.3 kg, 35 N m ankles)
is the robot that needed them: without the scaled force weight its default walk and 90° turn
stop at the 30-iteration cap with the dual CoM gap over its tolerance; and the kinematic warm
start's quasi-static ankle torques exceed its torque barrier's bound, which the warm start now
clips (``WholeBodyProblem.kinematic_guess``; the first solve of the 0.2 m sideways walk took
238 FDDP iterations unclipped, over the default limit of 100).

Fast: the scaled settings (HRP-2's are the defaults exactly), the merge with the caller's, the
warm start's torques clipped for G1 and untouched for HRP-2.
Slow: the default walk, a 90° turn in 6 steps and the 0.2 m sideways walk in 4 steps converge
to the physical stopping test within 30 ADMM iterations with ``G1_LEGS.planner_settings()``, and
meet the physics bounds and consensus gaps of ``tests/test_robots_env.py``, recomputed by
``planner.audit.audit`` from the saved q, v (and, for the wrench gap, from the two models'
saved wrenches).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from envs.robots import G1_LEGS, HRP2_LEGS, TALOS_LEGS
from planner.admm import ConsensusPlanner, PlannerSettings, plan_walk
from planner.audit import audit
from planner.centroidal import CentroidalSettings
from planner.gait import GaitParameters
from planner.wholebody import WholeBodySettings
from tests.test_walk_physics import sole_clearance

WALKS = {
    "default": {},
    "turn90": dict(n_steps=6, turn=15.0),  # 90 degrees in 6 steps
    "lateral0.2": dict(n_steps=4, lateral=0.05),  # 0.2 m to the left in 4 steps
}
"""The walks planned: ``G1_LEGS.gait(**WALKS[name])``."""
MAX_ADMM_ITERATIONS = 30
"""Each walk meets the physical stopping test within this many ADMM iterations (the default cap)."""


# ---------------------------------------------------------------------- settings
def _expected(robot) -> PlannerSettings:
    """PlannerSettings() with the centroidal force weight w_f = 1e-4 (m_HRP-2 / m)², written
    out here from the masses in the robots' files, and G1's iteration limit of 200."""
    factor = (HRP2_LEGS.mass() / robot.mass()) ** 2
    settings = dataclasses.replace(PlannerSettings(), centroidal=dataclasses.replace(
        CentroidalSettings(), force_weight=CentroidalSettings().force_weight * factor))
    if robot.name == "g1_legs":  # its one value of its own
        settings = dataclasses.replace(settings, wholebody=dataclasses.replace(
            WholeBodySettings(), max_iterations=200))
    return settings


def test_only_g1s_iteration_limit_is_its_own_and_hrp2s_settings_are_the_defaults():
    assert HRP2_LEGS.planner_overrides == {} and TALOS_LEGS.planner_overrides == {}
    assert G1_LEGS.planner_overrides == {"wholebody": {"max_iterations": 200}}
    assert HRP2_LEGS.planner_settings() == PlannerSettings()
    assert HRP2_LEGS.planner_settings().centroidal.force_weight == 1e-4


@pytest.mark.parametrize("robot", [TALOS_LEGS, G1_LEGS], ids=lambda r: r.name)
def test_the_force_weight_keeps_hrp2s_in_units_of_the_robots_weight(robot):
    settings = robot.planner_settings()
    assert settings == _expected(robot)
    mine = settings.centroidal.force_weight * robot.mass() ** 2
    hrp2 = PlannerSettings().centroidal.force_weight * HRP2_LEGS.mass() ** 2
    assert mine == pytest.approx(hrp2, rel=1e-12)
    assert settings.centroidal.force_weight > 1e-4  # both robots are lighter than HRP-2


def test_callers_overrides_merge_over_the_robots_field_by_field():
    settings = G1_LEGS.planner_settings(admm={"max_iterations": 45},
                                        centroidal={"tolerance": 1e-9},
                                        wholebody={"max_iterations": 500})
    assert settings.admm.max_iterations == 45
    assert settings.centroidal.tolerance == 1e-9
    assert settings.centroidal.force_weight == _expected(G1_LEGS).centroidal.force_weight  # kept
    assert settings.wholebody.max_iterations == 500
    assert G1_LEGS.planner_settings() == _expected(G1_LEGS)  # nothing was mutated
    assert HRP2_LEGS.planner_settings(admm={"max_iterations": 45}) == dataclasses.replace(
        PlannerSettings(), admm=dataclasses.replace(PlannerSettings().admm, max_iterations=45))
    # a robot's own values (planner_overrides) sit between the scaled defaults and the caller's
    own = dataclasses.replace(G1_LEGS, planner_overrides={"wholebody": {"max_iterations": 150}})
    assert own.planner_settings().wholebody.max_iterations == 150
    assert own.planner_settings().centroidal.force_weight == _expected(G1_LEGS).centroidal.force_weight
    assert own.planner_settings(wholebody={"max_iterations": 120}).wholebody.max_iterations == 120


def test_unknown_parts_and_fields_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown part 'wholebdy'"):
        G1_LEGS.planner_settings(wholebdy={"max_iterations": 3})
    with pytest.raises(ValueError, match="WholeBodySettings has no field 'max_iter'"):
        G1_LEGS.planner_settings(wholebody={"max_iter": 3})
    with pytest.raises(TypeError, match="admm must be a dict of ADMMSettings fields"):
        G1_LEGS.planner_settings(admm=5)
    broken = dataclasses.replace(G1_LEGS, planner_overrides={"centroidal": {"force_wieght": 1.0}})
    with pytest.raises(ValueError, match="g1_legs's planner_overrides: CentroidalSettings has no "
                                         "field 'force_wieght'"):
        broken.planner_settings()


def test_g1_force_weight_is_hrp2s_in_units_of_its_weight():
    """w_f (m g)² as HRP-2's, to the two digits the instance gives."""
    mine = G1_LEGS.planner_settings().centroidal.force_weight * G1_LEGS.mass() ** 2
    hrp2 = HRP2_LEGS.planner_settings().centroidal.force_weight * HRP2_LEGS.mass() ** 2
    assert mine == pytest.approx(hrp2, rel=0.02)


def test_the_warm_start_clips_g1s_torques_to_the_barrier_and_leaves_hrp2s():
    """The kinematic warm start of the sideways walk's first whole-body solve: G1's quasi-static
    joint torques exceed the torque barrier's bound (its 35 N m ankles less the 2 N m margin),
    and the guess holds them at the bound; HRP-2's stay well inside theirs, untouched."""
    def guess_and_quasi_static(robot):
        planner = ConsensusPlanner(**robot.planner_arguments(), gait=robot.gait(**WALKS["lateral0.2"]),
                                   settings=robot.planner_settings())
        wholebody = planner.wholebody
        xs, us = wholebody.kinematic_guess(planner.centroidal.solve_initial().com)
        quasi_static = list(wholebody.problem.quasiStatic(xs[:-1]))
        nodes = [int(i) for i in wholebody.running_index]
        return (np.array([us[i] for i in nodes]), np.array([quasi_static[i] for i in nodes]),
                wholebody.torque_bound)

    tau, quasi_static, bound = guess_and_quasi_static(G1_LEGS)
    assert (np.abs(quasi_static) / bound).max() > 1.1
    assert np.all(np.abs(tau) <= bound)
    inside = np.abs(quasi_static) <= bound
    np.testing.assert_array_equal(tau[inside], quasi_static[inside])
    np.testing.assert_array_equal(tau[~inside], np.sign(quasi_static[~inside]) * np.broadcast_to(bound, tau.shape)[~inside])
    tau, quasi_static, bound = guess_and_quasi_static(HRP2_LEGS)
    assert (np.abs(quasi_static) / bound).max() < 0.6
    np.testing.assert_array_equal(tau, quasi_static)


# ---------------------------------------------------------------------- slow: the three walks
_PLANS: dict[str, object] = {}
"""This session's plans, walk name -> ``PlanResult``."""


@pytest.fixture(scope="module", params=list(WALKS))
def planned(request):
    """(walk name, plan result, audit) of one G1 walk planned with the robot's settings."""
    walk = request.param
    if walk not in _PLANS:
        _PLANS[walk] = plan_walk(**G1_LEGS.planner_arguments(), gait=G1_LEGS.gait(**WALKS[walk]),
                                 method="admm", settings=G1_LEGS.planner_settings())
    result = _PLANS[walk]
    report = audit(G1_LEGS.pinocchio_model(), result.reference, G1_LEGS.sole_frames,
                   G1_LEGS.knee_joints, sole_half_size=G1_LEGS.sole_half_size)
    return walk, result, report


BOUNDS = {
    # name: (the measured figure from (reference, audit), relation, bound, unit)
    "knees_bent": (lambda ref, a: a.min_knee_flexion, ">=", 0.3, "rad"),
    "com_height_steady": (lambda ref, a: a.com_height_peak_to_peak, "<", 0.03, "m"),
    "stance_soles_still": (lambda ref, a: a.stance_sole_drift, "<", 5e-4, "m"),
    "soft_touchdowns": (lambda ref, a: a.touchdown_speed, "<", 0.15, "m/s"),
    "ends_at_rest": (lambda ref, a: a.final_rest, "<", 1e-2, ""),
    "soles_apart": (lambda ref, a: sole_clearance(G1_LEGS, ref), ">=", 0.01, "m"),
    "joint_ranges": (lambda ref, a: a.joint_range_margin, ">", 0.0, "rad"),
    "torque_limits": (lambda ref, a: a.torque_limit_margin, ">", 0.0, "N m"),
    "com_gap": (lambda ref, a: a.com_gap, "<", 1e-4, "m"),
    "angular_momentum_gap": (lambda ref, a: a.angular_momentum_gap, "<", 0.005, "of its peak"),
    "wrench_gap": (lambda ref, a: float(np.abs(np.asarray(ref.centroidal_wrenches)
                                              - np.asarray(ref.wrenches)).max()), "<", 0.1, "N"),
}
"""The bounds of tests/test_robots_env.py's ``PHYSICS_GOALS``: knees, CoM height, stance drift,
touch-downs, rest, 1 cm between the soles, the robot's joint and torque limits, and a converged
plan's consensus gaps (CoM 0.1 mm, angular momentum 0.5 % of its peak, wrenches 0.1 N)."""


@pytest.mark.slow
def test_g1_walk_converges_within_30_iterations(planned):
    walk, result, _ = planned
    reason = result.reference.meta["stop_reason"]
    assert reason.startswith("converged: every consensus gap under its tolerance"), f"{walk}: {reason}"
    assert len(result.history) <= MAX_ADMM_ITERATIONS
    assert result.history[-1].physical_test_met()
    # the plan records the settings it was planned with: the robot's
    settings = result.reference.meta["settings"]
    assert settings["centroidal"] == G1_LEGS.planner_settings().to_dict()["centroidal"]
    assert settings["centroidal"]["force_weight"] == _expected(G1_LEGS).centroidal.force_weight
    # the first whole-body solve (from the clipped warm start) within the default limit
    assert result.history[0].iterations_wholebody < PlannerSettings().wholebody.max_iterations


@pytest.mark.slow
@pytest.mark.parametrize("bound", list(BOUNDS))
def test_g1_walk_meets_the_physics_bounds(planned, bound):
    walk, result, report = planned
    measure, relation, limit, unit = BOUNDS[bound]
    value = float(measure(result.reference, report))
    met = {">=": value >= limit, ">": value > limit, "<": value < limit}[relation]
    assert met, f"G1 {walk} {bound}: {value:.4g} {unit}, needs {relation} {limit:g}"


LONG_WALK = GaitParameters(n_steps=5, step_length=0.427, step_width=0.255, step_height=0.063,
                           single_support=0.6, double_support=0.2, turn=1.608, lateral=0.025)
"""Walk 94 of G1's 120-walk dataset of the whole distribution (seed 0): 5 quick steps of
0.43 m, stepping sideways."""


@pytest.mark.slow
def test_g1s_iteration_limit_is_what_its_longest_walks_need():
    """The walk's first whole-body solve needs more FDDP iterations than the default limit of
    100 and fewer than G1's 200; with G1's settings it plans, to the physical stopping test."""
    result = plan_walk(**G1_LEGS.planner_arguments(), gait=LONG_WALK, settings=G1_LEGS.planner_settings())
    first = result.history[0].iterations_wholebody
    assert PlannerSettings().wholebody.max_iterations < first <= G1_LEGS.planner_settings().wholebody.max_iterations
    assert result.reference.meta["stop_reason"].startswith("converged"), result.reference.meta["stop_reason"]
