"""The consensus-MPC expert of HRP2Walk-v0 (``expert="mpc"``): it re-plans at its rate, walks,
is deterministic, starts each plan at the measured state, and keeps the last plan past its
time bound."""

from __future__ import annotations

import numpy as np
import pytest

from envs.hrp2_walk import HRP2WalkEnv
from envs.robot import mj_to_pin


@pytest.fixture(scope="module")
def mpc_env():
    env = HRP2WalkEnv(expert="mpc")
    yield env
    env.close()


def run_expert(env, seed: int, push_step: int | None = None, force=(0.0, 150.0, 0.0)):
    """One episode of the expert from the walk's start; returns (qpos per step, infos)."""
    env.reset(seed=seed)
    states, infos = [], []
    while True:
        if push_step is not None and len(states) == push_step:
            env.apply_push(np.asarray(force), 0.1)
        _, _, terminated, truncated, info = env.step(env.expert_action())
        states.append(env.data.qpos.copy())
        infos.append(info)
        if terminated or truncated:
            return np.array(states), infos


def test_expert_choice_is_checked():
    with pytest.raises(ValueError, match="unknown expert"):
        HRP2WalkEnv(expert="lqr")
    with pytest.raises(ValueError, match="expert='mpc'"):
        HRP2WalkEnv(mpc={"period": 0.2})
    with pytest.raises(ValueError, match="expert='mpc'"):
        HRP2WalkEnv(mpc_tracks="centroidal")
    with pytest.raises(ValueError, match="mpc_tracks"):
        HRP2WalkEnv(expert="mpc", mpc_tracks="joints")
    with pytest.raises(ValueError, match="unknown mpc settings.*horizn"):
        HRP2WalkEnv(expert="mpc", mpc={"horizn": 1.0})


@pytest.mark.slow
def test_mpc_expert_replans_at_its_rate_and_walks(mpc_env):
    states, infos = run_expert(mpc_env, seed=0)
    assert not infos[-1]["fell"] and len(states) == 190
    # a re-plan every 5 control steps (0.1 s), from the state the step starts from
    replanned = [k for k, info in enumerate(infos) if info["mpc_status"] == "replanned"]
    assert replanned == list(range(0, 186, 5))
    assert infos[-1]["mpc_replans"] == len(replanned)


def test_each_plan_starts_at_the_measured_state(mpc_env):
    env = mpc_env
    env.reset(seed=3)
    for _ in range(12):  # to the third re-plan (steps 0, 5, 10), after a push
        if env._steps == 7:
            env.apply_push(np.array([0.0, 120.0, 0.0]), 0.1)
        action = env.expert_action()
        if env._steps == 10:
            q, v = mj_to_pin(env.data.qpos, env.data.qvel)
            plan = env.expert.reference
            knot = int(round(env.time / env.reference.dt))
            np.testing.assert_allclose(plan.q[knot], q, atol=1e-12)
            np.testing.assert_allclose(plan.v[knot], v, atol=1e-12)
            assert plan is not env.reference  # the controller tracks the re-planned walk
        env.step(action)


def test_tracking_the_centroidal_replan_keeps_the_walks_joint_motion(mpc_env):
    """mpc_tracks="centroidal": after a push, the controller's reference has the re-planned
    CoM (that of the measured state at the re-plan's knot) and the walk's own joint motion."""
    env = mpc_env
    env._mpc.tracks = "centroidal"
    try:
        env.reset(seed=3)
        for _ in range(11):  # to the third re-plan (steps 0, 5, 10), after a push
            if env._steps == 7:
                env.apply_push(np.array([0.0, 120.0, 0.0]), 0.1)
            if env._steps == 10:
                q, _ = mj_to_pin(env.data.qpos, env.data.qvel)
                knot = int(round(env.time / env.reference.dt))
            env.step(env.expert_action())
        plan, walk = env.expert.reference, env.reference
        assert plan is not walk
        for name in ("q", "v", "tau"):
            np.testing.assert_array_equal(getattr(plan, name), getattr(walk, name))
        import pinocchio as pin
        model = env.robot.pinocchio_model()
        np.testing.assert_allclose(plan.com[knot], pin.centerOfMass(model, model.createData(), q), atol=1e-9)
        assert np.linalg.norm(plan.com[knot] - walk.com[knot]) > 1e-3  # the push moved it
    finally:
        env._mpc.tracks = "plan"


@pytest.mark.slow
def test_mpc_expert_is_deterministic(mpc_env):
    first, _ = run_expert(mpc_env, seed=5, push_step=60)
    second, _ = run_expert(mpc_env, seed=5, push_step=60)
    np.testing.assert_array_equal(first, second)


@pytest.mark.slow
def test_a_late_replan_keeps_the_last_plan():
    """With a bound no re-plan meets, every re-plan is discarded: the expert then tracks the
    walk's own plan and acts exactly as the inverse-dynamics expert."""
    bounded = HRP2WalkEnv(expert="mpc", mpc_time_limit=1e-9)
    plain = HRP2WalkEnv()
    bounded.reset(seed=2)
    plain.reset(seed=2)
    for _ in range(20):
        a, b = bounded.expert_action(), plain.expert_action()
        np.testing.assert_array_equal(a, b)
        _, _, _, _, info = bounded.step(a)
        plain.step(b)
    assert info["mpc_replans"] == 0 and bounded._mpc.counts["late"] == 4
    bounded.close()
    plain.close()
