"""Training and evaluation walks: seeded gait samples of ``demos.WalkDistribution``, planned
with ADMM.

There is one walk sampler, :class:`demos.distribution.WalkDistribution`: datasets, the
training walks of DAgger and PPO, and held-out evaluation walks drawn with another seed all
come from it. :data:`WHOLE_DISTRIBUTION` is the distribution of the README's pipeline
(straight, turning and sideways walks); :data:`TRAINING_DISTRIBUTION` the straight-walk
dataset default; :data:`OUT_OF_DISTRIBUTION` are a few walks outside it (longer
steps, faster timing, more steps), reported apart. The shipped evaluation suites, disjoint
from every sampled walk by construction, are in :mod:`policies.suites`.

Walks are HRP-2's by default; for another robot of ``envs.robots.ROBOTS`` the same gaits are
planned with its step width (:func:`gait_for_robot`; a distribution's default step-width
range follows it, ``WalkDistribution.for_robot``) and its ``planner_arguments()``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from demos.distribution import DEFAULT_STEP_WIDTH, WalkDistribution
from planner.gait import GaitParameters

DEFAULT_ROBOT = "hrp2_legs"
"""The robot walks are planned for when none is named (``envs.robots.HRP2_LEGS``)."""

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


def gait_for_robot(gait: GaitParameters, robot: str = DEFAULT_ROBOT) -> GaitParameters:
    """``gait`` (written for HRP-2's legs) for ``robot`` (a name of ``envs.robots.ROBOTS`` or a
    ``Robot``): its step width moved by the robot's ``step_width`` less HRP-2's 0.20 m (a walk
    at the default width walks at the robot's; one 2 cm wider stays 2 cm wider), and the
    robot's ``gait_overrides`` for the fields ``gait`` leaves at ``GaitParameters``' defaults.
    HRP-2's gaits are returned unchanged; so are Talos's (its step width is 0.20 m too)."""
    from envs.robots import get_robot
    robot = get_robot(robot)
    defaults = GaitParameters()
    changes = {name: value for name, value in robot.gait_overrides.items()
               if getattr(gait, name) == getattr(defaults, name)}
    if robot.step_width != DEFAULT_STEP_WIDTH:
        changes["step_width"] = round(gait.step_width + robot.step_width - DEFAULT_STEP_WIDTH, 10)
    return dataclasses.replace(gait, **changes) if changes else gait


def walks_robot(walks: str | Path) -> str | None:
    """The robot a walk file names (its ``meta["robot"]["name"]``, written by the planner from
    ``Robot.planner_arguments()``), or for a folder the first ``.npz``'s in name order; None
    where the file cannot be read or names none (a walk planned before robots were data). For
    messages only: whether a walk fits a robot is the env's check (``Robot.identity()``)."""
    from planner.errors import ReferenceFileError
    from planner.reference import WalkingReference
    path = Path(walks)
    if path.is_dir():
        path = next(iter(sorted(path.glob("*.npz"))), None)
        if path is None:
            return None
    try:
        meta = WalkingReference.load(path).meta
    except (OSError, ReferenceFileError):
        return None
    robot = meta.get("robot") if isinstance(meta, dict) else None
    name = robot.get("name") if isinstance(robot, dict) else None
    return name if isinstance(name, str) else None


def _plan_and_save(name: str, gait: GaitParameters, folder: Path,
                   robot: str = DEFAULT_ROBOT) -> Path:
    """Plan ``gait`` for ``robot`` with ADMM and the robot's planner settings
    (``Robot.planner_settings()``) and save it as ``folder/<name>.npz`` (written under a
    temporary name, then renamed: a file that exists is whole)."""
    from envs.robots import get_robot
    from planner.admm import plan_walk
    robot = get_robot(robot)
    result = plan_walk(**robot.planner_arguments(), gait=gait, settings=robot.planner_settings())
    path, tmp = folder / f"{name}.npz", folder / f".{name}.tmp.npz"
    result.reference.save(tmp)
    tmp.replace(path)
    return path


def plan_walks(gaits: dict[str, GaitParameters], folder: str | Path, progress: bool = False,
               workers: int = 1, robot: str = DEFAULT_ROBOT) -> list[Path]:
    """Plan each gait with ADMM for ``robot`` (a name of ``envs.robots.ROBOTS``; the gaits
    are planned as given, see :func:`gait_for_robot`) and save ``folder/<name>.npz``
    atomically (existing files are kept: a killed run resumes). ``workers`` > 1 plans that
    many walks at once in worker processes (which die with this one); the files do not depend
    on it (planning is deterministic). Returns the paths in the order of ``gaits``."""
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
                _plan_and_save(name, gait, folder, robot)
                if bar is not None:
                    bar.update()
        else:
            _plan_in_pool(todo, folder, min(workers, len(todo)), bar, robot)
    finally:
        if bar is not None:
            bar.close()
    return [folder / f"{name}.npz" for name in gaits]


def _plan_in_pool(todo: list[tuple[str, GaitParameters]], folder: Path, workers: int, bar,
                  robot: str = DEFAULT_ROBOT) -> None:
    """:func:`_plan_and_save` of each walk on ``demos.generate.worker_pool`` (spawned processes
    that die with this one); the first failure is raised once the walks in flight are saved,
    and no walk is started after it."""
    from concurrent.futures import FIRST_EXCEPTION, wait

    from demos.generate import worker_pool
    pool = worker_pool(workers)
    try:
        pending = {pool.submit(_plan_and_save, name, gait, folder, robot) for name, gait in todo}
        while pending:
            done, pending = wait(pending, return_when=FIRST_EXCEPTION)
            for future in done:
                future.result()
                if bar is not None:
                    bar.update()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


__all__ = ["OUT_OF_DISTRIBUTION", "TRAINING_DISTRIBUTION", "WHOLE_DISTRIBUTION",
           "WHOLE_DISTRIBUTION_FILE", "gait_for_robot", "plan_walks", "sample_gaits",
           "walks_robot"]
