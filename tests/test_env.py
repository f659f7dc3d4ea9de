"""HRP2Walk-v0: API conformance, reproducibility, input validation, reward bookkeeping."""

from __future__ import annotations

import shutil

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401
from envs.default_reference import default_reference_path, load_default_reference, standing_reference
from envs.hrp2_walk import HRP2WalkEnv, RewardWeights
from planner.errors import ReferenceFileError


@pytest.fixture(scope="module")
def env():
    e = HRP2WalkEnv()
    yield e
    e.close()


def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env
    e = gym.make("envs:HRP2Walk-v0")
    check_env(e.unwrapped, skip_render_check=True)
    e.close()


def test_sb3_env_checker():
    from stable_baselines3.common.env_checker import check_env
    e = HRP2WalkEnv()
    check_env(e, warn=True)
    e.close()


def test_registered_id_without_module_prefix():
    e = gym.make("HRP2Walk-v0", action_mode="pd")
    assert e.unwrapped.action_mode == "pd"
    e.close()


def test_default_reference_is_shipped_and_matches_robot():
    assert default_reference_path().is_file()
    ref = load_default_reference()
    assert ref.duration > 1.0
    assert ref.meta["method"] == "admm"


def _load_generator():
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "scripts" / "make_default_reference.py"
    spec = importlib.util.spec_from_file_location("make_default_reference", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_env_does_not_import_the_solvers():
    import subprocess
    import sys
    code = ("import sys, gymnasium as gym, envs; e = gym.make('HRP2Walk-v0'); e.reset(seed=0); "
            "e.unwrapped.expert_action(); "
            "print(sorted(m for m in sys.modules if m.startswith('planner')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = set(eval(out.stdout.strip().splitlines()[-1]))
    assert not loaded & {"planner.admm", "planner.centroidal", "planner.wholebody"}, loaded


@pytest.mark.slow
def test_shipped_default_reference_is_the_admm_plan(tmp_path):
    """Re-plan the default walk (ADMM, ~2-5 s) and compare with the shipped file. Planning is
    deterministic (bit-identical on one machine); 1e-6 (absolute and relative: wrenches are
    ~500 N) leaves room for BLAS rounding on other machines.
    If the planner changed on purpose: ``python scripts/make_default_reference.py``."""
    from planner.reference import ARRAY_KEYS
    fresh = _load_generator().plan_reference()
    shipped = load_default_reference()
    for key in ARRAY_KEYS:
        np.testing.assert_allclose(np.asarray(getattr(fresh, key), dtype=float),
                                   np.asarray(getattr(shipped, key), dtype=float), rtol=1e-6, atol=1e-6,
                                   err_msg=f"{key}: regenerate envs/assets/default_walk.npz with "
                                           "scripts/make_default_reference.py")
    import json
    for key in ("robot", "method", "gait", "settings", "sole_frames"):  # as stored (JSON)
        assert json.loads(json.dumps(fresh.meta[key])) == shipped.meta[key], key


@pytest.mark.parametrize("mode", ["torque", "residual", "pd"])
def test_reset_is_reproducible(mode):
    e = HRP2WalkEnv(action_mode=mode)
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (20, 12))
    runs = []
    for _ in range(2):
        obs, _ = e.reset(seed=3)
        trace = [obs]
        for a in actions:
            obs, reward, terminated, truncated, _ = e.step(a)
            trace.append(obs)
            assert np.all(np.isfinite(obs)) and np.isfinite(reward)
            if terminated or truncated:
                break
        runs.append(np.array(trace))
    assert np.array_equal(runs[0], runs[1])
    other, _ = e.reset(seed=4)
    assert not np.array_equal(other, runs[0][0])
    e.close()


def test_reward_is_weighted_sum_of_terms(env):
    env.reset(seed=0)
    for _ in range(10):
        _, reward, terminated, _, info = env.step(env.expert_action())
        terms = [info[f"reward_{t}"] for t in RewardWeights.TERMS]
        assert reward == pytest.approx(sum(terms), rel=1e-12)
        assert 0.0 <= reward <= 1.0 + 1e-12
        for key in ("time", "com_error_m", "sole_error_m", "joint_error_rad",
                    "base_orientation_error_rad", "base_position_error_m"):
            assert np.isfinite(info[key])


def test_custom_reward_weights():
    e = HRP2WalkEnv(reward_weights={"joint_pos": 1.0, "joint_vel": 0.0, "com": 0.0, "soles": 0.0,
                                    "base_orientation": 0.0})
    e.reset(seed=0)
    _, reward, _, _, info = e.step(np.zeros(12))
    assert reward == pytest.approx(info["reward_joint_pos"])
    e.close()


@pytest.mark.parametrize("bad", [np.zeros(11), np.zeros((12, 1)), np.zeros((2, 12))])
def test_wrong_action_shape_raises(env, bad):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_non_finite_action_raises(env, value):
    env.reset(seed=0)
    action = np.zeros(12)
    action[4] = value
    with pytest.raises(ValueError, match="finite"):
        env.step(action)


def test_unknown_action_mode_raises():
    with pytest.raises(ValueError, match="action_mode"):
        HRP2WalkEnv(action_mode="velocity")


def test_reference_hash_mismatch_raises(tmp_path):
    ref = standing_reference(0.5)
    ref.meta["robot"]["sha256"] = "0" * 64
    path = ref.save(tmp_path / "other_robot.npz")
    with pytest.raises(ReferenceFileError, match="SHA-256"):
        HRP2WalkEnv(reference=path)
    with pytest.raises(ReferenceFileError):
        HRP2WalkEnv(reference=ref)


def test_missing_and_truncated_reference_raise(tmp_path):
    with pytest.raises(ReferenceFileError, match="does not exist"):
        HRP2WalkEnv(reference=tmp_path / "nothing.npz")
    data = default_reference_path().read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReferenceFileError, match="truncated|corrupt"):
        HRP2WalkEnv(reference=truncated)
    with pytest.raises(ReferenceFileError):
        HRP2WalkEnv(reference=tmp_path)  # empty folder


def test_reference_folder_sampled_with_np_random(tmp_path):
    shutil.copy(default_reference_path(), tmp_path / "walk.npz")
    standing_reference(1.0).save(tmp_path / "stand.npz")
    e = HRP2WalkEnv(reference=tmp_path)
    durations = set()
    for seed in range(8):
        e.reset(seed=seed)
        durations.add(round(e.reference.duration, 3))
    assert durations == {1.0, round(load_default_reference().duration, 3)}
    seq = []
    for _ in range(2):
        e.reset(seed=11)
        seq.append([(e.reset(), e.reference.duration)[1] for _ in range(5)])
    assert seq[0] == seq[1]
    e.close()


def test_falling_terminates_and_end_truncates():
    e = HRP2WalkEnv()
    e.reset(seed=0)
    terminated = truncated = False
    for _ in range(500):
        _, _, terminated, truncated, info = e.step(np.zeros(12))  # no torque: collapses
        if terminated or truncated:
            break
    assert terminated and info["fell"]
    e = HRP2WalkEnv(reference=standing_reference(0.2))
    e.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = e.step(e.expert_action())
        steps += 1
        if terminated or truncated:
            break
    assert truncated and not terminated and steps == round(0.2 / e.dt)
    e = HRP2WalkEnv(max_episode_steps=3)
    e.reset(seed=0)
    assert [e.step(e.expert_action())[3] for _ in range(3)] == [False, False, True]


def test_rgb_array_render():
    pytest.importorskip("mujoco")
    e = HRP2WalkEnv(render_mode="rgb_array", width=160, height=120)
    e.reset(seed=0)
    try:
        frame = e.render()
    except Exception as exc:  # no OpenGL backend here
        pytest.skip(f"no rendering backend: {exc}")
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    e.close()
    assert e._renderer is None
