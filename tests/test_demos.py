"""Planner datasets (``demos``): the walk distribution, a small Minari dataset read back and
replayed, determinism across workers and backends, resuming after SIGKILL, failing walks.

The walks are short (one step, ~1 s) so that planning one takes ~1-2 s.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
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
    """A local Ray instance with 2 CPUs (~20 s, most of it Ray's start-up). Run through the
    script in a subprocess: Ray in the test process would leave its threads and global state
    (it reseeds the C library's RNG, which pinocchio.randomConfiguration draws from)."""
    pytest.importorskip("ray")
    subprocess.run(_command(tmp_path, "--backend", "ray", "--workers", "2"), check=True,
                   capture_output=True, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert json.loads((tmp_path / DATASET_ID / "summary.json").read_text())["run"]["backend"] == "ray"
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
