"""Walks a real robot could take: each plan audited from its saved q, v with Pinocchio.

The audit (planner/audit.py) recomputes every quantity from the reference's own ``q``, ``v``
and wrenches with Pinocchio's kinematics and momentum, independently of the solvers.
Acceptance, on the default walk, the paper's long-step reading (``step_length=0.8``), two
other walks and the four turning and sideways walks of issue 8: knees bent ≥ 0.3 rad, CoM
height within 3 cm, stance soles still (< 0.5 mm), soft touch-downs (< 0.15 m/s one knot
before), rest at the end (< 1e-2), and the consensus: CoM gap < 5 mm, momentum gaps < 5 % of
their peaks, every wrench in its cone (in each sole's own, rotated frame); the final base
heading within 2° of n_steps × turn; on every walk the soles' rectangles, recomputed from the
planned q with Pinocchio's forward kinematics, at least 1 cm apart in plan view at every knot;
q within the joint ranges and tau within the torque limits; ≤ 10 % of m g on a sole at its
lift-off and touch-down knots, and on the default walk no torque jump above 15 N m between
knots.

The walks are planned at the default step width (0.20 m; the model stands its soles 0.19 m
apart in half-sitting), but for the turn on the spot of 20° a step, which needs 0.22 m.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from envs.default_reference import load_default_reference
from planner.audit import audit
from planner.gait import GaitParameters

TURNING_WALKS = {
    # 90 degrees in 6 steps (plan.py --steps 6 --turn 15)
    "turn90": GaitParameters(n_steps=6, turn=15.0),
    # sideways: 5 cm a step to the left, 0.2 m in all (plan.py --steps 4 --lateral 0.05)
    "lateral0.2": GaitParameters(n_steps=4, lateral=0.05),
    # both: 90 degrees and 18 cm to the left in 6 steps
    "turn90-lateral0.03": GaitParameters(n_steps=6, turn=15.0, lateral=0.03),
    # a turn on the spot (--step-length 0 --turn 20 --step-width 0.22): 60 degrees in 3 steps
    "spot-turn20": GaitParameters(step_length=0.0, turn=20.0, step_width=0.22),
}
"""Issue 8's walks, at the default step width but for the turn on the spot: at 20° a step the
feet are 30° apart at double support and their corners need 0.22 m."""
MIRRORED_WALKS = {
    "turn-90": GaitParameters(n_steps=6, turn=-15.0),
    "lateral-0.2": GaitParameters(n_steps=4, lateral=-0.05),
}
"""The right-hand extremes of the default width (−15° and −5 cm a step), checked by a slow test."""
MIN_SOLE_CLEARANCE = 0.01
"""[m] the soles' rectangles at least this far apart in plan view at every knot."""
WALKS = {
    "default": GaitParameters(),
    "step0.8": GaitParameters(step_length=0.8),
    "4x0.30m": GaitParameters(n_steps=4, step_length=0.30),
    "3x0.50m-fast": GaitParameters(step_length=0.50, single_support=0.6, double_support=0.1),
    **TURNING_WALKS,
}
KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")
KNOWN_MISSES: dict[tuple[str, str], str] = {
}
"""Goals of the issue not met on a walk, with the measured figure. Each is a strict xfail: the
test fails as soon as the goal is met, so the entry must then go."""


def _goal(walk: str, goal: str, met: bool) -> None:
    if (walk, goal) in KNOWN_MISSES:
        if met:
            pytest.fail(f"goal {goal!r} is now met on {walk!r}: remove it from KNOWN_MISSES")
        pytest.xfail(KNOWN_MISSES[walk, goal])
    assert met


@pytest.fixture(scope="module", params=list(WALKS))
def planned(request):
    from tests.plans import admm_plan, admm_plans
    admm_plans(WALKS.values())  # two at a time, on the first walk's setup
    result = admm_plan(WALKS[request.param])  # shared with tests/test_expert.py
    report = audit(robot.load_pinocchio_model(), result.reference, robot.SOLE_FRAMES, KNEES,
                   sole_half_size=robot.SOLE_HALF_SIZE)
    return result, report, request.param


def test_knees_stay_bent(planned):
    assert planned[1].min_knee_flexion >= 0.3


def test_com_height_is_steady(planned):
    _goal(planned[2], "com_height", planned[1].com_height_peak_to_peak < 0.03)


def test_stance_soles_stay_put(planned):
    _goal(planned[2], "stance_drift", planned[1].stance_sole_drift < 5e-4)


def test_touchdowns_are_soft(planned):
    assert planned[1].touchdown_speed < 0.15


def test_walk_ends_at_rest(planned):
    assert planned[1].final_rest < 1e-2


def test_both_models_agree(planned):
    report = planned[1]
    assert report.com_gap < 5e-3
    assert report.linear_momentum_gap < 0.05
    assert report.angular_momentum_gap < 0.05
    assert report.centroidal_cone_violation < 1e-6  # [N]: IPOPT's constraint tolerance
    assert report.cone_violation < 1e-2            # [N]: the whole-body cone is a barrier cost
    # the stored whole-body CoM and momentum are the ones its q, v give
    assert report.stored_com_error < 1e-9 and report.stored_momentum_error < 1e-9


def test_loop_stops_with_a_reason(planned):
    result = planned[0]
    assert result.reference.meta["stop_reason"].startswith(("converged", "iteration limit"))
    primal = np.array([h.primal for h in result.history])
    assert primal[-1] < 1e-2 * primal[0]


def _yaw(R: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))


def test_walk_ends_facing_n_steps_times_turn(planned):
    """The final base heading (from the saved q) is within 2 degrees of n_steps × turn, and
    both soles face it too."""
    result, _, name = planned
    params = WALKS[name]
    q = result.reference.q[-1]
    base = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    target = params.n_steps * params.turn
    assert abs(_yaw(base) - target) < 2.0
    model = robot.load_pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    for frame in robot.SOLE_FRAMES:
        assert abs(_yaw(data.oMf[model.getFrameId(frame)].rotation) - target) < 2.0


def sole_polygon_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Separating-axis gap [m] of two convex polygons given by their corners in order (k, 2):
    over every edge normal of both, the largest distance between the two projections (the
    polygons' distance when apart along an edge normal; negative when they overlap)."""
    gap = -np.inf
    for poly in (a, b):
        for edge in np.roll(poly, -1, axis=0) - poly:
            n = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)
            pa, pb = a @ n, b @ n
            gap = max(gap, pb.min() - pa.max(), pa.min() - pb.max())
    return float(gap)


def sole_corners(placement: pin.SE3, half_size=robot.SOLE_HALF_SIZE) -> np.ndarray:
    """(4, 2) plan-view corners of the sole rectangle of a sole frame placement [m, world]."""
    hx, hy = half_size
    R, p = placement.rotation, placement.translation
    return np.array([(p + sx * hx * R[:, 0] + sy * hy * R[:, 1])[:2]
                     for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])


def kinematic_sole_clearance(q: np.ndarray, description=None) -> np.ndarray:
    """(T,) gap [m] between the two soles' rectangles in plan view at each saved configuration,
    placed by Pinocchio's forward kinematics of ``q`` (a lifted sole counts as on the ground),
    for ``description`` (an ``envs.robots.Robot``; HRP-2's legs by default)."""
    if description is None:
        from envs.robots import HRP2_LEGS as description
    model = description.pinocchio_model()
    data = model.createData()
    ids = [model.getFrameId(frame) for frame in description.sole_frames]
    gaps = []
    for qk in q:
        pin.framesForwardKinematics(model, data, qk)
        gaps.append(sole_polygon_gap(*(sole_corners(data.oMf[f], description.sole_half_size) for f in ids)))
    return np.array(gaps)


def sole_clearance(description, reference) -> float:
    """[m] the smallest plan-view gap between the soles of ``description`` over the saved q."""
    return float(kinematic_sole_clearance(reference.q, description).min())


def test_sole_polygon_gap_measures_distance_and_overlap():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    assert sole_polygon_gap(square, square + [3.0, 0.0]) == pytest.approx(1.0)
    assert sole_polygon_gap(square, square + [1.5, 0.5]) == pytest.approx(-0.5)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    diamond = square @ np.array([[c, s], [-s, c]])  # corners at distance sqrt(2) on the axes
    assert sole_polygon_gap(square, diamond + [1.0 + np.sqrt(2) + 0.1, 0.0]) == pytest.approx(0.1)


def test_soles_stay_a_centimetre_apart(planned):
    """At every knot, the two soles' rectangles (0.23 x 0.14 m, placed and turned as the planned
    q puts them, in plan view: a lifted sole counts as on the ground) are at least 1 cm apart."""
    result, _, name = planned
    gaps = kinematic_sole_clearance(result.reference.q)
    assert gaps.min() >= MIN_SOLE_CLEARANCE, f"{name}: soles {1000 * gaps.min():.1f} mm apart"


def test_shipped_default_walk_keeps_the_soles_apart():
    """The env's shipped default walk (envs/assets/default_walk.npz), from its saved q."""
    assert kinematic_sole_clearance(load_default_reference().q).min() >= MIN_SOLE_CLEARANCE


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MIRRORED_WALKS))
def test_right_hand_extremes_keep_the_soles_apart_and_the_bounds(name):
    """The default width's right-hand extremes (a 90° right turn, 0.2 m to the right) plan,
    keep the soles 1 cm apart at every knot and meet the physics bounds."""
    from tests.plans import admm_plan, admm_plans
    admm_plans(MIRRORED_WALKS.values())  # two at a time, on the first one
    result = admm_plan(MIRRORED_WALKS[name])
    assert kinematic_sole_clearance(result.reference.q).min() >= MIN_SOLE_CLEARANCE
    report = audit(robot.load_pinocchio_model(), result.reference, robot.SOLE_FRAMES, KNEES,
                   sole_half_size=robot.SOLE_HALF_SIZE)
    assert report.min_knee_flexion >= 0.3 and report.com_height_peak_to_peak < 0.03
    assert report.stance_sole_drift < 5e-4 and report.touchdown_speed < 0.15
    assert report.final_rest < 1e-2


def test_audit_sees_a_sinking_sole():
    """The audit is not blind: the whole robot lowered by 1 mm from knot 100 on (so every
    stance sole sinks 1 mm during its phase) is reported as drift and as a stored-CoM error."""
    model = robot.load_pinocchio_model()
    reference = load_default_reference()
    before = audit(model, reference, robot.SOLE_FRAMES, KNEES)
    assert before.stance_sole_drift < 5e-4
    q = reference.q.copy()
    q[100:, 2] -= 1e-3
    sunk = audit(model, dataclasses.replace(reference, q=q), robot.SOLE_FRAMES, KNEES)
    assert sunk.stance_sole_drift > 0.9e-3
    assert sunk.stored_com_error == pytest.approx(1e-3, rel=1e-6)


def test_limits_are_kept(planned):
    """Saved q within the model's joint ranges and tau within its effort limits (the MJCF's
    range and actuatorfrcrange), recomputed by the audit from the saved trajectory."""
    report = planned[1]
    assert report.joint_range_margin > 0.0
    assert report.torque_limit_margin > 0.0


def test_lift_offs_and_touch_downs_are_gradual(planned):
    """The leaving sole carries ≤ 10 % of m g on its last stance interval and the arriving one
    on its first; on the default walk no joint torque changes by more than 15 N m between
    consecutive intervals (46 N m when the load left the sole in one knot)."""
    report, name = planned[1], planned[2]
    assert report.liftoff_force_fraction <= 0.10
    assert report.touchdown_force_fraction <= 0.10
    if name == "default":
        assert report.max_torque_jump <= 15.0, f"at interval {report.max_torque_jump_knot}"
