"""HRP2Walk-v0's options (issue 9): reference-state initialisation, the residual and PD action
modes (what they do), the observation layout slice by slice, domain randomisation, pushes,
noise injection, vector envs."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pinocchio as pin
import pytest

import envs  # noqa: F401
from envs.default_reference import load_default_reference, standing_reference
from envs.expert import InverseDynamicsController, SolverSettings
from envs.hrp2_walk import DEFAULT_RESIDUAL_SCALE, OBS_LAYOUT, OBS_SLICES, HRP2WalkEnv
from envs.robot import NJ, SOLE_FRAMES, load_pinocchio_model, pin_to_mj
from envs.robustness import DomainRandomization, PushSettings
from envs.wrappers import ExpertNoiseInjection


@pytest.fixture(scope="module")
def walk():
    return load_default_reference()


# ---------------------------------------------------------------- reference-state initialisation
def _lowest_sole_height(q):
    model = load_pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return min(data.oMf[model.getFrameId(f)].translation[2] for f in SOLE_FRAMES)


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_start_time_starts_on_the_reference_state(walk, noise):
    e = HRP2WalkEnv(reset_noise_scale=noise)
    obs, info = e.reset(seed=0, options={"start_time": 1.0})
    assert info["time"] == 1.0 and info["start_time"] == 1.0
    sample = walk.at(1.0)
    qpos, qvel = pin_to_mj(sample.q, sample.v)
    d = e.data
    tol = noise + 1e-12
    assert np.abs(d.qpos[7:] - qpos[7:]).max() <= tol
    assert np.abs(d.qvel - qvel).max() <= tol
    np.testing.assert_allclose(d.qpos[:2], qpos[:2], atol=1e-12)
    np.testing.assert_allclose(d.qpos[3:7], qpos[3:7], atol=1e-12)
    if noise == 0.0:  # the base is only shifted down to put the lowest sole on the floor
        assert d.qpos[2] == pytest.approx(qpos[2] - _lowest_sole_height(sample.q), abs=1e-9)
    T = walk.duration
    np.testing.assert_allclose(obs[OBS_SLICES["phase"]], [math.sin(2 * math.pi / T), math.cos(2 * math.pi / T)])
    assert obs[OBS_SLICES["time_left"]][0] == pytest.approx(T - 1.0)
    e.close()


def test_episode_from_a_start_time_truncates_at_the_reference_end(walk):
    e = HRP2WalkEnv()
    start = e.dt * round(0.5 * walk.duration / e.dt)  # mid-walk, on the control grid
    e.reset(seed=1, options={"start_time": start})
    steps, done = 0, False
    while not done:
        obs, _, terminated, truncated, info = e.step(e.expert_action())
        steps += 1
        done = terminated or truncated
        t = start + steps * e.dt
        assert info["time"] == pytest.approx(t, abs=1e-12)
        assert obs[OBS_SLICES["time_left"]][0] == pytest.approx(walk.duration - t, abs=1e-12)
        assert obs[OBS_SLICES["time_left"]][0] >= -1e-12
    assert truncated and not terminated
    assert steps == round((walk.duration - start) / e.dt)
    e.reset(seed=1, options={"start_time": 0.01})  # off the control grid: no step beyond T
    while True:
        _, _, terminated, truncated, info = e.step(e.expert_action())
        if terminated or truncated:
            break
    assert truncated and walk.duration - e.dt < info["time"] <= walk.duration


@pytest.mark.parametrize("start", [-0.1, 10.0, float("nan"), "1.0"])
def test_start_time_out_of_range_raises(start):
    e = HRP2WalkEnv()
    with pytest.raises(ValueError, match="start_time"):
        e.reset(seed=0, options={"start_time": start})
    with pytest.raises(ValueError, match="start_time"):  # the last possible start is T - dt
        e.reset(seed=0, options={"start_time": e.reference.duration - 0.5 * e.dt})


def test_random_start_draws_control_step_multiples_with_np_random(walk):
    e = HRP2WalkEnv(random_start=True)
    starts = [e.reset(seed=s)[1]["start_time"] for s in range(30)]
    assert starts == [e.reset(seed=s)[1]["start_time"] for s in range(30)]  # seeded
    assert len(set(starts)) > 20  # spread over the walk
    k = np.array(starts) / e.dt
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert min(starts) >= 0 and max(starts) <= walk.duration - e.dt + 1e-9
    half = HRP2WalkEnv(random_start=0.5)
    starts = [half.reset(seed=s)[1]["start_time"] for s in range(40)]
    zeros = sum(s == 0.0 for s in starts)
    assert 8 <= zeros <= 32  # about half (binomial, p = 0.5: outside only with prob ~1e-4)
    assert HRP2WalkEnv().reset(seed=3)[1]["start_time"] == 0.0  # off by default
    assert e.reset(seed=3, options={"start_time": 1.5})[1]["time"] == 1.5  # an explicit time wins


def test_expert_completes_from_random_starts(walk):
    e = HRP2WalkEnv(random_start=True)
    results = []
    for seed in range(20):
        _, info = e.reset(seed=seed)
        while True:
            _, _, terminated, truncated, info = e.step(e.expert_action())
            if terminated or truncated:
                break
        results.append((terminated, info["start_time"], info["com_error_m"]))
    assert sum(not r[0] for r in results) == 20, results
    assert len({r[1] for r in results}) > 10


# ---------------------------------------------------------------- action modes: what they do
def test_residual_mode_adds_the_scaled_action_to_the_expert():
    e = HRP2WalkEnv(action_mode="residual", frame_skip=1)
    assert e.residual_scale == DEFAULT_RESIDUAL_SCALE
    expert = InverseDynamicsController(e.reference)  # an independent expert
    e.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1, 1, NJ)
        star = expert.action(e.data.qpos.copy(), e.data.qvel.copy(), e.time)
        e.step(a)
        np.testing.assert_allclose(e.data.ctrl, np.clip(star + DEFAULT_RESIDUAL_SCALE * a, -1, 1) * e.tau_max,
                                   rtol=1e-6, atol=1e-6 * e.tau_max.max())


def test_residual_mode_clips_the_sum_to_the_torque_range():
    """At the largest ``residual_scale`` (2) the sum a* + σ_r a leaves [−1, 1] in most joints:
    the torque applied is the sum clipped to [−1, 1], times τ_max (each bound reached)."""
    e = HRP2WalkEnv(action_mode="residual", residual_scale=2.0, frame_skip=1)
    expert = InverseDynamicsController(e.reference)  # an independent expert
    e.reset(seed=0)
    rng = np.random.default_rng(5)
    raw = []
    for _ in range(5):
        a = rng.uniform(-1, 1, NJ)
        star = expert.action(e.data.qpos.copy(), e.data.qvel.copy(), e.time)
        raw.append(star + 2.0 * a)
        e.step(a)
        np.testing.assert_allclose(e.data.ctrl, np.clip(raw[-1], -1, 1) * e.tau_max,
                                   rtol=1e-6, atol=1e-6 * e.tau_max.max())
    assert np.max(raw) > 1.1 and np.min(raw) < -1.1  # both bounds clipped


def test_residual_zero_is_the_expert_and_scale_changes_the_effect():
    runs = {}
    for name, kwargs in {"torque": dict(action_mode="torque"),
                         "residual0": dict(action_mode="residual"),
                         "small": dict(action_mode="residual", residual_scale=0.01),
                         "large": dict(action_mode="residual", residual_scale=0.5)}.items():
        e = HRP2WalkEnv(**kwargs)
        e.reset(seed=0)
        trace = []
        for _ in range(4):  # (a residual of +1 at scale 0.5 falls soon after)
            a = e.expert_action() if name == "torque" else (np.zeros(NJ) if name == "residual0" else np.ones(NJ))
            trace.append(e.step(a)[0])
        runs[name] = np.array(trace)
    np.testing.assert_allclose(runs["residual0"], runs["torque"], atol=1e-9)
    off = {k: np.abs(runs[k] - runs["torque"])[:, OBS_SLICES["joint_angles"]].max() for k in ("small", "large")}
    assert 0 < off["small"] < off["large"]


def test_pd_mode_applies_the_documented_law():
    e = HRP2WalkEnv(action_mode="pd", frame_skip=1)
    e.reset(seed=0)
    ref = e.reference
    rng = np.random.default_rng(2)
    for _ in range(10):
        a = rng.uniform(-1, 1, NJ)
        q, qd, t = e.data.qpos[7:].copy(), e.data.qvel[6:].copy(), e.time
        k = int(t / ref.dt + 1e-9)
        s = (t - ref.t[k]) / ref.dt
        q_ref = ref.q[k, 7:] + s * (ref.q[k + 1, 7:] - ref.q[k, 7:])
        kp = e.tau_max / 0.25
        expected = np.clip(ref.tau[k] + kp * (q_ref + 0.5 * a - q) - kp / 50 * qd, -e.tau_max, e.tau_max)
        e.step(a)
        np.testing.assert_allclose(e.data.ctrl, expected, rtol=1e-9, atol=1e-9)


def test_pd_mode_with_zero_action_stands_where_zero_torque_falls():
    outcome = {}
    for mode in ("pd", "torque"):
        e = HRP2WalkEnv(reference=standing_reference(1.0), action_mode=mode)
        e.reset(seed=0)
        while True:
            _, _, terminated, truncated, info = e.step(np.zeros(NJ))
            if terminated or truncated:
                break
        outcome[mode] = (terminated, info["com_error_m"])
    assert not outcome["pd"][0] and outcome["pd"][1] < 0.02
    assert outcome["torque"][0]


# ---------------------------------------------------------------- observation layout
def test_observation_layout_table_matches_the_space():
    assert sum(size for _, size, _, _ in OBS_LAYOUT) == HRP2WalkEnv().observation_space.shape[0]
    assert [OBS_SLICES[name] for name, *_ in OBS_LAYOUT] == sorted(OBS_SLICES.values(), key=lambda s: s.start)


def test_each_observation_slice_holds_what_it_claims(walk):
    """Each named slice against the state computed independently (Pinocchio for the kinematics
    and the base twist, the reference's own arrays)."""
    e = HRP2WalkEnv()
    e.reset(seed=4, options={"start_time": 0.6})
    rng = np.random.default_rng(0)
    model = load_pinocchio_model()
    data = model.createData()
    for step in range(12):
        obs, *_ = e.step(np.clip(e.expert_action() + rng.normal(0, 0.05, NJ), -1, 1))
        from envs.robot import mj_to_pin
        q, v = mj_to_pin(e.data.qpos, e.data.qvel)
        pin.framesForwardKinematics(model, data, q)
        oMb = data.oMi[1]  # the free joint's frame: the base
        R, p = oMb.rotation, oMb.translation
        part = lambda name: obs[OBS_SLICES[name]]  # noqa: E731
        assert part("base_height")[0] == pytest.approx(p[2], abs=1e-12)
        np.testing.assert_allclose(part("gravity"), R.T @ [0, 0, -1], atol=1e-9)
        # Pinocchio's base twist (linear, angular) is in the base frame
        np.testing.assert_allclose(part("base_linear_velocity"), v[:3], atol=1e-9)
        np.testing.assert_allclose(part("base_angular_velocity"), v[3:6], atol=1e-9)
        np.testing.assert_allclose(R @ part("base_linear_velocity"), e.data.qvel[:3], atol=1e-9)
        np.testing.assert_array_equal(part("joint_angles"), q[7:])
        np.testing.assert_array_equal(part("joint_velocities"), v[6:])
        t, T = e.time, walk.duration
        np.testing.assert_allclose(part("phase"), [math.sin(2 * math.pi * t / T), math.cos(2 * math.pi * t / T)])
        assert part("time_left")[0] == pytest.approx(T - t)
        np.testing.assert_array_equal(part("contacts"), walk.at(t).contacts.astype(float))
        k = int(round(t / walk.dt))
        preview = part("preview").reshape(3, 21)
        for j in range(3):
            kk = min(k + 1 + j, walk.n_knots)
            np.testing.assert_allclose(preview[j, :NJ], walk.q[kk, 7:] - q[7:], atol=1e-12)
            np.testing.assert_allclose(preview[j, NJ:NJ + 3], R.T @ (walk.com[kk] - p), atol=1e-9)
            for i in range(2):
                np.testing.assert_allclose(preview[j, NJ + 3 + 3 * i:NJ + 6 + 3 * i],
                                           R.T @ (walk.sole_positions[kk, i] - p), atol=1e-9)
                # the reference sole's heading in the base frame (its x axis seen from the base)
                x_axis = R.T @ walk.sole_rotations[kk, i][:, 0]
                assert part("preview_sole_headings")[2 * j + i] == pytest.approx(
                    math.atan2(x_axis[1], x_axis[0]), abs=1e-9)


# ---------------------------------------------------------------- robustness options
def test_domain_randomization_is_seeded_in_range_and_applied():
    e = HRP2WalkEnv(domain_randomization=True)
    nominal = HRP2WalkEnv()
    dr = e.domain_randomization  # (the defaults, resolved for the env's robot)
    assert dr == DomainRandomization().for_robot(e.robot)
    _, info = e.reset(seed=0)
    m, m0 = e.model, nominal.model
    lo, hi = dr.floor_friction
    assert lo <= info["floor_friction"] <= hi
    assert m.geom_friction[e._floor, 0] == info["floor_friction"]
    scale = info["mass_scale"]
    assert np.all((scale[1:] >= dr.mass_scale[0]) & (scale[1:] <= dr.mass_scale[1]))
    np.testing.assert_allclose(m.body_mass, m0.body_mass * scale)
    np.testing.assert_allclose(m.body_inertia, m0.body_inertia * scale[:, None])
    assert np.abs(info["com_offset_m"]).max() <= dr.com_offset
    np.testing.assert_allclose(m.body_ipos, m0.body_ipos + info["com_offset_m"])
    np.testing.assert_allclose(m.actuator_gear[:, 0], info["actuator_strength"])
    assert m.body_subtreemass[1] == pytest.approx(m.body_mass[1:].sum())  # constants recomputed
    _, again = e.reset(seed=0)
    assert again["floor_friction"] == info["floor_friction"]
    _, other = e.reset(seed=1)
    assert other["floor_friction"] != info["floor_friction"]
    _, _, _, _, step_info = e.step(e.expert_action())
    assert step_info["floor_friction"] == other["floor_friction"]
    assert "floor_friction" not in nominal.reset(seed=0)[1]
    # the applied actuator strength scales the joint torque MuJoCo applies
    e.step(np.full(NJ, 0.1, dtype=np.float32))
    np.testing.assert_allclose(e.data.qfrc_actuator[6:], 0.1 * e.tau_max * other["actuator_strength"], rtol=1e-6)


def test_domain_randomization_infos_are_copies():
    """Each step's ``info`` holds its own copies of the episode's randomised values: changing
    one step's ``mass_scale`` or ``com_offset_m`` leaves the next step's as drawn."""
    e = HRP2WalkEnv(domain_randomization=True)
    _, first = e.reset(seed=0)
    drawn = {key: first[key].copy() for key in ("mass_scale", "com_offset_m", "actuator_strength")}
    for _ in range(2):
        info = e.step(e.expert_action())[4]
        for key, value in drawn.items():
            np.testing.assert_array_equal(info[key], value)
            info[key] += 1.0  # (a user's change, in place)


def test_apply_push_pushes_the_base_for_its_duration():
    e = HRP2WalkEnv()
    e.reset(seed=0)
    e.apply_push([80.0, -20.0, 0.0], duration=0.06)  # 3 control steps of 20 ms
    forces = []
    for _ in range(5):
        _, _, _, _, info = e.step(e.expert_action())
        forces.append(info["push_force"])
    np.testing.assert_array_equal(np.array(forces[:3]), [[80.0, -20.0, 0.0]] * 3)
    np.testing.assert_array_equal(np.array(forces[3:]), 0.0)
    # and it moves the robot compared with no push
    pushed = e.data.qpos[:2].copy()
    e.reset(seed=0)
    for _ in range(5):
        e.step(e.expert_action())
    assert pushed[0] - e.data.qpos[0] > 1e-3


def test_random_pushes_are_seeded_horizontal_and_in_range():
    settings = PushSettings(force=(100.0, 200.0), duration=0.04, interval=(0.3, 0.5))
    e = HRP2WalkEnv(reference=standing_reference(2.0), push=settings)
    runs = []
    for _ in range(2):
        e.reset(seed=7)
        trace = []
        for _ in range(80):
            _, _, terminated, truncated, info = e.step(e.expert_action())
            trace.append(info["push_force"])
            if terminated or truncated:
                break
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])
    f = runs[0]
    on = np.linalg.norm(f, axis=1) > 0
    assert np.all(f[:, 2] == 0)
    assert np.all((np.linalg.norm(f[on], axis=1) >= 100) & (np.linalg.norm(f[on], axis=1) <= 200))
    starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
    assert len(starts) >= 3
    gaps = np.diff(starts) * e.dt
    assert np.all((gaps >= 0.3 - 1e-9) & (gaps <= 0.5 + e.dt))
    lengths = [np.argmin(on[s:]) for s in starts[:-1]]
    assert all(n == 2 for n in lengths)  # 0.04 s = 2 control steps


# ---------------------------------------------------------------- noise injection
def test_noise_injection_records_the_clean_expert_label():
    # no wall-clock limit on either QP: a loaded machine would cut one call short and not the other
    unbounded = {"time_limit": 1e6}
    env = ExpertNoiseInjection(HRP2WalkEnv(expert_solver=unbounded), noise_std=0.05)
    expert = InverseDynamicsController(env.unwrapped.reference, solver=SolverSettings(**unbounded))
    env.reset(seed=0)
    diffs = []
    for _ in range(40):
        u = env.unwrapped
        clean = expert.action(u.data.qpos.copy(), u.data.qvel.copy(), u.time)
        _, _, terminated, truncated, info = env.step(None)
        np.testing.assert_allclose(info["expert_action"], clean, atol=1e-6)
        np.testing.assert_allclose(u.data.ctrl, info["executed_action"] * u.tau_max, rtol=1e-6)
        inside = np.abs(info["executed_action"]) < 1
        diffs.append((info["executed_action"] - info["expert_action"])[inside])
        if terminated or truncated:
            break
    diffs = np.concatenate(diffs)
    assert len(diffs) > 300 and 0.04 < diffs.std() < 0.06 and abs(diffs.mean()) < 0.01
    clean = ExpertNoiseInjection(HRP2WalkEnv(), noise_std=0.0)
    clean.reset(seed=0)
    _, _, _, _, info = clean.step(None)
    np.testing.assert_array_equal(info["expert_action"], info["executed_action"])


def test_noise_injection_is_seeded_and_leaves_the_env_stream_alone():
    a = ExpertNoiseInjection(HRP2WalkEnv(random_start=True), noise_std=0.2)
    b = ExpertNoiseInjection(HRP2WalkEnv(random_start=True), noise_std=0.2)
    plain = HRP2WalkEnv(random_start=True)
    starts = [w.reset(seed=3)[1]["start_time"] for w in (a, b, plain)]
    assert starts[0] == starts[1] == starts[2]
    oa = [a.step(None)[0] for _ in range(5)]
    ob = [b.step(None)[0] for _ in range(5)]
    np.testing.assert_array_equal(oa, ob)
    a.reset(seed=4)
    oc = [a.step(None)[0] for _ in range(5)]
    assert not np.array_equal(oa, oc)


def test_noise_injection_executes_the_given_action_in_action_mode():
    env = ExpertNoiseInjection(HRP2WalkEnv(), noise_std=0.0, execute="action")
    env.reset(seed=0)
    a = np.full(NJ, 0.2, dtype=np.float32)
    _, _, _, _, info = env.step(a)
    np.testing.assert_allclose(info["executed_action"], a)
    assert not np.allclose(info["expert_action"], a)
    with pytest.raises(ValueError, match="action_mode"):
        ExpertNoiseInjection(HRP2WalkEnv(action_mode="pd"), noise_std=0.1)
    with pytest.raises(ValueError, match="noise_std"):
        ExpertNoiseInjection(HRP2WalkEnv(), noise_std=-1.0)


# ---------------------------------------------------------------- vector envs
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_gym_make_vec(mode):
    envs_ = gym.make_vec("HRP2Walk-v0", num_envs=2, vectorization_mode=mode)
    obs, info = envs_.reset(seed=[0, 1])
    assert obs.shape == (2, 108) and not np.array_equal(obs[0], obs[1])
    envs_.action_space.seed(0)
    for _ in range(5):
        obs, reward, terminated, truncated, info = envs_.step(envs_.action_space.sample() * 0.1)
        assert obs.shape == (2, 108) and reward.shape == (2,) and np.all(np.isfinite(obs))
        assert set(info["expert_status"]) <= {"none"}
    again = gym.make_vec("HRP2Walk-v0", num_envs=2, vectorization_mode=mode)
    np.testing.assert_array_equal(again.reset(seed=[0, 1])[0], envs_.reset(seed=[0, 1])[0])
    envs_.close()
    again.close()


def test_sb3_subproc_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv
    # "envs:" makes each worker process import the package (and so register the id)
    venv = make_vec_env("envs:HRP2Walk-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        env_kwargs={"action_mode": "residual"})
    obs = venv.reset()
    assert obs.shape == (2, 108) and not np.array_equal(obs[0], obs[1])
    for _ in range(10):
        obs, rewards, dones, infos = venv.step(np.zeros((2, 12), dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.all((rewards >= 0) & (rewards <= 1))
        assert all(i["expert_status"] in ("optimal", "relaxed", "failed") for i in infos)
    assert not dones.any()  # the expert (zero residual) does not fall in 10 steps
    venv.close()


@pytest.mark.slow
def test_default_ppo_in_residual_mode_runs_without_stalling():
    """A short smoke version of ``scripts/check_ppo.py`` (which runs 20k steps): SB3's default
    PPO settings but one 512-step rollout per update; the episodes reach the walk's end."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    env = Monitor(gym.make("HRP2Walk-v0", action_mode="residual"))
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=64, seed=0, device="cpu")
    model.learn(total_timesteps=1024)
    assert model.num_timesteps >= 1024
    lengths = env.get_episode_lengths()
    assert len(lengths) >= 4 and np.mean(lengths) > 150, lengths


def test_sole_orientations_read_from_site_matrices_agree_with_body_quaternions():
    """The observation step takes the soles' quaternions from their bodies' xquat when the sole
    sites turn with their bodies (the shipped model), else from the sites' rotation matrices:
    both readings give the same observation, reward and info at the same state."""
    import mujoco
    e = HRP2WalkEnv()
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        e.step(np.clip(e.expert_action() + 0.3 * rng.standard_normal(12), -1, 1))
    assert not e._sole_xmat  # the shipped model: body quaternions
    obs, reward, info = e._observe()
    for site in e._sole_sites:
        e.model.site_sameframe[site] = int(mujoco.mjtSameFrame.mjSAMEFRAME_NONE)
    e._views()
    assert e._sole_xmat  # now: the sites' rotation matrices
    obs2, reward2, info2 = e._observe()
    np.testing.assert_allclose(obs2, obs, rtol=0, atol=1e-12)
    assert reward2 == pytest.approx(reward, rel=1e-12)
    assert info2["sole_orientation_error_rad"] == pytest.approx(info["sole_orientation_error_rad"],
                                                                rel=1e-9, abs=1e-12)
