"""Training and evaluation walks: seeded gait samples, planned with ADMM.

:data:`TRAINING_RANGES` are the ranges of the datasets issue's default ``WalkDistribution``
(``demos/distribution.py`` on the ``datasets`` branch, copied here so that ``policies/`` does
not import that branch): the walks the expert is known to walk and what lies between them.
Evaluation walks are drawn from the same ranges with another seed (and checked disjoint from
the training gaits); :data:`OUT_OF_DISTRIBUTION` are a few walks outside them (longer steps,
faster timing), reported apart.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.gait import GaitParameters

TRAINING_RANGES: dict[str, tuple[float, float]] = {
    "n_steps": (2, 4), "step_length": (0.20, 0.50), "step_width": (0.18, 0.22),
    "step_height": (0.03, 0.07), "single_support": (0.60, 0.80),
    "double_support": (0.10, 0.30)}
"""(low, high) per ``GaitParameters`` field; integers uniform, durations on the 20 ms grid,
lengths rounded to 1 mm."""
OUT_OF_DISTRIBUTION: dict[str, GaitParameters] = {
    "ood_long_steps": GaitParameters(n_steps=3, step_length=0.60),
    "ood_fast": GaitParameters(n_steps=3, step_length=0.40, single_support=0.50,
                               double_support=0.10),
    "ood_five_steps": GaitParameters(n_steps=5, step_length=0.30),
}
"""Walks outside :data:`TRAINING_RANGES` (step 0.60 m > 0.50; single support 0.5 s < 0.6;
5 steps > 4)."""


def sample_gaits(n: int, seed: int, dt: float = 0.02) -> list[GaitParameters]:
    """``n`` gaits drawn from :data:`TRAINING_RANGES`, walk ``i`` from ``default_rng([seed, i])``."""
    out = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, 0x9A17])
        values = {}
        for name, (low, high) in TRAINING_RANGES.items():
            if name == "n_steps":
                values[name] = int(rng.integers(low, high + 1))
            elif name in ("single_support", "double_support"):
                k = rng.integers(round(low / dt), round(high / dt) + 1)
                values[name] = round(float(k * dt), 6)
            else:
                values[name] = round(float(rng.uniform(low, high)), 3)
        out.append(GaitParameters(dt=dt, **values))
    return out


def plan_walks(gaits: dict[str, GaitParameters], folder: str | Path, progress: bool = False
               ) -> list[Path]:
    """Plan each gait with ADMM and save ``folder/<name>.npz`` (existing files are kept)."""
    import sys
    from planner.admm import plan_walk
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from _hrp2 import hrp2_planner_arguments
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arguments = hrp2_planner_arguments()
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


__all__ = ["OUT_OF_DISTRIBUTION", "TRAINING_RANGES", "plan_walks", "sample_gaits"]
