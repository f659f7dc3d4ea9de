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
``ProcessPoolExecutor`` (``spawn``: each worker imports the planner once and plans many walks;
each asks the kernel to SIGKILL it when the driver dies, ``PR_SET_PDEATHSIG``, so no worker
outlives a killed driver). ``ray``: the same function as Ray tasks (``num_cpus=1`` each) on the
cluster at ``ray_address`` (the packages shipped as ``py_modules`` folders; the address is
probed first, so an unreachable one fails in seconds naming it), or on a local Ray instance of
the run's own with ``workers`` CPUs when no address is given (``address="local"``; stopped with
all its processes at the end). Results (a few MB a walk) come back to the driver, which alone
writes to ``out``: workers on other machines need no shared file system.

**Stopping.** SIGTERM and Ctrl-C stop the driver cleanly: workers stopped, the walk being
written removed (a resumed run would remove it anyway), no dataset half-assembled.
**Settings** are all checked (:func:`check_run_settings`, ``GenerationConfig``) before any walk.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import logging
import os
import signal
import socket
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

from demos.walk import (WALK_OK, GenerationConfig, WalkRecord, finished_walks, planning_order,
                        remove_damaged_walks, remove_partial_walks, run_walk, write_walk)

BACKENDS = ("process", "ray")
DEFAULT_DATASET_ID = "hrp2walk/admm-expert-v0"
"""The default dataset id of HRP-2's legs (:func:`default_dataset_id` of the others)."""
logger = logging.getLogger("demos.generate")


def default_dataset_id(robot: str = "hrp2_legs") -> str:
    """The default Minari dataset id of ``robot`` (a name of ``envs.robots.ROBOTS``):
    :data:`DEFAULT_DATASET_ID` for HRP-2's legs (the id of its datasets before robots were
    data), ``<robot>/admm-expert-v0`` for another (``talos_legs/admm-expert-v0``), so that the
    default datasets of two robots never share a folder."""
    from demos.walk import DEFAULT_ROBOT
    from envs.robots import get_robot
    name = get_robot(robot).name
    return DEFAULT_DATASET_ID if name == DEFAULT_ROBOT else f"{name}/admm-expert-v0"


def check_dataset_id(out: str | os.PathLike, dataset_id: str) -> tuple[str | None, str, int]:
    """Parse ``dataset_id`` with Minari's parser (``(namespace/)name-v<version>``, the version
    required) and check that the dataset and the run's working folder stay inside ``out``;
    returns (namespace, name, version). Raises ``ValueError`` naming the id."""
    from minari.dataset.minari_dataset import parse_dataset_id
    if not isinstance(dataset_id, str):
        raise ValueError(f"--dataset-id must be a string, got {dataset_id!r}")
    try:
        parsed = parse_dataset_id(dataset_id)
    except TypeError as exc:  # (Minari's parser matched no version: int(None))
        raise ValueError(f"--dataset-id {dataset_id!r} has no version: Minari ids end in "
                         f"-v<version>, e.g. {dataset_id + '-v0'!r}") from exc
    except ValueError as exc:
        raise ValueError(f"--dataset-id {dataset_id!r} is not a Minari dataset id "
                         f"'(namespace/)name-v<version>' (e.g. {DEFAULT_DATASET_ID!r}): "
                         f"{exc}") from exc
    root = Path(out).resolve()
    for path in (Path(out) / dataset_id, work_dir(out, dataset_id)):
        resolved = path.resolve()
        if resolved == root or root not in resolved.parents:
            raise ValueError(f"--dataset-id {dataset_id!r} leads outside --out {str(out)!r} "
                             f"({resolved})")
    if any(part in ("", ".", "..") or part.startswith(".") for part in dataset_id.split("/")):
        raise ValueError(f"--dataset-id {dataset_id!r} has an empty, '.' or hidden path part")
    return parsed


def check_run_settings(out: str | os.PathLike, dataset_id: str, backend: str, workers: int,
                       ray_address: str | None) -> None:
    """Every setting of :func:`generate` but the config (checked by ``GenerationConfig``
    itself), before any walk runs; raises ``ValueError`` naming the setting."""
    _check_backend(backend, workers, ray_address)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {str(out)!r} exists and is not a folder")
    check_dataset_id(out, dataset_id)


def _check_backend(backend: str, workers: int, ray_address: str | None) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {BACKENDS}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if ray_address is not None:
        if backend != "ray":
            raise ValueError(f"--ray-address {ray_address!r} needs --backend ray")
        if not isinstance(ray_address, str) or not ray_address.strip():
            raise ValueError(f"--ray-address must be 'auto', 'HOST:PORT' or 'ray://HOST:PORT', "
                             f"got {ray_address!r}")
        if ray_address not in ("auto", "local"):
            _split_address(ray_address)


def _split_address(address: str) -> tuple[str, int]:
    """(host, port) of ``HOST:PORT`` or ``ray://HOST:PORT``; ``ValueError`` naming it else."""
    rest = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    if not (sep and host and port.isdigit() and 0 < int(port) < 65536):
        raise ValueError(f"--ray-address {address!r} must be 'auto', 'HOST:PORT' or "
                         f"'ray://HOST:PORT'")
    return host.strip("[]"), int(port)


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
    damaged_rerun: list[int] = field(default_factory=list)
    """Finished walks whose files no longer matched their checksums: removed and run again."""
    wall_seconds: float = 0.0
    plan_seconds: float = 0.0
    rollout_seconds: float = 0.0
    backend: str = "process"
    workers: int = 1
    failed_walks: list[dict] = field(default_factory=list)
    """Index, status, reason and gait of each walk this run could not plan (index order)."""
    worker_code: dict = field(default_factory=dict)
    """Ray: the workers' ``code_sha256`` (:func:`code_digest`) and package folders, and the
    session folder of the local instance the run started (all of whose processes it stops)."""

    @property
    def walks_per_minute(self) -> float:
        return 60.0 * self.walks_run / self.wall_seconds if self.wall_seconds > 0 else 0.0

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items()}
        # in index order, whatever order the workers finished them in
        out["failed_walks"] = sorted(self.failed_walks, key=lambda w: w["index"])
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
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _worker_init(parent: int, pid_file: str | None) -> None:
    """Process-pool worker start-up: die with the driver. ``PR_SET_PDEATHSIG`` (Linux) has the
    kernel send SIGKILL to this worker when its parent dies, whatever killed it (SIGKILL
    included); the parent check after it closes the race of a parent that died before. SIGINT
    is ignored (Ctrl-C reaches the whole process group: the driver alone decides, and stops
    the workers). ``pid_file``: this worker's pid is appended to it (for tests and tools)."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
    else:  # elsewhere: a thread that exits when the driver is gone
        def watch() -> None:
            while os.getppid() == parent:
                time.sleep(1.0)
            os._exit(1)
        threading.Thread(target=watch, daemon=True).start()
    if os.getppid() != parent:
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if pid_file:
        with open(pid_file, "a") as f:
            f.write(f"{os.getpid()}\n")


def worker_pool(workers: int, pid_file: str | None = None) -> ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes that die with this one (SIGKILL included) and
    leave Ctrl-C to it (:func:`_worker_init`); ``pid_file``: each worker appends its pid."""
    import multiprocessing
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(), pid_file))


def _note_walk(exc: BaseException, index: int) -> None:
    if isinstance(exc, Exception):
        exc.add_note(f"(raised by walk {index}; the run stopped: a walk that cannot be planned "
                     f"is recorded only for an invalid gait or a PlanningError)")


def _run_serial(config: GenerationConfig, indices: list[int]) -> Iterator[WalkRecord]:
    for i in indices:
        try:
            record = run_walk(config, i)
        except Exception as exc:
            _note_walk(exc, i)
            raise
        yield record


def _run_pool(config: GenerationConfig, indices: list[int], workers: int) -> Iterator[WalkRecord]:
    pool = worker_pool(workers, os.environ.get("DEMOS_WORKER_PID_FILE"))
    finished = False
    try:
        index = {pool.submit(run_walk, config, i): i for i in indices}
        pending = set(index)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            while done:
                # a finished future holds its walk until it is dropped: drop it before the walk
                # is handed on, so that the driver's memory does not grow with the run
                future = done.pop()
                walk = index.pop(future)
                try:
                    record = future.result()
                except Exception as exc:
                    _note_walk(exc, walk)
                    raise
                del future
                yield record
        finished = True
    finally:
        if not finished:  # an error, Ctrl-C or SIGTERM: the walks in flight are lost anyway
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


class Terminated(KeyboardInterrupt):
    """SIGTERM received: raised in the driver's main thread so that the run stops as on Ctrl-C
    (workers stopped, a walk being written removed, nothing half-written left)."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated(f"signal {signum} received")


def package_root() -> str:
    """The folder that holds the ``demos``, ``envs`` and ``planner`` packages (a checkout or
    site-packages), put on Ray workers' ``PYTHONPATH``."""
    return str(Path(__file__).resolve().parent.parent)


PACKAGES = ("demos", "envs", "planner")


def package_dirs() -> list[str]:
    """The folders of the packages a walk runs (those this process imports)."""
    import importlib
    return [str(Path(importlib.import_module(name).__file__).resolve().parent) for name in PACKAGES]


def code_digest() -> str:
    """SHA-256 of the ``.py`` files of :data:`PACKAGES` as this process imports them (relative
    path and bytes): equal on the driver and a worker iff they run the same code."""
    digest = hashlib.sha256()
    for folder in package_dirs():
        root = Path(folder)
        for path in sorted(root.rglob("*.py")):
            digest.update(f"{root.name}/{path.relative_to(root)};".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _worker_code() -> dict:
    return {"code_sha256": code_digest(), "package_dirs": package_dirs()}


def ray_runtime_env(address: str | None) -> dict:
    """Ray's ``runtime_env`` for this code: on a local instance this process starts, the
    package root on ``PYTHONPATH``; on a cluster, the three packages' folders as
    ``py_modules`` (paths: Ray uploads them, the nodes need only the base dependencies, not
    this project)."""
    env_vars = {"OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")}
    if address is None:
        path = os.pathsep.join([package_root()] + [p for p in os.environ.get("PYTHONPATH", "").split(
            os.pathsep) if p])
        return {"env_vars": {**env_vars, "PYTHONPATH": path}}
    return {"env_vars": env_vars, "py_modules": package_dirs()}


RAY_CONNECT_TIMEOUT_S = 15.0
"""[s] how long to wait for a Ray cluster's address to answer (TCP) before giving up."""


def _probe(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Raise ``ConnectionError`` naming ``address`` when nothing accepts a TCP connection there
    within ``timeout`` (Ray's own connect retries for minutes)."""
    host, port = _split_address(address)
    try:
        socket.create_connection((host, port), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(f"cannot reach the Ray cluster at --ray-address {address!r} "
                              f"({host}:{port}: {exc or 'timed out'}); start it with "
                              f"'ray start --head' or check the address") from exc


def _start_reaper(session_dir: str) -> "subprocess.Popen":
    """:mod:`demos._ray_reaper` beside the local instance of ``session_dir``: it stops the
    session's processes when this driver closes the pipe or dies (even by SIGKILL)."""
    import subprocess
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [package_root()] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    reaper = subprocess.Popen([sys.executable, "-m", "demos._ray_reaper"], stdin=subprocess.PIPE,
                              env=env, start_new_session=True)
    reaper.stdin.write(f"{session_dir}\t{os.getpid()}\n".encode())
    reaper.stdin.flush()
    return reaper


def _stop_local_ray(ray, session_dir: str | None, reaper=None) -> None:
    """``ray.shutdown()``, then SIGTERM (SIGKILL 5 s later) to what is left of the local
    instance this process started (its agents outlive the raylet), then the reaper."""
    ray.shutdown()
    if session_dir and Path("/proc").is_dir():
        from demos._ray_reaper import stop_session
        left = stop_session(session_dir, exclude=(os.getpid(),))
        if left:
            logger.warning("Ray processes %s of %s still alive after shutdown", left, session_dir)
    if reaper is not None:
        reaper.stdin.close()
        try:
            reaper.wait(timeout=20)
        except Exception:  # (it stops by itself once it finds nothing)
            pass


def _run_ray(config: GenerationConfig, indices: list[int], workers: int,
             address: str | None, info: dict | None = None) -> Iterator[WalkRecord]:
    try:
        import ray
    except ImportError as exc:
        raise ImportError("--backend ray needs the 'ray' package: pip install -e \".[cluster]\"") from exc
    started = not ray.is_initialized()
    session_dir = reaper = None
    if started:
        kwargs = dict(runtime_env=ray_runtime_env(address), logging_level=logging.WARNING,
                      log_to_driver=False)
        if address is None:  # our own instance, never one /tmp/ray/ray_current_cluster names
            kwargs.update(address="local", num_cpus=workers, include_dashboard=False)
        else:
            if address not in ("auto", "local"):
                _probe(address)
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except ConnectionError as exc:
            raise ConnectionError(
                f"cannot connect to the Ray cluster at --ray-address {address!r}: {exc} (a "
                f"cluster with token authentication needs RAY_AUTH_MODE=token and its "
                f"RAY_AUTH_TOKEN in this driver's environment)") from exc
        if address is None:
            from ray._private.worker import global_worker
            node = getattr(global_worker, "node", None)
            session_dir = node.get_session_dir_path() if node is not None else None
            if info is not None:
                info["local_session_dir"] = session_dir
            if session_dir and Path("/proc").is_dir():
                reaper = _start_reaper(session_dir)
            logger.info("local Ray instance: session %s", session_dir)
    try:
        local = _worker_code()
        remote = ray.get(ray.remote(num_cpus=1)(_worker_code).remote())
        if remote["code_sha256"] != local["code_sha256"]:
            raise RuntimeError(
                f"Ray workers import other code than this driver (packages at "
                f"{remote['package_dirs']}, driver's at {local['package_dirs']}): their "
                f"datasets would differ; check the runtime_env / PYTHONPATH")
        logger.info("Ray workers import the packages from %s", remote["package_dirs"])
        if info is not None:
            info.update(remote)
        task = ray.remote(num_cpus=1, max_retries=2)(run_walk)
        config_ref = ray.put(config)
        pending = [task.remote(config_ref, i) for i in indices]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            _stop_local_ray(ray, session_dir, reaper) if address is None else ray.shutdown()


def run_walks(config: GenerationConfig, indices: list[int], backend: str = "process",
              workers: int = 1, ray_address: str | None = None,
              info: dict | None = None) -> Iterator[WalkRecord]:
    """Run walks ``indices`` on ``backend``; yields each record as it finishes (any order).
    With several workers the walks are started longest first (:func:`demos.walk.planning_order`).
    ``info`` (Ray): filled with the workers' code digest and package folders once they run."""
    _check_backend(backend, workers, ray_address)
    if not indices:
        return iter(())
    if workers > 1:
        indices = planning_order(config, indices)
    if backend == "ray":
        return _run_ray(config, indices, workers, ray_address, info)
    if workers == 1:
        return _run_serial(config, indices)
    return _run_pool(config, indices, workers)


# ---------------------------------------------------------------------- the run
def generate(config: GenerationConfig, out: str | os.PathLike,
             dataset_id: str | None = None, backend: str = "process", workers: int = 1,
             ray_address: str | None = None, progress: bool = True, assemble: bool = True,
             on_walk: Callable[[WalkRecord], None] | None = None) -> dict:
    """Generate (or resume) the dataset ``dataset_id`` under ``out``; returns the summary
    (also written to ``out/<dataset_id>/summary.json``). ``dataset_id`` None: the robot's
    default, :func:`default_dataset_id` ``(config.robot)``.

    Each walk that fails to plan is logged (``logging``, logger ``demos.generate``) with its
    gait and reason, and counted; the run goes on. ``assemble=False`` stops after the walks
    (the Minari dataset is then made by a later call).

    Every setting is checked before any walk runs (``ValueError`` naming it). Finished walks
    whose files fail their checksums are logged, removed and run again. SIGTERM (in the main
    thread) stops the run as Ctrl-C does: workers stopped, no half-written walk or dataset
    left, ``Terminated`` raised.
    """
    if dataset_id is None and isinstance(config, GenerationConfig):
        dataset_id = default_dataset_id(config.robot)
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main else None
    try:
        return _generate(config, out, dataset_id, backend, workers, ray_address, progress,
                         assemble, on_walk)
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)


def _generate(config, out, dataset_id, backend, workers, ray_address, progress, assemble,
              on_walk) -> dict:
    if not isinstance(config, GenerationConfig):
        raise ValueError(f"config must be a GenerationConfig, got {config!r}")
    check_run_settings(out, dataset_id, backend, workers, ray_address)
    out = Path(out)
    directory = work_dir(out, dataset_id)
    _check_config(directory, config)
    walks_dir = directory / "walks"
    stats = RunStats(walks_total=config.n_walks, backend=backend, workers=workers)
    stats.partial_removed = remove_partial_walks(walks_dir)
    damaged = remove_damaged_walks(walks_dir, logger)
    stats.damaged_rerun = sorted(damaged)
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
        for record in run_walks(config, todo, backend, workers, ray_address, stats.worker_code):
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


__all__ = ["generate", "run_walks", "work_dir", "check_dataset_id", "check_run_settings",
           "Terminated", "code_digest", "BACKENDS", "DEFAULT_DATASET_ID", "RunStats",
           "default_dataset_id"]
