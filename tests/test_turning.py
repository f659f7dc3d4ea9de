"""Turning and sideways walks (issue 8): the footsteps' geometry and validation, the rotated
cones of the centroidal problem, the reference's sole orientations and format versions, and the
env's sole-orientation reward and heading observation.

The planned walks themselves are audited in ``tests/test_walk_physics.py`` (consensus, cones in
the rotated soles, sole clearance from the planned q, final heading) and walked by the expert in
``tests/test_expert.py``.
"""

from __future__ import annotations

import json
import math

import crocoddyl
import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.errors import ReferenceFileError
from planner.gait import (LEFT, RIGHT, GaitParameters, build_gait, leading_side, sole_clearance,
                          yaw_rotation)
from planner.reference import FORMAT_VERSION, WalkingReference
from tests.test_walk_physics import TURNING_WALKS

LEG = 0.706  # HRP-2 legs' hip-to-sole distance [m] (robot.leg_length)


def _gait(params: GaitParameters):
    return build_gait(params, leg_length=LEG, sole_half_size=robot.SOLE_HALF_SIZE)


@pytest.mark.parametrize("walk", list(TURNING_WALKS))
def test_walk_ends_side_by_side_facing_and_displaced_as_asked(walk):
    p = TURNING_WALKS[walk]
    gait = _gait(p)
    heading = math.radians(p.n_steps * p.turn)
    np.testing.assert_allclose(gait.footstep_yaws[-1], [heading, heading], atol=1e-12)
    left, right = gait.footsteps[-1]
    # side by side: the right sole step_width to the right of the left one, in the final heading
    np.testing.assert_allclose(yaw_rotation(heading).T @ (left - right), [0, p.step_width, 0], atol=1e-12)
    # the sideways displacement: n_steps x lateral, in the path frame (for a walk that does not
    # turn, world y)
    if p.turn == 0:
        start_mid = gait.footsteps[0].mean(axis=0)
        assert gait.footsteps[-1].mean(axis=0)[1] - start_mid[1] == pytest.approx(p.n_steps * p.lateral, abs=1e-12)
    # the gait's nominal sole headings: each footstep's in stance, a smooth turn in swing
    # (minimum jerk: the peak rate is 15/8 of the mean over the swing)
    swing_turn = np.abs(np.diff(gait.footstep_yaws, axis=0)).max()
    assert np.abs(np.diff(gait.sole_yaws, axis=0)).max() <= 15 / 8 * swing_turn / (p.single_support / p.dt) + 1e-12
    peak = np.abs(gait.sole_yaw_rates).max()
    for k, side in gait.touchdown_knots():  # the heading arrives at rest (soft landing)
        assert abs(gait.sole_yaw_rates[k - 1, side]) <= 0.02 * peak
        assert gait.sole_yaw_rates[k, side] == 0.0


def test_leading_foot_is_on_the_side_of_the_turn():
    assert leading_side(GaitParameters(turn=10)) == LEFT
    assert leading_side(GaitParameters(turn=-10)) == RIGHT
    assert leading_side(GaitParameters(lateral=0.05)) == LEFT
    assert leading_side(GaitParameters(lateral=-0.05)) == RIGHT
    assert leading_side(GaitParameters()) == RIGHT  # straight walks: right foot first


def test_right_turn_mirrors_the_left_turn():
    left = _gait(GaitParameters(n_steps=6, turn=15))
    right = _gait(GaitParameters(n_steps=6, turn=-15))
    mirror = np.array([1.0, -1.0, 1.0])
    np.testing.assert_allclose(right.footsteps[:, ::-1] * mirror, left.footsteps, atol=1e-12)
    np.testing.assert_allclose(-right.footstep_yaws[:, ::-1], left.footstep_yaws, atol=1e-12)


def test_sideways_steps_never_bring_the_soles_closer_than_the_step_width():
    for lateral in (0.05, -0.05):
        gait = _gait(GaitParameters(n_steps=4, lateral=lateral))
        spacing = gait.footsteps[:, LEFT, 1] - gait.footsteps[:, RIGHT, 1]
        assert spacing.min() >= GaitParameters().step_width - 1e-12


@pytest.mark.parametrize("walk", list(TURNING_WALKS))
def test_soles_never_intersect_at_any_knot_of_the_gait(walk):
    """The nominal soles' rectangles (0.23 x 0.14 m) are apart at every knot, swing included
    (in plan view, so a lifted sole counts as on the ground). The planned soles are checked
    from the planned q in tests/test_walk_physics.py."""
    gap = sole_clearance(_gait(TURNING_WALKS[walk]), robot.SOLE_HALF_SIZE)
    assert gap.min() > 0.0


def test_rectangle_gap_is_the_distance_of_separated_soles():
    from planner.gait import _rectangle_gap
    half = robot.SOLE_HALF_SIZE
    assert _rectangle_gap(np.zeros(3), 0.0, np.array([0.0, 0.20, 0.0]), 0.0, half) == pytest.approx(0.06)
    assert _rectangle_gap(np.zeros(3), 0.0, np.array([0.0, 0.12, 0.0]), 0.0, half) == pytest.approx(-0.02)
    # a sole turned by 90 degrees in front of another: the gap along x
    assert _rectangle_gap(np.zeros(3), 0.0, np.array([0.30, 0.0, 0.0]), math.pi / 2, half) == pytest.approx(
        0.30 - 0.115 - 0.07)
    # corners: two soles turned by 45 degrees against each other overlap where axis-aligned boxes would not say
    assert _rectangle_gap(np.zeros(3), 0.0, np.array([0.0, 0.16, 0.0]), math.radians(45), half) < 0


@pytest.mark.parametrize("name, value, match", [
    ("turn", float("nan"), "'turn'.*finite"),
    ("turn", float("inf"), "'turn'.*finite"),
    ("lateral", float("nan"), "'lateral'.*finite"),
    ("turn", "10", "'turn'.*number"),
    ("turn", 25.0, "'turn'.*hips"),          # 3 steps: 37.5 deg between the feet
    ("lateral", 0.12, "'lateral'.*reach"),   # opens the stance to 0.48 m
])
def test_bad_turn_or_lateral_raises_naming_it(name, value, match):
    with pytest.raises(ValueError, match=match):
        build_gait(GaitParameters(step_width=0.2).replace(**{name: value}), leg_length=LEG)


def test_turning_needs_two_steps_and_clearance():
    with pytest.raises(ValueError, match="'turn'.*n_steps"):
        build_gait(GaitParameters(n_steps=1, turn=10))
    with pytest.raises(ValueError, match="'lateral'.*n_steps"):
        build_gait(GaitParameters(n_steps=1, lateral=0.05))  # one step cannot open and close
    # 0.16 m apart, the 0.14 m wide soles overlap as they turn
    with pytest.raises(ValueError, match="'turn'.*intersect.*step_width"):
        build_gait(GaitParameters(n_steps=6, turn=15, step_width=0.16), leg_length=LEG,
                   sole_half_size=robot.SOLE_HALF_SIZE)
    # 0.12 m apart they overlap standing side by side: straight walks are checked too
    with pytest.raises(ValueError, match="'step_width' = 0.12.*intersect"):
        build_gait(GaitParameters(step_width=0.12), leg_length=LEG, sole_half_size=robot.SOLE_HALF_SIZE)


EXTREMES = {
    "turn90": dict(n_steps=6, turn=15.0), "turn-90": dict(n_steps=6, turn=-15.0),
    "turn30-in-2": dict(n_steps=2, turn=15.0), "turn-60-in-4": dict(n_steps=4, turn=-15.0),
    "lateral0.2": dict(n_steps=4, lateral=0.05), "lateral-0.2": dict(n_steps=4, lateral=-0.05),
    "lateral0.15-in-3": dict(lateral=0.05), "turn90-lateral0.3": dict(n_steps=6, turn=15.0, lateral=0.05),
    "turn-90-lateral-0.3": dict(n_steps=6, turn=-15.0, lateral=-0.05),
}
"""Turns of ±15° and sideways steps of ±5 cm a step (steps of 0.40 m), at the default width."""


@pytest.mark.parametrize("walk", list(EXTREMES))
def test_default_width_keeps_a_centimetre_on_the_extremes(walk):
    """At the default step width, ±15° and ±5 cm a step build, and the nominal soles'
    rectangles (recomputed here from the gait's sole positions and headings) stay 1 cm apart
    at every knot, swing knots included."""
    from tests.test_walk_physics import MIN_SOLE_CLEARANCE, sole_polygon_gap
    gait = _gait(GaitParameters(**EXTREMES[walk]))
    hx, hy = robot.SOLE_HALF_SIZE
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    for k in range(gait.n_knots + 1):
        left, right = (gait.sole_positions[k, side, :2] + corners @ yaw_rotation(gait.sole_yaws[k, side])[:2, :2].T
                       for side in (LEFT, RIGHT))
        assert sole_polygon_gap(left, right) >= MIN_SOLE_CLEARANCE, (walk, k)


def test_straight_gait_is_unchanged_by_the_new_parameters():
    """turn = lateral = 0 gives the straight walk: identity sole headings, right foot first."""
    gait = build_gait(GaitParameters())
    assert not gait.turns and np.all(gait.sole_yaws == 0) and np.all(gait.footstep_yaws == 0)
    assert gait.phases[1].swing_side == RIGHT


# ---------------------------------------------------------------- centroidal cones
def test_centroidal_cone_of_a_rotated_sole_is_crocoddyls_rotated_cone():
    """The "mixed" form's variables y of a rotated stance sole: T-rows of
    crocoddyl.WrenchCone(R) A w as bounds, the other rows A_R T⁻¹ y; both equal
    WrenchCone(R, ...).A w for any world wrench w, and the wrench comes back unchanged."""
    from planner.centroidal import CentroidalProblem
    gait = _gait(GaitParameters(step_length=0.0, turn=20, step_width=0.22, dt=0.05, single_support=0.8,
                                double_support=0.2, initial_double_support=0.5, final_double_support=0.5))
    problem = CentroidalProblem(gait, 58.0, np.array([0.0, 0.0, 0.6]), robot.SOLE_HALF_SIZE, LEG)
    rotated = [key for key in problem.stance if gait.sole_yaws[key] != 0]
    assert rotated
    rng = np.random.default_rng(0)
    finite = problem._T_rows + problem._R_rows
    for key in rotated[::5]:
        R = gait.sole_rotation(*key)
        cone = crocoddyl.WrenchCone(R, 0.7, np.array([0.23, 0.14]), 4, True)
        A = np.array(cone.A)
        w = rng.normal(size=6) * [50, 50, 300, 10, 10, 5]
        y = problem._wrench_to_x(w, key)
        np.testing.assert_allclose(y, A[problem._T_rows] @ w, atol=1e-9)
        np.testing.assert_allclose(problem.cone_A[problem._R_rows] @ problem._T_inv @ y,
                                   A[problem._R_rows] @ w, atol=1e-9)
        x = problem._pack_x(np.zeros((problem.n + 1, 3)), np.zeros((problem.n + 1, 6)),
                            np.where(np.arange(2)[None, :, None] == key[1], w, 0) * np.ones((problem.n, 2, 6)))
        np.testing.assert_allclose(problem._unpack(x)[2][key], w, atol=1e-9)
        assert np.array_equal(np.array(cone.lb)[finite], problem.cone_lb[finite])


@pytest.fixture(scope="module")
def turning_centroidal_solutions():
    """The first centroidal solve of a 60-degree turn on the spot in each cone form."""
    from planner.centroidal import CentroidalProblem, CentroidalSettings
    model = robot.load_pinocchio_model()
    com0 = pin.centerOfMass(model, model.createData(), robot.half_sitting_configuration()).copy()
    gait = _gait(GaitParameters(step_length=0.0, turn=20.0, step_width=0.22))
    out = {}
    for form in ("mixed", "face", "span"):
        problem = CentroidalProblem(gait, 58.0, com0, robot.SOLE_HALF_SIZE, LEG,
                                    CentroidalSettings(cone_form=form))
        out[form] = problem.solve_initial()
    return gait, out


def test_centroidal_wrenches_of_a_turn_stay_in_their_rotated_soles(turning_centroidal_solutions):
    """Every stance wrench lies in crocoddyl.WrenchCone(R_sole) and its CoP, taken into the
    sole's frame, inside the turned 0.23 x 0.14 m rectangle (the CoPs of this walk stay within
    31 % of the half sizes, so this is a consistency check; the rotation of the rows themselves
    is checked against crocoddyl with random wrenches above)."""
    gait, solutions = turning_centroidal_solutions
    hx, hy = robot.SOLE_HALF_SIZE
    sol = solutions["mixed"]
    for k in range(gait.n_knots):
        for i in range(2):
            w = sol.wrenches[k, i]
            if not gait.contacts[k, i]:
                assert np.all(w == 0.0)
                continue
            R = gait.sole_rotation(k, i)
            cone = crocoddyl.WrenchCone(R, 0.7, np.array([2 * hx, 2 * hy]), 4, True)
            Aw = np.array(cone.A) @ w
            assert np.all(Aw >= np.array(cone.lb) - 1e-6) and np.all(Aw <= np.array(cone.ub) + 1e-6)
            f, tau = R.T @ w[:3], R.T @ w[3:]
            if f[2] > 1.0:
                cop = np.array([-tau[1] / f[2], tau[0] / f[2]])
                assert abs(cop[0]) <= hx + 1e-6 and abs(cop[1]) <= hy + 1e-6


def test_centroidal_cone_forms_agree_on_rotated_soles(turning_centroidal_solutions):
    """The face, mixed and span forms describe the same rotated polytopes: the same optimum."""
    _, solutions = turning_centroidal_solutions
    for form in ("face", "span"):
        assert solutions[form].cost == pytest.approx(solutions["mixed"].cost, rel=1e-5)
        np.testing.assert_allclose(solutions[form].com, solutions["mixed"].com, atol=1e-5)


# ---------------------------------------------------------------- reference format
def _small_reference(yaw: float = 0.3) -> WalkingReference:
    from tests.test_reference import make_reference
    ref = make_reference()
    R = ref.sole_rotations.copy()
    R[:, 0] = yaw_rotation(yaw)
    return WalkingReference(**{**{k: getattr(ref, k) for k in ref.__dataclass_fields__},
                               "sole_rotations": R, "meta": {**ref.meta, "format_version": FORMAT_VERSION}})


def test_sole_orientations_round_trip(tmp_path):
    ref = _small_reference()
    loaded = WalkingReference.load(ref.save(tmp_path / "walk.npz"))
    assert loaded.equals(ref)
    np.testing.assert_allclose(loaded.sole_yaws[:, 0], 0.3)
    np.testing.assert_allclose(loaded.sole_yaws[:, 1], 0.0)


def _rewrite(path, out, drop=(), meta_changes=None):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k not in drop}
    meta = json.loads(str(arrays.pop("meta")))
    for key, value in (meta_changes or {}).items():
        if value is None:
            meta.pop(key, None)
        else:
            meta[key] = value
    np.savez(out, meta=np.array(json.dumps(meta)), **arrays)
    return out


def test_version_1_files_load_flat_and_straight(tmp_path):
    from envs.default_reference import DEFAULT_REFERENCE
    old = _rewrite(DEFAULT_REFERENCE, tmp_path / "v1.npz", drop=("sole_rotations", "footstep_yaws"),
                   meta_changes={"format_version": None})
    ref = WalkingReference.load(old)
    assert np.array_equal(ref.sole_rotations, np.broadcast_to(np.eye(3), ref.sole_rotations.shape))
    assert np.array_equal(ref.footstep_yaws, np.zeros(ref.footsteps.shape[:2]))
    from envs.hrp2_walk import HRP2WalkEnv
    HRP2WalkEnv(reference=old).close()  # and drives the env


def test_bad_versions_fail_with_a_clear_message(tmp_path):
    from envs.default_reference import DEFAULT_REFERENCE
    later = _rewrite(DEFAULT_REFERENCE, tmp_path / "v9.npz", meta_changes={"format_version": 9})
    with pytest.raises(ReferenceFileError, match="format version 9"):
        WalkingReference.load(later)
    # a version-1 file cannot hold a turning walk: refused rather than read as straight
    meta = json.loads(str(np.load(DEFAULT_REFERENCE)["meta"]))
    turned = _rewrite(DEFAULT_REFERENCE, tmp_path / "v1turn.npz", drop=("sole_rotations", "footstep_yaws"),
                      meta_changes={"format_version": None, "gait": {**meta["gait"], "turn": 15.0}})
    with pytest.raises(ReferenceFileError, match="format version 1.*turn"):
        WalkingReference.load(turned)
    # a version-2 file without the key
    missing = _rewrite(DEFAULT_REFERENCE, tmp_path / "v2.npz", drop=("sole_rotations",))
    with pytest.raises(ReferenceFileError, match="sole_rotations"):
        WalkingReference.load(missing)


def test_shipped_default_walk_is_format_2_and_flat():
    from envs.default_reference import load_default_reference
    ref = load_default_reference()
    assert ref.meta["format_version"] == FORMAT_VERSION == 2
    assert np.array_equal(ref.sole_rotations, np.broadcast_to(np.eye(3), ref.sole_rotations.shape))


@pytest.mark.slow
def test_straight_walk_plans_as_before():
    """A re-plan of the default walk equals the shipped envs/assets/default_walk.npz to 1e-9 in
    every array the format had before issue 8 (checked bit-identical to the file of the commit
    before it when it was regenerated), and its new orientation keys are the identity."""
    from envs.default_reference import load_default_reference
    from planner.admm import plan_walk
    from planner.reference import ARRAY_KEYS, ORIENTATION_KEYS
    from scripts._hrp2 import hrp2_planner_arguments
    fresh = plan_walk(**hrp2_planner_arguments(), gait=GaitParameters()).reference
    shipped = load_default_reference()
    for key in ARRAY_KEYS:
        np.testing.assert_allclose(np.asarray(getattr(fresh, key), dtype=float),
                                   np.asarray(getattr(shipped, key), dtype=float), rtol=0, atol=1e-9,
                                   err_msg=key)
    assert set(ORIENTATION_KEYS) <= set(ARRAY_KEYS)


# ---------------------------------------------------------------- env
@pytest.fixture(scope="module")
def turning_plan():
    """A short turn on the spot (2 steps of 15 deg, dt 20 ms), planned once for the env tests."""
    from planner.admm import plan_walk
    from scripts._hrp2 import hrp2_planner_arguments
    gait = GaitParameters(n_steps=2, step_length=0.0, turn=10.0, single_support=0.6)
    return plan_walk(**hrp2_planner_arguments(), gait=gait)


@pytest.fixture(scope="module")
def turning_reference(turning_plan):
    return turning_plan.reference


def test_env_observes_sole_headings_and_rewards_sole_orientation(turning_reference):
    from envs.hrp2_walk import OBS_SLICES, HRP2WalkEnv
    from envs.robot import mj_to_pin
    ref = turning_reference
    env = HRP2WalkEnv(reference=ref)
    model = robot.load_pinocchio_model()
    data = model.createData()
    _, _ = env.reset(seed=0)
    seen = []
    for _ in range(60):
        obs, reward, terminated, truncated, info = env.step(env.expert_action())
        assert not terminated
        q, _ = mj_to_pin(env.data.qpos, env.data.qvel)
        pin.framesForwardKinematics(model, data, q)
        R = data.oMi[1].rotation
        k = int(round(env.time / ref.dt))
        for j in range(3):
            kk = min(k + 1 + j, ref.n_knots)
            for i in range(2):
                axis = R.T @ ref.sole_rotations[kk, i][:, 0]
                assert obs[OBS_SLICES["preview_sole_headings"]][2 * j + i] == pytest.approx(
                    math.atan2(axis[1], axis[0]), abs=1e-9)
        # the orientation error is the angle between the sole's frame and the reference's,
        # recomputed with Pinocchio (the sole frames are the MuJoCo sites)
        s = (env.time - ref.t[min(k, ref.n_knots - 1)]) / ref.dt
        angles = []
        for i, fid in enumerate(model.getFrameId(n) for n in robot.SOLE_FRAMES):
            k0 = min(int(env.time / ref.dt + 1e-9), ref.n_knots - 1)
            s = (env.time - ref.t[k0]) / ref.dt
            yaw = ref.sole_yaws[k0, i] + s * (ref.sole_yaws[k0 + 1, i] - ref.sole_yaws[k0, i])
            angles.append(np.linalg.norm(pin.log3(yaw_rotation(yaw).T @ data.oMf[fid].rotation)))
        assert info["sole_orientation_error_rad"] == pytest.approx(np.mean(angles), abs=2e-3)
        seen.append(obs[OBS_SLICES["preview_sole_headings"]].copy())
    assert np.ptp(np.array(seen)) > math.radians(5)  # the headings change along the turn


def test_soles_reward_falls_with_a_sole_turned_off_its_reference(turning_reference):
    from envs.hrp2_walk import HRP2WalkEnv
    env = HRP2WalkEnv(reference=turning_reference)
    env.reset(seed=0, options={"start_time": 0.0})
    _, _, _, _, info = env.step(env.expert_action())
    base = info["reward_soles"]
    w = env.reward_weights
    # the same state with the reference's soles turned by 0.2 rad: the term drops by
    # exp(-k_sole_orientation * Σθ²) with Σθ² = 2 (0.2)² (positions unchanged)
    turned = HRP2WalkEnv(reference=WalkingReference(**{
        **{k: getattr(turning_reference, k) for k in turning_reference.__dataclass_fields__},
        "sole_rotations": np.einsum("ij,...jk->...ik", yaw_rotation(0.2), turning_reference.sole_rotations)}))
    turned.reset(seed=0, options={"start_time": 0.0})
    _, _, _, _, info2 = turned.step(turned.expert_action())
    assert info2["sole_orientation_error_rad"] == pytest.approx(info["sole_orientation_error_rad"] + 0.2, abs=0.02)
    assert info2["reward_soles"] < base * math.exp(-w.k_sole_orientation * 2 * 0.15 ** 2)


# ---------------------------------------------------------------- figures
def test_sole_corners_are_the_turned_rectangle():
    from planner.plots import sole_corners
    corners = sole_corners(np.array([1.0, 2.0, 0.0]), math.pi / 2, (0.115, 0.07))
    np.testing.assert_allclose(corners[0], [1.0 - 0.07, 2.0 + 0.115], atol=1e-12)  # front-left
    edges = np.diff(np.vstack([corners, corners[:1]]), axis=0)
    np.testing.assert_allclose(sorted(np.linalg.norm(edges, axis=1)), [0.14, 0.14, 0.23, 0.23], atol=1e-12)


def _drawn(path):
    import matplotlib.image
    rgb = matplotlib.image.imread(path)[..., :3]
    return (rgb < 0.95).any(axis=2).mean(), (rgb.max(axis=2) - rgb.min(axis=2) > 0.2).mean()


def test_fig3_and_footsteps_figures_of_a_turning_walk(turning_plan, tmp_path):
    from planner.plots import com_xy_figure, footsteps_figure
    fig3 = com_xy_figure(turning_plan, tmp_path / "fig3.png", sole_half_size=robot.SOLE_HALF_SIZE)
    gaits = {name: _gait(params) for name, params in TURNING_WALKS.items()}
    steps = footsteps_figure(gaits, tmp_path / "footsteps.png", robot.SOLE_HALF_SIZE)
    for path in (fig3, steps):
        not_white, coloured = _drawn(path)
        assert not_white > 0.02 and coloured > 0.002, (path.name, not_white, coloured)


# ---------------------------------------------------------------- command line
def _plan_script():
    import importlib.util
    from pathlib import Path
    import sys
    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "scripts"))
    spec = importlib.util.spec_from_file_location("plan_script", root / "scripts" / "plan.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("argv, match", [
    (["--steps", "6", "--turn", "15", "--step-width", "0.16"], "--turn.*intersect"),
    (["--step-width", "0.12"], "--step-width.*intersect"),  # straight, soles overlapping
    (["--turn", "nan", "--step-width", "0.2"], "--turn.*finite"),
    (["--lateral", "0.2", "--step-width", "0.16"], "--lateral.*reach"),
])
def test_plan_script_refuses_bad_turns_before_solving(argv, match, tmp_path, capsys):
    """Refused before any solve, exit status 2, the message naming the flag (a value that is
    not a number at all already by the parser)."""
    plan = _plan_script()
    out = tmp_path / "walk.npz"
    try:
        status = plan.main(argv + ["--out", str(out)])
    except SystemExit as exc:
        status = exc.code
    assert status == 2
    import re
    assert re.search(match, capsys.readouterr().err)
    assert not out.exists()


def test_plan_script_passes_turn_and_lateral():
    args = _plan_script().parse_args(["--turn", "15", "--lateral", "-0.03"])
    assert (args.turn, args.lateral) == (15.0, -0.03)


def test_plan_script_turns_and_steps_sideways_at_the_default_width():
    """``--steps 6 --turn 15`` and ``--steps 4 --lateral 0.05`` plan at the default width: they
    are the walks planned and audited as "turn90" and "lateral0.2" in tests/test_walk_physics.py."""
    plan = _plan_script()
    for argv, walk in ((["--steps", "6", "--turn", "15"], "turn90"),
                       (["--steps", "4", "--lateral", "0.05"], "lateral0.2")):
        gait = plan.gait_from_args(plan.parse_args(argv))
        assert gait.step_width == GaitParameters().step_width  # the HRP-2 legs' default
        assert TURNING_WALKS[walk] == gait
        _gait(TURNING_WALKS[walk])  # accepted with the clearance check


def test_stance_configuration_widens_the_stance_in_place():
    """The IK that starts turning walks from their step width: soles flat, ±width/2 about their
    midpoint, CoM and base where half-sitting has them; an unreachable width raises."""
    from planner.admm import stance_configuration
    model = robot.load_pinocchio_model()
    q0 = robot.half_sitting_configuration()
    data0, data = model.createData(), model.createData()
    pin.framesForwardKinematics(model, data0, q0)
    q = stance_configuration(model, q0, robot.LEFT_SOLE, robot.RIGHT_SOLE, 0.24)
    pin.framesForwardKinematics(model, data, q)
    mid = 0.5 * sum(data0.oMf[model.getFrameId(f)].translation for f in robot.SOLE_FRAMES)
    for frame, sign in zip(robot.SOLE_FRAMES, (1.0, -1.0)):
        placement = data.oMf[model.getFrameId(frame)]
        np.testing.assert_allclose(placement.translation, mid + [0, sign * 0.12, 0], atol=1e-9)
        np.testing.assert_allclose(placement.rotation, data0.oMf[model.getFrameId(frame)].rotation, atol=1e-9)
    np.testing.assert_allclose(pin.centerOfMass(model, data, q), pin.centerOfMass(model, data0, q0), atol=1e-6)
    np.testing.assert_allclose(data.oMi[1].rotation, data0.oMi[1].rotation, atol=1e-7)
    assert q[model.joints[model.getJointId("RLEG_JOINT3")].idx_q] > 0.5  # knees still bent
    with pytest.raises(ValueError, match="'step_width'"):
        stance_configuration(model, q0, robot.LEFT_SOLE, robot.RIGHT_SOLE, 1.2)
