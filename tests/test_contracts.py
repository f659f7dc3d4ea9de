"""Contracts that users and learners rely on, each checked against an independent computation.

Every test here would catch a plausible single bug that the rest of the suite misses (issue 17):
the reward recomputed from the state and the reference with Pinocchio, episode ends by a shin
on the floor or a tilt alone, observations matched to the state that produced them and labels
to an expert queried anew at that state, falls counted in evaluation and datasets, DAgger's
resume, BC's normalisation, the reference checks, the audit shown walks that break its rules
and the expert's QP solutions checked against the cones and torque limits. They are fast
(short episodes, the shipped walk or the standing reference, no planning).
"""

from __future__ import annotations

import dataclasses
import json
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from envs.default_reference import load_default_reference, standing_reference
from envs.expert import InverseDynamicsController, SolverSettings
from envs.hrp2_walk import OBS_DIM, OBS_SLICES, HRP2WalkEnv, RewardWeights
from envs.robot import (SOLE_FRAMES, SOLE_HALF_SIZE, load_pinocchio_model, mj_to_pin,
                        torque_limits)
from tests.test_scripts_smoke import _video_frames

SOLVER = {"time_limit": 1e6}  # iteration caps only: the expert's answer does not depend on load
DOCUMENTED_REWARD = {  # HRP2WalkEnv's docstring / RewardWeights: (weight, sharpness)
    "joint_pos": (0.35, 2.0), "joint_vel": (0.10, 0.1), "com": (0.20, 100.0),
    "soles": (0.20, 40.0), "base_orientation": (0.15, 10.0)}
K_SOLE_ORIENTATION = 10.0


@pytest.fixture(scope="module")
def pin_model():
    return load_pinocchio_model()


def _fresh_expert(reference) -> InverseDynamicsController:
    return InverseDynamicsController(reference, solver=SolverSettings(**SOLVER))


def _rotation_angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))


# ---------------------------------------------------------------------- reward
def _recompute_errors(model, reference, qpos, qvel, time):
    """Squared errors of the reward terms at a knot time, from Pinocchio and the reference."""
    k = int(round(time / reference.dt))
    assert abs(time - k * reference.dt) < 1e-9, "recomputation is at knot times only"
    data = model.createData()
    q, v = mj_to_pin(qpos, qvel)
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q)
    q_ref = np.asarray(reference.q[k])
    sole_pos = [data.oMf[model.getFrameId(f)].translation.copy() for f in SOLE_FRAMES]
    sole_rot = [data.oMf[model.getFrameId(f)].rotation.copy() for f in SOLE_FRAMES]
    base_R = pin.Quaternion(q[3:7]).matrix()
    base_R_ref = pin.Quaternion(q_ref[3:7] / np.linalg.norm(q_ref[3:7])).matrix()
    sole_sq = [float(np.sum((sole_pos[i] - reference.sole_positions[k][i]) ** 2)) for i in (0, 1)]
    sole_ang = [_rotation_angle(reference.sole_rotations[k][i], sole_rot[i]) for i in (0, 1)]
    return {
        "joint_pos": float(np.sum((q[7:] - q_ref[7:]) ** 2)),
        "joint_vel": float(np.sum((v[6:] - reference.v[k][6:]) ** 2)),
        "com": float(np.sum((com - reference.com[k]) ** 2)),
        "soles": sole_sq, "sole_angles": sole_ang,
        "base_orientation": _rotation_angle(base_R_ref, base_R) ** 2,
        "com_value": com, "base_position": float(np.linalg.norm(q[:3] - q_ref[:3])),
    }


def _expected_terms(errors: dict) -> dict:
    out = {}
    for term, (w, k) in DOCUMENTED_REWARD.items():
        if term == "soles":
            out[term] = w * math.exp(-k * sum(errors["soles"])
                                     - K_SOLE_ORIENTATION * sum(a * a for a in errors["sole_angles"]))
        else:
            out[term] = w * math.exp(-k * errors[term])
    return out


def test_documented_reward_weights_are_the_defaults():
    w = RewardWeights()
    for term, (weight, k) in DOCUMENTED_REWARD.items():
        assert getattr(w, term) == weight and getattr(w, f"k_{term}") == k, term
    assert w.k_sole_orientation == K_SOLE_ORIENTATION


def test_each_reward_term_recomputed_from_the_state_and_the_reference(pin_model):
    """Off the plan (reset noise and noisy actions), each ``info["reward_<term>"]``, the reward
    and the reported errors equal ``w exp(−k err²)`` with the documented weights and scales and
    the errors recomputed with Pinocchio from MuJoCo's state and the reference's knot."""
    env = HRP2WalkEnv(reset_noise_scale=0.05, expert_solver=SOLVER)
    reference = env.reference
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    sizes = {term: [] for term in DOCUMENTED_REWARD}
    for step in range(25):
        action = np.clip(env.expert_action() + rng.normal(0.0, 0.3, 12), -1, 1)
        _, reward, terminated, truncated, info = env.step(action)
        errors = _recompute_errors(pin_model, reference, env.data.qpos, env.data.qvel, env.time)
        expected = _expected_terms(errors)
        for term, value in expected.items():
            assert info[f"reward_{term}"] == pytest.approx(value, rel=1e-6, abs=1e-9), (step, term)
            sizes[term].append(1.0 - value / DOCUMENTED_REWARD[term][0])
        assert reward == pytest.approx(sum(expected.values()), rel=1e-6)
        assert info["com_error_m"] == pytest.approx(math.sqrt(errors["com"]), rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(info["com"], errors["com_value"], atol=1e-9)
        np.testing.assert_allclose(info["com_ref"], reference.com[int(round(env.time / reference.dt))],
                                   atol=1e-12)
        assert info["joint_error_rad"] == pytest.approx(math.sqrt(errors["joint_pos"] / 12), rel=1e-6)
        assert info["sole_error_m"] == pytest.approx(
            0.5 * sum(math.sqrt(e) for e in errors["soles"]), rel=1e-6, abs=1e-9)
        assert info["sole_orientation_error_rad"] == pytest.approx(
            0.5 * sum(errors["sole_angles"]), rel=1e-5, abs=1e-7)
        assert info["base_orientation_error_rad"] == pytest.approx(
            math.sqrt(errors["base_orientation"]), rel=1e-5, abs=1e-7)
        assert info["base_position_error_m"] == pytest.approx(errors["base_position"], rel=1e-6,
                                                              abs=1e-9)
        if terminated or truncated:
            break
    # the errors were large enough for each scale to matter (a wrong k changes the term)
    for term, lost in sizes.items():
        assert max(lost) > 1e-3, (term, max(lost))


def test_reward_is_one_on_the_reference_state(pin_model):
    """Without noise an episode starts on the reference state: the joint, rate, CoM and base
    terms are at their weights at every knot, and the reward is 1, its maximum, at every knot
    of double support. (In single support the ``soles`` term stays below its weight: the
    reference's swing ``sole_rotations`` and ``sole_positions`` are not the forward kinematics
    of its ``q``, up to ~0.06 rad and ~1 mm on the shipped walk; the recomputation test above
    checks that term against those arrays.)"""
    env = HRP2WalkEnv(reset_noise_scale=0.0)
    contacts = np.asarray(env.reference.contacts, dtype=bool)
    double = 0
    for k in range(0, env.reference.n_knots, 3):
        _, info = env.reset(seed=0, options={"start_time": k * env.reference.dt})
        for term in ("joint_pos", "joint_vel", "com", "base_orientation"):
            assert info[f"reward_{term}"] == pytest.approx(DOCUMENTED_REWARD[term][0], rel=1e-4), (
                k, term)
        if contacts[k].all():
            double += 1
            total = sum(info[f"reward_{term}"] for term in DOCUMENTED_REWARD)
            assert total == pytest.approx(1.0, abs=1e-4), k
            errors = _recompute_errors(pin_model, env.reference, env.data.qpos, env.data.qvel,
                                       env.time)
            assert math.sqrt(errors["com"]) < 1e-3 and errors["joint_pos"] < 1e-12
        assert not info["fell"]
    assert double >= 10


# ---------------------------------------------------------------------- episode ends
def _geom_name(model, g: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""


def _floor_contacts(model, data) -> set[str]:
    names = set()
    for c in data.contact[:data.ncon]:
        names.update({_geom_name(model, int(c.geom1)), _geom_name(model, int(c.geom2))})
    return names - {"floor"}


def test_a_shin_on_the_floor_alone_terminates_with_fell():
    """Kneeling: both knees folded 2 rad, the ankles pitched 0.8 rad so that the feet stay off
    the floor, the robot lowered until its shank capsules touch it; the height and tilt tests
    are switched off, so only the contact can end the episode."""
    env = HRP2WalkEnv(reset_noise_scale=0.0, min_base_height=0.0, max_tilt=math.pi)
    _, info = env.reset(seed=0)
    assert not info["fell"]  # soles only on the reference state
    m, d = env.model, env.data
    shank = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "RLEG_shank")
    assert shank >= 0
    for leg in (0, 6):  # JOINT3 knee, JOINT4 ankle pitch (envs.robot.JOINT_NAMES)
        d.qpos[7 + leg + 3] = 2.0
        d.qpos[7 + leg + 4] = 0.8
    mujoco.mj_kinematics(m, d)
    axis = d.geom_xmat[shank].reshape(3, 3)[:, 2]
    radius, half = m.geom_size[shank][:2]
    lowest = min(d.geom_xpos[shank][2] + half * axis[2], d.geom_xpos[shank][2] - half * axis[2]) - radius
    d.qpos[2] -= lowest + 0.001
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    assert _floor_contacts(m, d) == {"RLEG_shank", "LLEG_shank"}
    _, _, terminated, truncated, info = env.step(np.zeros(12))
    assert _floor_contacts(m, d) == {"RLEG_shank", "LLEG_shank"}
    assert info["tilt_rad"] < 0.1
    assert terminated and info["fell"] and not truncated


def test_a_tilt_alone_terminates_with_fell():
    """The robot held in the air (no contact at all) with its base tilted 0.8 rad about x:
    above the height threshold, touching nothing, it still ends the episode."""
    env = HRP2WalkEnv(reset_noise_scale=0.0)
    env.reset(seed=0)
    m, d = env.model, env.data
    tilt = 0.8
    d.qpos[3:7] = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)
    d.qpos[2] = 1.5
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    _, _, terminated, _, info = env.step(np.zeros(12))
    assert d.ncon == 0 and d.qpos[2] > env.min_base_height
    assert info["leg_collision"] is False  # (no contact at all)
    assert info["tilt_rad"] == pytest.approx(tilt, abs=0.02)
    assert terminated and info["fell"]
    # the same pose upright is not a fall
    env.reset(seed=0)
    d.qpos[2] = 1.5
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    _, _, terminated, _, info = env.step(np.zeros(12))
    assert not terminated and not info["fell"]


def test_a_low_base_alone_terminates_with_fell():
    """Standing upright on its soles (no other contact, no tilt), the robot ends the episode
    when its base height is below ``min_base_height`` and only then: a threshold 2 cm above
    the standing height terminates the first step, one 2 cm below does not."""
    fell = {}
    for offset in (0.02, -0.02):
        height = HRP2WalkEnv(reference=standing_reference(1.0), reset_noise_scale=0.0)
        height.reset(seed=0)
        z = float(height.data.qpos[2])  # the floor is at z = 0
        env = HRP2WalkEnv(reference=standing_reference(1.0), reset_noise_scale=0.0,
                          min_base_height=z + offset)
        env.reset(seed=0)
        _, _, terminated, _, info = env.step(env.expert_action())
        assert info["tilt_rad"] < 0.05 and abs(env.data.qpos[2] - z) < 0.01
        assert terminated == info["fell"]
        fell[offset] = info["fell"]
    assert fell == {0.02: True, -0.02: False}


# ---------------------------------------------------------------------- label alignment
class _StateRecorder:
    """Wraps an env; remembers the MuJoCo state and reference time behind every observation it
    returns (keyed by the observation's bytes)."""

    def __new__(cls, env):
        import gymnasium as gym

        class Recorder(gym.Wrapper):
            def __init__(self, inner):
                super().__init__(inner)
                self.states = {}

            def _remember(self, obs):
                u = self.env.unwrapped
                self.states[np.asarray(obs, dtype=np.float64).tobytes()] = (
                    u.data.qpos.copy(), u.data.qvel.copy(), float(u.time))

            def reset(self, **kwargs):
                obs, info = self.env.reset(**kwargs)
                self._remember(obs)
                return obs, info

            def step(self, action):
                out = self.env.step(action)
                self._remember(out[0])
                return out

        return Recorder(env)


def _assert_observation_is_of_state(obs, qpos, qvel):
    """The parts of an observation that are the state itself (OBS_LAYOUT)."""
    np.testing.assert_array_equal(obs[OBS_SLICES["joint_angles"]], qpos[7:])
    np.testing.assert_array_equal(obs[OBS_SLICES["joint_velocities"]], qvel[6:])
    assert obs[OBS_SLICES["base_height"]][0] == qpos[2]


def _assert_labels_are_the_experts(reference, rows, atol=1e-4):
    """rows: (observation, label, qpos, qvel, time); the label equals a fresh expert's action
    at that state, the observation is that state's."""
    expert = _fresh_expert(reference)
    for i, (obs, label, qpos, qvel, t) in enumerate(rows):
        _assert_observation_is_of_state(obs, qpos, qvel)
        np.testing.assert_allclose(label, expert.action(qpos, qvel, t), atol=atol,
                                   err_msg=f"row {i}")


def test_bc_demonstration_labels_belong_to_their_observations():
    from policies.data import collect_demonstrations
    env = _StateRecorder(HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=12,
                                     random_start=1.0))
    demos = collect_demonstrations(env, n_episodes=2, noise_std=0.2, seed=0, progress=True)
    assert len(demos) == 2 * 13 and demos.labels.dtype == np.float32
    rows = []
    for obs, label in zip(demos.observations, demos.labels):
        qpos, qvel, t = env.states[np.asarray(obs, dtype=np.float64).tobytes()]
        rows.append((obs, label, qpos, qvel, t))
    _assert_labels_are_the_experts(env.unwrapped.reference, rows)
    # consecutive observations of an episode differ (a label shifted by one would not match)
    assert np.abs(np.diff(demos.labels[:13], axis=0)).max() > 1e-3


def test_dagger_round_observations_and_labels_belong_to_their_saved_states():
    from policies.dagger import collect_round

    class Shaky:  # a learner that pushes the robot off the plan
        def predict(self, obs, deterministic=True):
            return np.full(12, 0.05, np.float32), None

    env = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=12, random_start=1.0)
    rd = collect_round(env, Shaky(), beta=0.5, n_episodes=2, seed=4, exploration_std=0.2)
    assert len(rd.demos) >= 2 * 5
    rows = list(zip(rd.demos.observations, rd.demos.labels, rd.qpos, rd.qvel, rd.time))
    _assert_labels_are_the_experts(env.reference, rows)
    # the saved times are the episode's: t0, t0 + dt, ... (one row per observation)
    for e in (0, 1):
        t = rd.time[rd.demos.episode_ids == e]
        np.testing.assert_allclose(np.diff(t), env.dt, atol=1e-9)


def test_dataset_episode_observations_and_labels_replay_in_the_env():
    """``demos.walk.rollout``: replaying an episode's executed actions from its seed in the
    bare env gives its observations, and at each of those states a fresh expert gives its
    label; executed actions are the labels plus noise."""
    from demos.walk import GenerationConfig, make_env, rollout
    config = GenerationConfig(n_walks=1, noise_std=0.1, random_start=1.0)
    reference = load_default_reference()
    env = make_env(reference, config)
    env.unwrapped.max_episode_steps = 12
    record = rollout(env, seed=11)
    T = record.n_steps
    assert T == 12 and record.truncations[-1] and not record.terminations.any()
    bare = make_env(reference, config, noise=False)
    bare.max_episode_steps = 12
    obs, _ = bare.reset(seed=11)
    rows = []
    for k in range(T + 1):
        np.testing.assert_array_equal(obs, record.observations[k])
        assert record.infos["time"][k] == pytest.approx(bare.time)
        rows.append((obs, record.infos["expert_action"][k], bare.data.qpos.copy(),
                     bare.data.qvel.copy(), bare.time))
        if k < T:
            obs, reward, *_ = bare.step(record.actions[k])
            assert reward == record.rewards[k]
    _assert_labels_are_the_experts(reference, rows)
    gap = record.actions - record.infos["expert_action"][:-1]
    assert 0.03 < np.std(gap) < 0.2


# ---------------------------------------------------------------------- falls
class _Flail:
    """A policy that saturates every joint: the robot falls within a few steps."""

    def predict(self, obs, deterministic=False):
        assert deterministic is True and np.shape(obs) == (OBS_DIM,)  # asked as documented
        return np.ones(12, np.float32), None


def test_a_falling_policy_is_counted_as_fallen_not_completed():
    from envs.default_reference import default_reference_path
    from policies.evaluation import evaluate, load_policy, run_episode
    env = HRP2WalkEnv(expert_solver=SOLVER)
    result, _ = run_episode(env, load_policy(_Flail()), seed=0)
    assert result["fell"] and not result["completed"] and not result["success"]
    assert result["duration_s"] < env.reference.duration - env.dt
    results = evaluate(_Flail(), [default_reference_path()], episodes=2, seed=0)
    summary = results["summary"]
    assert summary["falls"] == 2 and summary["completion_rate"] == 0.0
    assert summary["success_rate"] == 0.0
    assert all(not e["completed"] and e["fell"] for e in results["walks"][0]["episodes"])
    # and the expert on the same walk completes (the flags are not constant)
    result, _ = run_episode(HRP2WalkEnv(expert_solver=SOLVER), load_policy("expert"), seed=0)
    assert result["completed"] and result["success"] and not result["fell"]
    # an episode cut short by a step limit is not a completed walk
    result, _ = run_episode(HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=10),
                            load_policy("expert"), seed=0)
    assert not result["completed"] and not result["fell"] and not result["success"]


def test_dataset_with_a_fall_flags_it_in_arrays_metadata_and_summary(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    from demos.export import assemble_dataset
    from demos.generate import work_dir
    from demos.walk import WALK_OK, GenerationConfig, WalkRecord, make_env, rollout, write_walk
    from planner.gait import GaitParameters
    reference = standing_reference(0.3)
    calm = GenerationConfig(n_walks=1, episodes_per_walk=2, noise_std=0.0, random_start=0.0)
    wild = dataclasses.replace(calm, noise_std=3.0)
    walked = rollout(make_env(reference, calm), seed=1)
    fallen = rollout(make_env(reference, wild), seed=2)
    assert walked.truncations[-1] and not walked.terminations.any() and not walked.fell
    assert fallen.terminations[-1] and fallen.fell and fallen.infos["fell"][-1]
    assert not fallen.terminations[:-1].any() and not fallen.infos["fell"][:-1].any()
    record = WalkRecord(0, GaitParameters(), WALK_OK, "", reference, [walked, fallen])
    dataset_id = "hrp2walk/falls-v0"
    write_walk(work_dir(tmp_path, dataset_id) / "walks", record)
    summary = assemble_dataset(tmp_path, dataset_id, calm)
    assert summary["episodes"] == 2 and summary["episodes_fallen"] == 1
    assert summary["episode_success_rate"] == pytest.approx(0.5)
    assert summary["walks_all_episodes_walked"] == 0
    on_disk = json.loads((tmp_path / dataset_id / "summary.json").read_text())
    assert on_disk["episodes_fallen"] == 1
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(dataset_id)
    metas = list(dataset.storage.get_episode_metadata([0, 1]))
    episodes = list(dataset.iterate_episodes([0, 1]))
    assert [bool(m["fell"]) for m in metas] == [False, True]
    assert [bool(ep.terminations[-1]) for ep in episodes] == [False, True]
    assert [bool(ep.truncations[-1]) for ep in episodes] == [True, False]


# ---------------------------------------------------------------------- DAgger and BC
def _toy_demos(n_episodes: int, steps: int, obs_dim: int, offset: float, seed: int):
    """Episode e's observations are N(offset · e², 1) per entry."""
    from policies.data import Demonstrations
    rng = np.random.default_rng(seed)
    ids = np.repeat(np.arange(n_episodes), steps)
    obs = rng.normal(0.0, 1.0, (len(ids), obs_dim)) + offset * ids[:, None] ** 2
    labels = rng.uniform(-0.5, 0.5, (len(ids), 12)).astype(np.float32)
    return Demonstrations(obs, labels, ids)


def test_bc_normalisation_is_the_training_splits_statistics_alone():
    """Episodes far apart in observation space: the held-out episodes shift the mean and the
    spread, so statistics over all samples would differ from the training split's."""
    from policies.bc import BCConfig, split_episodes, train_bc
    env = HRP2WalkEnv()
    demos = _toy_demos(5, 20, env.observation_space.shape[0], offset=10.0, seed=0)
    config = BCConfig(net_arch=(8,), max_epochs=1, seed=2, validation_fraction=0.4)
    result = train_bc(demos.observations, demos.labels, demos.episode_ids, config, env=env)
    extractor = result.model.policy.features_extractor
    train, val = split_episodes(demos.episode_ids, config.validation_fraction, config.seed)
    assert val.any() and train.any() and not (train & val).any() and (train | val).all()
    # the split holds out whole episodes
    assert not set(demos.episode_ids[train]) & set(demos.episode_ids[val])
    x = demos.observations
    np.testing.assert_allclose(extractor.obs_mean.numpy(), x[train].mean(axis=0), rtol=1e-5,
                               atol=1e-4)
    np.testing.assert_allclose(extractor.obs_std.numpy(), x[train].std(axis=0), rtol=1e-5)
    # (no two held-out episodes have the mean of all five: the statistics over all differ)
    assert np.abs(extractor.obs_mean.numpy() - x.mean(axis=0)).min() > 1.0
    assert np.abs(extractor.obs_std.numpy() - x.std(axis=0)).min() > 1.0


def test_dagger_resume_keeps_the_initial_demonstrations(tmp_path):
    from policies.bc import BCConfig, train_bc
    from policies.dagger import DAggerConfig, run_dagger
    env = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=5)
    obs_dim = env.observation_space.shape[0]
    initial = _toy_demos(2, 7, obs_dim, offset=0.0, seed=1)
    tiny = BCConfig(net_arch=(8,), max_epochs=1, seed=0)
    init = tmp_path / "init.zip"
    train_bc(initial.observations, initial.labels, initial.episode_ids, tiny, env=env).model.save(
        str(init))
    out = tmp_path / "dagger"
    first = run_dagger(env, init, out, DAggerConfig(rounds=1, episodes_per_round=1), tiny,
                       initial=initial)
    n0 = first.rounds[0]["states_added"]
    assert len(first.dataset) == len(initial) + n0
    resumed = run_dagger(env, init, out, DAggerConfig(rounds=2, episodes_per_round=1), tiny,
                         initial=initial)
    n1 = resumed.rounds[1]["states_added"]
    assert len(resumed.dataset) == len(initial) + n0 + n1
    assert resumed.rounds[1]["aggregate_states"] == len(initial) + n0 + n1
    np.testing.assert_array_equal(resumed.dataset.observations[:len(initial)], initial.observations)
    np.testing.assert_array_equal(resumed.dataset.labels[:len(initial)], initial.labels)
    np.testing.assert_array_equal(resumed.dataset.observations[len(initial):len(initial) + n0],
                                  first.dataset.observations[len(initial):])
    # every round's episodes are new episodes, after the initial ones
    assert resumed.dataset.n_episodes == initial.n_episodes + 2
    assert resumed.rounds[0] == first.rounds[0]  # round 0 read back, not re-run
    assert 0.0 < resumed.rounds[1]["wall_s"] < 600.0
    config = resumed.model.training_config
    assert config["algo"] == "dagger" and config["rounds_done"] == 2
    assert config["dagger"]["rounds"] == 2 and config["dagger_refit"]["net_arch"] == [8]
    with np.load(out / "round_001" / "data.npz") as data:
        assert len(data["qpos"]) == len(data["qvel"]) == len(data["time"]) == n1
        np.testing.assert_array_equal(data["observations"][:, OBS_SLICES["joint_angles"]],
                                      data["qpos"][:, 7:])
        np.testing.assert_array_equal(data["observations"][:, OBS_SLICES["joint_velocities"]],
                                      data["qvel"][:, 6:])
    with pytest.raises(ValueError, match=r"round_000 was written by a run with dagger=.*use another --out"):
        run_dagger(env, init, out, DAggerConfig(rounds=2, episodes_per_round=1, beta0=0.9), tiny,
                   initial=initial)
    saved = json.loads((out / "round_001" / "round.json").read_text())
    assert saved["initial_states"] == len(initial) and saved["states_added"] == n1
    assert saved["aggregate_states"] == len(initial) + n0 + n1 and saved["init"] == str(init)
    # without initial demonstrations, in a new nested folder holding a killed run's leftover
    fresh = tmp_path / "nested" / "run"
    (fresh / "round_000.tmp").mkdir(parents=True)
    assert run_dagger(env, init, tmp_path / "a" / "b", DAggerConfig(rounds=1, episodes_per_round=1),
                      tiny).rounds[0]["initial_states"] == 0  # (a folder two levels deep)
    alone = run_dagger(env, init, fresh, DAggerConfig(rounds=1, episodes_per_round=1), tiny,
                       progress=True)
    assert not (fresh / "round_000.tmp").exists() and (fresh / "round_000" / "model.zip").exists()
    assert len(alone.dataset) == alone.rounds[0]["states_added"] == alone.rounds[0]["aggregate_states"]
    assert alone.rounds[0]["initial_states"] == 0
    assert alone.dataset.observations.shape[1] == obs_dim and alone.dataset.labels.shape[1] == 12


class _ConstantLearner:
    """A learner whose deterministic action (0.05 on every joint) is not the expert's; its
    stochastic one (``deterministic=False``, SB3's default) is another (-0.05), so a rollout
    that asked for it would differ. Records the ``deterministic`` flag of every call."""

    def __init__(self):
        self.flags = []

    def predict(self, obs, deterministic=False):
        self.flags.append(deterministic)
        return np.full(12, 0.05 if deterministic is True else -0.05, np.float32), None


def _replay_mixture(env, learner, beta, n_episodes, seed, exploration_std):
    """The β-mixture as ``collect_round``'s docstring states it, stepped again in ``env``:
    episode e reset with seed ``seed + e``; per step one coin flip of
    ``default_rng([seed, 0xDA6])`` (expert's action below β, else the learner's deterministic
    one), then, with exploration, that generator's 12 standard normals times the std; the
    action clipped to [-1, 1] as the float32 the action space holds. Returns the rows
    (observation, label, qpos, qvel, time, episode), the episodes that reached the end and how
    many steps executed the expert and the learner."""
    rng = np.random.default_rng([seed, 0xDA6])
    rows, reached, executed = [], 0, {"expert": 0, "learner": 0}
    for e in range(n_episodes):
        obs, _ = env.reset(seed=seed + e)
        ended = False
        while not ended:
            label = env.unwrapped.expert_action()
            u = env.unwrapped
            rows.append((obs.copy(), label, u.data.qpos.copy(), u.data.qvel.copy(), u.time, e))
            expert = rng.random() < beta
            executed["expert" if expert else "learner"] += 1
            action = (label if expert else learner.predict(obs, deterministic=True)[0]).astype(float)
            if exploration_std > 0:
                action = action + exploration_std * rng.standard_normal(12)
            obs, _, terminated, truncated, _ = env.step(np.clip(action, -1, 1).astype(np.float32))
            ended = terminated or truncated
            reached += int(truncated and not terminated)
        u = env.unwrapped
        rows.append((obs.copy(), u.expert_action(), u.data.qpos.copy(), u.data.qvel.copy(),
                     u.time, e))
    return rows, reached, executed


def _assert_round_is_the_replay(rd, rows, episode_offset=0):
    assert len(rd.demos) == len(rows)
    for i, (obs, label, qpos, qvel, t, e) in enumerate(rows):
        np.testing.assert_array_equal(rd.demos.observations[i], obs, err_msg=f"row {i}")
        np.testing.assert_array_equal(rd.demos.labels[i], label, err_msg=f"row {i}")
        np.testing.assert_array_equal(rd.qpos[i], qpos, err_msg=f"row {i}")
        np.testing.assert_array_equal(rd.qvel[i], qvel, err_msg=f"row {i}")
        assert rd.time[i] == t and rd.demos.episode_ids[i] == episode_offset + e, i


def test_dagger_round_is_the_documented_mixture_replayed_step_by_step():
    """``collect_round`` with β = 0.5 and a learner unlike the expert, with and without
    exploration noise, equals the mixture stepped again here from its documented seeds (the
    resets', the coin flips' and the noise's): the same observations, labels, states, times,
    episode ids (from 0, or from ``episode_offset``) and completed count (episodes truncated,
    not terminated); the learner is asked
    for its deterministic action; a second call with the same seed gives the same round."""
    from policies.dagger import collect_round
    env = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=6, random_start=1.0)
    completions = set()
    for std in (0.1, 0.0):
        learner = _ConstantLearner()
        rd = collect_round(env, learner, beta=0.5, n_episodes=2, seed=4, exploration_std=std)
        assert learner.flags and all(flag is True for flag in learner.flags)
        fresh = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=6, random_start=1.0)
        rows, reached, executed = _replay_mixture(fresh, _ConstantLearner(), 0.5, 2, 4, std)
        assert min(executed.values()) >= 3, executed  # both actions executed, several times
        assert len({r[4] for r in rows if r[5] == 0} & {r[4] for r in rows if r[5] == 1}) == 0
        _assert_round_is_the_replay(rd, rows)
        assert rd.completed == reached
        completions.add(reached)
    assert completions == {1, 2}  # (with the noise, episode 0 falls: it is not counted)
    again = collect_round(env, _ConstantLearner(), beta=0.5, n_episodes=2, seed=4,
                          exploration_std=0.0, episode_offset=3)
    _assert_round_is_the_replay(again, rows, episode_offset=3)


def test_dagger_round_reference_index_is_the_tracked_walks_place_in_the_sorted_folder(tmp_path):
    """With a folder of two walks, each row's ``reference_index`` is the position, among the
    folder's sorted files, of the walk whose knots the episode tracks (both walks drawn over
    the seeds used); an env without a pool (no ``_tracks``) gives 0."""
    from envs.default_reference import default_reference_path
    from planner.reference import WalkingReference
    from policies.dagger import _reference_index, collect_round
    import shutil
    shutil.copy(default_reference_path(), tmp_path / "a_default.npz")
    standing_reference(0.6).save(tmp_path / "b_stand.npz")
    knots = [WalkingReference.load(tmp_path / name).q for name in ("a_default.npz", "b_stand.npz")]
    env = HRP2WalkEnv(tmp_path, expert_solver=SOLVER, max_episode_steps=2)
    rd = collect_round(env, None, beta=1.0, n_episodes=6, seed=0)
    fresh = HRP2WalkEnv(tmp_path, expert_solver=SOLVER, max_episode_steps=2)
    expected = []
    for e in range(6):
        fresh.reset(seed=e)
        index = [k for k, q in enumerate(knots) if np.array_equal(q, fresh.reference.q)]
        assert len(index) == 1
        expected.append(index[0])
    assert set(expected) == {0, 1}
    for e in range(6):
        assert np.all(rd.reference_index[rd.demos.episode_ids == e] == expected[e]), e
    assert rd.reference_index.dtype.kind == "i"
    from types import SimpleNamespace
    assert _reference_index(SimpleNamespace(track=object())) == 0


def test_dagger_config_accepts_the_closed_interval_and_refuses_outside():
    """β₀ and the decay may each be 0 or 1 (the learner alone; no decay); a decay above 1 is
    refused."""
    from policies.dagger import DAggerConfig
    for beta0 in (0.0, 1.0):
        for decay in (0.0, 1.0):
            assert DAggerConfig(beta0=beta0, beta_decay=decay).beta(1) == beta0 * decay
    with pytest.raises(ValueError, match="beta_decay"):
        DAggerConfig(beta_decay=1.5)
    from types import SimpleNamespace
    from policies.dagger import collect_round
    with pytest.raises(ValueError, match="needs action_mode='torque'.*None"):  # not an HRP2 env
        collect_round(SimpleNamespace(unwrapped=SimpleNamespace()), None, 1.0, 1, 0)


def test_dagger_validation_is_the_evaluation_summarys_four_entries(monkeypatch):
    """``_validate`` evaluates the model on the walks with the episodes, seed and condition
    given and keeps the summary's success rate, completion rate, CoM RMS and episodes."""
    import policies.evaluation as evaluation
    from policies.dagger import _validate
    calls = []

    def fake_evaluate(policy, references, episodes=1, seed=0, condition="nominal", **kwargs):
        calls.append((policy, list(references), episodes, seed, condition, kwargs))
        return {"summary": {"success_rate": 0.25, "completion_rate": 0.5, "com_rms_m": 0.03,
                            "episodes": 4, "return": 12.0}, "walks": []}
    monkeypatch.setattr(evaluation, "evaluate", fake_evaluate)
    model = object()
    got = _validate(model, ["w1.npz", "w2.npz"], 2, 17, "randomized")
    assert got == {"success_rate": 0.25, "completion_rate": 0.5, "com_rms_m": 0.03, "episodes": 4}
    assert calls == [(model, ["w1.npz", "w2.npz"], 2, 17, "randomized", {})]


def test_dagger_rounds_roll_out_each_rounds_learner_and_validate_its_policy(tmp_path, monkeypatch):
    """β₀ = 0 with exploration noise: round i's states are the previous round's policy (the
    initial clone for round 0) rolled out with the noise, replayed here from the documented
    seeds (resets ``seed + 10_000 (i + 1) + e``); each round's refitted policy is validated
    with the validation seed ``seed + 900_000``, one episode per walk by default and the
    condition given; the saved states carry their reference index; the initial clone's
    ``training_config`` entries are kept; a second run reads every round back (the last one's
    saved policy, not re-validated); a plain PPO zip (no ``training_config``) starts
    a run too."""
    import torch
    import policies.dagger as dagger
    from policies.bc import BCConfig, train_bc
    from stable_baselines3 import PPO
    env = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=5, random_start=1.0)
    obs_dim = env.observation_space.shape[0]
    initial = _toy_demos(2, 7, obs_dim, offset=0.0, seed=1)
    tiny = BCConfig(net_arch=(8,), max_epochs=1, seed=0)
    init = tmp_path / "init.zip"
    train_bc(initial.observations, initial.labels, initial.episode_ids, tiny, env=env,
             extra_config={"dataset": "toy"}).model.save(str(init))
    seen = []

    def fake_validate(model, references, episodes, seed, condition):
        seen.append(([p.detach().clone() for p in model.policy.parameters()], list(references),
                     episodes, seed, condition))
        return {"success_rate": 1.0, "completion_rate": 1.0, "com_rms_m": 0.01, "episodes": 1}
    monkeypatch.setattr(dagger, "_validate", fake_validate)
    stand = tmp_path / "stand.npz"
    cfg = dagger.DAggerConfig(rounds=2, episodes_per_round=1, beta0=0.0, exploration_std=0.1,
                              seed=3)
    out = tmp_path / "dagger"
    result = dagger.run_dagger(env, init, out, cfg, tiny, initial=initial,
                               validation_references=[stand], validation_condition="randomized")
    learners = [PPO.load(str(init), device="cpu"),
                PPO.load(str(out / "round_000" / "model.zip"), device="cpu")]
    for i, learner in enumerate(learners):
        fresh = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=5, random_start=1.0)
        rows, reached, executed = _replay_mixture(fresh, learner, 0.0, 1, 3 + 10_000 * (i + 1), 0.1)
        assert executed["expert"] == 0
        rd = dagger.Demonstrations.load(out / f"round_{i:03d}" / "data.npz")
        with np.load(out / f"round_{i:03d}" / "data.npz") as data:
            saved = dagger.RoundData(rd, data["qpos"], data["qvel"], data["time"],
                                     data["reference_index"], reached)
        _assert_round_is_the_replay(saved, rows)
        assert saved.reference_index.dtype.kind == "i" and np.all(saved.reference_index == 0)
        kept = PPO.load(str(out / f"round_{i:03d}" / "model.zip"), device="cpu")
        params, references, episodes, seed, condition = seen[i]
        assert all(torch.equal(a, b) for a, b in zip(params, kept.policy.parameters()))
        assert (references, episodes, seed, condition) == ([stand], 1, 3 + 900_000, "randomized")
    assert len(seen) == 2 and result.best_round == 1
    assert result.rounds[0]["validation_walks"] == {"walks": ["stand.npz"], "episodes": 1,
                                                    "condition": "randomized"}
    config = result.model.training_config
    assert config["dataset"] == "toy" and config["algo"] == "dagger"
    # a run with every round on disk reads them back: the policy is the saved last round's
    resumed = dagger.run_dagger(env, init, out, cfg, tiny, initial=initial,
                                validation_references=[stand], validation_condition="randomized")
    assert len(seen) == 2 and resumed.rounds == result.rounds
    assert all(torch.equal(a, b) for a, b in zip(resumed.model.policy.parameters(),
                                                 kept.policy.parameters()))
    plain = tmp_path / "plain.zip"
    PPO("MlpPolicy", env, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0).save(str(plain))
    run = dagger.run_dagger(env, plain, tmp_path / "from_plain",
                            dagger.DAggerConfig(rounds=1, episodes_per_round=1), tiny)
    assert run.model.training_config["algo"] == "dagger"
    assert run.model.training_config["rounds_done"] == 1


# ---------------------------------------------------------------------- reference checks
def _reference_with(reference, key, value):
    return dataclasses.replace(reference, **{key: value})


@pytest.fixture(scope="module")
def short_reference():
    return standing_reference(0.2)


def test_nan_in_every_numeric_reference_array_is_refused_naming_the_key(short_reference):
    from envs.reference_checks import check_reference
    from planner.errors import ReferenceFileError
    from planner.reference import ARRAY_KEYS
    check_reference(short_reference)  # the unbroken reference passes
    checked = []
    for key in ARRAY_KEYS:
        arr = np.array(getattr(short_reference, key), dtype=float if key != "contacts" else bool)
        if arr.dtype == bool:
            continue
        bad = arr.copy()
        flat = sorted({bad.size // 2, bad.size - 1})
        bad.reshape(-1)[flat] = np.nan
        first = tuple(int(i) for i in np.unravel_index(flat[0], bad.shape))
        with pytest.raises(ReferenceFileError, match=re_escape(
                f"walking reference (in memory): key '{key}' holds {len(flat)} non-finite values "
                f"(first at index {first})")):
            check_reference(_reference_with(short_reference, key, bad))
        inf = arr.copy()
        inf.reshape(-1)[-1] = np.inf
        with pytest.raises(ReferenceFileError, match=f"key '{key}'"):
            check_reference(_reference_with(short_reference, key, inf))
        checked.append(key)
    assert {"sole_rotations", "footsteps", "footstep_yaws", "sole_positions", "momentum",
            "centroidal_com", "centroidal_momentum", "centroidal_wrenches"} <= set(checked)


@pytest.mark.parametrize("how", ["scaled", "reflected", "sheared"])
def test_a_sole_rotation_that_is_not_a_rotation_is_refused(short_reference, how):
    from envs.reference_checks import check_reference
    from planner.errors import ReferenceFileError
    R = np.array(short_reference.sole_rotations, dtype=float)
    if how == "scaled":
        R[3, 1] *= 1.001
    elif how == "reflected":
        R[3, 1] = R[3, 1] @ np.diag([1.0, 1.0, -1.0])
    else:
        R[3, 1, 0, 1] += 1e-3
    with pytest.raises(ReferenceFileError, match=r"^walking reference walk\.npz: key 'sole_rotations' "
                                                 r"at knot 3, sole 1 is not a rotation matrix"):
        check_reference(_reference_with(short_reference, "sole_rotations", R), source="walk.npz")
    # a true rotation (a yaw) passes
    yaw = pin.rpy.rpyToMatrix(0.0, 0.0, 0.7)
    R_ok = np.array(short_reference.sole_rotations, dtype=float)
    R_ok[3, 1] = yaw
    check_reference(_reference_with(short_reference, "sole_rotations", R_ok))


# ---------------------------------------------------------------------- audit
def _audit(model, reference):
    from planner.audit import audit
    return audit(model, reference, SOLE_FRAMES, ("RLEG_JOINT3", "LLEG_JOINT3"),
                 sole_half_size=SOLE_HALF_SIZE)


def _yawed(reference, yaw: float):
    """The whole walk turned by ``yaw`` about the world z axis through the origin."""
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, yaw)
    q = np.array(reference.q, dtype=float)
    q[:, :3] = q[:, :3] @ Rz.T
    for k in range(len(q)):
        quat = pin.Quaternion(Rz @ pin.Quaternion(q[k, 3:7]).matrix())
        q[k, 3:7] = quat.coeffs()
    w = np.array(reference.wrenches, dtype=float)
    w[..., :3] = w[..., :3] @ Rz.T
    w[..., 3:] = w[..., 3:] @ Rz.T
    rot = np.einsum("ij,...jk->...ik", Rz, np.asarray(reference.sole_rotations))
    return dataclasses.replace(reference, q=q, wrenches=w, sole_rotations=rot,
                               sole_positions=np.asarray(reference.sole_positions) @ Rz.T)


def _inside_pyramid(f, mu_inner, tol=0.0):
    return abs(f[0]) <= mu_inner * f[2] + tol and abs(f[1]) <= mu_inner * f[2] + tol


def test_audit_flags_a_cone_violation_seen_only_in_the_rotated_soles_frame(pin_model):
    """The shipped walk turned by 20°; one stance wrench replaced by a pure force that lies
    outside the friction pyramid of its sole's own frame by 5 % of the pyramid's half-width,
    yet inside the world-aligned pyramid: only a check in the sole's frame sees it."""
    reference = _yawed(load_default_reference(), math.radians(20.0))
    baseline = _audit(pin_model, reference)
    mu_inner = 0.7 / math.sqrt(2.0)
    contacts = np.asarray(reference.contacts, dtype=bool)
    k = int(np.argmax(contacts[:-1, 1] & ~contacts[:-1, 0]))  # right sole alone in stance
    assert contacts[k, 1] and not contacts[k, 0]
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, reference.q[k])
    R = data.oMf[pin_model.getFrameId(SOLE_FRAMES[1])].rotation
    assert _rotation_angle(np.eye(3), R) > math.radians(15.0)
    fz = float(reference.wrenches[k, 1, 2])
    found = None
    for y in np.linspace(-1.0, 1.0, 41):
        f_sole = np.array([1.05 * mu_inner * fz, y * mu_inner * fz, fz])
        f_world = R @ f_sole
        if _inside_pyramid(f_world, mu_inner, tol=-0.02 * mu_inner * fz):
            found = f_world
            break
    assert found is not None
    wrenches = np.array(reference.wrenches, dtype=float)
    wrenches[k, 1] = np.concatenate([found, np.zeros(3)])
    corrupted = _audit(pin_model, dataclasses.replace(reference, wrenches=wrenches))
    violation = 0.05 * mu_inner * fz  # |f_x| − μ/√2 f_z in the sole frame
    assert corrupted.cone_violation == pytest.approx(violation, rel=0.05)
    assert baseline.cone_violation < 0.1 * violation
    assert corrupted.centroidal_cone_violation == baseline.centroidal_cone_violation


def _sole_speeds_before_touchdowns(model, reference):
    data = model.createData()
    ids = [model.getFrameId(f) for f in SOLE_FRAMES]
    pos = np.zeros((len(reference.t), 2, 3))
    for k, q in enumerate(reference.q):
        pin.framesForwardKinematics(model, data, q)
        for i in (0, 1):
            pos[k, i] = data.oMf[ids[i]].translation
    c = np.asarray(reference.contacts, dtype=bool)
    speeds = [np.linalg.norm(pos[k - 1, i] - pos[k - 2, i]) / reference.dt
              for k in range(2, len(c)) for i in (0, 1) if c[k, i] and not c[k - 1, i]]
    return speeds


def test_audit_flags_a_hard_touchdown(pin_model):
    """The right hip pitched 0.15 rad further one knot before a touch-down: the swing sole's
    recomputed speed before touch-down jumps, and the audit reports it."""
    reference = load_default_reference()
    baseline = _audit(pin_model, reference)
    c = np.asarray(reference.contacts, dtype=bool)
    k = next(k for k in range(2, len(c)) if c[k, 1] and not c[k - 1, 1])
    q = np.array(reference.q, dtype=float)
    q[k - 2, 7 + 2] += 0.15  # RLEG_JOINT2, hip pitch
    hard = dataclasses.replace(reference, q=q)
    speeds = _sole_speeds_before_touchdowns(pin_model, hard)
    result = _audit(pin_model, hard)
    assert result.touchdown_speed == pytest.approx(max(speeds), rel=1e-6)
    assert result.touchdown_speed > 1.0 > 3 * baseline.touchdown_speed
    assert baseline.touchdown_speed == pytest.approx(
        max(_sole_speeds_before_touchdowns(pin_model, reference)), rel=1e-6)


def test_audit_flags_a_walk_that_does_not_end_at_rest(pin_model):
    reference = load_default_reference()
    baseline = _audit(pin_model, reference)
    v = np.array(reference.v, dtype=float)
    v[-1, 6 + 3] = 0.5  # the right knee still moving at the end [rad/s]
    moving = _audit(pin_model, dataclasses.replace(reference, v=v))
    data = pin_model.createData()
    L = pin.computeCentroidalMomentum(pin_model, data, reference.q[-1], v[-1]).angular
    assert moving.final_rest == pytest.approx(max(0.5, np.abs(v[-1]).max(), np.linalg.norm(L)))
    assert baseline.final_rest < 0.05
    v = np.array(reference.v, dtype=float)
    v[-1, 0] = 0.3  # the base drifting forward: linear momentum only
    drifting = _audit(pin_model, dataclasses.replace(reference, v=v))
    assert drifting.final_rest == pytest.approx(0.3, abs=baseline.final_rest + 1e-9)


# ---------------------------------------------------------------------- expert QP
def _check_expert_solution(model, expert, qpos, qvel, t, tol_force=1e-3):
    """Recompute, from the QP solution (accelerations, sole wrenches at the sole origins in
    world-aligned axes), the sole-frame friction pyramid, CoP and unilateral inequalities and
    the joint torques by inverse dynamics; returns the status."""
    tau = expert.torques(qpos, qvel, t)
    status = expert.last_status.status
    if status == "failed":
        return status
    x = expert.last_solution
    nv = model.nv
    q, v = mj_to_pin(qpos, qvel)
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    a = x[:nv]
    tau_id = pin.rnea(model, data, q, v, a).copy()
    mu_inner = expert.gains.friction / math.sqrt(2.0)
    hx, hy = SOLE_HALF_SIZE
    for i, frame in enumerate(SOLE_FRAMES):
        fid = model.getFrameId(frame)
        w = x[nv + 6 * i:nv + 6 * i + 6]
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        tau_id -= J.T @ w
        R = data.oMf[fid].rotation
        f, m = R.T @ w[:3], R.T @ w[3:]
        tol = tol_force * max(1.0, abs(f[2]))
        assert f[2] >= -tol, ("unilateral", i, f)
        assert abs(f[0]) <= mu_inner * f[2] + tol and abs(f[1]) <= mu_inner * f[2] + tol, (
            "friction", i, f)
        assert abs(m[0]) <= hy * f[2] + tol and abs(m[1]) <= hx * f[2] + tol, ("CoP", i, f, m)
    limit = torque_limits()
    scale = np.max(limit)
    assert np.abs(tau_id[:6]).max() < 1e-3 * scale, "floating-base rows"
    assert np.all(np.abs(tau_id[6:]) <= limit + 1e-3 * scale), ("torque limits", tau_id[6:], limit)
    np.testing.assert_allclose(tau, tau_id[6:], atol=1e-3 * scale)
    return status


def test_expert_qp_solutions_satisfy_the_cones_and_torque_limits(pin_model):
    """On the plan (no noise, the expert's own actions) and off it (the expert's action plus
    noise of std 1): the solution's sole wrenches lie in their cones in the sole frame and its
    torques, recomputed by inverse dynamics, within the limits and equal to those returned."""
    env = HRP2WalkEnv(reset_noise_scale=0.0, expert_solver=SOLVER)
    reference = env.reference
    expert = _fresh_expert(reference)
    env.reset(seed=0)
    on_plan = []
    for step in range(60):
        on_plan.append(_check_expert_solution(pin_model, expert, env.data.qpos, env.data.qvel,
                                              env.time))
        env.step(env.expert_action())
    assert on_plan.count("optimal") == len(on_plan)
    env = HRP2WalkEnv(expert_solver=SOLVER)
    rng = np.random.default_rng(0)
    statuses = []
    for episode in range(4):
        env.reset(seed=episode, options={"start_time": 0.4 * episode})
        for _ in range(25):
            statuses.append(_check_expert_solution(pin_model, expert, env.data.qpos,
                                                   env.data.qvel, env.time))
            _, _, terminated, truncated, _ = env.step(
                np.clip(env.expert_action() + rng.normal(0.0, 1.0, 12), -1, 1))
            if terminated or truncated:
                break
    checked = [s for s in statuses if s != "failed"]
    assert len(checked) >= 0.9 * len(statuses)
    assert "relaxed" in checked  # off the plan the stance rows' slack is in use


def _loose(reference, **changes):
    """The reference's fields as a plain object (no shape checks of its own), with changes:
    what ``check_reference`` sees of a file that another tool wrote."""
    from types import SimpleNamespace
    fields = {f.name: getattr(reference, f.name) for f in dataclasses.fields(reference)}
    return SimpleNamespace(**{**fields, **changes})


def _malformed_cases(ref):
    t, n = np.asarray(ref.t), len(ref.t) - 1
    shifted = t.copy()
    shifted[3] = shifted[2]
    uneven = t.copy()
    uneven[4] += 1e-6
    q = np.array(ref.q)
    q[2, 3:7] *= 1.01
    q_short = np.array(ref.q)
    q_short[4, 3:7] *= 0.99
    contacts = np.asarray(ref.contacts).astype(int)
    contacts[5, 0] = 2
    cases = [
        ("t", {"t": t[:, None]}, r"must be 1-D, has shape \(11, 1\)"),
        ("t", {"t": t[:1]}, r"must hold at least two knots, holds 1"),
        ("t", {"t": t + 2e-9}, r"must start at 0, starts at (np\.float64\()?2e-09"),
        ("t", {"t": shifted}, r"must be strictly increasing, t\[3\] = (np\.float64\()?0.04\)? <= t\[2\] = "
                            r"(np\.float64\()?0.04"),
        ("t", {"t": uneven}, r"must be a uniform grid, t\[4\] = (np\.float64\()?0.080001\)? is 1e-06 s off 4 · "
                             r"dt \(dt = (np\.float64\()?0.02\)? s\)"),
        ("q", {"q": q}, r"base quaternion \(columns 3-6\) at knot 2 has norm (np\.float64\()?1.01"),
        ("q", {"q": q_short}, r"base quaternion \(columns 3-6\) at knot 4 has norm (np\.float64\()?0.99"),
        ("contacts", {"contacts": contacts}, r"must hold booleans \(0 or 1\)"),
        ("footsteps", {"footsteps": np.zeros((1, 2, 2))}, r"has shape \(1, 2, 2\), expected \(S\+1, 2, 3\)"),
        ("footsteps", {"footsteps": np.zeros((0, 2, 3)), "footstep_yaws": np.zeros((0, 2))},
         r"has shape \(0, 2, 3\), expected \(S\+1, 2, 3\)"),
        ("footsteps", {"footsteps": np.zeros((2, 3))}, r"has shape \(2, 3\), expected \(S\+1, 2, 3\)"),
        ("footstep_yaws", {"footstep_yaws": np.zeros((1, 3))},
         r"has shape \(1, 3\), expected \(1, 2\) \(one heading per footstep\)"),
        ("tau", {"tau": np.full((n, 12), "a")}, r"must be numeric, has dtype <U1"),
    ]
    from planner.reference import field_shapes
    for key, shape in field_shapes(n, 19, 18, 12).items():
        arr = np.asarray(getattr(ref, key))
        wrong = arr[..., :-1] if key not in ("contacts",) else arr[:-1]
        expected = tuple(shape)
        cases.append((key, {key: wrong}, rf"has shape {re_escape(str(wrong.shape))}, expected "
                                         rf"{re_escape(str(expected))} for this robot \(nq = 19, "
                                         rf"nv = 18, 12 actuated joints\) and N = {n} intervals"))
    return cases


def re_escape(text: str) -> str:
    import re
    return re.escape(text)


def test_each_malformed_reference_is_refused_naming_the_source_the_key_and_the_fault(
        short_reference):
    """Every check of ``envs.reference_checks`` on a reference the dataclass did not build:
    the message names the source, the key and what is wrong, with the offending numbers."""
    from envs.reference_checks import check_reference
    from planner.errors import ReferenceFileError
    check_reference(_loose(short_reference), source="walk.npz")
    for key, change, message in _malformed_cases(short_reference):
        with pytest.raises(ReferenceFileError,
                           match=rf"^walking reference walk\.npz: key '{key}' {message}"):
            check_reference(_loose(short_reference, **change), source="walk.npz")


def test_references_at_the_edge_of_the_checks_pass(short_reference):
    """What the checks must accept: integer 0/1 contacts, a time grid within the tolerance of
    k·dt, quaternions of norm 1 to 10⁻⁷, rotation matrices to 10⁻⁸."""
    from envs.reference_checks import GRID_TOLERANCE, check_reference
    ref = short_reference
    t = np.asarray(ref.t, dtype=float)
    q = np.array(ref.q)
    q[2, 3:7] *= 1 + 1e-7
    rolled = np.array(ref.q)  # a unit quaternion with every component nonzero, hip yaws turned
    rolled[:, 3:7] = (0.5, -0.3, 0.1, math.sqrt(1 - 0.35))
    rolled[:, 7] = rolled[:, 13] = 0.2
    R = np.array(ref.sole_rotations)
    R[3, 1] *= 1 + 1e-8
    ok = [{"contacts": np.asarray(ref.contacts).astype(int)},
          {"contacts": np.tile([0, 1], (len(t), 1))},
          {"t": t + 0.5 * GRID_TOLERANCE}, {"q": q}, {"q": rolled}, {"sole_rotations": R}]
    for change in ok:
        check_reference(_loose(ref, **change))


def _independent_audit(model, reference, mu=0.7, half_size=SOLE_HALF_SIZE):
    """Every field of ``planner.audit.WalkAudit`` from its definition (planner/audit.py's
    docstring), the cones with crocoddyl's ``WrenchCone`` rotated into each sole."""
    crocoddyl = pytest.importorskip("crocoddyl")
    data = model.createData()
    q, v = np.asarray(reference.q), np.asarray(reference.v)
    c = np.asarray(reference.contacts, dtype=bool)
    n, dt = len(q) - 1, reference.dt
    ids = [model.getFrameId(f) for f in SOLE_FRAMES]
    pos, rot = np.zeros((n + 1, 2, 3)), np.zeros((n + 1, 2, 3, 3))
    com, h = np.zeros((n + 1, 3)), np.zeros((n + 1, 6))
    for k in range(n + 1):
        pin.framesForwardKinematics(model, data, q[k])
        for i in (0, 1):
            pos[k, i], rot[k, i] = data.oMf[ids[i]].translation, data.oMf[ids[i]].rotation
        com[k] = pin.centerOfMass(model, data, q[k])
        h[k] = pin.computeCentroidalMomentum(model, data, q[k], v[k]).vector
    drift = 0.0
    for i in (0, 1):
        start = None
        for k in range(n + 2):
            if k <= n and c[k, i]:
                start = k if start is None else start
                drift = max(drift, float(np.linalg.norm(pos[k, i] - pos[start, i])))
            else:
                start = None
    touch = [(k, i) for k in range(2, n + 1) for i in (0, 1) if c[k, i] and not c[k - 1, i]]
    speed_before = max([np.linalg.norm(pos[k - 1, i] - pos[k - 2, i]) / dt for k, i in touch],
                       default=0.0)
    speed_at = max([np.linalg.norm(pos[k, i] - pos[k - 1, i]) / dt for k, i in touch], default=0.0)

    def cone(wrenches, rotations):
        worst = 0.0
        for k in range(len(wrenches)):
            for i in (0, 1):
                w = wrenches[k, i]
                if not c[k, i]:
                    worst = max(worst, float(np.abs(w).max()))
                    continue
                wc = crocoddyl.WrenchCone(rotations[k, i], mu,
                                          np.array([2 * half_size[0], 2 * half_size[1]]), 4, True)
                aw = wc.A @ w
                worst = max(worst, float(np.max(aw - wc.ub)), float(np.max(wc.lb - aw)))
        return worst

    c_com, c_h = np.asarray(reference.centroidal_com), np.asarray(reference.centroidal_momentum)
    tau = np.asarray(reference.tau)
    fz = np.asarray(reference.wrenches)[:, :, 2]  # world z: the floor's normal
    weight = 9.81 * sum(inertia.mass for inertia in model.inertias)
    jumps = [float(np.abs(tau[k + 1] - tau[k]).max()) for k in range(n - 1)]
    knees = [model.joints[model.getJointId(j)].idx_q for j in ("RLEG_JOINT3", "LLEG_JOINT3")]
    return {
        "min_knee_flexion": float(q[:, knees].min()),
        "com_height_peak_to_peak": float(com[:, 2].max() - com[:, 2].min()),
        "stance_sole_drift": drift, "touchdown_speed": speed_before,
        "touchdown_speed_at_contact": speed_at,
        "final_rest": max(float(np.abs(v[-1]).max()), float(np.linalg.norm(h[-1, 3:]))),
        "com_gap": float(np.linalg.norm(c_com - com, axis=1).max()),
        "linear_momentum_gap": float(np.linalg.norm(c_h[:, :3] - h[:, :3], axis=1).max()
                                     / np.linalg.norm(h[:, :3], axis=1).max()),
        "angular_momentum_gap": float(np.linalg.norm(c_h[:, 3:] - h[:, 3:], axis=1).max()
                                      / np.linalg.norm(h[:, 3:], axis=1).max()),
        "cone_violation": cone(np.asarray(reference.wrenches), rot),
        # the centroidal model's soles are the gait's, stored in the reference
        "centroidal_cone_violation": cone(np.asarray(reference.centroidal_wrenches),
                                          np.asarray(reference.sole_rotations)),
        "stored_com_error": float(np.abs(com - np.asarray(reference.com)).max()),
        "stored_momentum_error": float(np.abs(h - np.asarray(reference.momentum)).max()),
        "joint_range_margin": min(min(float(q[k, j] - model.lowerPositionLimit[j]),
                                      float(model.upperPositionLimit[j] - q[k, j]))
                                  for k in range(n + 1) for j in range(7, model.nq)),
        "torque_limit_margin": min(float(model.effortLimit[6 + j] - abs(tau[k, j]))
                                   for k in range(n) for j in range(tau.shape[1])),
        "liftoff_force_fraction": max([fz[k, i] for k in range(n) for i in (0, 1)
                                       if c[k, i] and not c[k + 1, i]], default=0.0) / weight,
        "touchdown_force_fraction": max([fz[k, i] for k in range(1, n) for i in (0, 1)
                                         if c[k, i] and not c[k - 1, i]], default=0.0) / weight,
        "max_torque_jump": max(jumps),
        "max_torque_jump_knot": int(np.argmax(jumps)),
    }


def _shaken(reference, seed: int):
    """The walk turned by 20° with noise on every array the audit reads and a few contact flags
    flipped: a walk that breaks every rule a little, differently on each sole and knot."""
    rng = np.random.default_rng(seed)
    ref = _yawed(reference, math.radians(20.0))
    q = np.array(ref.q)
    q[:, :3] += rng.normal(0, 0.005, q[:, :3].shape)
    q[:, 7:] += rng.normal(0, 0.02, q[:, 7:].shape)
    c = np.array(ref.contacts, dtype=bool)
    flips = rng.choice(len(c), 6, replace=False)
    c[flips, rng.integers(0, 2, 6)] ^= True
    n = len(c) - 1
    # touch-downs at knots 1 (no knot before the one before: not counted), 2 and n
    c[0, 0], c[1, 0] = False, True
    c[0, 1], c[1, 1], c[2, 1] = True, False, True
    c[n - 1, 0], c[n, 0] = False, True
    c[n - 4:n - 1, 1] = True
    q[n - 1, 7 + 6 + 2] += 0.1  # the left hip at the end: the left sole drifts most, last
    q[0, 7 + 2] += 0.2  # the right sole's touch-down at knot 2 is the fastest
    noisy = {key: np.asarray(getattr(ref, key)) + rng.normal(0, scale, np.shape(getattr(ref, key)))
             for key, scale in (("v", 0.05), ("wrenches", 15.0), ("centroidal_wrenches", 15.0),
                                ("centroidal_com", 0.002), ("centroidal_momentum", 0.5),
                                ("com", 1e-4), ("momentum", 0.01))}
    return dataclasses.replace(ref, q=q, contacts=c, **noisy)


@pytest.mark.parametrize("seed", [None, 0, 1])
def test_audit_equals_its_definition_on_shaken_walks(pin_model, seed):
    """The shipped walk (seed None) and two shaken copies: every audit field equals the
    independent recomputation."""
    reference = load_default_reference() if seed is None else _shaken(load_default_reference(), seed)
    got = _audit(pin_model, reference).to_dict()
    expected = _independent_audit(pin_model, reference)
    assert set(got) == set(expected)
    for key, value in expected.items():
        assert got[key] == pytest.approx(value, rel=1e-7, abs=1e-9), key
    if seed is not None:  # the shaken walk does break the rules the audit checks
        assert got["cone_violation"] > 1.0 and got["stance_sole_drift"] > 0.005


# ---------------------------------------------------------------------- evaluation
def _my_episode(reference, seed, policy, steps):
    """An episode walked here, its metrics from the infos as policies/evaluation.py defines them."""
    env = HRP2WalkEnv(reference=reference, action_mode="torque", expert_solver=SOLVER,
                      max_episode_steps=steps)
    obs, info = env.reset(seed=seed)
    infos, ret, done = [], 0.0, False
    while not done:
        action = env.expert_action() if policy is None else policy.predict(obs, deterministic=True)[0]
        obs, reward, terminated, truncated, info = env.step(action)
        infos.append(info)
        ret += reward
        done = terminated or truncated
    ref = env.reference
    end = np.asarray(ref.q[-1])
    final_error = float(np.linalg.norm(env.data.qpos[:3] - end[:3]))
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, env.data.qpos[3:7])
    heading = math.atan2(rotation[3], rotation[0])  # R[1, 0], R[0, 0]: the x axis's heading
    heading_ref = math.atan2(pin.Quaternion(end[6], *end[3:6]).matrix()[1, 0],
                             pin.Quaternion(end[6], *end[3:6]).matrix()[0, 0])
    heading_error = math.degrees(abs(math.remainder(heading - heading_ref, 2 * math.pi)))
    reached = bool(truncated and not terminated and ref.duration - info["time"] < env.dt)
    return {"seed": seed, "completed": reached, "fell": bool(terminated),
            "success": reached and final_error <= 0.05 and heading_error <= 10.0,
            "steps": len(infos), "duration_s": info["time"] - info["start_time"],
            "com_rms_m": math.sqrt(np.mean([i["com_error_m"] ** 2 for i in infos])),
            "final_position_error_m": final_error, "final_heading_error_deg": heading_error,
            "return": ret,
            "joint_error_rad": np.mean([i["joint_error_rad"] for i in infos]),
            "sole_error_m": np.mean([i["sole_error_m"] for i in infos]),
            "base_orientation_error_rad": np.mean([i["base_orientation_error_rad"] for i in infos])}


def test_evaluation_metrics_equal_their_definitions(tmp_path):
    """Two walks (the shipped one and the standing reference), two episodes each, of a policy
    that falls: every per-episode metric, per-walk and overall summary recomputed from
    episodes walked here; the video has one frame per step plus the first."""
    from envs.default_reference import default_reference_path
    from policies.evaluation import METRICS, evaluate, markdown_table, plot_results

    stand = tmp_path / "stand.npz"
    standing_reference(0.6).save(stand)
    walks = [default_reference_path(), stand]
    steps = 15
    results = evaluate(_Flail(), walks, episodes=2, seed=5,
                       env_kwargs={"max_episode_steps": steps, "width": 64, "height": 48},
                       video_dir=tmp_path / "video")
    assert results["policy"] == "_Flail" and results["seed"] == 5 and results["episodes_per_walk"] == 2
    everything = []
    for w, (walk, path) in enumerate(zip(results["walks"], walks)):
        assert walk["reference"] == str(path)
        for e, got in enumerate(walk["episodes"]):
            mine = _my_episode(str(path), 5 + 1000 * w + e, _Flail(), steps)
            for key, value in mine.items():
                assert got[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (w, e, key)
            everything.append(mine)
        frames, _ = _video_frames(walk["episodes"][0]["video"])
        assert frames == walk["episodes"][0]["steps"] + 1 and "video" not in walk["episodes"][1]
        _check_summary(walk["summary"], walk["episodes"])
    _check_summary(results["summary"], everything)
    assert set(METRICS) <= set(results["summary"])
    # the expert walks where the flailing policy falls; the table lists the expert first
    cut = evaluate("expert", walks[:1], episodes=1, env_kwargs={"max_episode_steps": 5})
    assert cut["walks"][0]["episodes"][0]["steps"] == 5  # the env keywords are passed on
    assert cut["summary"]["completion_rate"] == 0.0 and cut["summary"]["falls"] == 0  # cut short
    expert = evaluate("expert", walks[:1], episodes=1)
    assert expert["summary"]["success_rate"] == 1.0 and expert["summary"]["falls"] == 0
    with pytest.raises(ValueError, match="episodes must be an integer >= 1, got 0"):
        evaluate("expert", walks, episodes=0)
    with pytest.raises(ValueError, match="no references to evaluate on"):
        evaluate("expert", [])
    table = markdown_table([results, expert]).splitlines()
    assert table[0].count("|") == table[1].count("|") == 10 and set(table[1]) == {"|", "-"}
    assert table[2].startswith("| expert | nominal | straight | 100 % (1/1; 21-100 %) | 100 % | 0 |")
    s = results["families"]["straight"]
    assert s["episodes"] == 4 and s["success_count"] == 0
    assert table[3] == (f"| _Flail | nominal | straight | 0 % (0/4; 0-49 %) | "
                        f"{100 * s['completion_rate']:.0f} % | {s['falls']} | "
                        f"{100 * s['final_position_error_m']:.1f} | "
                        f"{s['final_heading_error_deg']:.1f} | {100 * s['com_rms_m']:.2f} |")
    png = plot_results([results, expert], tmp_path / "per_walk.png")
    assert png.read_bytes()[:4] == b"\x89PNG"


def _check_summary(summary, episodes):
    assert summary["episodes"] == len(episodes)
    assert summary["completion_rate"] == pytest.approx(np.mean([e["completed"] for e in episodes]))
    assert summary["success_count"] == sum(e["success"] for e in episodes)
    assert summary["falls"] == sum(e["fell"] for e in episodes)
    assert summary["mean_return"] == pytest.approx(np.mean([e["return"] for e in episodes]))
    for key in ("com_rms_m", "final_position_error_m", "final_heading_error_deg",
                "joint_error_rad", "sole_error_m", "base_orientation_error_rad", "duration_s"):
        assert summary[key] == pytest.approx(np.mean([e[key] for e in episodes])), key


def test_load_policy_names_and_loads(tmp_path):
    from policies.bc import BCConfig, train_bc
    from policies.evaluation import load_policy
    expert = load_policy("expert")
    assert (expert.name, expert.action_mode) == ("expert", "torque")
    assert load_policy("open_loop_pd").action_mode == "pd"
    with pytest.raises(FileNotFoundError, match="missing.zip does not exist"):
        load_policy(str(tmp_path / "missing.zip"))
    with pytest.raises(ValueError, match="policy must be one of"):
        load_policy(42)
    env = HRP2WalkEnv()
    env.reset(seed=0)
    flail = load_policy(_Flail())
    assert flail.name == "_Flail"
    np.testing.assert_array_equal(flail.start(env, None)(np.zeros(OBS_DIM)), np.ones(12))
    demos = _toy_demos(2, 5, env.observation_space.shape[0], offset=0.0, seed=0)
    model = train_bc(demos.observations, demos.labels, demos.episode_ids,
                     BCConfig(net_arch=(4,), max_epochs=1), env=env).model
    (tmp_path / "run7").mkdir()
    model.save(str(tmp_path / "run7" / "model.zip"))
    model.save(str(tmp_path / "clone.zip"))
    obs = demos.observations[:3]
    for path, name in ((tmp_path / "run7" / "model.zip", "run7"), (tmp_path / "clone.zip", "clone")):
        loaded = load_policy(path)
        assert loaded.name == name and loaded.action_mode == "torque"
        act = loaded.start(env, obs[0])
        for o in obs:
            np.testing.assert_array_equal(act(o), model.predict(o, deterministic=True)[0])


# ---------------------------------------------------------------------- demonstrations, DAgger
def test_demonstrations_concatenate_save_and_load(tmp_path, monkeypatch):
    from pathlib import Path
    from policies.data import Demonstrations, load_demonstrations
    a = _toy_demos(2, 3, 5, offset=1.0, seed=0)
    b = _toy_demos(3, 2, 5, offset=2.0, seed=1)
    both = a.concatenate(b)
    assert len(both) == 12 and both.n_episodes == 5 and a.n_episodes == 2
    np.testing.assert_array_equal(both.episode_ids, np.concatenate([a.episode_ids, b.episode_ids + 2]))
    np.testing.assert_array_equal(both.observations[6:], b.observations)
    np.testing.assert_array_equal(both.labels[:6], a.labels)
    empty = Demonstrations.empty(5)
    assert empty.observations.shape == (0, 5) and empty.labels.shape == (0, 12) and len(empty) == 0
    assert empty.labels.dtype == np.float32
    np.testing.assert_array_equal(empty.concatenate(b).episode_ids, b.episode_ids)
    assert empty.episode_ids.dtype.kind == "i" and empty.concatenate(b).episode_ids.dtype.kind == "i"
    path = both.save(tmp_path / "sub" / "deeper" / "demos.npz")
    assert path == tmp_path / "sub" / "deeper" / "demos.npz"
    assert both.save(path) == path  # (again, into the existing folder)
    assert [p.name for p in path.parent.iterdir()] == ["demos.npz"]
    for loaded in (Demonstrations.load(path), load_demonstrations(str(path))):
        for field in ("observations", "labels", "episode_ids"):
            np.testing.assert_array_equal(getattr(loaded, field), getattr(both, field))
            assert getattr(loaded, field).dtype == getattr(both, field).dtype
    np.savez(tmp_path / "pickled.npz", observations=np.array([{"not": "numbers"}], dtype=object),
             labels=both.labels, episode_ids=both.episode_ids)
    with pytest.raises(ValueError, match="allow_pickle"):  # never unpickles what it reads
        Demonstrations.load(tmp_path / "pickled.npz")
    np.savez(tmp_path / "other.npz", observations=both.observations)
    with pytest.raises(ValueError, match=r"is not a Demonstrations file: it lacks \['episode_ids', 'labels'\]"):
        Demonstrations.load(tmp_path / "other.npz")
    with pytest.raises(FileNotFoundError, match="demonstrations file .*missing.npz does not exist"):
        load_demonstrations(str(tmp_path / "missing.npz"))
    # anything else is a Minari dataset id
    import policies.data
    asked = []
    monkeypatch.setattr(policies.data, "load_minari", lambda name, root=None: asked.append((name, root)) or a)
    assert load_demonstrations(Path("hrp2walk/admm-expert-v0")) is a
    assert load_demonstrations("hrp2walk/admm-expert-v0", tmp_path) is a
    assert asked == [(Path("hrp2walk/admm-expert-v0"), None), ("hrp2walk/admm-expert-v0", tmp_path)]


def test_dagger_settings_and_the_mixture():
    from policies.dagger import DAggerConfig, collect_round
    cfg = DAggerConfig(beta0=0.8, beta_decay=0.5)
    assert [cfg.beta(i) for i in range(3)] == pytest.approx([0.8, 0.4, 0.2])
    for bad in ({"rounds": 0}, {"episodes_per_round": 0}, {"beta0": 1.5}, {"beta_decay": -0.1},
                {"exploration_std": -1.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            DAggerConfig(**bad)
    with pytest.raises(ValueError, match="needs action_mode='torque'.*'pd'"):
        collect_round(HRP2WalkEnv(action_mode="pd"), None, 1.0, 1, 0)

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros(12, np.float32), None

    env = HRP2WalkEnv(expert_solver=SOLVER, max_episode_steps=6)
    expert_only = collect_round(env, Zero(), beta=1.0, n_episodes=1, seed=3)
    plain = collect_round(env, None, beta=0.0, n_episodes=1, seed=3)
    learner = collect_round(env, Zero(), beta=0.0, n_episodes=1, seed=3, episode_offset=4)
    # β = 1 (or no model) executes the expert: the same states; β = 0 the learner's zeros
    np.testing.assert_array_equal(expert_only.qpos, plain.qpos)
    assert np.abs(learner.qpos[-1] - plain.qpos[-1]).max() > 1e-3
    assert expert_only.completed == plain.completed == 1 and len(plain.demos) == 7
    assert set(learner.demos.episode_ids) == {4}
    assert np.all(plain.reference_index == 0) and plain.time[0] == 0.0
    noisy = collect_round(env, None, beta=1.0, n_episodes=1, seed=3, exploration_std=0.3)
    assert np.abs(noisy.qpos[-1] - plain.qpos[-1]).max() > 1e-3


def test_audit_cone_violation_of_single_wrenches_equals_crocoddyls_rotated_cone(pin_model):
    """One nonzero wrench at a time on a short standing walk turned by 20° (every other wrench
    zero, which violates nothing): the audit's cone violation is that wrench's, each row of the
    polytope (friction, CoP, yaw torque, unilaterality) the binding one in some draws."""
    crocoddyl = pytest.importorskip("crocoddyl")
    ref = _yawed(standing_reference(0.1), math.radians(20.0))
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, ref.q[2])
    rng = np.random.default_rng(7)
    hx, hy = SOLE_HALF_SIZE
    binding = set()
    for draw in range(40):
        side = draw % 2
        R = data.oMf[pin_model.getFrameId(SOLE_FRAMES[side])].rotation
        fz = rng.uniform(-20.0, 500.0)
        local = np.array([rng.uniform(-0.6, 0.6) * abs(fz), rng.uniform(-0.6, 0.6) * abs(fz), fz,
                          rng.uniform(-1.3, 1.3) * hy * abs(fz), rng.uniform(-1.3, 1.3) * hx * abs(fz),
                          rng.uniform(-0.15, 0.15) * abs(fz)])
        w = np.concatenate([R @ local[:3], R @ local[3:]])
        wrenches = np.zeros_like(np.asarray(ref.wrenches))
        wrenches[2, side] = w
        wc = crocoddyl.WrenchCone(R, 0.7, np.array([2 * hx, 2 * hy]), 4, True)
        rows = np.concatenate([wc.A @ w - wc.ub, wc.lb - wc.A @ w])
        expected = max(0.0, float(rows.max()))
        binding.add(int(np.argmax(rows)) % len(wc.ub))
        result = _audit(pin_model, dataclasses.replace(ref, wrenches=wrenches,
                                                       centroidal_wrenches=wrenches))
        assert result.cone_violation == pytest.approx(expected, rel=1e-9, abs=1e-9), draw
        assert result.centroidal_cone_violation == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert len(binding) >= 6  # friction, CoP and yaw rows, and f_z >= 0, each binding somewhere


def test_from_episodes_casts_and_refuses_nothing():
    from types import SimpleNamespace
    from policies.data import from_episodes
    eps = [SimpleNamespace(observations=np.arange(6).reshape(3, 2),
                           infos={"expert_action": np.full((3, 12), 0.25)}) for _ in range(2)]
    d = from_episodes(eps)
    assert d.observations.dtype == np.float64 and d.labels.dtype == np.float32
    assert d.episode_ids.dtype.kind == "i" and list(d.episode_ids) == [0, 0, 0, 1, 1, 1]
    with pytest.raises(ValueError, match="^no episodes$"):
        from_episodes([])


def test_evaluation_figure_plots_each_policys_rates_per_walk(tmp_path, monkeypatch):
    """``plot_results``: one bar group per walk, one bar per policy (centred on the walk, 0.8
    wide in all), heights the per-walk success rate and final base error [cm], labelled."""
    import planner.plots
    from policies.evaluation import plot_results
    shown = {}

    def keep(fig, path, dpi=120):
        shown["fig"], shown["dpi"] = fig, dpi
        return planner.plots.__dict__["_saved"](fig, path, dpi=dpi)

    monkeypatch.setitem(planner.plots.__dict__, "_saved", planner.plots.save_figure)
    monkeypatch.setattr(planner.plots, "save_figure", keep)
    results = [{"policy": name, "walks": [{"reference": f"walk_{w}",
                                           "summary": {"success_rate": c, "final_position_error_m": r}}
                                          for w, (c, r) in enumerate(walks)]}
               for name, walks in (("expert", [(1.0, 0.002), (0.5, 0.004), (0.25, 0.001)]),
                                   ("clone", [(0.75, 0.010), (0.0, 0.020), (1.0, 0.003)]))]
    path = plot_results(results, tmp_path / "fig" / "per_walk.png")
    assert path == tmp_path / "fig" / "per_walk.png" and path.read_bytes()[:4] == b"\x89PNG"
    completion, com = shown["fig"].axes
    assert completion.get_ylabel() == "success rate" and com.get_ylabel() == "final base error [cm]"
    assert completion.get_xlabel() == com.get_xlabel() == "walk"
    for ax, key, scale in ((completion, "success_rate", 1.0), (com, "final_position_error_m", 100.0)):
        bars = ax.patches
        assert len(bars) == 6
        for i, r in enumerate(results):
            for w, walk in enumerate(r["walks"]):
                bar = bars[3 * i + w]
                assert bar.get_height() == pytest.approx(scale * walk["summary"][key])
                assert bar.get_width() == pytest.approx(0.4)
                assert bar.get_x() + bar.get_width() / 2 == pytest.approx(w + (i - 0.5) * 0.4)
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert [t for t in labels if t != "success tolerance"] == ["expert (nominal)", "clone (nominal)"]
