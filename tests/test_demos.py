"""Planner datasets (``demos``): the walk distribution, a small Minari dataset read back and
replayed, determinism across workers and backends (a process pool, a local Ray instance, a
Ray head node reached through ``ray://``), resuming after SIGKILL and over a damaged walk,
failing walks, settings refused up front, workers that die with their driver, the assembly's
memory, and the env recovered from a moved dataset.

The walks are short (one step, ~1 s) so that planning one takes ~1-2 s.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import pytest

from demos.distribution import DURATION_FIELDS, WalkDistribution
from demos.export import episode_env
from demos.generate import generate, work_dir
from demos.walk import (INFO_FIELDS, WALK_INVALID_GAIT, WALK_OK, GenerationConfig,
                        reference_sha256, run_walk)
from envs.hrp2_walk import OBS_DIM
from planner.errors import PlanningError
from planner.gait import GaitParameters
from planner.reference import WalkingReference

ROOT = Path(__file__).resolve().parents[1]
DATASET_ID = "hrp2walk/admm-expert-v0"
SHORT = {"n_steps": (1, 1), "single_support": (0.4, 0.6), "double_support": (0.1, 0.2),
         "initial_double_support": (0.3, 0.3), "final_double_support": (0.3, 0.3)}
"""One-step walks of 1.0-1.2 s (the rest of the ranges are the defaults)."""
CONFIG = GenerationConfig(n_walks=3, seed=7, episodes_per_walk=2,
                          distribution=WalkDistribution(**SHORT))


def _load(out: Path):
    import minari
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(out)
    try:
        return minari.load_dataset(DATASET_ID)
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _fingerprint(out: Path) -> dict:
    """Everything a dataset holds but timings: each episode's arrays, infos and metadata, the
    references' arrays, the per-walk outcomes and the summary's counts."""
    dataset = _load(out)
    folder = out / DATASET_ID
    ids = list(range(dataset.total_episodes))
    episodes = []
    for ep, meta in zip(dataset.iterate_episodes(ids), dataset.storage.get_episode_metadata(ids)):
        episodes.append({"meta": {k: (v.item() if hasattr(v, "item") else v) for k, v in meta.items()},
                         "arrays": {k: getattr(ep, k).tobytes() for k in
                                    ("observations", "actions", "rewards", "terminations", "truncations")},
                         "infos": {k: v.tobytes() for k, v in ep.infos.items()}})
    references = {p.name: reference_sha256(WalkingReference.load(p))
                  for p in sorted((folder / "references").glob("*.npz"))}
    summary = json.loads((folder / "summary.json").read_text())
    summary.pop("run")
    return {"episodes": episodes, "references": references, "summary": summary,
            "walks": (folder / "walks.jsonl").read_text(),
            "generation": (folder / "generation.json").read_text()}


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("two_workers")
    generate(CONFIG, out, DATASET_ID, workers=2, progress=False)
    return out


@pytest.fixture(scope="module")
def reference_fingerprint(two_workers) -> dict:
    return _fingerprint(two_workers)


# ---------------------------------------------------------------------- the distribution
def test_distribution_covers_every_gait_parameter():
    """Every GaitParameters field but dt has a range (a new gait parameter, e.g. a turn, must be
    listed in WalkDistribution to be sampled), and a range for an unknown name is refused."""
    ranges = WalkDistribution().ranges()
    assert {f.name for f in fields(GaitParameters)} - {"dt"} == set(ranges)

    @dataclass(frozen=True)
    class WithTurn(WalkDistribution):  # a range listed before the planner has the parameter
        turn_rate: tuple[float, float] = (0.0, 0.1)

    with pytest.raises(ValueError, match="'turn_rate'.*not a field of planner.gait.GaitParameters"):
        WithTurn()
    with pytest.raises(ValueError, match="unknown keys \\['turn_rate'\\]"):
        WalkDistribution.from_dict({"turn_rate": [0.0, 0.1]})
    with pytest.raises(ValueError, match="no multiple of dt"):
        WalkDistribution(double_support=(0.11, 0.115))


def test_distribution_samples_in_range_on_grid_and_by_index():
    dist = WalkDistribution()
    gaits = [dist.sample(3, i) for i in range(50)]
    for gait in gaits:
        for name, (low, high) in dist.ranges().items():
            assert low - 1e-9 <= getattr(gait, name) <= high + 1e-9, name
        for name in DURATION_FIELDS:
            n = getattr(gait, name) / dist.dt
            assert abs(n - round(n)) < 1e-9, name
    assert dist.sample(3, 17) == gaits[17]  # walk i depends on (seed, i) only
    assert dist.sample(4, 17) != gaits[17]
    assert len({g.step_length for g in gaits}) > 40  # it does vary
    assert WalkDistribution.from_dict(json.loads(dist.to_json())) == dist
    assert GenerationConfig.from_dict(json.loads(json.dumps(CONFIG.to_dict()))) == CONFIG


# ---------------------------------------------------------------------- the dataset
def test_dataset_reads_back_with_minari_and_replays(two_workers):
    """Counts, shapes, the episode → reference link and, for every episode, its observations
    reproduced by replaying its executed actions in the env from its seed."""
    dataset = _load(two_workers)
    folder = two_workers / DATASET_ID
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["walks"] == 3 and summary["walks_planned"] == 3
    assert dataset.total_episodes == 3 * 2 == summary["episodes"]
    assert dataset.observation_space.shape == (OBS_DIM,) and dataset.action_space.shape == (12,)
    ids = list(range(dataset.total_episodes))
    metas = list(dataset.storage.get_episode_metadata(ids))
    walks = [json.loads(line) for line in (folder / "walks.jsonl").read_text().splitlines()]
    assert [m["walk_index"] for m in metas] == [0, 0, 1, 1, 2, 2]
    starts = []
    for ep, meta in zip(dataset.iterate_episodes(ids), metas):
        T = len(ep.rewards)
        assert ep.observations.shape == (T + 1, OBS_DIM) and ep.actions.shape == (T, 12)
        assert ep.terminations.shape == ep.truncations.shape == (T,)
        assert ep.terminations[-1] or ep.truncations[-1]
        assert not (ep.terminations[:-1].any() or ep.truncations[:-1].any())
        assert set(ep.infos) == set(INFO_FIELDS)
        assert all(len(v) == T + 1 for v in ep.infos.values())
        # executed = clean label + noise: close to the label, not equal to it
        gap = ep.actions - ep.infos["expert_action"][:-1]
        assert 0.02 < np.std(gap) < 0.08
        # the link to the reference, by hash
        reference = WalkingReference.load(folder / meta["reference_file"])
        assert reference_sha256(reference) == meta["reference_sha256"]
        assert walks[meta["walk_index"]]["reference_sha256"] == meta["reference_sha256"]
        assert GaitParameters(**walks[meta["walk_index"]]["gait"]) == CONFIG.distribution.sample(
            CONFIG.seed, meta["walk_index"])
        assert reference.meta["gait"] == walks[meta["walk_index"]]["gait"]
        # replay
        env = episode_env(folder, meta)
        obs, _ = env.reset(seed=meta["seed"])
        np.testing.assert_array_equal(obs, ep.observations[0])
        for k, action in enumerate(ep.actions):
            obs, reward, terminated, truncated, _ = env.step(action)
            np.testing.assert_array_equal(obs, ep.observations[k + 1])
            assert reward == ep.rewards[k]
            assert (terminated, truncated) == (ep.terminations[k], ep.truncations[k])
        starts.append(meta["start_time"])
    assert len(set(starts)) > 1  # random starts happen
    assert (folder / "README.md").read_text().count("planning success rate") == 1
    assert (folder / "walks.png").stat().st_size > 10_000


def test_one_worker_gives_the_same_dataset(tmp_path, reference_fingerprint):
    generate(CONFIG, tmp_path, DATASET_ID, workers=1, progress=False)
    assert _fingerprint(tmp_path) == reference_fingerprint


def _run_script(command: list[str], timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    """Run ``command`` with this checkout first on ``PYTHONPATH``; on a non-zero exit, fail
    showing its stderr (the cause is there, e.g. a Ray start-up error)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), **kwargs.pop("env", {})}
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout, **kwargs)
    if done.returncode != 0:
        pytest.fail(f"{' '.join(command[1:3])} ... exited with {done.returncode}; stderr:\n"
                    f"{done.stderr[-6000:]}", pytrace=False)
    return done


def _command(out: Path, *extra: str) -> list[str]:
    """``scripts/generate_dataset.py`` with :data:`CONFIG`'s arguments."""
    dist = out / "dist.json"
    dist.parent.mkdir(parents=True, exist_ok=True)
    dist.write_text(json.dumps(CONFIG.distribution.to_dict()))
    return [sys.executable, str(ROOT / "scripts" / "generate_dataset.py"), "--walks",
            str(CONFIG.n_walks), "--seed", str(CONFIG.seed), "--episodes",
            str(CONFIG.episodes_per_walk), "--out", str(out), "--distribution", str(dist),
            "--no-progress", *extra]


@pytest.mark.slow
def test_ray_backend_gives_the_same_dataset(tmp_path, reference_fingerprint):
    """A local Ray instance with 2 CPUs (~20 s, most of it Ray's start-up), started by the run
    itself (``address="local"``, never a cluster ``/tmp/ray`` names), and none of its
    processes left after it. Run through the script in a subprocess: Ray in the test process
    would leave its threads and global state (it reseeds the C library's RNG, which
    pinocchio.randomConfiguration draws from); its stderr is shown if it fails."""
    pytest.importorskip("ray")
    _run_script(_command(tmp_path, "--backend", "ray", "--workers", "2"), timeout=300)
    run = json.loads((tmp_path / DATASET_ID / "summary.json").read_text())["run"]
    assert run["backend"] == "ray"
    from demos.generate import code_digest
    assert run["worker_code"]["code_sha256"] == code_digest()
    # the instance the run started is gone: GCS, raylet, dashboard and runtime-env agents
    session = run["worker_code"]["local_session_dir"]
    assert session and Path(session).is_dir()
    assert not _processes_naming(session)
    assert _fingerprint(tmp_path) == reference_fingerprint


def test_killed_run_resumes_to_the_same_dataset(tmp_path, reference_fingerprint):
    """SIGKILL a run once its first walk is written, start it again: the same dataset as the
    uninterrupted run, with the finished walk kept (not written twice) and the walk that was in
    flight redone."""
    command = _command(tmp_path, "--workers", "1")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    walks = work_dir(tmp_path, DATASET_ID) / "walks"
    proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (walks / "walk_000000").exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "no walk finished in 120 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    assert not (tmp_path / DATASET_ID).exists()  # killed before the assembly
    first = (walks / "walk_000000" / "walk.json").stat()
    (walks / ".tmp-walk_000001-killed").mkdir()  # what a kill during a write leaves
    subprocess.run(command, env=env, check=True, capture_output=True)
    assert (walks / "walk_000000" / "walk.json").stat().st_mtime_ns == first.st_mtime_ns
    assert not list(walks.glob(".tmp-*"))
    run = json.loads((tmp_path / DATASET_ID / "summary.json").read_text())["run"]
    assert run["walks_resumed"] >= 1 and run["walks_run"] == 3 - run["walks_resumed"]
    assert run["partial_removed"] == 1
    assert _fingerprint(tmp_path) == reference_fingerprint


def test_a_resume_with_another_config_is_refused(two_workers):
    other = GenerationConfig(**{**CONFIG.__dict__, "noise_std": 0.1})
    with pytest.raises(ValueError, match="another configuration.*noise_std"):
        generate(other, two_workers, DATASET_ID, progress=False)


# ---------------------------------------------------------------------- failing walks
def test_invalid_gait_is_a_failed_walk_not_a_crash():
    """Parameters the planner cannot satisfy (a step longer than the legs reach)."""
    config = GenerationConfig(n_walks=1, distribution=WalkDistribution(step_length=(1.5, 1.6)))
    record = run_walk(config, 0)
    assert record.status == WALK_INVALID_GAIT and record.reference is None
    assert "step_length" in record.reason and "legs reach" in record.reason


def test_planning_error_is_logged_counted_and_the_run_completes(tmp_path, monkeypatch, caplog):
    """Walk 1's planner raises PlanningError (injected): it is logged with its gait and reason,
    counted, listed; the other walks make the dataset."""
    import demos.walk
    failing = CONFIG.distribution.sample(CONFIG.seed, 1)
    real_plan = demos.walk.plan

    def plan(gait, config):
        if gait == failing:
            raise PlanningError("whole-body subproblem failed at ADMM iteration 3: injected",
                                subproblem="wholebody", iteration=3)
        return real_plan(gait, config)

    monkeypatch.setattr(demos.walk, "plan", plan)
    with caplog.at_level("WARNING", logger="demos.generate"):
        summary = generate(CONFIG, tmp_path, DATASET_ID, workers=1, progress=False)
    assert summary["walks_planning_failed"] == 1 and summary["walks_planned"] == 2
    assert summary["run"]["failures"] == 1
    assert summary["run"]["failed_walks"][0]["index"] == 1
    assert summary["planning_success_rate"] == pytest.approx(2 / 3)
    assert any("walk 1 failed (planning_failed)" in r.message and "injected" in r.message
               and "step_length" in r.message for r in caplog.records)
    walks = [json.loads(line) for line in
             (tmp_path / DATASET_ID / "walks.jsonl").read_text().splitlines()]
    assert [w["status"] for w in walks] == [WALK_OK, "planning_failed", WALK_OK]
    assert "injected" in walks[1]["reason"] and walks[1]["episodes"] == []
    assert _load(tmp_path).total_episodes == 4


# ---------------------------------------------------------------------- settings, up front
def _distribution_file(tmp_path: Path, overrides: dict) -> str:
    path = tmp_path / "bad_dist.json"
    path.write_text(json.dumps({**CONFIG.distribution.to_dict(), **overrides}))
    return str(path)


BAD_SETTINGS = [
    (["--max-admm-iterations", "0"], "max_admm_iterations"),
    (["--max-admm-iterations", "-3"], "max_admm_iterations"),
    (["--dataset-id", "notversioned"], "'notversioned' has no version"),
    (["--dataset-id", "../../escape-v0"], "'../../escape-v0'"),
    (["--dataset-id", "hrp2walk/admm expert-v0"], "is not a Minari dataset id"),
    (["--walks", "0"], "n_walks"),
    (["--episodes", "0"], "episodes_per_walk"),
    (["--workers", "0"], "workers"),
    (["--noise-std", "nan"], "noise_std"),
    (["--reset-noise", "-0.1"], "reset_noise_scale"),
    (["--random-start", "1.5"], "random_start"),
    (["--ray-address", "127.0.0.1:1"], "--ray-address '127.0.0.1:1' needs --backend ray"),
    (["--backend", "ray", "--ray-address", "head-without-port"], "--ray-address"),
    ([], "'step_length'"),  # with a distribution of inverted range (below)
]


@pytest.mark.parametrize("args, message", BAD_SETTINGS,
                         ids=[" ".join(a) or "bad-distribution" for a, _ in BAD_SETTINGS])
def test_bad_settings_fail_fast_naming_the_setting_with_no_walk_planned(tmp_path, args, message):
    out = tmp_path / "out"
    command = _command(out, *args)
    if not args:
        command[command.index("--distribution") + 1] = _distribution_file(
            tmp_path, {"step_length": [0.3, 0.1]})
    start = time.monotonic()
    done = subprocess.run(command, env={**os.environ, "PYTHONPATH": str(ROOT)},
                          capture_output=True, text=True, timeout=60)
    elapsed = time.monotonic() - start
    assert done.returncode == 2, done.stderr[-3000:]
    assert message in done.stderr and "error:" in done.stderr
    assert elapsed < 15.0
    assert not (out / ".generation").exists() and not list(tmp_path.rglob("walk_*"))
    assert not list(tmp_path.parent.glob("escape-v0*")) and not list(tmp_path.glob("escape-v0*"))


def test_a_dataset_id_through_a_symlink_out_of_out_is_refused(tmp_path):
    """Minari's parser accepts ``ns/x-v0``; ``out/ns`` being a link to another folder would
    put the dataset outside ``out``."""
    from demos.generate import check_dataset_id
    (tmp_path / "out").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "out" / "ns").symlink_to(tmp_path / "elsewhere")
    assert check_dataset_id(tmp_path / "out", "other/x-v3") == ("other", "x", 3)
    with pytest.raises(ValueError, match="'ns/x-v0' leads outside --out"):
        check_dataset_id(tmp_path / "out", "ns/x-v0")
    with pytest.raises(ValueError, match="'ns/x-v0' leads outside --out"):
        generate(CONFIG, tmp_path / "out", "ns/x-v0", progress=False)
    assert not list((tmp_path / "elsewhere").iterdir())


def test_a_value_error_inside_a_walk_stops_the_run_and_is_not_a_finished_walk(tmp_path,
                                                                              monkeypatch):
    """Only the gait validator's InvalidGait marks a walk ``invalid_gait``; another ValueError
    (here the planner refusing a setting) stops the run, and nothing is recorded for the walk,
    so that a corrected run plans it."""
    import demos.walk

    def plan(gait, config):
        raise ValueError("max_iterations must be at least 1, got 0")

    monkeypatch.setattr(demos.walk, "plan", plan)
    with pytest.raises(ValueError, match="max_iterations must be at least 1") as error:
        generate(CONFIG, tmp_path, DATASET_ID, workers=1, progress=False)
    assert any("raised by walk 0" in note for note in error.value.__notes__)
    assert not list((work_dir(tmp_path, DATASET_ID) / "walks").glob("walk_*"))


def test_the_gait_check_is_the_planners_validator():
    """check_gait rejects what planner.gait.build_gait rejects for the HRP-2 legs' reach and
    sole size, with its message, and accepts the default distribution's gaits."""
    from demos.walk import InvalidGait, check_gait
    from planner.gait import build_gait
    gait = GaitParameters(step_length=1.5)
    with pytest.raises(ValueError) as planner_error:
        build_gait(gait, leg_length=0.6, sole_half_size=(0.115, 0.07))
    with pytest.raises(InvalidGait) as ours:
        check_gait(gait)
    assert "step_length" in str(ours.value) and "step_length" in str(planner_error.value)
    turn = GaitParameters(n_steps=2, turn=40.0, step_width=0.16)  # feet turned past the hips
    with pytest.raises(InvalidGait, match="intersect|turn"):
        check_gait(turn)
    for i in range(5):
        check_gait(WalkDistribution().sample(0, i))


# ---------------------------------------------------------------------- workers die with the driver
def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped by its new parent, does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT],
                         ids=["SIGKILL", "SIGTERM", "SIGINT"])
def test_killing_the_driver_kills_its_workers(tmp_path, sig):
    """A 2-worker run's driver killed once both workers run: none of them (nor any other
    child of the driver) is alive 15 s later. SIGTERM and SIGINT (Ctrl-C; from a terminal
    the workers get it too and ignore it) also stop the driver itself cleanly: exit status
    143 / 130, no half-written walk, no dataset."""
    pid_file = tmp_path / "workers.pid"
    command = _command(tmp_path / "out", "--workers", "2")
    log = tmp_path / "stderr.txt"  # (a file: orphaned workers would hold a pipe open)
    with open(log, "w") as stderr_file:
        # SIGINT at its default disposition in the driver, as under a terminal: a shell without
        # job control starts background jobs (e.g. `make test &`) with SIGINT ignored, and a
        # Python started so keeps ignoring it
        proc = subprocess.Popen(command, env={**os.environ, "PYTHONPATH": str(ROOT),
                                              "DEMOS_WORKER_PID_FILE": str(pid_file)},
                                stdout=subprocess.DEVNULL, stderr=stderr_file,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not (pid_file.exists() and len(pid_file.read_text().split()) == 2):
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() < deadline, "the 2 workers did not start in 120 s"
        time.sleep(0.1)
    workers = {int(p) for p in pid_file.read_text().split()}
    children = _children(proc.pid)  # the workers and multiprocessing's resource tracker
    assert workers <= children and all(_alive(p) for p in workers)
    time.sleep(1.0)  # (the workers are planning their first walk)
    proc.send_signal(sig)
    rc = proc.wait(timeout=30)
    deadline = time.monotonic() + 15
    while any(_alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    alive = [p for p in children if _alive(p)]
    for pid in alive:  # (the test's own clean-up when it fails)
        os.kill(pid, signal.SIGKILL)
    assert not alive, f"children {alive} of the driver alive 15 s after {sig.name}"
    stderr = log.read_text()
    if sig != signal.SIGKILL:
        assert rc == (143 if sig == signal.SIGTERM else 130), stderr[-3000:]
        assert ("stopped by SIGTERM" if sig == signal.SIGTERM else "interrupted") in stderr
        walks = work_dir(tmp_path / "out", DATASET_ID) / "walks"
        assert not list(walks.glob(".tmp-*")) if walks.exists() else True
        assert not (tmp_path / "out" / DATASET_ID).exists()
    else:
        assert rc == -signal.SIGKILL


# ---------------------------------------------------------------------- damaged walks
def test_a_damaged_walk_is_named_and_rerun_on_resume(tmp_path, two_workers,
                                                     reference_fingerprint, caplog):
    """Walk 1's episodes.npz truncated after the run: the assembly refuses it naming the walk;
    a resume logs it, plans it again, and the dataset equals the undamaged run's."""
    from demos.export import assemble_dataset
    shutil.copytree(work_dir(two_workers, DATASET_ID), work_dir(tmp_path, DATASET_ID))
    walks = work_dir(tmp_path, DATASET_ID) / "walks"
    episodes = walks / "walk_000001" / "episodes.npz"
    size = episodes.stat().st_size
    with open(episodes, "r+b") as f:
        f.truncate(size // 2)
    kept = (walks / "walk_000000" / "walk.json").stat().st_mtime_ns
    with pytest.raises(RuntimeError, match="walk 1 .*episodes.npz does not match its SHA-256"):
        assemble_dataset(tmp_path, DATASET_ID, CONFIG)
    with caplog.at_level("WARNING", logger="demos.generate"):
        summary = generate(CONFIG, tmp_path, DATASET_ID, workers=1, progress=False)
    assert any("walk 1 " in r.message and "episodes.npz" in r.message and "damaged" in r.message
               for r in caplog.records)
    assert summary["run"]["damaged_rerun"] == [1] and summary["run"]["walks_run"] == 1
    assert (walks / "walk_000000" / "walk.json").stat().st_mtime_ns == kept
    assert (walks / "walk_000001" / "episodes.npz").stat().st_size == size
    assert _fingerprint(tmp_path) == reference_fingerprint


def test_a_relative_out_folder_assembles_the_same_dataset(tmp_path, monkeypatch, two_workers,
                                                         reference_fingerprint):
    """``--out out/datasets`` as a user types it (relative to the working folder): Minari
    joins its files under ``MINARI_DATASETS_PATH``, so the assembly must not hand it a
    relative root."""
    from demos.export import assemble_dataset
    shutil.copytree(work_dir(two_workers, DATASET_ID), work_dir(tmp_path / "out", DATASET_ID))
    monkeypatch.chdir(tmp_path)
    assemble_dataset(Path("out"), DATASET_ID, CONFIG)
    assert _fingerprint(tmp_path / "out") == reference_fingerprint


# ---------------------------------------------------------------------- assembly memory
def test_assembly_memory_is_flat_in_the_number_of_walks(tmp_path):
    """Peak RSS of the assembly (a fresh process each) at 8 and 32 synthetic walks of 4 x 500
    steps: the walk files grow 4x (~18 to ~72 MB), the peak by < 20 % (an assembly that holds
    every walk grows by ~60 MB, ~27 %)."""
    result = tmp_path / "memory.json"
    _run_script([sys.executable, str(ROOT / "scripts" / "bench_dataset.py"), "--assembly-memory",
                 "8", "32", "--episodes", "4", "--steps", "500", "--out", str(result)], timeout=300)
    small, large = json.loads(result.read_text())["results"]
    assert large["walk_files_mb"] > 3.5 * small["walk_files_mb"]
    assert large["peak_rss_mb"] < 1.2 * small["peak_rss_mb"]


# ---------------------------------------------------------------------- the env, recovered
def test_recover_environment_draws_the_datasets_references_after_a_move(tmp_path, two_workers):
    """The dataset folder copied elsewhere (the original's path nowhere in its env spec):
    ``recover_environment()`` and ``recover_environment(eval_env=True)`` give HRP2Walk-v0 with
    the run's env keywords, drawing at each reset one of the moved folder's references, whose
    arrays hash to the episodes' ``reference_sha256``."""
    import minari
    moved = tmp_path / "moved"
    shutil.copytree(two_workers / DATASET_ID, moved / DATASET_ID)
    for meta in two_workers.rglob("namespace_metadata.json"):
        target = moved / meta.relative_to(two_workers)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(meta, target)
    assert str(two_workers) not in (moved / DATASET_ID / "data" / "metadata.json").read_text()
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(moved)
    try:
        dataset = minari.load_dataset(DATASET_ID)
        ids = list(range(dataset.total_episodes))
        hashes = {m["reference_sha256"] for m in dataset.storage.get_episode_metadata(ids)}
        for eval_env in (False, True):
            env = dataset.recover_environment(eval_env=eval_env)
            base = env.unwrapped
            assert env.spec.id == "HRP2Walk-v0"
            assert base.frame_skip == CONFIG.frame_skip
            assert base.reset_noise_scale == CONFIG.reset_noise_scale
            drawn = set()
            for seed in range(12):
                env.reset(seed=seed)
                drawn.add(reference_sha256(base.reference))
            assert drawn <= hashes and len(drawn) >= 2
            pool = {str(p) for p in base._reference_pool}
            assert all(p.startswith(str(moved)) for p in pool) and len(pool) == len(hashes)
            env.close()
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old
    assert "recover_environment" in (moved / DATASET_ID / "README.md").read_text()


# ---------------------------------------------------------------------- Ray cluster path
def test_an_unreachable_ray_address_fails_fast_naming_it(tmp_path):
    pytest.importorskip("ray")
    for address in ("ray://127.0.0.1:1", "127.0.0.1:1"):
        start = time.monotonic()
        done = subprocess.run(_command(tmp_path / "out", "--backend", "ray", "--ray-address",
                                       address),
                              env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True,
                              text=True, timeout=120)
        assert time.monotonic() - start < 30.0
        assert done.returncode == 1, done.stderr[-3000:]
        assert f"cannot reach the Ray cluster at --ray-address {address!r}" in done.stderr
        assert not list((tmp_path / "out").rglob("walk_*"))


def _free_ports(n: int) -> list[int]:
    sockets = [socket.socket() for _ in range(n)]
    try:
        for s in sockets:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def _processes_naming(text: str) -> list[int]:
    """Live processes whose command line holds ``text``, or that hold a file open whose path
    starts with it (Ray's agents rename their command line but keep their logs open)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if text in (entry / "cmdline").read_bytes().decode(errors="replace"):
                pids.append(int(entry.name))
                continue
            for fd in (entry / "fd").iterdir():
                try:
                    if os.readlink(fd).startswith(text):
                        pids.append(int(entry.name))
                        break
                except OSError:
                    pass
        except OSError:
            pass
    return [p for p in pids if _alive(p)]


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_killing_a_ray_driver_leaves_nothing_of_its_local_instance(tmp_path):
    """SIGKILL of a driver running on its own local Ray instance, once a walk is written:
    15 s later no process of that instance is alive (Ray's GCS and raylet share the driver's
    fate by themselves; its dashboard and runtime-env agents do not) (~30 s)."""
    pytest.importorskip("ray")
    log = tmp_path / "stderr.txt"
    walks = work_dir(tmp_path / "out", DATASET_ID) / "walks"
    command = _command(tmp_path / "out", "--backend", "ray", "--workers", "2")
    command[command.index("--walks") + 1] = "40"
    with open(log, "w") as stderr_file:
        proc = subprocess.Popen(command, env={**os.environ, "PYTHONPATH": str(ROOT)},
                                stdout=subprocess.DEVNULL, stderr=stderr_file)
    deadline = time.monotonic() + 180
    while not (walks.is_dir() and list(walks.glob("walk_*"))):
        assert proc.poll() is None, log.read_text()[-3000:]
        assert time.monotonic() < deadline, "no walk finished in 180 s"
        time.sleep(0.2)
    session = log.read_text().split("local Ray instance: session ")[1].split()[0]
    before = _processes_naming(session)
    assert len(before) >= 4  # GCS, raylet, agents, workers
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 15
    while _processes_naming(session) and time.monotonic() < deadline:
        time.sleep(0.2)
    left = _processes_naming(session)
    for pid in left:  # (the test's own clean-up when it fails)
        os.kill(pid, signal.SIGKILL)
    assert not left, f"processes {left} of the killed driver's Ray instance alive after 15 s"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_ray_cluster_through_ray_client_gives_the_same_dataset(tmp_path, reference_fingerprint):
    """A real head node (``ray start --head --block``, its own temp dir and ports), the
    dataset generated through ``ray://127.0.0.1:<client port>``: the same dataset as the
    process backend's; the workers ran this checkout's code (shipped as py_modules: their
    code digest is this checkout's, and the package folders are Ray's copies, not a
    checkout); the head node is stopped by the process ids it started (~60 s)."""
    pytest.importorskip("ray")
    from demos.generate import code_digest, package_dirs
    import secrets
    gcs, client, agent, metrics = _free_ports(4)
    # token authentication, explicit on both sides (Ray enables it by itself on a head node
    # when ~/.ray/auth_token exists, which a local ray.init() writes)
    auth = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    temp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # (Ray's socket paths are short)
    ray_bin = Path(sys.executable).with_name("ray")
    log = tmp_path / "head.log"
    log_file = open(log, "w")
    head = subprocess.Popen(
        [str(ray_bin), "start", "--head", f"--port={gcs}", f"--ray-client-server-port={client}",
         f"--dashboard-agent-listen-port={agent}", f"--metrics-export-port={metrics}",
         "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
         f"--temp-dir={temp}", "--block"],
        env={**os.environ, "RAY_USAGE_STATS_ENABLED": "0", **auth}, stdout=log_file,
        stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 180
        while "block forever" not in log.read_text():  # (printed once every process runs)
            assert head.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "the head node did not start in 180 s"
            time.sleep(0.5)
        _run_script(_command(tmp_path, "--backend", "ray", "--ray-address",
                             f"ray://127.0.0.1:{client}"), timeout=400, env=auth)
        run = json.loads((tmp_path / DATASET_ID / "summary.json").read_text())["run"]
        assert run["backend"] == "ray"
        assert run["worker_code"]["code_sha256"] == code_digest()
        for folder in run["worker_code"]["package_dirs"]:
            assert folder not in package_dirs() and not folder.startswith("/work/main")
        assert _fingerprint(tmp_path) == reference_fingerprint
    finally:
        started = set(_processes_naming(str(temp))) | {head.pid}
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=20)
        except subprocess.TimeoutExpired:
            pass
        for pid in started:
            if _alive(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        head.wait(timeout=30)
        log_file.close()
        deadline = time.monotonic() + 15
        while _processes_naming(str(temp)) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _processes_naming(str(temp))
        shutil.rmtree(temp, ignore_errors=True)
    assert not left, f"head-node processes {left} outlived the test"


def test_distribution_file_overrides_defaults_and_names_itself_when_bad(tmp_path):
    from demos.distribution import WalkDistribution
    good = tmp_path / "d.json"
    good.write_text('{"turn": [-15, 15], "n_steps": [2, 6]}')
    d = WalkDistribution.from_file(good)
    assert d.turn == (-15, 15) and d.n_steps == (2, 6)
    assert d.step_length == WalkDistribution().step_length  # not named: the default
    for text, cause in (("[1, 2]", "JSON object"), ("{", "d.json"), ('{"turns": [0, 1]}', "turns"),
                        ('{"turn": [5, -5]}', "low <= high")):
        good.write_text(text)
        with pytest.raises(ValueError, match=cause):
            WalkDistribution.from_file(good)
    with pytest.raises(ValueError, match="missing.json"):
        WalkDistribution.from_file(tmp_path / "missing.json")


def test_make_walks_skips_refused_gaits_and_keeps_indices():
    """The shipped whole distribution (turns, sideways steps) draws gaits the validator
    refuses (a sideways 2-step walk, a stance wider than the legs reach); make_walks keeps the
    others under their own index, as a dataset does."""
    import importlib.util

    from demos.distribution import WalkDistribution
    spec = importlib.util.spec_from_file_location("make_walks", ROOT / "scripts" / "make_walks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    distribution = WalkDistribution.from_file(ROOT / "policies" / "distributions" / "whole.json")
    invalid: dict = {}
    kept = module.valid_walks(40, 0, distribution, invalid)
    assert invalid and kept and len(kept) + len(invalid) == 40
    for i in range(40):
        gait = distribution.sample(0, i)
        name = f"walk_{i:03d}"
        if name in kept:
            assert kept[name] == gait
        else:
            assert f"seed0/{name}" in invalid
    # a refused gait with no lateral step and <= 4 steps would be a validator change: the
    # refusals here are all sideways steps the legs or the step count cannot take
    refused = [distribution.sample(0, int(k.split("_")[1])) for k in invalid]
    assert all(abs(g.lateral) > 0 for g in refused)
