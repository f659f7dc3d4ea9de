"""Training and evaluation walks: seeded gait samples of ``demos.WalkDistribution``, planned
with ADMM.

There is one walk sampler, :class:`demos.distribution.WalkDistribution`: datasets, the
training walks of DAgger and PPO, and held-out evaluation walks drawn with another seed all
come from it. :data:`WHOLE_DISTRIBUTION` is the distribution of the README's pipeline
(straight, turning and sideways walks); :data:`TRAINING_DISTRIBUTION` the straight-walk
dataset default; :data:`OUT_OF_DISTRIBUTION` are a few walks outside it (longer
steps, faster timing, more steps), reported apart. The shipped evaluation suites, disjoint
from every sampled walk by construction, are in :mod:`policies.suites`.
"""

from __future__ import annotations

from pathlib import Path

from demos.distribution import WalkDistribution
from planner.gait import GaitParameters

TRAINING_DISTRIBUTION = WalkDistribution()
"""``WalkDistribution``'s defaults: straight walks (the dataset default)."""
WHOLE_DISTRIBUTION_FILE = Path(__file__).resolve().parent / "distributions" / "whole.json"
"""The shipped policy's training distribution as ``generate_dataset.py --distribution`` reads
it: the defaults with 2-6 steps, turns of up to ±15° a step, sideways steps of up to ±5 cm a
step and widths 0.20-0.22 m (the room turns need)."""
WHOLE_DISTRIBUTION = WalkDistribution.from_file(WHOLE_DISTRIBUTION_FILE)
"""The walks of the README's learning pipeline (:data:`WHOLE_DISTRIBUTION_FILE`): the
straight, turning and sideways suites lie inside it, the out-of-distribution suite outside."""
OUT_OF_DISTRIBUTION: dict[str, GaitParameters] = {
    "ood_long_steps": GaitParameters(n_steps=3, step_length=0.60),
    "ood_fast": GaitParameters(n_steps=3, step_length=0.40, single_support=0.50,
                               double_support=0.10),
    "ood_eight_steps": GaitParameters(n_steps=8, step_length=0.30),
}
"""Walks outside :data:`WHOLE_DISTRIBUTION` and :data:`TRAINING_DISTRIBUTION` (step 0.60 m >
0.50; single support 0.5 s < 0.6; 8 steps > 6)."""


def sample_gaits(n: int, seed: int, distribution: WalkDistribution = TRAINING_DISTRIBUTION
                 ) -> list[GaitParameters]:
    """Walks ``0..n-1`` of ``distribution`` for ``seed`` (``WalkDistribution.sample``: walk
    ``i`` is the same whatever ``n``)."""
    return [distribution.sample(seed, i) for i in range(n)]


def _plan_and_save(name: str, gait: GaitParameters, folder: Path) -> Path:
    """Plan ``gait`` with ADMM and save it as ``folder/<name>.npz`` (written under a temporary
    name, then renamed: a file that exists is whole)."""
    from envs.robot import planner_arguments
    from planner.admm import plan_walk
    result = plan_walk(**planner_arguments(), gait=gait)
    path, tmp = folder / f"{name}.npz", folder / f".{name}.tmp.npz"
    result.reference.save(tmp)
    tmp.replace(path)
    return path


def plan_walks(gaits: dict[str, GaitParameters], folder: str | Path, progress: bool = False,
               workers: int = 1) -> list[Path]:
    """Plan each gait with ADMM and save ``folder/<name>.npz`` atomically (existing files are
    kept: a killed run resumes). ``workers`` > 1 plans that many walks at once in worker
    processes (which die with this one); the files do not depend on it (planning is
    deterministic). Returns the paths in the order of ``gaits``."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    todo = [(name, gait) for name, gait in gaits.items() if not (folder / f"{name}.npz").exists()]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(gaits), initial=len(gaits) - len(todo), desc=f"planning {folder.name}")
    try:
        if workers == 1 or len(todo) < 2:
            for name, gait in todo:
                _plan_and_save(name, gait, folder)
                if bar is not None:
                    bar.update()
        else:
            _plan_in_pool(todo, folder, min(workers, len(todo)), bar)
    finally:
        if bar is not None:
            bar.close()
    return [folder / f"{name}.npz" for name in gaits]


def _plan_in_pool(todo: list[tuple[str, GaitParameters]], folder: Path, workers: int, bar) -> None:
    """:func:`_plan_and_save` of each walk on ``demos.generate.worker_pool`` (spawned processes
    that die with this one); the first failure is raised once the walks in flight are saved,
    and no walk is started after it."""
    from concurrent.futures import FIRST_EXCEPTION, wait

    from demos.generate import worker_pool
    pool = worker_pool(workers)
    try:
        pending = {pool.submit(_plan_and_save, name, gait, folder) for name, gait in todo}
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in done:
                future.result()
                if bar is not None:
                    bar.update()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["OUT_OF_DISTRIBUTION", "TRAINING_DISTRIBUTION", "WHOLE_DISTRIBUTION",
           "WHOLE_DISTRIBUTION_FILE", "plan_walks", "sample_gaits"]
