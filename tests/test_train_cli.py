"""``scripts/train.py`` fails fast and clearly, and BC loses nothing on Ctrl-C.

Every bad input (a number out of range, a missing or contradictory flag, an ``--out`` that is
a file, an ``--init`` that is no SB3 zip or a model of another env, a truncated or corrupt
dataset, another run's folder) ends ``main`` before any work with exit status 2 and one line
``train.py: error: argument --FLAG: ...`` on stderr (and nothing else), no traceback, and no
run folder created.
These call ``main(argv)`` in this process (parsing and checks only, no training), and one
runs the script to see the real exit status.

BC's resume: :func:`policies.bc.fit_policy` interrupted and resumed from its checkpoint ends
with the curves and weights of an uninterrupted run; a Ctrl-C arriving while the best model
and the checkpoint are written is held back until both are; and the script, sent SIGINT
mid-training, leaves a loadable best model and ``metrics.json`` marked interrupted, exits
with 130, and the same command resumes from the epoch it stopped at.
"""

from __future__ import annotations

import argparse

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from envs.hrp2_walk import OBS_DIM

REPO = Path(__file__).resolve().parents[1]
NJ = 12


def _script():
    if str(REPO / "scripts") not in sys.path:
        sys.path.insert(0, str(REPO / "scripts"))
    import train
    return train


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a shared 2-core machine
    yield
    torch.set_num_threads(threads)


class _BoxEnv(gym.Env):
    """An env with only spaces (observation size ``obs_dim``, HRP2Walk's action space)."""

    def __init__(self, obs_dim: int = OBS_DIM):
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (NJ,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape), 0.0, False, False, {}


def _demos_file(path: Path, n_episodes: int = 4, steps: int = 50, obs_dim: int = OBS_DIM,
                seed: int = 0) -> Path:
    """A demonstrations .npz of a smooth map (labels = tanh of a linear map of the state)."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n_episodes * steps, obs_dim))
    w = rng.standard_normal((obs_dim, NJ)) * 0.1
    np.savez(path, observations=x, labels=np.tanh(x @ w).astype(np.float32),
             episode_ids=np.repeat(np.arange(n_episodes), steps))
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Good and bad files: demonstrations, policies, a Minari dataset and a truncated copy."""
    from stable_baselines3 import PPO
    d = tmp_path_factory.mktemp("inputs")
    good = _demos_file(d / "demos.npz")
    data = good.read_bytes()
    (d / "truncated.npz").write_bytes(data[:len(data) // 2])
    (d / "corrupt.npz").write_text("not an npz at all\n")
    _demos_file(d / "other_env.npz", obs_dim=50)
    (d / "text.zip").write_text("a text file named .zip\n")
    with zipfile.ZipFile(d / "not_sb3.zip", "w") as z:
        z.writestr("readme.txt", "a zip, but no SB3 model inside")
    PPO("MlpPolicy", _BoxEnv(obs_dim=3), n_steps=64, batch_size=64, device="cpu").save(
        str(d / "other_spaces.zip"))
    PPO("MlpPolicy", _BoxEnv(), n_steps=64, batch_size=64, device="cpu",
        policy_kwargs={"net_arch": [8]}).save(str(d / "policy.zip"))
    (d / "no_walks").mkdir()
    (d / "bad_walk.npz").write_bytes(b"not a walk")
    return {"demos": good, "truncated": d / "truncated.npz", "corrupt": d / "corrupt.npz",
            "other_env": d / "other_env.npz", "text_zip": d / "text.zip",
            "not_sb3": d / "not_sb3.zip", "other_spaces": d / "other_spaces.zip",
            "policy": d / "policy.zip", "no_walks": d / "no_walks", "bad_walk": d / "bad_walk.npz",
            **_minari_datasets(d)}


def _minari_datasets(d: Path) -> dict[str, Path]:
    """A 2-episode Minari dataset in the datasets' format and a copy with its HDF5 truncated."""
    minari = pytest.importorskip("minari")
    from minari.data_collector import EpisodeBuffer
    rng = np.random.default_rng(1)
    buffers = []
    for e in range(2):
        steps = 10
        buffers.append(EpisodeBuffer(
            id=e, seed=e, observations=rng.standard_normal((steps + 1, OBS_DIM)),
            actions=rng.uniform(-1, 1, (steps, NJ)).astype(np.float32), rewards=np.zeros(steps),
            terminations=np.zeros(steps, bool), truncations=np.arange(steps) == steps - 1,
            infos={"expert_action": rng.uniform(-1, 1, (steps + 1, NJ)).astype(np.float32)}))
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(d / "minari")
    try:
        import warnings
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # (Minari's advice on authors and permalinks)
            minari.create_dataset_from_buffers(
                "hrp2walk/toy-v0", buffers, env=None,
                observation_space=gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float64),
                action_space=gym.spaces.Box(-1.0, 1.0, (NJ,), np.float32),
                algorithm_name="test", data_format="hdf5")
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    folder = d / "minari" / "hrp2walk" / "toy-v0"
    truncated = d / "minari_truncated"
    (truncated / "data").mkdir(parents=True)
    metadata = (folder / "data" / "metadata.json").read_bytes()
    (truncated / "data" / "metadata.json").write_bytes(metadata)
    hdf5 = (folder / "data" / "main_data.hdf5").read_bytes()
    (truncated / "data" / "main_data.hdf5").write_bytes(hdf5[:len(hdf5) // 2])
    return {"minari": folder, "minari_truncated": truncated}


def _refused(argv: list[str], capsys) -> str:
    """The one error line ``main(argv)`` ends with (exit status 2), checked for its form."""
    with pytest.raises(SystemExit) as exit_info:
        _script().main([str(a) for a in argv])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("train.py: error: "), err
    return lines[0]


BC = ["--algo", "bc", "--demo-episodes", "1"]


@pytest.mark.parametrize("argv, flag", [
    (BC + ["--max-epochs", "0"], "--max-epochs"),
    (BC + ["--lr", "-1"], "--lr"),
    (BC + ["--lr", "nan"], "--lr"),
    (BC + ["--batch-size", "0"], "--batch-size"),
    (BC + ["--patience", "0"], "--patience"),
    (BC + ["--seed", "-1"], "--seed"),
    (BC + ["--net-arch", "64", "0"], "--net-arch"),
    (BC + ["--noise-std", "-0.1"], "--noise-std"),
    (BC + ["--demo-random-start", "1.5"], "--demo-random-start"),
    (BC + ["--threads", "0"], "--threads"),
    (["--algo", "ppo", "--timesteps", "-5"], "--timesteps"),
    (["--algo", "ppo", "--n-envs", "0"], "--n-envs"),
    (["--algo", "ppo", "--ppo-lr", "inf"], "--ppo-lr"),
    (["--algo", "dagger", "--rounds", "0"], "--rounds"),
    (["--algo", "dagger", "--beta0", "2"], "--beta0"),
])
def test_a_number_out_of_range_names_its_flag(argv, flag, tmp_path, capsys):
    line = _refused(argv + ["--out", tmp_path / "run"], capsys)
    assert line.startswith(f"train.py: error: argument {flag}: "), line
    assert not (tmp_path / "run").exists()


def test_out_naming_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "run").write_text("a file")
    line = _refused(BC + ["--out", tmp_path / "run"], capsys)
    assert line == (f"train.py: error: argument --out: {tmp_path / 'run'} is a file, not a folder "
                    "(see --help)")


@pytest.mark.parametrize("argv, flag, says", [
    (["--algo", "dagger"], "--init", "--algo dagger needs --init"),
    (["--algo", "ppo"], "--init", "--algo ppo needs --init"),
    (["--algo", "bc"], "--dataset", "needs --dataset or --demo-episodes"),
    (["--algo", "bc", "--demo-episodes", "2", "--dataset", "x.npz"], "--dataset", "one of them"),
    (BC + ["--push"], "--push", "applies to --algo dagger and ppo, not bc"),
    (["--algo", "ppo", "--demo-episodes", "3"], "--demo-episodes", "applies to --algo bc"),
    (BC + ["--timesteps", "1000"], "--timesteps", "applies to --algo ppo, not bc"),
    (["--algo", "ppo", "--rounds", "2"], "--rounds", "applies to --algo dagger, not ppo"),
    (["--algo", "dagger", "--max-epochs", "2"], "--max-epochs", "applies to --algo bc, not"),
    (["--algo", "dagger", "--init", "{policy}", "--push-force", "100", "200"], "--push-force",
     "needs --push"),
    (["--algo", "dagger", "--init", "{policy}", "--push", "--push-force", "200", "100"],
     "--push-force", "force"),
    (["--algo", "bc", "--init", "{policy}", "--demo-episodes", "1"], "--init", "applies to"),
    (BC + ["--references", "{no_walks}"], "--references", "holds no walking reference"),
    (BC + ["--references", "missing.npz"], "--references", "does not exist"),
    (BC + ["--references", "{bad_walk}"], "--references", "bad_walk.npz"),
    (["--algo", "bc", "--dataset", "x", "--dataset-root", "missing"], "--dataset-root",
     "does not exist"),
    (BC + ["--dataset-root", "{no_walks}"], "--dataset-root", "needs --dataset"),
    (["--algo", "ppo", "--init", "{policy}", "--lr", "0.1"], "--lr",
     "applies to --algo bc and dagger, not ppo"),
    (["--algo", "dagger", "--init", "missing.zip"], "--init", "missing.zip does not exist"),
])
def test_missing_or_contradictory_flags_are_refused(argv, flag, says, files, tmp_path, capsys):
    argv = [a.format(**files) for a in argv]
    line = _refused(argv + ["--out", tmp_path / "run"], capsys)
    assert line.startswith(f"train.py: error: argument {flag}: ") and says in line, line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("algo", ["dagger", "ppo"])
@pytest.mark.parametrize("name, says", [
    ("text_zip", "is not a zip file"),
    ("not_sb3", "is a zip but not an SB3 model (it has no data, policy.pth)"),
    ("other_spaces", f"the policy's observation space has shape (3,), the env's ({OBS_DIM},)"),
])
def test_a_bad_init_policy_is_refused_before_training(algo, name, says, files, tmp_path, capsys):
    line = _refused(["--algo", algo, "--init", files[name], "--out", tmp_path / "run"], capsys)
    assert line.startswith("train.py: error: argument --init: ") and str(files[name]) in line
    assert says in line, line
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("name, says", [
    ("truncated", "could not be read as an .npz (truncated or corrupt?): BadZipFile"),
    ("corrupt", "could not be read as an .npz"),
    ("other_env", f"observations of 50 and labels of 12 entries, the env's spaces {OBS_DIM} "
                  "and 12"),
    ("minari_truncated", "truncated file"),
])
def test_a_truncated_or_corrupt_dataset_is_refused_naming_it(name, says, files, tmp_path, capsys):
    line = _refused(["--algo", "bc", "--dataset", files[name], "--out", tmp_path / "run"], capsys)
    assert line.startswith("train.py: error: argument --dataset: ") and str(files[name]) in line
    assert says in line, line
    assert not (tmp_path / "run").exists()


def test_the_data_module_names_the_bad_file(files):
    """policies.data raises DatasetFileError (a ValueError) naming the file, never numpy's or
    h5py's own exception."""
    from policies.data import DatasetFileError, Demonstrations, load_demonstrations
    for name in ("truncated", "corrupt"):
        with pytest.raises(DatasetFileError, match=str(files[name])):
            Demonstrations.load(files[name])
    with pytest.raises(DatasetFileError, match=str(files["minari_truncated"])):
        load_demonstrations(files["minari_truncated"])
    assert len(load_demonstrations(files["minari"])) == 22  # the intact one reads
    hdf5 = files["minari"] / "data" / "main_data.hdf5"
    with pytest.raises(DatasetFileError, match="is a file but not an .npz"):
        load_demonstrations(hdf5)


def test_another_runs_folder_is_refused_and_the_same_run_resumes(files, tmp_path, capsys):
    """A BC folder holds its checkpoint: another learning rate or other data is refused
    (naming the flag), the same command reads the finished run back."""
    train = _script()
    out = tmp_path / "run"
    argv = ["--algo", "bc", "--dataset", str(files["demos"]), "--net-arch", "8",
            "--max-epochs", "2", "--out", str(out), "--quiet"]
    first = train.main(argv)
    capsys.readouterr()
    line = _refused(argv + ["--lr", "0.01"], capsys)
    assert line.startswith("train.py: error: argument --out: ")
    assert "--lr 0.001 (this run: --lr 0.01)" in line, line
    other = _demos_file(tmp_path / "other.npz", seed=5)
    line = _refused([str(other) if a == str(files["demos"]) else a for a in argv], capsys)
    assert "other demonstrations" in line, line
    again = train.main(argv)
    assert again["resumed_from_epoch"] == 2 and again["val_loss"] == first["val_loss"]
    # a DAgger folder of other settings: refused before the first round
    rounds = tmp_path / "dagger" / "rounds" / "round_000"
    rounds.mkdir(parents=True)
    saved = {"rounds": 4, "episodes_per_round": 12, "beta0": 0.9, "beta_decay": 0.5,
             "exploration_std": 0.0, "seed": 0}
    (rounds / "round.json").write_text(json.dumps({"dagger": saved}))
    line = _refused(["--algo", "dagger", "--init", files["policy"], "--out", tmp_path / "dagger"],
                    capsys)
    assert line.startswith("train.py: error: argument --out: ") and "beta0" in line, line


def test_the_real_exit_status_and_stderr():
    """As a user runs it: exit status 2, the one line naming the flag and the file, no
    traceback, nothing created."""
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        bad = Path(d) / "demos.npz"
        bad.write_bytes(b"PK\x03\x04 truncated")
        done = subprocess.run([sys.executable, str(REPO / "scripts" / "train.py"), "--algo", "bc",
                               "--dataset", str(bad), "--out", str(Path(d) / "run")],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, done.stderr
        assert "Traceback" not in done.stderr and done.stdout == ""
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1, done.stderr
        assert lines[0].startswith(f"train.py: error: argument --dataset: demonstrations file "
                                   f"{bad} ")
        assert not (Path(d) / "run").exists()


def test_help_documents_every_flag_with_its_default():
    parser = _script().build_parser()
    text = parser.format_help()
    for action in parser._actions:
        if not action.option_strings or action.dest == "help":
            continue
        assert action.help and len(action.help) > 15, action.option_strings
    with_default = [a for a in parser._actions if a.dest != "help" and not a.required
                    and a.default is not None and a.default is not False
                    and a.default is not argparse.SUPPRESS]
    assert with_default  # a default is shown for every flag that has one (not switches, not None)
    assert " ".join(text.split()).count("(default: ") == len(with_default)
    for flag, unit in (("--push-force", "[N]"), ("--noise-std", "[normalised torque]"),
                       ("--net-arch", "[units]"), ("--max-epochs", "[passes"),
                       ("--timesteps", "[control steps of 20 ms]"),
                       ("--n-steps", "[control steps of 20 ms]")):
        action = next(a for a in parser._actions if flag in a.option_strings)
        assert unit in action.help, (flag, action.help)


# ---------------------------------------------------------------------- BC's checkpoints
def _toy(seed: int = 0):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((300, OBS_DIM))
    y = np.tanh(x @ (rng.standard_normal((OBS_DIM, NJ)) * 0.1)).astype(np.float32)
    return x, y, np.repeat(np.arange(6), 50)


def test_bc_resumed_from_its_checkpoint_ends_as_an_uninterrupted_run(tmp_path, capsys):
    from stable_baselines3 import PPO
    import policies.bc as bc
    x, y, ids = _toy()
    config = bc.BCConfig(net_arch=(16,), max_epochs=6, patience=50, batch_size=32, seed=0)
    whole = bc.train_bc(x, y, ids, config, env=_BoxEnv(), progress=True)
    bar = capsys.readouterr().err
    assert f"val_mse={whole.val_loss[-1]:.4g}" in bar
    assert f"train_mse={whole.train_loss[-1]:.4g}" in bar

    def stop_at_epoch_3(tag, value, epoch):  # (before epoch 3's checkpoint: a Ctrl-C mid-epoch)
        if epoch == 3 and tag == "bc/val_mse":
            raise KeyboardInterrupt
    fit = bc.fit_policy
    ck, best = tmp_path / "bc_checkpoint.pt", tmp_path / "model.zip"
    try:
        bc.fit_policy = lambda *a, **k: fit(*a, **{**k, "logger": stop_at_epoch_3})
        with pytest.raises(KeyboardInterrupt):
            bc.train_bc(x, y, ids, config, env=_BoxEnv(), checkpoint=ck, best_model=best)
    finally:
        bc.fit_policy = fit
    saved = bc.read_checkpoint(ck)
    assert saved.epochs == 3 and saved.val_loss == whole.val_loss[:3]
    kept = PPO.load(str(best), device="cpu")  # the best of the epochs done, as the checkpoint says
    assert kept.training_config["best_epoch"] == saved.best_epoch == int(np.argmin(saved.val_loss))
    resumed = bc.train_bc(x, y, ids, config, env=_BoxEnv(), checkpoint=ck, best_model=best)
    assert resumed.resumed_from_epoch == 3 and whole.resumed_from_epoch == 0
    assert resumed.train_loss == whole.train_loss and resumed.val_loss == whole.val_loss
    assert resumed.best_epoch == whole.best_epoch
    for a, b in zip(resumed.model.policy.parameters(), whole.model.policy.parameters()):
        assert torch.equal(a, b)
    # a larger max_epochs continues the finished run; another seed is refused
    longer = bc.train_bc(x, y, ids, dataclasses.replace(config, max_epochs=8), env=_BoxEnv(),
                         checkpoint=ck)
    assert len(longer.val_loss) == 8 and longer.val_loss[:6] == whole.val_loss
    with pytest.raises(bc.CheckpointMismatchError, match="seed=0, this run has 1"):
        bc.train_bc(x, y, ids, dataclasses.replace(config, seed=1), env=_BoxEnv(), checkpoint=ck)


def test_a_ctrl_c_while_the_best_model_is_written_waits_for_the_checkpoint(tmp_path):
    """SIGINT arriving while epoch 0's best model is saved: the checkpoint of that epoch is
    still written, then the KeyboardInterrupt comes; model and checkpoint agree."""
    from stable_baselines3 import PPO
    import policies.bc as bc
    x, y, ids = _toy()
    config = bc.BCConfig(net_arch=(8,), max_epochs=4, patience=50, seed=0)
    ck, best = tmp_path / "bc_checkpoint.pt", tmp_path / "model.zip"
    save = bc.save_model

    def save_then_ctrl_c(model, path):
        save(model, path)
        if model.training_config["best_epoch"] == 0:
            os.kill(os.getpid(), signal.SIGINT)
    bc.save_model = save_then_ctrl_c
    # Python's own SIGINT handler, even where the test runner was started with SIGINT ignored
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            bc.train_bc(x, y, ids, config, env=_BoxEnv(), checkpoint=ck, best_model=best)
    finally:
        bc.save_model = save
        signal.signal(signal.SIGINT, previous)
    saved = bc.read_checkpoint(ck)
    assert saved.epochs == 1 and saved.best_epoch == 0
    assert PPO.load(str(best), device="cpu").training_config["best_epoch"] == 0


def _wait_for_epochs(process, checkpoint: Path, epochs: int) -> None:
    from policies.bc import read_checkpoint
    while process.poll() is None:
        if checkpoint.exists() and read_checkpoint(checkpoint).epochs >= epochs:
            return
        time.sleep(0.02)
    raise AssertionError(f"the run ended before {epochs} epochs: {process.communicate()}")


@pytest.mark.slow
def test_ctrl_c_during_bc_keeps_the_best_model_and_the_same_command_resumes(tmp_path):
    from policies.policy_file import load_ppo
    demos = _demos_file(tmp_path / "demos.npz", n_episodes=5, steps=400)
    out = tmp_path / "run"
    command = [sys.executable, str(REPO / "scripts" / "train.py"), "--algo", "bc", "--dataset",
               str(demos), "--net-arch", "32", "--max-epochs", "15", "--patience", "15",
               "--batch-size", "32", "--out", str(out), "--quiet"]
    # SIGINT at its default disposition in the child, as under a terminal: a shell without job
    # control starts background jobs (e.g. `make test &`) with SIGINT ignored, which Python keeps
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        _wait_for_epochs(process, out / "bc_checkpoint.pt", 1)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        process.kill()
    assert process.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"train.py: interrupted: kept {out / 'model.zip'}"), err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and 1 <= metrics["epochs"] < 15
    assert len(metrics["val_loss"]) == metrics["epochs"]
    model = load_ppo(out / "model.zip", _BoxEnv().observation_space, _BoxEnv().action_space)
    assert model.training_config["best_epoch"] == metrics["best_epoch"] == int(
        np.argmin(metrics["val_loss"]))

    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{out / 'model.zip'}" in done.stdout and f"{out / 'metrics.json'}" in done.stdout
    resumed = json.loads((out / "metrics.json").read_text())
    assert resumed["interrupted"] is False and resumed["resumed_from_epoch"] == metrics["epochs"]
    assert resumed["epochs"] == 15
    assert resumed["val_loss"][:metrics["epochs"]] == metrics["val_loss"]
    final = load_ppo(out / "model.zip", _BoxEnv().observation_space, _BoxEnv().action_space)
    assert final.training_config["best_epoch"] == int(np.argmin(resumed["val_loss"]))


def test_an_interrupted_collection_resumes_with_the_same_demonstrations(tmp_path):
    """Episodes saved as they finish are read back, not rolled out again, and the result is an
    uninterrupted collection's; episodes of other settings are refused."""
    from envs.hrp2_walk import HRP2WalkEnv
    from policies.data import DatasetFileError, collect_demonstrations
    settings = {"noise_std": 0.05, "seed": 7}

    def env():
        return HRP2WalkEnv(expert_solver={"time_limit": 1e6}, random_start=1.0,
                           max_episode_steps=4)
    whole = collect_demonstrations(env(), 3, 0.05, seed=7)
    folder = tmp_path / "demonstrations"
    first = collect_demonstrations(env(), 2, 0.05, seed=7, episodes_dir=folder, settings=settings)
    assert sorted(p.name for p in folder.iterdir()) == ["episode_00000.npz", "episode_00001.npz"]
    (folder / "episode_00000.npz").write_bytes((folder / "episode_00001.npz").read_bytes())
    with pytest.raises(DatasetFileError, match=r"episode_00000.npz was collected with other "
                                               r"settings: episode=1 \(this run: 0\)"):
        collect_demonstrations(env(), 3, 0.05, seed=7, episodes_dir=folder, settings=settings)
    np.savez(folder / "episode_00000.npz", **{k: v[first.episode_ids == 0] for k, v in
                                              zip(first._fields, first)})  # (no settings)
    with pytest.raises(DatasetFileError, match="episode=None"):
        collect_demonstrations(env(), 3, 0.05, seed=7, episodes_dir=folder, settings=settings)
    (folder / "episode_00000.npz").unlink()
    kept = (folder / "episode_00001.npz").stat().st_mtime_ns
    resumed = collect_demonstrations(env(), 3, 0.05, seed=7, episodes_dir=folder, settings=settings)
    assert (folder / "episode_00001.npz").stat().st_mtime_ns == kept  # read back, not rewritten
    for field in whole._fields:
        np.testing.assert_array_equal(getattr(resumed, field), getattr(whole, field))
    assert len(list(folder.glob("episode_*.npz"))) == 3
