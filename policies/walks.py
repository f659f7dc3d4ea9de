"""Training and evaluation walks: seeded gait samples of ``demos.WalkDistribution``, planned
with ADMM.

There is one walk sampler, :class:`demos.distribution.WalkDistribution`: datasets, the
training walks of DAgger and PPO, and held-out evaluation walks drawn with another seed all
come from it. :data:`TRAINING_DISTRIBUTION` is the straight-walk distribution of the README's
pipeline (the dataset default); :data:`OUT_OF_DISTRIBUTION` are a few walks outside it (longer
steps, faster timing, more steps), reported apart. The shipped evaluation suites, disjoint
from every sampled walk by construction, are in :mod:`policies.suites`.
"""

from __future__ import annotations

from pathlib import Path

from demos.distribution import WalkDistribution
from planner.gait import GaitParameters

TRAINING_DISTRIBUTION = WalkDistribution()
"""The walks of the README's learning pipeline: ``WalkDistribution``'s defaults (straight)."""
OUT_OF_DISTRIBUTION: dict[str, GaitParameters] = {
    "ood_long_steps": GaitParameters(n_steps=3, step_length=0.60),
    "ood_fast": GaitParameters(n_steps=3, step_length=0.40, single_support=0.50,
                               double_support=0.10),
    "ood_five_steps": GaitParameters(n_steps=5, step_length=0.30),
}
"""Walks outside :data:`TRAINING_DISTRIBUTION` (step 0.60 m > 0.50; single support 0.5 s <
0.6; 5 steps > 4)."""


def sample_gaits(n: int, seed: int, distribution: WalkDistribution = TRAINING_DISTRIBUTION
                 ) -> list[GaitParameters]:
    """Walks ``0..n-1`` of ``distribution`` for ``seed`` (``WalkDistribution.sample``: walk
    ``i`` is the same whatever ``n``)."""
    return [distribution.sample(seed, i) for i in range(n)]


def plan_walks(gaits: dict[str, GaitParameters], folder: str | Path, progress: bool = False
               ) -> list[Path]:
    """Plan each gait with ADMM and save ``folder/<name>.npz`` atomically (existing files are
    kept: a killed run resumes)."""
    from envs.robot import planner_arguments
    from planner.admm import plan_walk
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arguments = planner_arguments()
    items = list(gaits.items())
    if progress:
        from tqdm import tqdm
        items = tqdm(items, desc=f"planning {folder.name}")
    paths = []
    for name, gait in items:
        path = folder / f"{name}.npz"
        if not path.exists():
            result = plan_walk(**arguments, gait=gait)
            tmp = folder / f".{name}.tmp.npz"
            result.reference.save(tmp)
            tmp.replace(path)
        paths.append(path)
    return paths


__all__ = ["OUT_OF_DISTRIBUTION", "TRAINING_DISTRIBUTION", "plan_walks", "sample_gaits"]
