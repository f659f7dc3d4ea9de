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


def test_legs_touching_is_reported_and_is_not_a_fall():
    """Legs crossed in the air (the right hip rolled 0.2 rad inward, the robot 1 m up):
    ``info["leg_collision"]`` is set and the episode goes on (a fall is a floor contact of a
    geom other than a sole, a low or tilted base); standing in half-sitting it is not set."""
    import mujoco

    from envs import robot
    e = HRP2WalkEnv(reference=standing_reference(1.0))
    _, info = e.reset(seed=0)
    assert info["leg_collision"] is False and info["fell"] is False
    qpos = e.data.qpos.copy()
    qpos[2] += 1.0
    qpos[7 + robot.JOINT_NAMES.index("RLEG_JOINT1")] = 0.2
    e.data.qpos[:] = qpos
    e.data.qvel[:] = 0.0
    mujoco.mj_forward(e.model, e.data)
    _, _, terminated, _, info = e.step(np.zeros(12))
    assert info["leg_collision"] is True
    assert not terminated and info["fell"] is False
    e.close()


def test_expert_walks_the_default_walk_without_touching_its_legs():
    """Reset noise on (seed 0): at no control step of the default walk do the legs touch."""
    e = HRP2WalkEnv()
    e.reset(seed=0)
    touched = 0
    while True:
        _, _, terminated, truncated, info = e.step(e.expert_action())
        touched += info["leg_collision"]
        if terminated or truncated:
            break
    assert truncated and not terminated and touched == 0
    e.close()


def test_rgb_array_render():
    """Offscreen rendering works here (MUJOCO_GL=osmesa, set by conftest): a frame of the asked
    size that shows the robot, and a different frame when the robot's pose changes."""
    e = HRP2WalkEnv(render_mode="rgb_array", width=160, height=120)
    e.reset(seed=0)
    frame = e.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
    again = e.render()  # (the tracking camera may still settle a little)
    e.data.qpos[7 + 3] += 1.0  # bend the right knee by 1 rad
    import mujoco
    mujoco.mj_forward(e.model, e.data)
    bent = e.render()
    changed = lambda a, b: np.abs(a.astype(int) - b.astype(int)).sum(axis=2).astype(bool).mean()  # noqa: E731
    assert changed(again, bent) > 0.002 and changed(again, bent) > 5 * changed(frame, again)
    e.close()
    assert e._renderer is None


# ---------------------------------------------------------------- strict inputs (issue 9)
def _modified(tmp_path, name, **changes):
    """The default walk saved with some arrays replaced (``None``: key removed from the file)."""
    data = dict(np.load(default_reference_path(), allow_pickle=False))
    for key, value in changes.items():
        data[key] = value(data[key]) if callable(value) else value
    path = tmp_path / f"{name}.npz"
    np.savez(path, **data)
    return path


def _nan_at(index):
    def change(arr):
        arr = arr.astype(float).copy()
        arr[index] = np.nan
        return arr
    return change


MALFORMED = {
    # name: (key named in the error, changes)
    "q_columns": ("q", {"q": lambda a: a[:, :-1]}),
    "v_columns": ("v", {"v": lambda a: np.hstack([a, a[:, :1]])}),
    "tau_columns": ("tau", {"tau": lambda a: a[:, :10]}),
    "q_nan": ("q", {"q": _nan_at((5, 9))}),
    "v_inf": ("v", {"v": lambda a: np.where(np.arange(a.shape[1]) == 3, np.inf, a)}),
    "tau_nan": ("tau", {"tau": _nan_at((0, 0))}),
    "com_nan": ("com", {"com": _nan_at((3, 2))}),
    "wrenches_nan": ("wrenches", {"wrenches": _nan_at((1, 0, 2))}),
    "t_offset": ("t", {"t": lambda a: a + 1.0}),
    "t_non_uniform": ("t", {"t": lambda a: np.concatenate([a[:10], a[10:] + 0.005])}),
    "t_decreasing": ("t", {"t": lambda a: a[::-1].copy()}),
    "t_repeated": ("t", {"t": lambda a: np.concatenate([a[:5], a[4:-1]])}),
    "footsteps_shape": ("footsteps", {"footsteps": lambda a: a[:, :, :2]}),
    "footsteps_empty": ("footsteps", {"footsteps": lambda a: a[:0]}),
    "contacts_shape": ("contacts", {"contacts": lambda a: a[:, :1]}),
    "quaternion_norm": ("q", {"q": lambda a: np.hstack([a[:, :3], 2 * a[:, 3:7], a[:, 7:]])}),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_reference_file_raises_naming_the_key(tmp_path, case):
    key, changes = MALFORMED[case]
    path = _modified(tmp_path, case, **changes)
    with pytest.raises(ReferenceFileError, match=f"'{key}'"):
        HRP2WalkEnv(reference=path)


def test_reference_with_fewer_than_two_knots_raises(tmp_path):
    ref = standing_reference(0.02)  # one interval: two knots, accepted
    HRP2WalkEnv(reference=ref).close()
    one = {key: getattr(ref, key)[:1] for key in ("t", "q", "v", "contacts", "com", "momentum",
                                                  "centroidal_com", "centroidal_momentum",
                                                  "sole_positions", "sole_rotations")}
    one.update(tau=ref.tau[:0], wrenches=ref.wrenches[:0], centroidal_wrenches=ref.centroidal_wrenches[:0])
    path = _modified(tmp_path, "one_knot", **one)
    with pytest.raises(ReferenceFileError, match="'t'.*two knots"):
        HRP2WalkEnv(reference=path)


def test_malformed_in_memory_reference_raises(tmp_path):
    ref = standing_reference(0.5)
    ref.v[3, 2] = np.nan
    with pytest.raises(ReferenceFileError, match="'v'"):
        HRP2WalkEnv(reference=ref)


def test_one_malformed_file_in_a_folder_fails_at_construction(tmp_path):
    shutil.copy(default_reference_path(), tmp_path / "good.npz")
    _modified(tmp_path, "bad", t=lambda a: a + 0.5)
    with pytest.raises(ReferenceFileError, match="bad.npz.*'t'"):
        HRP2WalkEnv(reference=tmp_path)


BAD_ARGUMENTS = [
    ("timestep", 0.0), ("timestep", -0.002), ("timestep", np.nan), ("frame_skip", 0),
    ("frame_skip", 2.5), ("reset_noise_scale", -0.01), ("reset_noise_scale", np.inf),
    ("width", 1281), ("height", 721), ("width", 0), ("max_episode_steps", 0),
    ("min_base_height", -1.0), ("max_tilt", 0.0), ("max_tilt", 4.0), ("residual_scale", 0.0),
    ("residual_scale", -0.1), ("random_start", 1.5), ("random_start", -0.1),
    ("reward_weights", {"joint_pos": 0.9}),  # sum 1.55
    ("reward_weights", {"joint_pos": -0.35, "joint_vel": 0.8}),  # sum 1, a negative weight
    ("reward_weights", {"k_com": -1.0}), ("reward_weights", {"joint_angles": 0.35}),
    ("domain_randomization", {"mass_scale": (1.1, 0.9)}), ("domain_randomization", {"gravity": 1}),
    ("push", {"force": (-10.0, 10.0)}), ("push", {"duration": 0.0}),
]


@pytest.mark.parametrize("name, value", BAD_ARGUMENTS)
def test_argument_out_of_range_raises_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        HRP2WalkEnv(**{name: value})


def test_unknown_reset_option_raises(env):
    with pytest.raises(ValueError, match="start_tme"):
        env.reset(seed=0, options={"start_tme": 1.0})


# ---------------------------------------------------------------- conventions (issue 9)
def test_gym_make_episode_ends_at_its_own_references_end():
    """No silent truncation (issue 16): the registration has no TimeLimit, so an episode longer
    than the default walk's 190 steps (here the default walk at a 10 ms control step: 380
    steps) runs to its reference's end under gym.make too."""
    e = gym.make("HRP2Walk-v0", frame_skip=5)
    assert e.spec.max_episode_steps is None
    steps = round(load_default_reference().duration / e.unwrapped.dt)
    assert steps > 190
    e.reset(seed=0)
    n, done = 0, False
    while not done:
        _, _, terminated, truncated, info = e.step(e.unwrapped.expert_action())
        n, done = n + 1, terminated or truncated
    assert truncated and not terminated and n == steps
    assert info["time"] == pytest.approx(load_default_reference().duration, abs=1e-9)
    e.close()


@pytest.mark.parametrize("frame_skip", [3, 10, 20])
def test_render_fps_is_one_over_the_control_step(frame_skip):
    e = HRP2WalkEnv(frame_skip=frame_skip)
    assert e.metadata["render_fps"] == pytest.approx(1.0 / (e.model.opt.timestep * frame_skip), rel=1e-12)
    assert HRP2WalkEnv.metadata["render_fps"] == pytest.approx(1.0 / HRP2WalkEnv().dt)


def test_step_after_terminal_step_raises():
    e = HRP2WalkEnv()
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(12))  # before the first reset
    e.reset(seed=0)
    terminated = False
    for _ in range(500):
        _, _, terminated, truncated, _ = e.step(np.zeros(12))
        if terminated or truncated:
            break
    assert terminated
    with pytest.raises(RuntimeError, match="reset"):
        e.step(np.zeros(12))
    e.reset(seed=0)
    e.step(np.zeros(12))  # fine again
    e = HRP2WalkEnv(reference=standing_reference(0.1))
    e.reset(seed=0)
    assert [e.step(e.expert_action())[3] for _ in range(5)] == [False] * 4 + [True]
    with pytest.raises(RuntimeError, match="reset"):
        e.step(e.expert_action())


def test_saved_meta_is_strict_json(tmp_path):
    import json
    ref = standing_reference(0.2)
    ref.meta["residuals"] = [1.0, float("nan"), float("inf")]
    ref.meta["nested"] = {"gap": np.float64("nan"), "n": np.int64(3)}
    path = ref.save(tmp_path / "walk.npz")
    text = str(np.load(path)["meta"])

    def reject(constant):
        raise ValueError(f"non-strict JSON constant {constant}")
    meta = json.loads(text, parse_constant=reject)
    assert meta["residuals"] == [1.0, None, None] and meta["nested"] == {"gap": None, "n": 3}


@pytest.mark.parametrize("mode", ["torque", "residual", "pd"])
def test_env_pickles_at_any_time(mode):
    """Before reset, after reset, after expert calls and mid-episode: the copy continues exactly
    like the original (MuJoCo state, RNG, expert)."""
    import pickle
    e = HRP2WalkEnv(action_mode=mode, push=True, domain_randomization=True)
    pickle.loads(pickle.dumps(e)).close()  # before reset
    e.reset(seed=5)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.1, 0.1, (30, 12)).astype(np.float32)
    for a in actions[:10]:
        e.expert_action()
        e.step(a)
    copy = pickle.loads(pickle.dumps(e))
    for a in actions[10:]:
        out = [env.step(np.clip(env.expert_action() + a, -1, 1) if mode == "torque" else a)
               for env in (e, copy)]
        assert np.array_equal(out[0][0], out[1][0]) and out[0][1] == out[1][1]
        assert out[0][4]["expert_status"] == out[1][4]["expert_status"]
        if out[0][2] or out[0][3]:
            break
    obs = [env.reset()[0] for env in (e, copy)]  # same RNG stream after the copy
    assert np.array_equal(obs[0], obs[1])


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_step_renders_only_in_human_mode(render_mode):
    """Only the ``"human"`` mode draws at each step (Gymnasium's convention): without a render
    mode, or in ``"rgb_array"`` (frames on request), :meth:`step` never calls :meth:`render`
    (which warns when there is no render mode, and costs a frame in ``"rgb_array"``)."""
    e = HRP2WalkEnv(render_mode=render_mode)
    e.reset(seed=0)
    calls = []
    e.render = lambda: calls.append(1)  # (an instance attribute shadows the method)
    for _ in range(3):
        e.step(e.expert_action())
    assert calls == []
    e.close()


def _reference_at(ref, t):
    """The reference's CoM, soles (2, 3) and base position at time ``t``, each coordinate
    interpolated linearly between its knots (np.interp over ``ref.t``)."""
    def lerp(values):
        flat = np.asarray(values, dtype=float).reshape(len(ref.t), -1)
        return np.array([np.interp(t, ref.t, column) for column in flat.T])
    return lerp(ref.com), lerp(ref.sole_positions).reshape(2, 3), lerp(np.asarray(ref.q)[:, :3])


def test_reward_reference_is_the_reference_interpolated_at_the_step_time():
    """The reward's reference (``info``'s ``com_ref``, ``soles_ref``, ``base_position_ref``) is
    the reference at the step's time, linear between knots: at a 10 ms control step every
    other step falls halfway between two 20 ms knots; the step that reaches the reference's
    end T compares against its last knot."""
    ref = load_default_reference()
    e = HRP2WalkEnv(frame_skip=5)  # 10 ms control steps
    e.reset(seed=0, options={"start_time": 1.0})
    times = []
    for _ in range(4):
        info = e.step(e.expert_action())[4]
        times.append(info["time"])
        com, soles, base = _reference_at(ref, info["time"])
        np.testing.assert_allclose(info["com_ref"], com, rtol=0, atol=1e-12)
        np.testing.assert_allclose(info["soles_ref"], soles, rtol=0, atol=1e-12)
        np.testing.assert_allclose(info["base_position_ref"], base, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(info["base_position"], e.data.qpos[:3])  # MuJoCo's base
    assert any(abs(t / ref.dt - round(t / ref.dt)) > 0.4 for t in times)  # halfway knots seen
    T = float(ref.t[-1])
    e.reset(seed=0, options={"start_time": T - e.dt})
    _, _, _, truncated, info = e.step(e.expert_action())
    assert truncated and info["time"] == pytest.approx(T)
    np.testing.assert_allclose(info["com_ref"], ref.com[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(info["soles_ref"], ref.sole_positions[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(info["base_position_ref"], np.asarray(ref.q)[-1, :3], rtol=0, atol=1e-12)


def test_reward_base_orientation_error_between_knots_is_against_the_slerped_reference():
    """Halfway between two knots (10 ms control steps on the 20 ms grid, where the reference
    base turns by up to ~0.008 rad a knot) ``info["base_orientation_error_rad"]`` is the angle
    between the base and the reference's orientation slerped at that time (scipy), not the
    angle to an un-normalised interpolated quaternion."""
    from scipy.spatial.transform import Rotation, Slerp
    ref = load_default_reference()
    q = np.asarray(ref.q)
    slerp = Slerp(np.asarray(ref.t), Rotation.from_quat(q[:, 3:7]))  # pinocchio: (x, y, z, w)
    e = HRP2WalkEnv(frame_skip=5)
    e.reset(seed=0, options={"start_time": 1.40})
    halfway = 0
    for _ in range(8):
        info = e.step(e.expert_action())[4]
        t = info["time"]
        w, x, y, z = e.data.qpos[3:7]
        angle = (Rotation.from_quat([x, y, z, w]).inv() * slerp(t)).magnitude()
        assert info["base_orientation_error_rad"] == pytest.approx(angle, rel=1e-7, abs=1e-10), t
        halfway += abs(t / ref.dt - round(t / ref.dt)) > 0.4
    assert halfway >= 4
