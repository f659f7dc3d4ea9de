"""The inverse-dynamics expert walks ADMM plans in HRP2Walk-v0.

Acceptance: 20/20 episodes with reset noise (seeds 0-19) reach the end of the walk without
falling, for the default walk and the other planned walks, at control steps of 10 ms, the env's
default 20 ms and 40 ms (the longest that works), all with 2 ms physics; and at 20 ms with
domain randomisation at its default ranges. The tracking bounds (CoM error RMS, final base
position error, final sole orientation error) are about 3× the values measured (the worst of
seeds 0-19, :data:`TRACKING_BOUNDS`), so that a regression of the expert's tracking shows.

Off the plan (issue 9), driven by the expert's action plus noise of std 1 or by uniform random
actions, every call stays under the iteration cap, returns finite torques within the limits and
reports its status; ``scripts/bench_expert.py`` times the worst call.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.default_reference import load_default_reference, standing_reference
from collections import Counter

from envs.expert import EXPERT_STATUSES, InverseDynamicsController, SolverSettings, wrench_cone
from envs.hrp2_walk import HRP2WalkEnv
from tests.test_walk_physics import TURNING_WALKS as _TURNING

CONTROL_STEPS = {  # name: (physics step [s], frame_skip)
    "10ms": (0.002, 5),
    "20ms": (0.002, 10),  # the env's default
    "40ms": (0.002, 20),  # the longest control step that works
}
OTHER_WALKS = {
    "4x0.30m": dict(n_steps=4, step_length=0.30),
    "ss0.6_ds0.1": dict(single_support=0.6, double_support=0.1),
    "step0.8": dict(step_length=0.8),  # the paper's "40 cm steps" read as soles 40 cm apart
}
TURNING_WALKS = {name: params.to_dict() for name, params in _TURNING.items()}
"""Issue 8's turning and sideways walks (tests/test_walk_physics.py), walked at the default
20 ms control step."""
TRACKING_BOUNDS = {  # (CoM error RMS [m], final base position error [m]); measured worst
    "stand": (0.003, None),  # 0.97 mm
    "one_episode": (0.004, 0.004),  # default walk, seed 0, 10 and 40 ms: 1.34-1.38 mm, 0.82-1.07 mm
    "walks": (0.006, 0.006),  # default, 4x0.30m, ss0.6_ds0.1 at 10-40 ms: 1.93 mm, 1.72 mm
    "step0.8": (0.009, 0.007),  # at 10 and 20 ms: 3.08 mm, 2.07 mm
    "step0.8@40ms": (0.02, 0.017),  # 12.9 mm, 5.67 mm: the hardest case (1.6x, 3x)
    "turning": (0.006, 0.005),  # turning and sideways walks: 1.85 mm, 1.47 mm
    "domain_randomization": (0.02, None),  # 7.83 mm (2.6x)
}
"""Bounds on the expert's tracking, about 3× the worst episode measured (seeds 0-19 of each
test, 2 ms physics, reset noise 0.01, the robot model of this commit); where 3× would loosen
the bound these tests had before (0.02 m), that bound is kept."""
TURNING_SOLE_ORIENTATION_BOUND = 0.015
"""[rad] the final sole orientation error on the turning walks; measured 4.5 mrad at worst."""


def run_episode(env, seed):
    env.reset(seed=seed)
    com_errors = []
    while True:
        _, _, terminated, truncated, info = env.step(env.expert_action())
        com_errors.append(info["com_error_m"])
        if terminated or truncated:
            return terminated, float(np.sqrt(np.mean(np.square(com_errors)))), info


@pytest.fixture(scope="session")
def planned_walks():
    """The ADMM plans of the other gaits (a few seconds of planning each, shared)."""
    from planner.gait import GaitParameters
    from tests.plans import admm_plans  # shared with tests/test_walk_physics.py
    gaits = {name: GaitParameters(**params) for name, params in {**OTHER_WALKS, **TURNING_WALKS}.items()}
    plans = admm_plans(gaits.values())
    return {"default": load_default_reference(), **{name: plan.reference for name, plan in zip(gaits, plans)}}


def test_wrench_cone_matches_crocoddyl():
    crocoddyl = pytest.importorskip("crocoddyl")
    cone = crocoddyl.WrenchCone(np.eye(3), 0.7, np.array([0.23, 0.14]), 4, True)
    a, lb, ub = wrench_cone(0.7)
    np.testing.assert_allclose(a, cone.A, atol=1e-12)
    assert np.array_equal(np.isinf(cone.ub), ub > 1e19)


def test_expert_stands():
    env = HRP2WalkEnv(reference=standing_reference(1.0))
    terminated, com_rms, info = run_episode(env, 0)
    assert not terminated and com_rms < TRACKING_BOUNDS["stand"][0]
    assert np.all(np.abs(env.expert_action()) <= 1.0)


@pytest.mark.parametrize("control", ["10ms", "40ms"])
def test_expert_walks_one_episode(control):
    timestep, frame_skip = CONTROL_STEPS[control]
    env = HRP2WalkEnv(timestep=timestep, frame_skip=frame_skip)
    terminated, com_rms, info = run_episode(env, 0)
    assert not terminated and info["time"] == pytest.approx(env.reference.duration)
    com_bound, base_bound = TRACKING_BOUNDS["one_episode"]
    assert com_rms < com_bound
    assert info["base_position_error_m"] < base_bound


def test_kkt_shortcut_equals_full_qp():
    """Where no inequality is active the KKT solution is the QP's optimum: proxsuite agrees; where
    one is, the proxsuite result satisfies the cones and torque limits."""
    env = HRP2WalkEnv(timestep=0.002, frame_skip=5)
    expert = env.expert
    full = InverseDynamicsController(env.reference)
    full._feasible = lambda *args, **kwargs: False  # always the inequality-constrained QP
    env.reset(seed=1)
    shortcut = 0
    for _ in range(150):
        qpos, qvel, t = env.data.qpos.copy(), env.data.qvel.copy(), env.time
        calls = expert.qp_calls
        tau = expert.torques(qpos, qvel, t)
        tau_full = full.torques(qpos, qvel, t)
        if expert.qp_calls == calls:
            shortcut += 1
            np.testing.assert_allclose(tau, tau_full, atol=1e-3 * np.max(np.abs(tau)))
        env.step(tau / env.tau_max)
    assert shortcut > 100
    assert full.failures == 0
    assert full.counts["failed"] == 0 and full.counts["optimal"] > 100


def drive_off_plan(env, driver: str, episodes: int = 20):
    """Run ``episodes`` episodes driven by ``driver`` ("noisy": the expert's action plus N(0, 1)
    noise; "uniform": uniform random actions), checking each expert call and its report in
    ``info``; returns the statuses counted."""
    st = env.expert.solver
    rng = np.random.default_rng(0)
    statuses = Counter()
    for episode in range(episodes):
        env.reset(seed=episode)
        seen = Counter()
        while True:
            action = env.expert_action()
            status = env.expert.last_status
            assert status.status in EXPERT_STATUSES
            assert status.outer_iterations <= st.max_iter_hard + st.max_iter
            assert status.iterations <= status.outer_iterations * st.max_iter_in
            # (torques = action · τ_max: finite and within the limits)
            assert action.dtype == np.float32 and np.all(np.isfinite(action))
            assert np.all(np.abs(action) <= 1.0)
            seen[status.status] += 1
            if driver == "noisy":
                executed = np.clip(action + rng.normal(0.0, 1.0, 12), -1.0, 1.0)
            else:
                executed = rng.uniform(-1.0, 1.0, 12)
            _, _, terminated, truncated, info = env.step(executed)
            assert info["expert_status"] == status.status
            assert info["expert_slack"] == status.slack and info["expert_iterations"] == status.iterations
            assert info["expert_relaxed"] == seen["relaxed"]
            assert info["expert_failed"] == seen["failed"]
            if terminated or truncated:
                break
        statuses.update(seen)
    return statuses


@pytest.mark.parametrize("driver", ["noisy", "uniform"])
def test_expert_is_bounded_and_reports_off_the_plan(driver):
    statuses = drive_off_plan(HRP2WalkEnv(), driver)
    # the noise does take the robot where the hard QP fails: the soft QP is exercised (a call
    # the time limit cuts, on a loaded machine, is "failed" rather than "relaxed")
    assert statuses["relaxed"] + statuses["failed"] > 0.2 * sum(statuses.values()), statuses


def test_expert_caps_hold_when_tight():
    """With caps of one iteration and a negligible time limit the expert still returns finite
    torques within the limits, and says it failed."""
    tight = SolverSettings(max_iter_hard=1, max_iter=1, chunk_iter=1, time_limit=1e-9)
    statuses = drive_off_plan(HRP2WalkEnv(expert_solver=tight), "noisy", episodes=3)
    assert statuses["failed"] > 0, statuses
    limited = SolverSettings(time_limit=1e-9, chunk_iter=2)
    env = HRP2WalkEnv(expert_solver=limited)
    drive_off_plan(env, "uniform", episodes=3)  # one chunk per QP: at most 2 + 2 outer iterations
    assert env.expert.last_status.outer_iterations <= 4


def test_expert_status_is_none_when_not_called(env=None):
    env = HRP2WalkEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(12))
    assert info["expert_status"] == "none" and info["expert_slack"] == 0.0
    env.expert_action()
    _, _, _, _, info = env.step(np.zeros(12))
    assert info["expert_status"] in EXPERT_STATUSES


def _walk_states(n=40, seed=0, noise=0.05):
    """(qpos, qvel, t) along an expert-driven episode of the default walk, with action noise so
    that the states leave the plan (both solver paths, stance and swing)."""
    env = HRP2WalkEnv()
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        states.append((env.data.qpos.copy(), env.data.qvel.copy(), env.time))
        _, _, terminated, truncated, _ = env.step(
            np.clip(env.expert_action() + noise * rng.standard_normal(12), -1, 1))
        if terminated or truncated:
            break
    return env.reference, states


def test_expert_tables_follow_reference_switches():
    """A controller switched to another reference and back answers exactly like controllers
    built for each (the per-reference tables are cached and restored as a whole), on the KKT
    shortcut (proxsuite's iterates are not bit-reproducible)."""
    walk, states = _walk_states()
    standing = standing_reference(duration=walk.duration)
    switched = InverseDynamicsController(walk)
    compared = 0
    for reference in (standing, walk, standing):
        switched.set_reference(reference)
        fresh = InverseDynamicsController(reference)
        for qpos, qvel, t in states:
            expected = fresh.torques(qpos, qvel, t)
            tau = switched.torques(qpos, qvel, t)
            assert switched.last_status.qp == fresh.last_status.qp
            if not fresh.last_status.qp:
                assert np.array_equal(tau, expected)
                compared += 1
    assert compared >= 15


def test_expert_kkt_solution_satisfies_the_dynamics_and_contacts():
    """On the shortcut, the solution satisfies the floating-base dynamics and keeps the stance
    soles still (J a + J̇ v = −K_c J v), checked with Pinocchio's own RNEA and frame
    accelerations at the state (not the controller's matrices)."""
    import pinocchio as pin
    from envs.robot import mj_to_pin
    walk, states = _walk_states()
    expert = InverseDynamicsController(walk)
    model, data = expert.model, expert.model.createData()
    checked = 0
    for qpos, qvel, t in states:
        tau = expert.torques(qpos, qvel, t)
        if expert.last_status.qp:
            continue
        q, v = mj_to_pin(qpos, qvel)
        x = expert.last_solution
        a, f = x[:expert.nv], x[expert.nv:].reshape(2, 6)
        k = min(int(t / (walk.t[1] - walk.t[0]) + 1e-9), len(walk.t) - 2)
        contacts = walk.contacts[k]
        # inverse dynamics with the contact wrenches (world-aligned, at the sole origins)
        pin.forwardKinematics(model, data, q, v, a)
        pin.updateFramePlacements(model, data)
        generalised = pin.rnea(model, data, q, v, a).copy()
        for i, name in enumerate(("LLEG_SOLE", "RLEG_SOLE")):
            fid = model.getFrameId(name)
            J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            generalised -= J.T @ f[i]
            if contacts[i]:
                acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector
                np.testing.assert_allclose(acc, -expert.gains.kd_contact * (J @ v), atol=1e-6)
            else:
                np.testing.assert_allclose(f[i], 0.0, atol=1e-9)
        np.testing.assert_allclose(generalised[:6], 0.0, atol=1e-6 * (1 + np.abs(generalised).max()))
        np.testing.assert_allclose(generalised[6:], tau, atol=1e-6 * (1 + np.abs(tau).max()))
        checked += 1
    assert checked >= 10


def test_solver_settings_out_of_range_raise():
    for name, value in [("max_iter", 0), ("chunk_iter", 1.5), ("time_limit", 0.0),
                        ("w_slack", -1.0), ("eps_abs", float("nan"))]:
        with pytest.raises(ValueError, match=name):
            SolverSettings(**{name: value})


@pytest.mark.slow
@pytest.mark.parametrize("control", list(CONTROL_STEPS))
@pytest.mark.parametrize("walk", ["default", *OTHER_WALKS])
def test_expert_walks_twenty_noisy_episodes(planned_walks, walk, control):
    timestep, frame_skip = CONTROL_STEPS[control]
    env = HRP2WalkEnv(reference=planned_walks[walk], timestep=timestep, frame_skip=frame_skip,
                      reset_noise_scale=0.01)
    results = [run_episode(env, seed) for seed in range(20)]
    assert sum(not r[0] for r in results) == 20, "episodes that did not fall"
    assert all(r[2]["time"] == pytest.approx(env.reference.duration) for r in results)
    key = "walks" if walk != "step0.8" else ("step0.8@40ms" if control == "40ms" else "step0.8")
    com_bound, base_bound = TRACKING_BOUNDS[key]
    assert max(r[1] for r in results) < com_bound, "CoM tracking error RMS"
    assert max(r[2]["base_position_error_m"] for r in results) < base_bound, "final base position"


@pytest.mark.slow
@pytest.mark.parametrize("walk", list(TURNING_WALKS))
def test_expert_walks_twenty_noisy_episodes_of_turning_walks(planned_walks, walk):
    """Issue 8: 20/20 with reset noise (seeds 0-19) on each turning or sideways walk, with the
    CoM and final-position bounds of TRACKING_BOUNDS["turning"], and the soles' orientation tracked."""
    env = HRP2WalkEnv(reference=planned_walks[walk], reset_noise_scale=0.01)
    results = [run_episode(env, seed) for seed in range(20)]
    assert sum(not r[0] for r in results) == 20, "episodes that did not fall"
    assert all(r[2]["time"] == pytest.approx(env.reference.duration) for r in results)
    com_bound, base_bound = TRACKING_BOUNDS["turning"]
    assert max(r[1] for r in results) < com_bound, "CoM tracking error RMS"
    assert max(r[2]["base_position_error_m"] for r in results) < base_bound, "final base position"
    assert max(r[2]["sole_orientation_error_rad"] for r in results) < TURNING_SOLE_ORIENTATION_BOUND, (
        "final sole orientation")


@pytest.mark.slow
@pytest.mark.parametrize("walk", ["default", *OTHER_WALKS])
def test_expert_walks_twenty_noisy_episodes_with_domain_randomization(planned_walks, walk):
    env = HRP2WalkEnv(reference=planned_walks[walk], reset_noise_scale=0.01,
                      domain_randomization=True)
    results = [run_episode(env, seed) for seed in range(20)]
    assert sum(not r[0] for r in results) == 20, "episodes that did not fall"
    assert max(r[1] for r in results) < TRACKING_BOUNDS["domain_randomization"][0], (
        "CoM tracking error RMS")
    assert len({r[2]["floor_friction"] for r in results}) == 20  # each episode randomised anew


def _near_the_cone_boundary(violation, rng) -> np.ndarray:
    """A wrench on a random ray from a strictly inside one (f_z alone), at a violation of
    ±10^u, u uniform in [-7, -2] (inside for -, outside for +), found by bisection on the
    ray (``violation`` is convex along it: the largest of affine rows)."""
    w0 = np.array([0.0, 0.0, rng.uniform(50.0, 500.0), 0.0, 0.0, 0.0])
    while True:
        d = rng.normal(0.0, 1.0, 6) * np.array([100.0, 100.0, 100.0, 5.0, 5.0, 5.0])
        far = 1.0
        while violation(w0 + far * d) <= 1.0 and far < 1e6:
            far *= 2.0
        if violation(w0 + far * d) > 1.0:
            break  # (a ray that stays in the cone is drawn again)
    target = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-7, -2)
    target = max(target, 0.5 * violation(w0))  # (inside, not deeper than the start)

    def root(a, b):  # violation(w0 + a d) <= target < violation(w0 + b d)
        for _ in range(200):
            m = 0.5 * (a + b)
            if violation(w0 + m * d) <= target:
                a = m
            else:
                b = m
        return a if target < 0 else b
    return w0 + root(0.0, far) * d


def test_kkt_feasibility_check_is_the_stance_cones_and_the_torque_limits():
    """``_feasible`` decides whether the KKT solution is returned without the QP: it is true iff
    every torque is within its limit (inclusive, as the returned torques are clipped) and each
    *stance* sole's wrench, rotated into that sole's frame, lies in :func:`wrench_cone`'s
    polytope ``lb <= A w <= ub`` to 1e-9; a swinging sole's wrench is not checked. Wrenches on
    rays from a strictly inside one, ending inside or outside by 1e-7 to 1e-2 (N, N m), soles
    turned by random rotations; the verdict recomputed from the polytope's rows."""
    import pinocchio as pin
    expert = InverseDynamicsController(standing_reference(0.2))
    A, lb, ub = wrench_cone(expert.gains.friction)
    nv, rng = expert.nv, np.random.default_rng(3)

    def violation(w):  # the largest amount by which w leaves lb <= A w <= ub (<= 0: inside)
        return float(max((A @ w - ub).max(), (lb - A @ w).max()))

    verdicts = {True: 0, False: 0}
    margins = []
    for draw in range(300):
        rotations = [pin.exp3(rng.normal(0.0, 1.0, 3)) for _ in range(2)]
        local = [_near_the_cone_boundary(violation, rng) for _ in range(2)]
        contacts = [(True, True), (True, False), (False, True)][draw % 3]
        x = np.zeros(expert.n)
        for i, (R, w) in enumerate(zip(rotations, local)):
            expert._sole_placements[i, :3, :3] = R
            x[nv + 6 * i:nv + 6 * i + 3] = R @ w[:3]
            x[nv + 6 * i + 3:nv + 6 * i + 6] = R @ w[3:]
        tau = expert.tau_max * rng.uniform(-1.0, 1.0, 12)
        expected = all(violation(w) <= 1e-9 for w, c in zip(local, contacts) if c)
        margins += [violation(w) for w, c in zip(local, contacts) if c]
        assert expert._feasible(x, tau, contacts) == expected, draw
        verdicts[expected] += 1
        # a torque over its limit makes it infeasible; one at its limit does not
        j = draw % 12
        over = tau.copy()
        over[j] = np.sign(rng.uniform(-1, 1)) * (expert.tau_max[j] + 10.0 ** rng.uniform(-6, 0))
        assert not expert._feasible(x, over, contacts)
        at = tau.copy()
        at[j] = expert.tau_max[j] * (1 if draw % 2 else -1)
        assert expert._feasible(x, at, contacts) == expected
        # a swinging sole's wrench does not count, however far outside
        if not all(contacts):
            swing = contacts.index(False)
            far = x.copy()
            far[nv + 6 * swing + 2] = -1e3
            assert expert._feasible(far, tau, contacts) == expected
    assert min(verdicts.values()) >= 60  # both verdicts, many times
    margins = np.array(margins)
    assert ((margins > 1e-9) & (margins < 1e-2)).sum() >= 60  # outside by far less than 1 N


def _off_plan_states(n_episodes=4, steps=25, std=1.0):
    """(qpos, qvel, t) visited by the expert's action plus N(0, std²) noise, from starts 0.4 s
    apart."""
    env = HRP2WalkEnv(expert_solver={"time_limit": 1e6})
    rng = np.random.default_rng(0)
    states = []
    for episode in range(n_episodes):
        env.reset(seed=episode, options={"start_time": 0.4 * episode})
        for _ in range(steps):
            states.append((env.data.qpos.copy(), env.data.qvel.copy(), env.time))
            action = np.clip(env.expert_action() + rng.normal(0.0, std, 12), -1, 1)
            if any(env.step(action)[2:4]):
                break
    return env.reference, states


def test_expert_qp_status_reports_what_the_solve_did():
    """Off the plan, each call's :class:`ExpertStatus` says what was solved: ``qp`` iff
    ``qp_calls`` went up (by one); the KKT shortcut's status is (optimal, 0, 0, 0); a QP call
    has at least one outer iteration and at least as many inner ones; its slack is the largest
    residual |J_i a − b_i| of the stance rows (the rows the soft QP relaxes) at the returned
    solution, to the solver's tolerance (0 for a hard QP, whose rows hold), and a solved soft
    QP is "relaxed" iff that slack exceeds ``slack_tolerance``. With the hard QP capped at one
    outer iteration and a tolerance of 1 m/s², soft QPs settle on either side of it (some
    "optimal" with a slack > 0); with both capped every QP call fails, and ``failures``
    counts them."""
    reference, states = _off_plan_states()
    settings = {"default": SolverSettings(time_limit=1e6),
                "hard capped": SolverSettings(max_iter_hard=1, time_limit=1e6, slack_tolerance=1.0),
                "both capped": SolverSettings(max_iter_hard=1, max_iter=1, chunk_iter=1,
                                              time_limit=1e6)}
    seen = {}
    for name, st in settings.items():
        expert = InverseDynamicsController(reference, solver=st)
        statuses = []
        for qpos, qvel, t in states:
            calls = expert.qp_calls
            expert.torques(qpos, qvel, t)
            s = expert.last_status
            assert expert.qp_calls - calls == int(s.qp), (name, s)
            statuses.append(s)
            if not s.qp:
                assert s == ("optimal", 0.0, 0, 0, False)
                continue
            assert isinstance(s.outer_iterations, int) and isinstance(s.iterations, int)
            assert 1 <= s.outer_iterations <= s.iterations, (name, s)
            if s.status == "failed":
                continue
            x = expert.last_solution
            residual = max(float(np.abs(expert._A[6 + 6 * i:12 + 6 * i] @ x
                                        - expert._b[6 + 6 * i:12 + 6 * i]).max()) for i in range(2))
            assert isinstance(s.slack, float)
            if s.slack == 0.0:  # the hard QP
                assert s.status == "optimal" and residual <= st.eps_abs, (name, s, residual)
            else:
                assert abs(s.slack - residual) <= st.eps_abs_soft, (name, s, residual)
                assert (s.status == "relaxed") == (s.slack > st.slack_tolerance), (name, s)
        seen[name] = statuses
        if name == "both capped":
            failed = sum(s.status == "failed" for s in statuses)
            assert failed == sum(s.qp for s in statuses) > 10
            assert expert.failures == expert.counts["failed"] == failed
    default = seen["default"]
    assert sum(not s.qp for s in default) >= 3 and sum(s.qp and s.slack == 0.0 for s in default) >= 3
    assert sum(s.status == "relaxed" for s in default) >= 3
    soft_optimal = [s for s in seen["hard capped"] if s.qp and s.status == "optimal" and s.slack > 0]
    assert len(soft_optimal) >= 3, seen["hard capped"]


def test_expert_qp_after_a_non_finite_kkt_solve_starts_from_zero(monkeypatch):
    """Where the KKT system gives no finite solution (a singular system: LAPACK's ``info`` > 0
    with NaNs, or NaNs in the primal part alone), the QP is warm-started from zero instead and
    returns the same torques as after a finite KKT solve (to the 10⁻³ · max|τ| of the
    KKT-versus-QP comparison above), on the off-plan states where the QP was needed. From zero
    the soft QP needs more iterations than from the KKT point: it gets 10× the default cap
    (with the default's 100 it stopped at the cap on one of these states in 2 of 6 full runs
    of the suite, not reproduced alone), as what is tested is where it starts."""
    import envs.expert as expert_module
    reference, states = _off_plan_states()
    st = SolverSettings(time_limit=1e6)
    plain = InverseDynamicsController(reference, solver=st)
    wanted = []
    for qpos, qvel, t in states:
        tau = plain.torques(qpos, qvel, t)
        if plain.last_status.qp and plain.last_status.status != "failed":
            wanted.append((qpos, qvel, t, tau))
    assert len(wanted) >= 10
    dgesv = expert_module.lapack.dgesv
    for broken in ("all", "primal"):
        def nan_dgesv(K, rhs, broken=broken):
            lu, piv, x_y, info = dgesv(K, rhs)
            x_y = x_y.copy()
            x_y[:K.shape[0] if broken == "all" else plain.n] = np.nan
            return lu, piv, x_y, (1 if broken == "all" else info)
        monkeypatch.setattr(expert_module.lapack, "dgesv", nan_dgesv)
        cold = InverseDynamicsController(reference, solver=SolverSettings(time_limit=1e6, max_iter=1000))
        for k, (qpos, qvel, t, tau) in enumerate(wanted):
            got = cold.torques(qpos, qvel, t)
            assert cold.last_status.qp and cold.last_status.status != "failed", (broken, k)
            np.testing.assert_allclose(got, tau, atol=1e-3 * np.max(np.abs(tau)),
                                       err_msg=f"{broken} {k}")
        monkeypatch.setattr(expert_module.lapack, "dgesv", dgesv)



def _open_loop_states(n_episodes=6, steps=25, std=0.3):
    """(qpos, qvel, t) visited by the reference's torques plus N(0, std²) noise (normalised),
    from starts 0.2 s apart: off-plan states that do not depend on the expert's code."""
    env = HRP2WalkEnv()
    rng = np.random.default_rng(0)
    states = []
    for episode in range(n_episodes):
        env.reset(seed=episode, options={"start_time": 0.2 * episode})
        for _ in range(steps):
            states.append((env.data.qpos.copy(), env.data.qvel.copy(), env.time))
            k = min(int(round(env.time / env.dt)), len(env.reference.tau) - 1)
            action = env.reference.tau[k] / env.tau_max + rng.normal(0.0, std, 12)
            if any(env.step(np.clip(action, -1, 1))[2:4]):
                break
    return env.reference, states


def test_expert_qp_soft_stage_settles_off_the_plan():
    """``SolverSettings``: proxsuite's default BCL update stalls on the soft QP or wrongly
    declares it infeasible off the plan; the plain update, resumed after a numerical
    infeasibility verdict, settles it: with no time limit, none of the QP calls on ~100
    off-plan states (reached without the expert) fails, and the QPs there need both stages
    (some hard QPs solve, some calls are relaxed)."""
    reference, states = _open_loop_states()
    expert = InverseDynamicsController(reference, solver=SolverSettings(time_limit=1e6))
    for qpos, qvel, t in states:
        expert.torques(qpos, qvel, t)
    assert len(states) >= 100 and expert.qp_calls >= 50
    assert expert.counts["failed"] == 0 and expert.failures == 0, expert.counts
    assert expert.counts["relaxed"] >= 10


def test_expert_status_in_info_is_the_call_made_at_the_steps_start():
    """``info``'s expert entries (``expert_status``, ``expert_slack``, ``expert_iterations``)
    are those of the :meth:`expert_action` call made at the state the step started from, the
    ``"none"`` / 0 / 0 defaults when no call was made there, and ``expert_relaxed`` /
    ``expert_failed`` count this episode's calls, checked against the expert's own
    ``last_status`` recorded here call by call. Uniform random actions take the robot off the
    plan, so that relaxed calls (slack > 0, iterations > 0) are among those reported."""
    env = HRP2WalkEnv()
    rng = np.random.default_rng(3)
    reported = Counter()
    for episode in range(2):
        env.reset(seed=episode)
        seen = Counter()
        for step in range(40):
            status = None
            if step % 3 != 2:  # two steps of three from a state the expert was asked about
                env.expert_action()
                status = env.expert.last_status
                seen[status.status] += 1
            _, _, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, 12))
            if status is None:
                assert (info["expert_status"], info["expert_slack"], info["expert_iterations"]) == ("none", 0.0, 0)
            else:
                assert (info["expert_status"], info["expert_slack"], info["expert_iterations"]) == (
                    status.status, status.slack, status.iterations)
                reported[status.status] += 1
                if status.status == "relaxed":
                    assert info["expert_slack"] > 0 and info["expert_iterations"] > 0
            assert (info["expert_relaxed"], info["expert_failed"]) == (seen["relaxed"], seen["failed"])
            if terminated or truncated:
                break
    assert reported["relaxed"] > 0, reported


def test_expert_status_in_residual_mode_is_the_steps_own_expert_call():
    """In the ``"residual"`` mode the step calls the expert at its start state: ``info`` then
    reports that call (not ``"none"``), whether or not :meth:`expert_action` was called before."""
    env = HRP2WalkEnv(action_mode="residual")
    env.reset(seed=0)
    rng = np.random.default_rng(4)
    for step in range(6):
        if step % 2:
            env.expert_action()  # (the step reuses this call: the same state)
        _, _, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, 12))
        status = env.expert.last_status  # the last call: the one made at the step's start
        assert info["expert_status"] == status.status != "none"
        assert (info["expert_slack"], info["expert_iterations"]) == (status.slack, status.iterations)
        assert not terminated and not truncated


def test_compiled_state_conversion_is_mj_to_pin():
    """The expert's compiled MuJoCo -> Pinocchio conversion is :func:`envs.robot.mj_to_pin`,
    also for a quaternion that is not of unit norm (its rotation is the normalised one's)."""
    from envs._expert_kernels import mujoco_to_pinocchio
    from envs.robot import mj_to_pin
    rng = np.random.default_rng(3)
    for scale in (1.0, 0.7, 1.3):
        qpos, qvel = rng.normal(size=19), rng.normal(size=18)
        qpos[3:7] *= scale / np.linalg.norm(qpos[3:7])
        q, v = np.empty(19), np.empty(18)
        mujoco_to_pinocchio(qpos, qvel, q, v)
        q_ref, v_ref = mj_to_pin(qpos, qvel)
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-14)


def test_compiled_kkt_assembly_is_the_task_stack_of_the_state():
    """After a call, the KKT system the compiled assembly wrote is the one of the docstring,
    rebuilt here with numpy from Pinocchio's terms at the same state: H = SᵀS (S with its state
    rows: CoM J_c, swing J_i, torque T, all weighted), Aᵀ beside it, the right-hand side
    [Sᵀr; b] with [r; b] = w ⊙ ρ − G z (the dense G of ``_rhs_map``, z from Pinocchio), and
    T = [M_j, −J_f,jᵀ]; in single and double support."""
    import math

    import pinocchio as pin

    from envs.robot import mj_to_pin
    reference, states = _off_plan_states(n_episodes=4, steps=6, std=0.3)
    expert = InverseDynamicsController(reference, solver=SolverSettings(time_limit=1e6))
    model, data = expert.model, expert.model.createData()
    n, nv = expert.n, expert.nv
    modes = set()
    for qpos, qvel, t in states:
        expert.torques(qpos, qvel, t)
        q, v = mj_to_pin(qpos, qvel)
        tt = min(max(float(t), expert._t_first), expert._t_last)
        k, s = expert._knot(tt)
        q_ref = expert._q[k] + s * expert._q_diff[k]
        q_ref[3:7] /= math.sqrt(q_ref[3:7] @ q_ref[3:7])
        contacts = expert._contact_list[k + 1] if s >= 1.0 else expert._contact_list[k]
        modes.add(contacts)
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J_com = pin.jacobianCenterOfMass(model, data, q).copy()
        pin.centerOfMass(model, data, q, v, np.zeros(nv))
        com, acom = data.com[0].copy(), data.acom[0].copy()  # c and J̇_c v
        J = np.vstack([pin.computeFrameJacobian(model, data, q, f, pin.LOCAL_WORLD_ALIGNED)
                       for f in expert.sole_ids])
        pin.forwardKinematics(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        drift = np.concatenate([pin.getFrameClassicalAcceleration(model, data, f, pin.LOCAL_WORLD_ALIGNED).vector
                                for f in expert.sole_ids])
        p = np.concatenate([data.oMf[f].translation for f in expert.sole_ids])
        log = np.zeros(6)
        for i, f in enumerate(expert.sole_ids):
            if not contacts[i]:
                R_ref = expert._sole_rot[k, i] @ pin.exp3(s * expert._sole_omega[k, i])
                log[3 * i:3 * i + 3] = pin.log3(R_ref @ data.oMf[f].rotation.T)
        M = pin.crba(model, data, q).copy()
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v).copy()
        z = np.concatenate([pin.difference(model, q, q_ref), v, com, J_com @ v, acom, J @ v, p,
                            log, drift, h])
        w, G = expert._rhs_maps[contacts]
        rb = w * (expert._rb_table[k] + s * expert._rb_diff[k]) - G @ z
        n_r = expert._S.shape[0]
        r, b = rb[:n_r], rb[n_r:]
        T = np.hstack([M[6:], -J[:, 6:].T])
        S = expert._S.copy()
        S[nv + 12:nv + 15, :nv] = expert._s_com * J_com
        for i in range(2):
            rows = slice(nv + 15 + 6 * i, nv + 21 + 6 * i)
            S[rows, :nv] = 0.0 if contacts[i] else expert._s_sw * J[6 * i:6 * i + 6]
        S[nv + 27:] = expert._s_tau * T
        A = np.zeros((18, n))
        A[:6, :nv], A[:6, nv:] = M[:6], -J[:, :6].T
        for i in range(2):
            rows = slice(6 + 6 * i, 12 + 6 * i)
            if contacts[i]:
                A[rows, :nv] = J[6 * i:6 * i + 6]
            else:
                A[rows, nv + 6 * i:nv + 6 * i + 6] = np.eye(6)
        K = np.block([[S.T @ S, A.T], [A, np.zeros((18, 18))]])
        scale = np.abs(K).max()
        np.testing.assert_allclose(expert._K, K, rtol=0, atol=1e-10 * scale)
        np.testing.assert_allclose(expert._rhs, np.r_[S.T @ r, b], rtol=0,
                                   atol=1e-10 * max(np.abs(np.r_[S.T @ r, b]).max(), 1.0))
        np.testing.assert_allclose(expert._T, T, rtol=0, atol=1e-10 * np.abs(T).max())
        np.testing.assert_allclose(expert._S, S, rtol=0, atol=1e-10 * np.abs(S).max())
    assert (True, True) in modes and modes & {(True, False), (False, True)}, modes


def test_proxsuite_runs_its_portable_build_in_a_fresh_process():
    """The expert's QPs run on proxsuite's portable build (envs/_proxsuite.py), whose results do
    not depend on the heap: imported first, as the env imports it, in a fresh interpreter."""
    import subprocess
    import sys
    code = "import envs.expert; from envs._proxsuite import BUILD; print(BUILD)"
    done = subprocess.run([sys.executable, "-W", "error::RuntimeWarning", "-c", code], capture_output=True,
                          text=True, timeout=120, cwd=str(__import__("pathlib").Path(__file__).parents[1]))
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "proxsuite.proxsuite_pywrap"
