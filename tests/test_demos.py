"""Planner datasets (``demos``): the walk distribution, a small Minari dataset read back and
replayed, determinism across workers and backends (a process pool, a local Ray instance, a
Ray head node reached through ``ray://``), resuming after SIGKILL and over a damaged walk,
failing walks, settings refused up front, workers that die with their driver, the assembly's
memory, and the env recovered from a moved dataset.

The walks are short (one step, ~1 s) so that planning one takes ~1-2 s.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import warnings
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
    (["--max-admm-iterations", "0"], "argument --max-admm-iterations"),
    (["--max-admm-iterations", "-3"], "argument --max-admm-iterations"),
    (["--dataset-id", "notversioned"], "'notversioned' has no version"),
    (["--dataset-id", "../../escape-v0"], "'../../escape-v0'"),
    (["--dataset-id", "hrp2walk/admm expert-v0"], "is not a Minari dataset id"),
    (["--walks", "0"], "argument --walks"),
    (["--episodes", "0"], "argument --episodes"),
    (["--workers", "0"], "workers"),
    (["--noise-std", "nan"], "argument --noise-std"),
    (["--reset-noise", "-0.1"], "argument --reset-noise"),
    (["--random-start", "1.5"], "argument --random-start"),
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
    checkout); the head node is stopped by the process ids it started (~60 s). A run whose
    Ray client server does not start is resumed once (see below)."""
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
        for attempt in (1, 2):
            try:
                _run_script(_command(tmp_path, "--backend", "ray", "--ray-address",
                                     f"ray://127.0.0.1:{client}"), timeout=400, env=auth)
                break
            except pytest.fail.Exception as exc:  # the head node's logs say why
                logs = sorted(temp.glob("session_2*/logs/ray_client_server*")) + sorted(
                    temp.glob("session_2*/logs/runtime_env_agent.*"))
                message = f"{exc}\n" + "\n".join(
                    f"== {path.name}:\n{path.read_text(errors='replace')[-2000:]}" for path in logs)
                # Ray's per-client server sometimes exits at start-up inside the full suite
                # (2 of 4 runs in one session, never alone): the run is resumed once, as a
                # user would rerun it; a second failure, or any other, fails the test
                if attempt == 1 and "Starting Ray client server failed" in str(exc):
                    warnings.warn(f"retrying once: {message[-3000:]}")
                    continue
                pytest.fail(message, pytrace=False)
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


# ---------------------------------------------------------------------- one walk: config, records, files
# Fast tests of demos.walk's contracts without planning (a standing reference, a few env steps),
# so that mutation testing (scripts/mutate.py walk) runs them for each mutant in seconds.
@pytest.mark.parametrize("changes, name", [
    ({"n_walks": 0}, "n_walks"), ({"n_walks": True}, "n_walks"), ({"n_walks": 2.0}, "n_walks"),
    ({"episodes_per_walk": 0}, "episodes_per_walk"), ({"frame_skip": 0}, "frame_skip"),
    ({"frame_skip": 1.5}, "frame_skip"),
    ({"seed": -1}, "seed"), ({"seed": True}, "seed"), ({"seed": 1.0}, "seed"),
    ({"random_start": -0.01}, "random_start"), ({"random_start": 1.01}, "random_start"),
    ({"random_start": True}, "random_start"), ({"random_start": "0.5"}, "random_start"),
    ({"noise_std": -0.1}, "noise_std"), ({"noise_std": math.nan}, "noise_std"),
    ({"noise_std": math.inf}, "noise_std"), ({"noise_std": True}, "noise_std"),
    ({"noise_std": "0.1"}, "noise_std"),
    ({"reset_noise_scale": -1e-3}, "reset_noise_scale"),
    ({"reset_noise_scale": math.nan}, "reset_noise_scale"),
    ({"distribution": {"n_steps": (1, 1)}}, "distribution"),
    ({"max_admm_iterations": 0}, "max_admm_iterations"),
    ({"max_admm_iterations": True}, "max_admm_iterations"),
    ({"max_admm_iterations": 2.0}, "max_admm_iterations"),
    ({"expert_time_limit": 0.0}, "expert_time_limit"),
    ({"expert_time_limit": True}, "expert_time_limit"),
    ({"expert_time_limit": "1"}, "expert_time_limit"),
    ({"domain_randomization": 1}, "domain_randomization"), ({"push": 0}, "push"),
], ids=lambda v: repr(v) if isinstance(v, dict) else None)
def test_dataset_config_refuses_a_bad_setting_naming_it(changes, name):
    """Each out-of-range or mistyped setting of GenerationConfig is refused with its name."""
    with pytest.raises(ValueError, match=f"^{name} must be"):
        GenerationConfig(**{"n_walks": 1, **changes})


def test_dataset_config_accepts_the_edges_of_each_range():
    """The documented bounds themselves are valid settings (>= 1, >= 0, [0, 1], > 0)."""
    for changes in ({"seed": 0}, {"episodes_per_walk": 1, "frame_skip": 1},
                    {"random_start": 0.0}, {"random_start": 1.0}, {"random_start": 1},
                    {"noise_std": 0.0, "reset_noise_scale": 0}, {"max_admm_iterations": 1},
                    {"max_admm_iterations": None}, {"expert_time_limit": 1e-9},
                    {"expert_time_limit": 2}, {"domain_randomization": True, "push": True}):
        config = GenerationConfig(n_walks=1, **changes)
        assert all(getattr(config, k) == v for k, v in changes.items())


def test_dataset_config_env_keywords_seeds_and_json():
    """env_kwargs are the config's env settings (with the expert's time limit); episode seeds
    depend on (seed, walk, episode) only, differ across them and fit reset's uint32; to_dict
    is JSON-able and from_dict inverts it, refusing unknown keys by name."""
    config = GenerationConfig(n_walks=2, seed=5, reset_noise_scale=0.02, random_start=0.25,
                              frame_skip=5, domain_randomization=True, push=True,
                              expert_time_limit=3.0, distribution=WalkDistribution(**SHORT))
    assert config.env_kwargs() == {"reset_noise_scale": 0.02, "random_start": 0.25,
                                   "frame_skip": 5, "domain_randomization": True, "push": True,
                                   "expert_solver": {"time_limit": 3.0}}
    seeds = {(s, i, j): GenerationConfig(n_walks=1, seed=s).episode_seed(i, j)
             for s in (0, 1) for i in (0, 1, 2) for j in (0, 1, 2)}
    assert len(set(seeds.values())) == len(seeds)
    assert all(isinstance(v, int) and 0 <= v < 2 ** 32 for v in seeds.values())
    assert GenerationConfig(n_walks=9, noise_std=0.3).episode_seed(2, 1) == seeds[(0, 2, 1)]
    assert config.episode_seed(np.int64(1), np.int64(2)) == config.episode_seed(1, 2)
    data = json.loads(json.dumps(config.to_dict()))
    assert data["distribution"] == json.loads(json.dumps(config.distribution.to_dict()))
    assert {k: v for k, v in data.items() if k != "distribution"} == {
        f.name: getattr(config, f.name) for f in fields(GenerationConfig)
        if f.name not in ("distribution", "robot")}  # (HRP-2's robot: left out, as before robots)
    assert GenerationConfig.from_dict(data) == config
    talos = GenerationConfig(n_walks=2, robot="talos_legs")
    assert json.loads(json.dumps(talos.to_dict()))["robot"] == "talos_legs"
    assert GenerationConfig.from_dict(talos.to_dict()) == talos
    assert talos.env_kwargs()["robot"] == "talos_legs" and "robot" not in config.env_kwargs()
    assert "distribution" in data and data["n_walks"] == 2  # from_dict did not change its input
    assert GenerationConfig.from_dict({"n_walks": 3}) == GenerationConfig(n_walks=3)
    with pytest.raises(ValueError, match=r"unknown keys \['colour', 'size'\]"):
        GenerationConfig.from_dict({"n_walks": 1, "size": 2, "colour": 1})


def test_dataset_make_env_applies_the_config():
    """make_env: HRP2WalkEnv on the reference with the config's settings, inside
    ExpertNoiseInjection at noise_std (the bare env with ``noise=False``)."""
    from envs.default_reference import standing_reference
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.wrappers import ExpertNoiseInjection
    from demos.walk import make_env
    reference = standing_reference(0.2)
    config = GenerationConfig(n_walks=1, noise_std=0.07, reset_noise_scale=0.03,
                              random_start=0.75, frame_skip=5, expert_time_limit=2.5)
    env = make_env(reference, config)
    bare = make_env(reference, config, noise=False)
    assert isinstance(env, ExpertNoiseInjection) and env.noise_std == 0.07
    assert type(bare) is HRP2WalkEnv
    for base in (env.unwrapped, bare):
        assert reference_sha256(base.reference) == reference_sha256(reference)
        assert (base.frame_skip, base.reset_noise_scale, base.random_start) == (5, 0.03, 0.75)
        assert base.expert.solver.time_limit == 2.5


@pytest.fixture(scope="module")
def standing_walk():
    """A finished walk record on a 0.3 s standing reference: a calm episode (no noise, from the
    start) and one with noise and random starts, each truncated at the reference's end."""
    from demos.walk import WalkRecord, make_env, rollout
    from envs.default_reference import standing_reference
    reference = standing_reference(0.3)
    calm = GenerationConfig(n_walks=1, noise_std=0.0, random_start=0.0)
    noisy = GenerationConfig(n_walks=1, noise_std=0.2, random_start=1.0)
    episodes = [rollout(make_env(reference, calm), seed=3),
                rollout(make_env(reference, noisy), seed=4)]
    gait = WalkDistribution(**SHORT).sample(0, 0)
    return WalkRecord(4, gait, WALK_OK, "", reference, episodes, 1.25, 2.5)


def test_dataset_rollout_arrays_and_summaries(standing_walk):
    """A rollout's arrays as the glossary gives them (shapes, dtypes, last-step flags, the
    reference contacts read from the observations, both soles on the floor while standing) and
    the episode's and walk's summaries computed from those arrays."""
    from envs.hrp2_walk import OBS_SLICES
    for ep in standing_walk.episodes:
        T = len(ep.rewards)
        assert T >= 2 and ep.n_steps == T and ep.observations.shape == (T + 1, OBS_DIM)
        assert ep.actions.shape == (T, 12) and ep.actions.dtype == np.float32
        assert ep.rewards.dtype == np.float64 and np.all((ep.rewards >= 0) & (ep.rewards <= 1))
        assert ep.truncations.dtype == ep.terminations.dtype == bool
        assert ep.truncations[-1] and not ep.truncations[:-1].any() and not ep.terminations.any()
        assert list(ep.infos) == list(INFO_FIELDS)
        assert all(len(v) == T + 1 for v in ep.infos.values())
        assert ep.infos["expert_action"].dtype == np.float32
        assert ep.infos["expert_action"].shape == (T + 1, 12)
        assert ep.infos["expert_status"].dtype == np.int8
        assert set(ep.infos["expert_status"]) <= {1, 2}  # optimal or relaxed, never none/failed
        assert ep.infos["expert_slack"].dtype == np.float64 and (ep.infos["expert_slack"] >= 0).all()
        assert ep.infos["fell"].dtype == bool and not ep.infos["fell"].any()
        for key in ("reference_contacts", "sole_contacts"):
            assert ep.infos[key].dtype == bool and ep.infos[key].shape == (T + 1, 2)
        assert ep.infos["reference_contacts"].all()  # standing: both soles in contact
        np.testing.assert_array_equal(ep.infos["reference_contacts"],
                                      ep.observations[:, OBS_SLICES["contacts"]] > 0.5)
        np.testing.assert_allclose(np.diff(ep.infos["time"]), 0.02, atol=1e-9)
        assert ep.fell is False and ep.start_time == ep.infos["time"][0]
        assert ep.summary() == {"seed": ep.seed, "steps": T, "start_time": ep.infos["time"][0],
                                "fell": False, "return": pytest.approx(ep.rewards.sum())}
    calm, noisy = standing_walk.episodes
    assert calm.seed == 3 and noisy.seed == 4 and calm.start_time == 0.0
    np.testing.assert_array_equal(calm.actions, calm.infos["expert_action"][:-1])  # no noise
    # without noise both soles are on the floor once the reset's joint noise has settled (a
    # sole may start a hair above it); the noisy episode's torques lift one
    assert calm.infos["sole_contacts"][1:].all() and not noisy.infos["sole_contacts"].all()
    assert np.std(noisy.actions - noisy.infos["expert_action"][:-1]) > 0.1
    summary = standing_walk.summary()
    assert summary == {"index": 4, "gait": standing_walk.gait.to_dict(), "status": WALK_OK,
                       "reason": "", "reference_sha256": reference_sha256(standing_walk.reference),
                       "episodes": [calm.summary(), noisy.summary()],
                       "plan_seconds": 1.25, "rollout_seconds": 2.5}


def test_dataset_sole_contacts_are_floor_contacts_of_each_sole():
    """_sole_contacts: both soles on the floor standing; lifting the left sole's foot (its
    ankle roll turned) or the whole robot clears that sole or both, in [left, right] order."""
    import mujoco

    from demos.walk import _sole_contacts, make_env
    from envs.default_reference import standing_reference
    env = make_env(standing_reference(0.2), GenerationConfig(n_walks=1, random_start=0.0),
                   noise=False)
    env.reset(seed=0)
    assert _sole_contacts(env).tolist() == [True, True]
    qpos = env.data.qpos.copy()
    env.data.qpos[2] += 0.2
    mujoco.mj_forward(env.model, env.data)
    assert _sole_contacts(env).tolist() == [False, False]
    for side, name in ((0, "LLEG_JOINT3"), (1, "RLEG_JOINT3")):  # bend one knee: that sole lifts
        env.data.qpos[:] = qpos
        joint = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_JOINT, name)
        env.data.qpos[env.model.jnt_qposadr[joint]] += 0.6
        mujoco.mj_forward(env.model, env.data)
        expected = [True, True]
        expected[side] = False
        assert _sole_contacts(env).tolist() == expected, name


def test_dataset_leg_length_is_hip_to_sole():
    """_leg_length: the right sole frame's distance to the right hip (RLEG_JOINT0's origin) at
    the neutral configuration, computed here by name."""
    import pinocchio as pin

    from demos.walk import _gait_bounds, _leg_length
    from envs import robot
    model = robot.load_pinocchio_model()
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    hip = data.oMi[model.getJointId("RLEG_JOINT0")].translation
    sole = data.oMf[model.getFrameId(robot.RIGHT_SOLE)].translation
    assert _leg_length(model, robot.RIGHT_SOLE) == pytest.approx(np.linalg.norm(sole - hip),
                                                                 abs=1e-12)
    assert 0.5 < _leg_length(model, robot.RIGHT_SOLE) < 0.9
    assert _gait_bounds() == {"leg_length": _leg_length(model, robot.RIGHT_SOLE),
                              "sole_half_size": robot.SOLE_HALF_SIZE}
    # another robot's bounds are its own (Talos: hip leg_right_1_joint, its sole's size)
    from envs.robots import TALOS_LEGS
    talos = TALOS_LEGS.pinocchio_model()
    data = talos.createData()
    pin.framesForwardKinematics(talos, data, pin.neutral(talos))
    hip = data.oMi[talos.getJointId("leg_right_1_joint")].translation
    sole = data.oMf[talos.getFrameId(TALOS_LEGS.sole_frames[1])].translation
    assert _gait_bounds("talos_legs") == {"leg_length": pytest.approx(np.linalg.norm(sole - hip),
                                                                      abs=1e-12),
                                          "sole_half_size": TALOS_LEGS.sole_half_size}


def test_dataset_plan_passes_the_admm_cap(monkeypatch):
    """plan: plan_walk with the HRP-2 legs and ADMM capped at max_admm_iterations (the
    planner's default settings when None), its reference returned."""
    import planner.admm
    from envs import robot
    calls = []

    class Result:
        reference = "the reference"

    def plan_walk(**kwargs):
        calls.append(kwargs)
        return Result()

    monkeypatch.setattr(planner.admm, "plan_walk", plan_walk)
    from demos.walk import plan
    gait = GaitParameters(n_steps=1)
    assert plan(gait, GenerationConfig(n_walks=1, max_admm_iterations=3)) == "the reference"
    assert plan(gait, GenerationConfig(n_walks=1)) == "the reference"
    capped, default = calls
    assert capped["settings"].admm.max_iterations == 3
    assert default["settings"] == planner.admm.PlannerSettings()
    assert capped["settings"].wholebody == default["settings"].wholebody
    for call in calls:
        assert call["gait"] == gait
        assert call["left_sole"] == robot.LEFT_SOLE and call["right_sole"] == robot.RIGHT_SOLE
        assert call["sole_half_size"] == robot.SOLE_HALF_SIZE
        np.testing.assert_array_equal(call["q0"], robot.half_sitting_configuration())
        assert call["robot_meta"] == {"name": "hrp2_legs", "file": robot.ROBOT_XML.name,
                                      "sha256": robot.robot_sha256()}
        assert call["model"].nq == robot.load_pinocchio_model().nq


def test_dataset_run_walk_records_each_outcome(monkeypatch):
    """run_walk without planning (plan replaced): the sampled gait; K episodes seeded by
    episode_seed on the planned reference; an invalid gait and a PlanningError recorded with
    their reasons and no reference; timings measured."""
    import demos.walk
    from envs.default_reference import standing_reference
    reference = standing_reference(0.1)
    config = GenerationConfig(n_walks=3, seed=2, episodes_per_walk=2, random_start=0.0,
                              distribution=WalkDistribution(**SHORT))

    def plan(gait, cfg):
        assert cfg is config
        if gait == config.distribution.sample(config.seed, 1):
            raise PlanningError("injected", subproblem="wholebody", iteration=2)
        time.sleep(0.01)
        return reference

    monkeypatch.setattr(demos.walk, "plan", plan)
    begin = time.perf_counter()
    ok = run_walk(config, 2)
    wall = time.perf_counter() - begin
    assert ok.index == 2 and ok.status == WALK_OK and ok.reason == "" and ok.reference is reference
    assert ok.gait == config.distribution.sample(2, 2)
    assert [e.seed for e in ok.episodes] == [config.episode_seed(2, j) for j in range(2)]
    assert all(e.truncations[-1] and e.n_steps == 5 for e in ok.episodes)
    assert ok.plan_seconds >= 0.01 and ok.rollout_seconds > 0
    assert ok.plan_seconds + ok.rollout_seconds <= wall  # the durations of the call's parts
    begin = time.perf_counter()
    failed = run_walk(config, 1)
    wall = time.perf_counter() - begin
    assert failed.gait == config.distribution.sample(2, 1)
    assert (failed.index, failed.status, failed.reference, failed.episodes) == (
        1, "planning_failed", None, [])
    assert failed.reason.startswith("PlanningError: ") and "injected" in failed.reason
    assert 0 < failed.plan_seconds <= wall and failed.rollout_seconds == 0
    long_steps = GenerationConfig(n_walks=1, distribution=WalkDistribution(step_length=(1.5, 1.6)))
    begin = time.perf_counter()
    invalid = run_walk(long_steps, 0)
    wall = time.perf_counter() - begin
    assert invalid.gait == long_steps.distribution.sample(0, 0) and invalid.status == WALK_INVALID_GAIT
    assert invalid.plan_seconds <= wall
    assert invalid.reason.startswith("ValueError: ") and "step_length" in invalid.reason
    assert invalid.plan_seconds > 0 and invalid.index == 0 and invalid.episodes == []


def test_dataset_walk_files_round_trip_with_checksums(tmp_path, standing_walk):
    """write_walk then read_walk gives the record back (every array with its dtype, the seeds,
    the outcome); walk.json lists each file's SHA-256 (hashlib over the bytes read here); a
    failed walk stores walk.json alone; a walk already there is not written again; nothing
    temporary is left."""
    import hashlib

    from demos.walk import WalkRecord, file_sha256, read_walk, walk_damage, write_walk
    walks = tmp_path / "walks"
    path = write_walk(walks, standing_walk)
    assert path == walks / "walk_000004" and walk_damage(path) is None
    summary = json.loads((path / "walk.json").read_text())
    assert summary["files"] == {name: hashlib.sha256((path / name).read_bytes()).hexdigest()
                                for name in ("reference.npz", "episodes.npz")}
    assert summary["files"]["episodes.npz"] == file_sha256(path / "episodes.npz")
    assert {k: v for k, v in summary.items() if k != "files"} == json.loads(
        json.dumps(standing_walk.summary()))
    back = read_walk(path)
    assert (back.index, back.gait, back.status, back.reason) == (4, standing_walk.gait, WALK_OK, "")
    assert (back.plan_seconds, back.rollout_seconds) == (1.25, 2.5)
    assert reference_sha256(back.reference) == reference_sha256(standing_walk.reference)
    assert len(back.episodes) == 2
    for ours, theirs in zip(back.episodes, standing_walk.episodes):
        assert ours.seed == theirs.seed and type(ours.seed) is int
        for name in ("observations", "actions", "rewards", "terminations", "truncations"):
            a, b = getattr(ours, name), getattr(theirs, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert list(ours.infos) == list(INFO_FIELDS)
        for key in INFO_FIELDS:
            assert ours.infos[key].dtype == theirs.infos[key].dtype
            np.testing.assert_array_equal(ours.infos[key], theirs.infos[key])
    assert back.summary() == standing_walk.summary()
    # written once: a second record with the same index leaves the first as it is
    stamp = (path / "walk.json").stat().st_mtime_ns
    assert write_walk(walks, WalkRecord(4, standing_walk.gait, "planning_failed", "x")) == path
    assert (path / "walk.json").stat().st_mtime_ns == stamp and read_walk(path).status == WALK_OK
    # a failed walk: walk.json alone, no checksums to list
    failed = WalkRecord(7, standing_walk.gait, WALK_INVALID_GAIT, "ValueError: too long",
                        plan_seconds=0.5)
    path = write_walk(walks, failed)
    assert sorted(p.name for p in path.iterdir()) == ["walk.json"]
    assert json.loads((path / "walk.json").read_text())["files"] == {}
    assert walk_damage(path) is None
    back = read_walk(path)
    assert (back.index, back.status, back.reason, back.reference, back.episodes,
            back.plan_seconds) == (7, WALK_INVALID_GAIT, "ValueError: too long", None, [], 0.5)
    assert sorted(p.name for p in walks.iterdir()) == ["walk_000004", "walk_000007"]


def test_dataset_walk_write_interrupted_leaves_nothing(tmp_path, standing_walk, monkeypatch):
    """The walk is filled in ``walks/.tmp-walk_<index>-*``; an exception while writing (here
    KeyboardInterrupt, as SIGINT raises, or an OSError) removes that folder and propagates: no
    walk is recorded; a rename that loses the race to another writer of the same walk keeps
    that writer's folder."""
    import demos.walk
    from demos.walk import finished_walks, write_walk
    walks = tmp_path / "walks"

    real_savez = np.savez

    def interrupted(f, **arrays):  # np.savez(file, **arrays): the reference's, then episodes.npz
        if "ep0_seed" not in arrays:
            return real_savez(f, **arrays)
        folder = Path(f.name).parent  # filled under a temporary name beside the walks, which
        assert folder.parent == walks  # remove_partial_walks finds after a kill
        assert folder.name.startswith(".tmp-walk_000004-") and folder.is_dir()
        assert sorted(p.name for p in folder.iterdir()) == ["episodes.npz", "reference.npz"]
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(np, "savez", interrupted)
        with pytest.raises(KeyboardInterrupt):
            write_walk(walks, standing_walk)
    assert list(walks.iterdir()) == []
    real_rename = os.rename

    def disk_full(src, dst):
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(demos.walk.os, "rename", disk_full)
        with pytest.raises(OSError, match="No space left"):
            write_walk(walks, standing_walk)
    assert list(walks.iterdir()) == []

    def raced(src, dst):  # another writer renames its copy first
        (Path(dst) / "walk.json").parent.mkdir()
        (Path(dst) / "walk.json").write_text("{}")
        real_rename(src, Path(dst) / "inner")  # what rename onto a non-empty folder refuses
        raise OSError(39, "Directory not empty")

    with monkeypatch.context() as m:
        m.setattr(demos.walk.os, "rename", raced)
        assert write_walk(walks, standing_walk) == walks / "walk_000004"
    assert (walks / "walk_000004" / "walk.json").read_text() == "{}"
    assert not list(walks.glob(".tmp-*")) and list(finished_walks(walks)) == [4]


def test_dataset_walk_damage_names_each_cause(tmp_path, standing_walk):
    """walk_damage: None for a whole walk; otherwise the cause, for each way a folder can be
    unusable (walk.json missing or not JSON, no checksums, the wrong files listed for its
    status, a file missing, a byte changed)."""
    from demos.walk import walk_damage, write_walk
    source = write_walk(tmp_path / "walks", standing_walk)
    summary = json.loads((source / "walk.json").read_text())

    def damaged(edit):
        path = tmp_path / f"case{len(list(tmp_path.glob('case*')))}"
        shutil.copytree(source, path)
        edit(path)
        return walk_damage(path)

    assert damaged(lambda p: None) is None
    assert damaged(lambda p: (p / "walk.json").unlink()).startswith("walk.json unreadable")
    assert damaged(lambda p: (p / "walk.json").write_text("{")).startswith("walk.json unreadable")
    no_files = {k: v for k, v in summary.items() if k != "files"}
    assert damaged(lambda p: (p / "walk.json").write_text(json.dumps(no_files))) == \
        "walk.json has no file checksums"
    listed = {**summary, "files": list(summary["files"])}
    assert damaged(lambda p: (p / "walk.json").write_text(json.dumps(listed))) == \
        "walk.json has no file checksums"
    one = {**summary, "files": {"reference.npz": summary["files"]["reference.npz"]}}
    assert damaged(lambda p: (p / "walk.json").write_text(json.dumps(one))) == \
        "walk.json lists files ['reference.npz'], expected ['episodes.npz', 'reference.npz']"
    failed_with_files = {**summary, "status": "planning_failed"}
    assert damaged(lambda p: (p / "walk.json").write_text(json.dumps(failed_with_files))) == \
        "walk.json lists files ['episodes.npz', 'reference.npz'], expected []"
    assert damaged(lambda p: (p / "reference.npz").unlink()) == "reference.npz is missing"
    assert damaged(lambda p: (p / "episodes.npz").mkdir() if (p / "episodes.npz").unlink() is None
                   else None) == "episodes.npz is missing"

    def flip_last_byte(p):
        data = bytearray((p / "episodes.npz").read_bytes())
        data[-1] ^= 1
        (p / "episodes.npz").write_bytes(bytes(data))

    assert damaged(flip_last_byte) == \
        "episodes.npz does not match its SHA-256 in walk.json (damaged or truncated)"


def test_dataset_finished_and_damaged_walks_are_found_and_removed(tmp_path, standing_walk, caplog):
    """finished_walks lists the walk folders with a walk.json by index (not temporary folders,
    files or folders without one); remove_damaged_walks deletes and logs the damaged ones,
    keeps the whole ones, and returns index → cause; remove_partial_walks deletes the
    temporary folders and counts them."""
    import logging

    from demos.walk import (WalkRecord, finished_walks, remove_damaged_walks,
                            remove_partial_walks, write_walk)
    walks = tmp_path / "walks"
    assert finished_walks(walks) == {} and remove_partial_walks(walks) == 0
    assert remove_damaged_walks(walks) == {}
    paths = {i: write_walk(walks, WalkRecord(i, standing_walk.gait, WALK_INVALID_GAIT, "r"))
             for i in (0, 3, 12)}
    good = write_walk(walks, standing_walk)
    (walks / "walk_000005").mkdir()  # no walk.json: not finished
    (walks / "walk_000006").write_text("a file")
    for name in (".tmp-walk_000008-abc", ".tmp-walk_000009-killed"):
        (walks / name).mkdir()
        (walks / name / "walk.json").write_text("{}")
    (walks / "other").mkdir()
    assert finished_walks(walks) == {0: paths[0], 3: paths[3], 4: good, 12: paths[12]}
    (paths[3] / "walk.json").write_text("not json")
    stale = walks / ".tmp-walk_000003-damaged"  # what a removal killed midway leaves
    (stale / "sub").mkdir(parents=True)
    (good / "reference.npz").unlink()
    log = logging.getLogger("test.walks")
    with caplog.at_level("WARNING", logger="test.walks"):
        damaged = remove_damaged_walks(walks, log)
    assert set(damaged) == {3, 4} and damaged[4] == "reference.npz is missing"
    assert damaged[3].startswith("walk.json unreadable")
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2 and all(r.levelname == "WARNING" for r in caplog.records)
    assert messages[0].startswith(f"walk 3 ({paths[3]}) is damaged: walk.json unreadable")
    assert messages[1] == f"walk 4 ({good}) is damaged: reference.npz is missing; it is run again"
    assert finished_walks(walks) == {0: paths[0], 12: paths[12]}
    assert not paths[3].exists() and not good.exists() and not list(walks.glob("*damaged*"))
    assert remove_damaged_walks(walks, log) == {}
    assert remove_partial_walks(walks) == 2 and not list(walks.glob(".tmp-*"))
    assert sorted(p.name for p in walks.iterdir()) == ["other", "walk_000000", "walk_000005",
                                                       "walk_000006", "walk_000012"]


def test_dataset_hashes_are_of_the_bytes_and_the_arrays():
    """file_sha256 is hashlib's SHA-256 of the whole file (larger than its 1 MiB blocks);
    reference_sha256 changes with any array's values, dtype or shape, not with meta."""
    import dataclasses
    import hashlib

    from demos.walk import file_sha256
    from envs.default_reference import standing_reference
    path = Path(tempfile.mkdtemp()) / "blob"
    data = np.random.default_rng(0).bytes(int(2.5 * (1 << 20)))
    path.write_bytes(data)
    assert file_sha256(path) == hashlib.sha256(data).hexdigest()
    path.write_bytes(b"")
    assert file_sha256(path) == hashlib.sha256(b"").hexdigest()
    shutil.rmtree(path.parent)
    reference = standing_reference(0.2)
    digest = reference_sha256(reference)
    assert len(digest) == 64 and reference_sha256(standing_reference(0.2)) == digest
    assert reference_sha256(dataclasses.replace(reference, meta={"other": 1})) == digest
    for key in ("t", "q", "tau", "com", "sole_rotations", "footstep_yaws"):
        changed = getattr(reference, key).copy()
        changed.flat[-1] += 1e-12 if key != "footstep_yaws" else 0.5
        assert reference_sha256(dataclasses.replace(reference, **{key: changed})) != digest, key
    contacts = reference.contacts
    other_dtype = contacts.astype(np.uint8) if contacts.dtype == bool else contacts.astype(bool)
    assert reference_sha256(dataclasses.replace(reference, contacts=other_dtype)) != digest
    assert reference_sha256(standing_reference(0.24)) != digest


# ---------------------------------------------------------------------- assembly (demos.export), fast
def _outcome(index, status, fells=(), steps=10):
    """A walk.json-like outcome: ``fells`` gives each episode's fall flag."""
    return {"index": index, "status": status,
            "gait": WalkDistribution(**SHORT).sample(0, index).to_dict(),
            "reason": "" if status == WALK_OK else "why", "reference_sha256": None,
            "episodes": [{"seed": j, "steps": steps + j, "start_time": 0.0, "fell": f,
                          "return": 1.0} for j, f in enumerate(fells)],
            "plan_seconds": 1.0, "rollout_seconds": 2.0}


def test_export_summary_counts_and_rates_by_hand():
    """summarise on five hand-made outcomes (3 planned with 2 + 3 + 1 episodes, 2 of them
    fallen; a planning failure; an invalid gait) and status counts: every count and rate
    recomputed here."""
    from demos.export import summarise
    walks = [_outcome(0, WALK_OK, (False, True), steps=10), _outcome(1, "planning_failed"),
             _outcome(2, WALK_OK, (False, False, False), steps=20),
             _outcome(3, WALK_INVALID_GAIT), _outcome(4, WALK_OK, (True,), steps=5)]
    config = GenerationConfig(n_walks=5, frame_skip=4)
    s = summarise(walks, config, {1: 6, 2: 3, 3: 1})
    steps = [10, 11, 20, 21, 22, 5]
    assert s == {"walks": 5, "walks_planned": 3, "walks_planning_failed": 1,
                 "walks_invalid_gait": 1, "planning_success_rate": 3 / 5, "episodes": 6,
                 "episodes_fallen": 2, "episode_success_rate": pytest.approx(1 - 2 / 6),
                 "walks_all_episodes_walked": 1, "steps": sum(steps),
                 "episode_steps": {"min": 5, "mean": pytest.approx(sum(steps) / 6), "max": 22},
                 "control_step_s": pytest.approx(0.008),
                 "expert_status_fractions": {"optimal": 0.6, "relaxed": 0.3, "failed": 0.1}}
    assert type(s["steps"]) is int and type(s["episodes_fallen"]) is int
    assert type(s["episode_steps"]["min"]) is int and type(s["episode_steps"]["max"]) is int
    json.dumps(s)  # JSON-able
    none = summarise([_outcome(0, "planning_failed")], config)
    assert none["episodes"] == 0 and none["episode_steps"] is None and none["steps"] == 0
    assert none["planning_success_rate"] == 0.0 and none["episode_success_rate"] == 0.0
    assert none["expert_status_fractions"] == {"optimal": 0.0, "relaxed": 0.0, "failed": 0.0}
    assert summarise([], config)["planning_success_rate"] == 0.0


def test_export_dataset_env_and_its_spec(tmp_path, monkeypatch):
    """dataset_env_spec: HRP2Walk-v0 by dataset_env, no TimeLimit, the run's env keywords and
    the dataset's id; dataset_env finds references/ under MINARI_DATASETS_PATH or dataset_dir,
    and refuses a folder without them or no dataset named."""
    from demos.export import DATASET_ENV_ENTRY_POINT, dataset_env, dataset_env_spec
    from envs.default_reference import standing_reference
    config = GenerationConfig(n_walks=1, frame_skip=5, reset_noise_scale=0.02)
    spec = dataset_env_spec("ns/name-v1", config)
    assert (spec.id, spec.entry_point, spec.max_episode_steps) == (
        "HRP2Walk-v0", DATASET_ENV_ENTRY_POINT, None)
    assert spec.disable_env_checker is True
    assert spec.kwargs == {"dataset_id": "ns/name-v1", **config.env_kwargs()}
    folder = tmp_path / "ns" / "name-v1"
    reference = standing_reference(0.2)
    reference.save(folder / "references" / "a.npz")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    for env in (dataset_env("ns/name-v1", frame_skip=5),
                dataset_env(dataset_dir=folder, frame_skip=5)):
        env.reset(seed=0)
        assert env.frame_skip == 5
        assert reference_sha256(env.reference) == reference_sha256(reference)
    with pytest.raises(ValueError, match="needs dataset_id or dataset_dir"):
        dataset_env()
    with pytest.raises(FileNotFoundError, match="no references/ folder in .*'ns/other-v0'"):
        dataset_env("ns/other-v0")


def _write_walks(out, dataset_id, records):
    from demos.generate import work_dir
    from demos.walk import write_walk
    for record in records:
        write_walk(work_dir(out, dataset_id) / "walks", record)


def test_export_assembly_from_walk_files(tmp_path, standing_walk, monkeypatch):
    """assemble_dataset on two written walks (walk 0 failed, walk 1 the standing walk): the
    Minari episodes are walk 1's arrays with their metadata, the reference is copied under its
    hash, walks.jsonl holds the outcomes without timings or checksums, generation.json the
    config, summary.json the counts with the expert-status fractions counted here, the card and
    the figure exist; a second assembly replaces the first, and stale temporary roots go; the
    caller's MINARI_DATASETS_PATH is kept."""
    import dataclasses

    import minari

    from demos.export import assemble_dataset, episode_env
    from demos.walk import WalkRecord
    dataset_id = "fast/standing-v0"
    config = GenerationConfig(n_walks=2, episodes_per_walk=2, distribution=WalkDistribution(**SHORT))
    failed = WalkRecord(0, standing_walk.gait, "planning_failed", "PlanningError: x")
    walk = dataclasses.replace(standing_walk, index=1)
    _write_walks(tmp_path, dataset_id, [failed, walk])
    monkeypatch.setenv("MINARI_DATASETS_PATH", "/somewhere/else")
    (tmp_path / ".assembly-stale").mkdir()
    (tmp_path / ".old-stale").mkdir()
    summary = assemble_dataset(tmp_path, dataset_id, config, run={"note": 1})
    assert os.environ["MINARI_DATASETS_PATH"] == "/somewhere/else"
    assert not list(tmp_path.glob(".assembly-*")) and not list(tmp_path.glob(".old-*"))
    folder = tmp_path / dataset_id
    statuses = np.concatenate([e.infos["expert_status"] for e in walk.episodes])
    n = len(statuses)
    assert summary["expert_status_fractions"] == {
        name: pytest.approx(np.sum(statuses == code) / n) for name, code in
        (("optimal", 1), ("relaxed", 2), ("failed", 3))}
    assert summary["dataset_id"] == dataset_id and summary["run"] == {"note": 1}
    assert (summary["walks"], summary["walks_planned"], summary["episodes"]) == (2, 1, 2)
    assert summary["steps"] == sum(e.n_steps for e in walk.episodes)
    assert summary["versions"]["env"] == "HRP2Walk-v0"
    assert json.loads((folder / "summary.json").read_text()) == json.loads(json.dumps(summary))
    lines = [json.loads(x) for x in (folder / "walks.jsonl").read_text().splitlines()]
    assert [w["index"] for w in lines] == [0, 1] and [w["status"] for w in lines] == [
        "planning_failed", WALK_OK]
    assert all(not {"plan_seconds", "rollout_seconds", "files"} & set(w) for w in lines)
    assert lines[1]["episodes"] == json.loads(json.dumps([e.summary() for e in walk.episodes]))
    generation = json.loads((folder / "generation.json").read_text())
    assert GenerationConfig.from_dict(generation["config"]) == config
    assert generation["env_kwargs"] == json.loads(json.dumps(config.env_kwargs()))
    assert generation["info_fields"] == INFO_FIELDS
    sha = reference_sha256(walk.reference)
    assert sorted(p.name for p in (folder / "references").iterdir()) == [f"{sha}.npz"]
    assert "planning success rate | 0.500" in (folder / "README.md").read_text()
    assert (folder / "walks.png").stat().st_size > 5_000
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset = minari.load_dataset(dataset_id)
    assert dataset.total_episodes == 2
    metas = list(dataset.storage.get_episode_metadata([0, 1]))
    for j, (ep, meta, ours) in enumerate(zip(dataset.iterate_episodes([0, 1]), metas,
                                             walk.episodes)):
        assert meta["seed"] == ours.seed and ep.id == j
        assert (meta["walk_index"], meta["episode_in_walk"]) == (1, j)
        assert meta["reference_sha256"] == sha and meta["reference_file"] == f"references/{sha}.npz"
        assert meta["start_time"] == ours.start_time and bool(meta["fell"]) is False
        for name in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(ep, name), getattr(ours, name))
        assert set(ep.infos) == set(INFO_FIELDS)
        np.testing.assert_array_equal(ep.infos["expert_action"], ours.infos["expert_action"])
        env = episode_env(folder, meta)
        assert reference_sha256(env.reference) == sha and env.frame_skip == config.frame_skip
    spec = dataset.storage.metadata["env_spec"]
    assert json.loads(spec)["kwargs"]["dataset_id"] == dataset_id
    # a second assembly (another run's note) replaces the first
    assert assemble_dataset(tmp_path, dataset_id, config, run={"note": 2})["run"] == {"note": 2}
    assert json.loads((folder / "summary.json").read_text())["run"] == {"note": 2}
    assert not list(tmp_path.glob(".old-*")) and not list(tmp_path.glob(".assembly-*"))
    assert (tmp_path / "fast" / "namespace_metadata.json").is_file()


def test_export_assembly_refuses_missing_damaged_or_unplanned_walks(tmp_path, standing_walk):
    """assemble_dataset names the unfinished walks, a damaged one, or a run with nothing
    planned, and writes no dataset."""
    from demos.export import assemble_dataset
    from demos.generate import work_dir
    from demos.walk import WalkRecord
    dataset_id = "fast/refused-v0"
    config = GenerationConfig(n_walks=12)
    _write_walks(tmp_path, dataset_id, [WalkRecord(i, standing_walk.gait, "planning_failed", "x")
                                        for i in (0, 2)])
    with pytest.raises(RuntimeError, match=r"walks \[1, 3, 4, 5, 6, 7, 8, 9, 10, 11\] are not finished"):
        assemble_dataset(tmp_path, dataset_id, config)
    with pytest.raises(RuntimeError, match=r"walks \[1, 3, 4, 5, 6, 7, 8, 9, 10, 11\] \.\.\.are not"):
        assemble_dataset(tmp_path, dataset_id, GenerationConfig(n_walks=13))
    with pytest.raises(RuntimeError, match=r"walks \[1\] are not finished"):
        assemble_dataset(tmp_path, dataset_id, GenerationConfig(n_walks=3))
    _write_walks(tmp_path, dataset_id, [WalkRecord(1, standing_walk.gait, WALK_INVALID_GAIT, "y")])
    with pytest.raises(RuntimeError, match="none of the 3 walks was planned"):
        assemble_dataset(tmp_path, dataset_id, GenerationConfig(n_walks=3))
    (work_dir(tmp_path, dataset_id) / "walks" / "walk_000002" / "walk.json").write_text("{")
    with pytest.raises(RuntimeError, match=r"walk 2 \(.*walk_000002\) is damaged: walk.json"):
        assemble_dataset(tmp_path, dataset_id, GenerationConfig(n_walks=3))
    assert not (tmp_path / dataset_id).exists() and not list(tmp_path.glob(".assembly-*"))


def test_export_card_names_the_settings_and_counts():
    """dataset_card: the distribution's ranges, the settings and each count of the summary."""
    from demos.export import dataset_card, summarise
    config = GenerationConfig(n_walks=2, seed=3, noise_std=0.07, episodes_per_walk=3,
                              max_admm_iterations=4, push=True,
                              distribution=WalkDistribution(**SHORT))
    walks = [_outcome(0, WALK_OK, (False, True, False), steps=8), _outcome(1, WALK_INVALID_GAIT)]
    summary = {"dataset_id": "a/b-v0", **summarise(walks, config, {1: 3, 2: 1}),
               "versions": {"minari": "9.9"}}
    card = dataset_card(summary, config)
    assert card.startswith("# a/b-v0\n")
    assert "rolled out 3 times" in card and "N(0, 0.07²)" in card
    for name, (low, high) in config.distribution.ranges().items():
        assert f"| `{name}` | {low} | {high} |" in card
    assert f"| `dt` | {config.distribution.dt} | {config.distribution.dt} |" in card
    assert "Seed 3;" in card and "ADMM iteration cap 4;" in card
    assert "domain randomisation off; pushes on." in card
    for row in ("| walks sampled | 2 |", "| walks planned | 1 |", "| invalid gait (ValueError) | 1 |",
                "| planning success rate | 0.500 |", "| episodes | 3 |",
                "| episodes fallen (kept, flagged) | 1 |",
                "| episode success rate (walked to the end) | 0.667 |", "| steps | 27 |",
                "| episode length min / mean / max [steps] | 8 / 9.0 / 10 |",
                "| expert QP optimal / relaxed / failed | 0.750 / 0.250 / 0.000 |",
                "| minari | 9.9 |"):
        assert row in card, row
    assert all(f"`{k}`: {v}" in card for k, v in INFO_FIELDS.items())
    default = dataset_card(summary, GenerationConfig(n_walks=2))
    assert "ADMM iteration cap planner default;" in default and "pushes off." in default


def test_dataset_sole_contacts_count_the_floor_only():
    """_sole_contacts on contact lists made here: a sole touching another geom (the other leg)
    is not on the floor, the floor touching another geom (a shin) is not a sole contact."""
    from types import SimpleNamespace

    import mujoco

    from demos.walk import _sole_contacts, make_env
    from envs.default_reference import standing_reference
    from envs.robot import FLOOR_GEOM, SOLE_GEOMS
    env = make_env(standing_reference(0.2), GenerationConfig(n_walks=1), noise=False)
    gid = lambda name: mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, name)  # noqa: E731
    left, right, floor = gid(SOLE_GEOMS[0]), gid(SOLE_GEOMS[1]), gid(FLOOR_GEOM)
    other = next(g for g in range(env.model.ngeom) if g not in (left, right, floor))

    def contacts(pairs, ncon=None):
        pairs = np.array(pairs + [[left, floor]], dtype=np.int32)  # a last row past ncon
        data = SimpleNamespace(contact=SimpleNamespace(geom=pairs),
                               ncon=len(pairs) - 1 if ncon is None else ncon)
        return _sole_contacts(SimpleNamespace(model=env.model, data=data,
                                              robot=env.robot)).tolist()

    assert contacts([[left, right], [floor, other]]) == [False, False]
    assert contacts([[right, floor], [left, other]]) == [False, True]
    assert contacts([[floor, left], [right, other], [other, floor]]) == [True, False]
    assert contacts([[floor, right], [floor, left]]) == [True, True]
    assert contacts([]) == [False, False]


def test_dataset_walk_files_with_pickles_are_refused(tmp_path, standing_walk):
    """read_walk loads episodes.npz without pickles: an object array there is refused, not
    unpickled."""
    from demos.walk import read_walk, write_walk
    path = write_walk(tmp_path / "walks", standing_walk)
    with np.load(path / "episodes.npz") as data:
        arrays = dict(data)
    arrays["ep0_seed"] = np.array([{"a": 1}], dtype=object)
    np.savez(path / "episodes.npz", **arrays)
    with pytest.raises(ValueError, match="allow_pickle"):
        read_walk(path)


def test_export_versions_are_the_installed_ones(monkeypatch):
    """The summary's versions: each distribution's installed version (None where it is not
    installed: crocoddyl made missing here), the planner's, the env id and the robot file's
    SHA-256."""
    from importlib import metadata

    import planner
    from demos.export import _versions
    from envs.robot import robot_sha256

    def installed(dist):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return None

    versions = _versions()
    assert versions == {"planner": planner.__version__,
                        **{d: installed(d) for d in ("hrp2-consensus-walk", "minari", "mujoco",
                                                     "crocoddyl", "gymnasium")},
                        "env": "HRP2Walk-v0", "robot_sha256": robot_sha256()}
    assert versions["minari"] and versions["mujoco"] and len(versions["robot_sha256"]) == 64
    from envs.robots import TALOS_LEGS
    talos = _versions("talos_legs")
    assert talos == {**versions, "env": "TalosWalk-v0", "robot_sha256": TALOS_LEGS.sha256()}
    assert talos["robot_sha256"] != versions["robot_sha256"]
    real_version = metadata.version

    def version(dist):
        if dist == "crocoddyl":
            raise metadata.PackageNotFoundError(dist)
        return real_version(dist)

    monkeypatch.setattr(metadata, "version", version)
    missing = _versions()
    assert missing["crocoddyl"] is None and missing["minari"] == versions["minari"]


def test_export_figure_colours_each_walk_by_its_outcome(tmp_path, monkeypatch):
    """plot_walks: in each parameter's panel, each walk at (index, its value) in the series of
    its outcome (all walked / some fell / planning failed / gait refused, worked out here), the
    panel titles with their units (the turn in degrees), and the last panel's bars the fraction
    of each walk's episodes fallen."""
    import planner.plots
    from demos.export import plot_walks
    figures = []
    monkeypatch.setattr(planner.plots, "save_figure", lambda fig, path, dpi: figures.append(fig))
    walks = [_outcome(0, WALK_OK, (False, True)), _outcome(1, "planning_failed"),
             _outcome(2, WALK_OK, (False, False, False)), _outcome(3, WALK_OK, (True, True)),
             _outcome(4, WALK_INVALID_GAIT)]
    expected = {"some episodes fell": [0, 3], "planning failed": [1], "gait refused": [4],
                "all episodes walked": [2]}
    config = GenerationConfig(n_walks=5, distribution=WalkDistribution(**SHORT))
    plot_walks(walks, config, tmp_path / "walks.png")
    (fig,) = figures
    names = list(config.distribution.ranges())
    shown = [ax for ax in fig.axes if ax.axison]
    assert len(shown) == len(names) + 1
    units = {"n_steps": "", "step_length": " [m]", "turn": " [deg]", "lateral": " [m]",
             "single_support": " [s]", "step_width": " [m]"}
    for ax, name in zip(fig.axes, names):
        if name in units:
            assert ax.get_title() == name + units[name]
        series = {c.get_label(): c.get_offsets() for c in ax.collections}
        assert {k: sorted(v[:, 0].astype(int).tolist()) for k, v in series.items()} == expected
        for points in series.values():
            for i, value in points:
                assert value == pytest.approx(float(walks[int(i)]["gait"][name]))
    bars = [p.get_height() for p in shown[-1].patches]
    np.testing.assert_allclose(bars, [0.5, np.nan, 0.0, 1.0, np.nan])


def test_pools_start_the_longest_walks_first_and_refused_gaits_last():
    """The longest-processing-time rule: a permutation of the walks, by decreasing duration,
    refused gaits (planned in milliseconds) at the end; the walks themselves do not change."""
    from demos.walk import InvalidGait, check_gait, planning_cost, planning_order
    dist = WalkDistribution(n_steps=(1, 4), step_width=(0.18, 0.22), turn=(-15.0, 15.0))
    config = GenerationConfig(n_walks=40, seed=3, distribution=dist)
    order = planning_order(config, range(40))
    assert sorted(order) == list(range(40))
    gaits = {i: dist.sample(3, i) for i in range(40)}

    def refused(gait):
        try:
            check_gait(gait)
        except InvalidGait:
            return True
        return False
    flags = [refused(gaits[i]) for i in order]
    assert any(flags) and not all(flags)
    assert flags == sorted(flags)  # every refused gait after every plannable one
    durations = [gaits[i].initial_double_support + gaits[i].n_steps * gaits[i].single_support
                 + (gaits[i].n_steps - 1) * gaits[i].double_support
                 + gaits[i].final_double_support for i, bad in zip(order, flags) if not bad]
    assert durations == sorted(durations, reverse=True)
    assert len(set(durations)) > 5
    assert planning_cost(gaits[order[0]]) == pytest.approx(durations[0] / 0.02)
    assert planning_order(config, [5, 2]) == sorted([5, 2], key=lambda i: -planning_cost(gaits[i]))


def test_a_pool_drops_each_walk_once_it_is_handed_on():
    """The driver keeps no finished walk: once the consumer drops a yielded record, nothing
    else holds it (a finished future held its walk until the run's end: 0.76 MB a walk, 570 MB
    over the 751 planned walks of a 1,000-walk run)."""
    import gc
    import weakref

    from demos.generate import run_walks
    config = GenerationConfig(n_walks=4, distribution=WalkDistribution(step_length=(1.5, 1.6)))
    walks = run_walks(config, [0, 1, 2, 3], backend="process", workers=2)
    refs = []
    for _ in range(4):
        record = next(walks)
        assert record.status == WALK_INVALID_GAIT
        refs.append(weakref.ref(record))
        del record
    gc.collect()
    assert [ref() is None for ref in refs[:3]] == [True, True, True]
    walks.close()
