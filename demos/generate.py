"""Generate a dataset: run :func:`demos.walk.run_walk` for every walk, on one of two backends,
write each walk as it finishes, then assemble the Minari dataset (:mod:`demos.export`).

Layout under ``out`` (the ``MINARI_DATASETS_PATH`` the dataset is loaded with)::

    out/<dataset_id>/                  the Minari dataset (data/, metadata.json) and beside it
        references/<sha256>.npz        each planned walk's WalkingReference
        walks.jsonl, summary.json, generation.json, README.md, walks.png
    out/.generation/<dataset_id>/      the run's working state (hidden from Minari)
        config.json                    the GenerationConfig; a resume must match it
        walks/walk_<index>/            one folder per finished walk (demos.walk.write_walk)

**Resuming.** Walks are written one folder each, atomically; a run started again with the same
config skips the finished ones and removes the temporary folders of the walks that were in
flight when it was killed. The Minari dataset is assembled from the finished walks at the end
of the run (and assembled again, identically, by a later run), never patched in place, so a kill
at any moment loses at most the walks in flight.

**Determinism.** A walk's gait and episode seeds come from ``(seed, walk index)`` only; the
driver writes walks in whatever order they finish, and the assembly reads them by index.

**Backends.** ``process``: ``workers`` = 1 runs in this process; more use a
``ProcessPoolExecutor`` (``spawn``: each worker imports the planner once and plans many walks).
``ray``: the same function as Ray tasks (``num_cpus=1`` each) on the cluster at
``ray_address``, or on a local Ray instance with ``workers`` CPUs when no address is given.
Results (a few MB a walk) come back to the driver, which alone writes to ``out``: workers on
other machines need no shared file system.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from demos.walk import (WALK_OK, GenerationConfig, WalkRecord, finished_walks,
                        remove_partial_walks, run_walk, write_walk)

BACKENDS = ("process", "ray")
DEFAULT_DATASET_ID = "hrp2walk/admm-expert-v0"
logger = logging.getLogger("demos.generate")


def work_dir(out: Path, dataset_id: str) -> Path:
    """The run's working folder for ``dataset_id`` under ``out``."""
    return Path(out) / ".generation" / dataset_id


@dataclass
class RunStats:
    """What a run did (the run's part of the summary; the dataset's is in :mod:`demos.export`)."""

    walks_total: int
    walks_resumed: int = 0
    """Walks already finished by an earlier run, skipped."""
    walks_run: int = 0
    failures: int = 0
    """Walks of this run whose planning failed (PlanningError or invalid gait)."""
    partial_removed: int = 0
    """Temporary folders of walks in flight when an earlier run was killed, removed."""
    wall_seconds: float = 0.0
    plan_seconds: float = 0.0
    rollout_seconds: float = 0.0
    backend: str = "process"
    workers: int = 1
    failed_walks: list[dict] = field(default_factory=list)

    @property
    def walks_per_minute(self) -> float:
        return 60.0 * self.walks_run / self.wall_seconds if self.wall_seconds > 0 else 0.0

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items()}
        out["walks_per_minute"] = self.walks_per_minute
        return out


def _check_config(directory: Path, config: GenerationConfig) -> None:
    """Write ``config.json``, or check that an earlier run's matches ``config``."""
    path = directory / "config.json"
    data = config.to_dict()
    if path.is_file():
        old = json.loads(path.read_text())
        if old != json.loads(json.dumps(data)):
            diff = sorted(k for k in set(old) | set(data)
                          if json.dumps(old.get(k), sort_keys=True)
                          != json.dumps(data.get(k), sort_keys=True))
            raise ValueError(
                f"{directory} holds a run with another configuration (differs in {diff}); use "
                f"another --out or --dataset-id, or delete {directory} to start over")
        return
    directory.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


# ---------------------------------------------------------------------- backends
def _run_serial(config: GenerationConfig, indices: list[int]) -> Iterator[WalkRecord]:
    for i in indices:
        yield run_walk(config, i)


def _run_pool(config: GenerationConfig, indices: list[int], workers: int) -> Iterator[WalkRecord]:
    import multiprocessing
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
    try:
        pending = {pool.submit(run_walk, config, i) for i in indices}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield future.result()
    finally:  # (on an error or Ctrl-C: drop the walks not started, finish those running)
        pool.shutdown(wait=True, cancel_futures=True)


def package_root() -> str:
    """The folder that holds the ``demos``, ``envs`` and ``planner`` packages (a checkout or
    site-packages), put on Ray workers' ``PYTHONPATH``."""
    return str(Path(__file__).resolve().parent.parent)


def ray_runtime_env(address: str | None) -> dict:
    """Ray's ``runtime_env`` for this code: locally, the package root on ``PYTHONPATH``; on a
    remote cluster, the three packages shipped as ``py_modules`` (the cluster's nodes need the
    base dependencies installed, not this project)."""
    env_vars = {"OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    if address is None:
        path = os.pathsep.join([package_root()] + [p for p in os.environ.get("PYTHONPATH", "").split(
            os.pathsep) if p])
        return {"env_vars": {**env_vars, "PYTHONPATH": path}}
    import demos
    import envs
    import planner
    return {"env_vars": env_vars, "py_modules": [demos, envs, planner]}


def _run_ray(config: GenerationConfig, indices: list[int], workers: int,
             address: str | None) -> Iterator[WalkRecord]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--backend ray needs the 'ray' package: pip install -e \".[cluster]\"") from exc
    started = not ray.is_initialized()
    if started:
        kwargs = dict(address=address, runtime_env=ray_runtime_env(address),
                      include_dashboard=False, logging_level=logging.WARNING,
                      log_to_driver=False)
        if address is None:
            kwargs["num_cpus"] = workers
        ray.init(**kwargs)
    try:
        task = ray.remote(num_cpus=1, max_retries=2)(run_walk)
        config_ref = ray.put(config)
        pending = [task.remote(config_ref, i) for i in indices]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()


def run_walks(config: GenerationConfig, indices: list[int], backend: str = "process",
              workers: int = 1, ray_address: str | None = None) -> Iterator[WalkRecord]:
    """Run walks ``indices`` on ``backend``; yields each record as it finishes (any order)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if not indices:
        return iter(())
    if backend == "ray":
        return _run_ray(config, indices, workers, ray_address)
    if workers == 1:
        return _run_serial(config, indices)
    return _run_pool(config, indices, workers)


# ---------------------------------------------------------------------- the run
def generate(config: GenerationConfig, out: str | os.PathLike,
             dataset_id: str = DEFAULT_DATASET_ID, backend: str = "process", workers: int = 1,
             ray_address: str | None = None, progress: bool = True, assemble: bool = True,
             on_walk: Callable[[WalkRecord], None] | None = None) -> dict:
    """Generate (or resume) the dataset ``dataset_id`` under ``out``; returns the summary
    (also written to ``out/<dataset_id>/summary.json``).

    Each walk that fails to plan is logged (``logging``, logger ``demos.generate``) with its
    gait and reason, and counted; the run goes on. ``assemble=False`` stops after the walks
    (the Minari dataset is then made by a later call).
    """
    out = Path(out)
    directory = work_dir(out, dataset_id)
    _check_config(directory, config)
    walks_dir = directory / "walks"
    stats = RunStats(walks_total=config.n_walks, backend=backend, workers=workers)
    stats.partial_removed = remove_partial_walks(walks_dir)
    done = finished_walks(walks_dir)
    todo = [i for i in range(config.n_walks) if i not in done]
    stats.walks_resumed = config.n_walks - len(todo)
    start = time.perf_counter()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=config.n_walks, initial=stats.walks_resumed, unit="walk",
                   desc="walks", file=sys.stderr, dynamic_ncols=True)
    try:
        for record in run_walks(config, todo, backend, workers, ray_address):
            write_walk(walks_dir, record)
            stats.walks_run += 1
            stats.plan_seconds += record.plan_seconds
            stats.rollout_seconds += record.rollout_seconds
            if record.status != WALK_OK:
                stats.failures += 1
                stats.failed_walks.append({"index": record.index, "status": record.status,
                                           "reason": record.reason, "gait": record.gait.to_dict()})
                logger.warning("walk %d failed (%s): %s; gait %s", record.index, record.status,
                               record.reason, record.gait.to_dict())
            else:
                fallen = sum(e.fell for e in record.episodes)
                if fallen:
                    logger.info("walk %d: the expert fell in %d of %d episodes", record.index,
                                fallen, len(record.episodes))
            if on_walk is not None:
                on_walk(record)
            if bar is not None:
                elapsed = time.perf_counter() - start
                bar.set_postfix(failures=stats.failures,
                                walks_per_min=f"{60 * stats.walks_run / max(elapsed, 1e-9):.1f}")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    stats.wall_seconds = time.perf_counter() - start
    if not assemble:
        return {"run": stats.to_dict()}
    from demos.export import assemble_dataset
    return assemble_dataset(out, dataset_id, config, run=stats.to_dict())


__all__ = ["generate", "run_walks", "work_dir", "BACKENDS", "DEFAULT_DATASET_ID", "RunStats"]
