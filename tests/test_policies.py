"""policies/: behaviour cloning, DAgger, PPO fine-tuning and evaluation, at toy scale.

Demonstrations come from the env's expert with DART noise (``policies.data``), so these tests
do not depend on the datasets branch; the Minari adapter is tested on Minari-shaped episodes.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from envs.hrp2_walk import HRP2WalkEnv
from planner.gait import GaitParameters
from policies.bc import BCConfig, NormalizedFeatures, train_bc
from policies.data import Demonstrations, collect_demonstrations, from_episodes

REPO = Path(__file__).resolve().parents[1]
TOY_BC = BCConfig(net_arch=(32, 32), max_epochs=40, patience=10, batch_size=128, seed=0)
EXPERT_SOLVER = {"time_limit": 1e6}  # iteration caps only: labels independent of the load


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a shared 2-core machine: 2 threads are slower here
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def demos() -> Demonstrations:
    env = HRP2WalkEnv(expert_solver=EXPERT_SOLVER, random_start=0.5)
    return collect_demonstrations(env, n_episodes=4, noise_std=0.05, seed=0)


@pytest.fixture(scope="module")
def bc_zip(demos, tmp_path_factory) -> tuple[Path, object]:
    result = train_bc(demos.observations, demos.labels, demos.episode_ids, TOY_BC,
                      env=HRP2WalkEnv(), extra_config={"dataset": "toy"})
    path = tmp_path_factory.mktemp("bc") / "bc.zip"
    result.model.save(str(path))
    return path, result


def test_demonstrations_label_every_observation(demos):
    assert demos.observations.shape[1] == HRP2WalkEnv().observation_space.shape[0]
    assert demos.labels.shape[1] == 12
    assert len(demos.observations) == len(demos.labels) == len(demos.episode_ids)
    assert demos.n_episodes == 4
    assert np.all(np.abs(demos.labels) <= 1.0)


def test_bc_lowers_validation_loss_and_zip_loads_with_normalisation(demos, bc_zip):
    from stable_baselines3 import PPO
    path, result = bc_zip
    assert min(result.val_loss) < 0.8 * result.initial_val_loss, (result.initial_val_loss,
                                                                  result.val_loss)
    assert result.train_loss[-1] < result.train_loss[0]
    loaded = PPO.load(str(path), device="cpu")
    extractor = loaded.policy.features_extractor
    assert isinstance(extractor, NormalizedFeatures)
    # the normalisation is the training split's statistics, and the policy applies it
    original = result.model.policy.features_extractor
    assert torch.equal(extractor.obs_mean, original.obs_mean)
    assert torch.equal(extractor.obs_std, original.obs_std)
    obs = demos.observations[:50]
    # in float32, the policy's arithmetic: in float64 the rounding of the float32 observations
    # is magnified by the smallest standard deviations (1/std) beyond the tolerance
    obs32 = np.asarray(obs, dtype=np.float32)
    expected = np.clip((obs32 - extractor.obs_mean.numpy()) / extractor.obs_std.numpy(), -10, 10)
    with torch.no_grad():
        got = extractor(torch.as_tensor(obs, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    a0 = result.model.predict(obs, deterministic=True)[0]
    a1 = loaded.predict(obs, deterministic=True)[0]
    np.testing.assert_array_equal(a0, a1)
    cfg = loaded.training_config
    assert cfg["algo"] == "bc" and cfg["bc"]["net_arch"] == [32, 32] and cfg["dataset"] == "toy"
    assert cfg["best_epoch"] == result.best_epoch


def test_bc_is_seeded(demos):
    small = BCConfig(net_arch=(16,), max_epochs=3, seed=3)
    a = train_bc(demos.observations, demos.labels, demos.episode_ids, small, env=HRP2WalkEnv())
    b = train_bc(demos.observations, demos.labels, demos.episode_ids, small, env=HRP2WalkEnv())
    assert a.val_loss == b.val_loss


def test_bc_rejects_misaligned_arrays(demos):
    with pytest.raises(ValueError, match="aligned"):
        train_bc(demos.observations, demos.labels[:-1], env=HRP2WalkEnv())
    with pytest.raises(ValueError, match="observation space"):
        train_bc(demos.observations[:, :50], demos.labels, env=HRP2WalkEnv())


def test_dagger_round_labels_equal_expert_action_and_resumes(bc_zip, tmp_path):
    from policies.dagger import DAggerConfig, run_dagger
    path, _ = bc_zip
    env = HRP2WalkEnv(expert_solver=EXPERT_SOLVER)
    cfg = DAggerConfig(rounds=1, episodes_per_round=1, beta0=0.5, seed=0)
    refit = BCConfig(net_arch=(32, 32), max_epochs=3, seed=0)
    initial = Demonstrations.empty(env.observation_space.shape[0], env.action_space.shape[0])
    result = run_dagger(env, path, tmp_path / "dagger", cfg, refit, initial=initial)
    round0 = tmp_path / "dagger" / "round_000"
    assert (round0 / "model.zip").exists() and (round0 / "round.json").exists()
    with np.load(round0 / "data.npz") as data:
        rd = {k: data[k] for k in data.files}
    n = len(rd["observations"])
    assert n >= 2 and result.rounds[0]["states_added"] == n == len(result.dataset)
    # every visited state's label is what the expert says at that state (a fresh env, the
    # state set from the saved qpos, qvel and reference time)
    fresh = HRP2WalkEnv(expert_solver=EXPERT_SOLVER)
    fresh.reset(seed=0)
    for k in np.linspace(0, n - 1, 6).astype(int):
        label = fresh.unwrapped.expert.action(rd["qpos"][k], rd["qvel"][k], float(rd["time"][k]))
        np.testing.assert_allclose(rd["labels"][k], label, atol=1e-4, err_msg=f"state {k}")
    # resume: a second run with 2 rounds loads round 0 and runs only round 1
    before = (round0 / "data.npz").stat().st_mtime_ns
    cfg2 = DAggerConfig(rounds=2, episodes_per_round=1, beta0=0.5, seed=0)
    result2 = run_dagger(env, path, tmp_path / "dagger", cfg2, refit, initial=initial)
    assert (round0 / "data.npz").stat().st_mtime_ns == before
    assert [r["round"] for r in result2.rounds] == [0, 1]
    assert len(result2.dataset) == n + result2.rounds[1]["states_added"]
    assert result2.model.training_config["rounds_done"] == 2
    # resuming with other settings names the mismatch instead of mixing two runs
    with pytest.raises(ValueError, match="beta0"):
        run_dagger(env, path, tmp_path / "dagger",
                   DAggerConfig(rounds=2, episodes_per_round=1, beta0=0.9, seed=0), refit,
                   initial=initial)


def test_dagger_keeps_the_round_best_on_the_validation_walks(bc_zip, tmp_path, monkeypatch):
    """DAgger returns the round whose policy did best on held-out training-distribution walks,
    not the last one; each round's validation result is saved in its round.json."""
    import policies.dagger as dagger
    from envs.default_reference import default_reference_path
    from stable_baselines3 import PPO
    path, _ = bc_zip
    env = HRP2WalkEnv(expert_solver=EXPERT_SOLVER)
    cfg = dagger.DAggerConfig(rounds=3, episodes_per_round=1, beta0=0.5, seed=0)
    refit = BCConfig(net_arch=(32, 32), max_epochs=3, seed=0)
    scores = iter([0.5, 1.0, 0.0])  # round 1 best

    def fake_validate(model, references, episodes, seed, condition):
        assert [Path(r).name for r in references] == ["default_walk.npz"] and episodes == 2
        return {"success_rate": next(scores), "completion_rate": 1.0, "com_rms_m": 0.01,
                "episodes": 2}
    monkeypatch.setattr(dagger, "_validate", fake_validate)
    result = dagger.run_dagger(env, path, tmp_path / "dagger", cfg, refit,
                               validation_references=[default_reference_path()],
                               validation_episodes=2)
    assert result.best_round == 1
    assert [r["validation"]["success_rate"] for r in result.rounds] == [0.5, 1.0, 0.0]
    kept = PPO.load(str(tmp_path / "dagger" / "round_001" / "model.zip"), device="cpu")
    for a, b in zip(result.model.policy.parameters(), kept.policy.parameters()):
        assert torch.equal(a, b)
    last = PPO.load(str(tmp_path / "dagger" / "round_002" / "model.zip"), device="cpu")
    assert any(not torch.equal(a, b) for a, b in zip(result.model.policy.parameters(),
                                                       last.policy.parameters()))
    # resuming without the validation walks (or a run without them with them) is refused:
    # the best round would be chosen among unscored rounds
    with pytest.raises(ValueError, match="validation_walks"):
        dagger.run_dagger(env, path, tmp_path / "dagger", cfg, refit)
    dagger.run_dagger(env, path, tmp_path / "plain", dagger.DAggerConfig(
        rounds=1, episodes_per_round=1, seed=0), refit)  # writes round 0 unscored
    saved = tmp_path / "plain" / "round_000" / "round.json"  # as a round of earlier code wrote it
    saved.write_text(json.dumps({k: v for k, v in json.loads(saved.read_text()).items()
                                 if k != "validation_walks"}))
    with pytest.raises(ValueError, match="validation_walks"):
        dagger.run_dagger(env, path, tmp_path / "plain", dagger.DAggerConfig(
            rounds=2, episodes_per_round=1, seed=0), refit,
            validation_references=[default_reference_path()], validation_episodes=2)
    # ties are broken by survival, then by CoM tracking
    assert dagger._validation_score({"round": 0, "validation": {
        "success_rate": 0.5, "completion_rate": 1.0, "com_rms_m": 0.01}}) == (0.5, 1.0, -0.01, 0)


def test_ppo_starts_from_clone_and_warmup_freezes_actor(demos, bc_zip):
    from policies.finetune import PPOConfig, ValueWarmup, actor_parameters, build_finetune_model
    from policies.finetune import make_vec_env
    path, result = bc_zip
    cfg = PPOConfig(n_envs=1, n_steps=64, batch_size=64, n_epochs=2, vec_env="dummy",
                    warmup_updates=1, total_timesteps=64, learning_rate=1e-3)
    venv = make_vec_env(None, cfg)
    model = build_finetune_model(path, venv, cfg)
    obs = demos.observations[:40]
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0],
                                  result.model.predict(obs, deterministic=True)[0])
    assert model.training_config["algo"] == "ppo" and model.training_config["bc"]
    actor0 = {n: p.detach().clone() for n, p in actor_parameters(model.policy)}
    critic0 = {n: p.detach().clone() for n, p in model.policy.named_parameters() if n not in actor0}
    model.learn(total_timesteps=64, callback=ValueWarmup(cfg.warmup_updates))
    for n, p in actor_parameters(model.policy):
        assert torch.equal(p.detach(), actor0[n]), f"actor parameter {n} moved during warm-up"
    assert any(not torch.equal(p.detach(), critic0[n])
               for n, p in model.policy.named_parameters() if n in critic0), "critic did not train"
    assert all(p.requires_grad for _, p in actor_parameters(model.policy))
    venv.close()


def test_minari_adapter_from_episodes():
    eps = [SimpleNamespace(observations=np.ones((4, 102)) * i,
                           infos={"expert_action": np.full((4, 12), 0.1 * i, np.float32)})
           for i in range(2)]
    d = from_episodes(eps)
    assert d.observations.shape == (8, 102) and list(d.episode_ids) == [0] * 4 + [1] * 4
    np.testing.assert_allclose(d.labels[4:], 0.1)
    with pytest.raises(ValueError, match="expert_action"):
        from_episodes([SimpleNamespace(observations=np.ones((4, 102)), infos={})])
    with pytest.raises(ValueError, match="one label per observation"):
        from_episodes([SimpleNamespace(observations=np.ones((4, 102)),
                                       infos={"expert_action": np.ones((3, 12))})])


@pytest.fixture(scope="module")
def two_walks(tmp_path_factory) -> Path:
    """The shipped default walk and a one-step walk planned here (~3 s)."""
    from envs.default_reference import default_reference_path
    from planner.admm import plan_walk
    from planner.gait import GaitParameters
    sys.path.insert(0, str(REPO / "scripts"))
    from _hrp2 import hrp2_planner_arguments
    folder = tmp_path_factory.mktemp("walks")
    shutil.copy(default_reference_path(), folder / "a_default.npz")
    result = plan_walk(**hrp2_planner_arguments(),
                       gait=GaitParameters(n_steps=1, step_length=0.2))
    result.reference.save(folder / "b_one_step.npz")
    return folder


def test_evaluate_script_on_expert_completes_two_walks(two_walks, tmp_path):
    sys.path.insert(0, str(REPO / "scripts"))
    import evaluate as evaluate_script
    out = tmp_path / "eval"
    evaluate_script.main(["--policy", "expert", "--references", str(two_walks), "--episodes", "1",
                          "--seed", "0", "--out", str(out)])
    results = json.loads((out / "results.json").read_text())
    assert results["summary"]["completion_rate"] == 1.0
    assert results["summary"]["success_rate"] == 1.0
    assert results["summary"]["falls"] == 0
    assert len(results["walks"]) == 2
    assert all(w["summary"]["completion_rate"] == 1.0 for w in results["walks"])
    assert results["summary"]["com_rms_m"] < 0.03
    assert (out / "results.md").read_text().splitlines()[2].startswith("| expert |")
    assert (out / "per_walk.png").exists()


def test_train_script_bc_writes_zip_curve_and_tensorboard(tmp_path, capsys):
    sys.path.insert(0, str(REPO / "scripts"))
    import train as train_script
    from stable_baselines3 import PPO
    out = tmp_path / "bc"
    metrics = train_script.main(["--algo", "bc", "--demo-episodes", "2", "--max-epochs", "3",
                                 "--net-arch", "16", "--out", str(out), "--seed", "1"])
    assert metrics["episodes"] == 2 and len(metrics["val_loss"]) == 3
    model = PPO.load(str(out / "model.zip"), device="cpu")
    assert model.training_config["command"].startswith("scripts/train.py --algo bc")
    assert (out / "learning_curve.png").exists() and (out / "dataset.npz").exists()
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        train_script.main(["--algo", "ppo", "--out", str(tmp_path / "ppo")])
    assert exit_info.value.code == 2 and "needs --init" in capsys.readouterr().err


@pytest.mark.slow
def test_plan_walks_gives_the_same_files_with_two_workers(tmp_path):
    """Two short walks planned by 2 worker processes equal, array for array, those planned in
    this process; a walk whose gait the planner refuses raises, and the others are saved."""
    from planner.reference import ARRAY_KEYS, WalkingReference
    from policies.walks import plan_walks
    short = dict(n_steps=1, single_support=0.6, double_support=0.1, initial_double_support=0.2,
                 final_double_support=0.2)
    gaits = {"a": GaitParameters(step_length=0.2, **short), "b": GaitParameters(step_length=0.3, **short)}
    with pytest.raises(ValueError):  # the refused walk last: the other two are running by then
        plan_walks({**gaits, "bad": GaitParameters(step_length=2.0, **short)}, tmp_path / "pooled", workers=2)
    assert sorted(p.name for p in (tmp_path / "pooled").iterdir()) == ["a.npz", "b.npz"]
    pooled = plan_walks(gaits, tmp_path / "pooled", workers=2)  # both there: nothing planned
    alone = plan_walks(gaits, tmp_path / "alone")
    assert [p.name for p in pooled] == ["a.npz", "b.npz"]
    for p, q in zip(pooled, alone):
        mine, theirs = WalkingReference.load(p), WalkingReference.load(q)
        for key in ARRAY_KEYS:
            np.testing.assert_array_equal(getattr(mine, key), getattr(theirs, key), err_msg=key)
    with pytest.raises(ValueError, match="workers"):
        plan_walks(gaits, tmp_path / "pooled", workers=0)


def test_walk_samples_are_seeded_and_in_range():
    """policies.walks draws from the one walk sampler, demos.WalkDistribution."""
    from policies.walks import TRAINING_DISTRIBUTION, sample_gaits
    a, b = sample_gaits(5, seed=0), sample_gaits(5, seed=0)
    assert a == b and a != sample_gaits(5, seed=1)
    assert a == [TRAINING_DISTRIBUTION.sample(0, i) for i in range(5)]
    for g in a:
        for name, (low, high) in TRAINING_DISTRIBUTION.ranges().items():
            assert low - 1e-9 <= getattr(g, name) <= high + 1e-9, (name, getattr(g, name))


def test_load_minari_reads_the_datasets_format(tmp_path, monkeypatch):
    """A Minari dataset in the datasets issue's format (``demos/export.py``: one EpisodeBuffer
    per episode, ``infos["expert_action"]`` (T+1, 12)) reads back as its arrays."""
    minari = pytest.importorskip("minari")
    pytest.importorskip("h5py")
    from gymnasium import spaces
    from minari.data_collector import EpisodeBuffer
    from envs.wrappers import ExpertNoiseInjection
    from policies.data import load_minari
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    env = ExpertNoiseInjection(HRP2WalkEnv(expert_solver=EXPERT_SOLVER, random_start=1.0), 0.05)
    buffers, expected_obs, expected_labels = [], [], []
    for e in range(2):
        obs, _ = env.reset(seed=e)
        observations, actions, labels, rewards, terms, truncs = [obs], [], [], [], [], []
        for _ in range(15):  # a short episode is enough for the format
            obs, r, term, trunc, info = env.step(None)
            observations.append(obs)
            actions.append(info["executed_action"])
            labels.append(info["expert_action"])
            rewards.append(r)
            terms.append(term)
            truncs.append(trunc)
            if term or trunc:
                break
        labels.append(env.unwrapped.expert_action())
        buffers.append(EpisodeBuffer(
            id=e, seed=e, observations=np.asarray(observations), actions=np.asarray(actions),
            rewards=np.asarray(rewards), terminations=np.asarray(terms),
            truncations=np.asarray(truncs), infos={"expert_action": np.asarray(labels)}))
        expected_obs.append(np.asarray(observations))
        expected_labels.append(np.asarray(labels))
    minari.create_dataset_from_buffers(
        "hrp2walk/toy-v0", buffers, env=None,
        observation_space=spaces.Box(-np.inf, np.inf, (102,), np.float64),
        action_space=spaces.Box(-1.0, 1.0, (12,), np.float32), algorithm_name="test",
        data_format="hdf5")
    d = load_minari("hrp2walk/toy-v0")
    np.testing.assert_allclose(d.observations, np.concatenate(expected_obs))
    np.testing.assert_allclose(d.labels, np.concatenate(expected_labels))
    assert d.n_episodes == 2
    # the same dataset by its folder, and by its id under an explicit root
    from policies.data import dataset_sha256, load_demonstrations, minari_dataset_folder
    monkeypatch.delenv("MINARI_DATASETS_PATH")
    folder = minari_dataset_folder("hrp2walk/toy-v0", root=tmp_path)
    assert folder == (tmp_path / "hrp2walk" / "toy-v0").resolve()
    for source, root in ((folder, None), ("hrp2walk/toy-v0", tmp_path)):
        np.testing.assert_array_equal(load_demonstrations(source, root).labels, d.labels)
    with pytest.raises(FileNotFoundError, match="no Minari dataset 'hrp2walk/other-v0'"):
        load_demonstrations("hrp2walk/other-v0", tmp_path)
    digest = dataset_sha256(folder)
    assert len(digest) == 64 and digest == dataset_sha256(folder)


def test_ppo_push_force_reaches_the_training_envs_and_is_checked(bc_zip, tmp_path, capsys):
    """PPOConfig.push_force: the vectorised envs push with that range; without push, or with a
    bad range, the config is refused; train.py refuses --push-force without --push."""
    from envs.robustness import PushSettings
    from policies.finetune import PPOConfig, make_vec_env
    assert PPOConfig(push=True).push_settings() is True and PPOConfig().push_settings() is None
    config = PPOConfig(push=True, push_force=(150.0, 250.0), n_envs=1, vec_env="dummy")
    assert config.push_settings() == PushSettings(force=(150.0, 250.0))
    vec = make_vec_env(None, config)
    try:
        assert vec.envs[0].unwrapped.push_settings.force == (150.0, 250.0)
    finally:
        vec.close()
    with pytest.raises(ValueError, match="push is off"):
        PPOConfig(push_force=(150.0, 250.0))
    with pytest.raises(ValueError, match="force"):
        PPOConfig(push=True, push_force=(250.0, 150.0))
    sys.path.insert(0, str(REPO / "scripts"))
    import train as train_script
    with pytest.raises(SystemExit) as exit_info:
        train_script.main(["--algo", "ppo", "--init", str(bc_zip[0]), "--out",
                           str(tmp_path / "ppo"), "--push-force", "100", "200"])
    assert exit_info.value.code == 2
    assert "argument --push-force: needs --push" in capsys.readouterr().err
    assert not (tmp_path / "ppo").exists()
