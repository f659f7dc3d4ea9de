#!/usr/bin/env python3
"""(Re)make the env's default walk ``envs/assets/default_walk.npz`` with the ADMM planner.

    python scripts/make_default_reference.py            # writes the shipped asset
    python scripts/make_default_reference.py --out /tmp/walk.npz --steps 4 --step-length 0.3

The default walk is :func:`planner.admm.plan_walk` of HRP-2 (``envs.robot``) with the default
:class:`planner.gait.GaitParameters` and :class:`planner.admm.PlannerSettings` (3 steps of
0.40 m). Planning is deterministic, so ``tests/test_env.py`` re-plans it and
compares it with the shipped file. ``gym.make("HRP2Walk-v0")`` only loads the file.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _hrp2 import hrp2_planner_arguments  # noqa: E402
from envs.default_reference import DEFAULT_REFERENCE  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402
from planner.reference import WalkingReference  # noqa: E402


def plan_reference(gait: GaitParameters = GaitParameters()) -> WalkingReference:
    """The ADMM plan of ``gait`` for HRP-2 (the same call as ``scripts/plan.py``)."""
    from planner.admm import PlannerSettings, plan_walk
    result = plan_walk(**hrp2_planner_arguments(), gait=gait, method="admm", settings=PlannerSettings())
    return result.reference


def main(argv=None) -> int:
    default = GaitParameters()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=DEFAULT_REFERENCE)
    p.add_argument("--steps", type=int, default=default.n_steps)
    p.add_argument("--step-length", type=float, default=default.step_length)
    p.add_argument("--single-support", type=float, default=default.single_support)
    p.add_argument("--double-support", type=float, default=default.double_support)
    args = p.parse_args(argv)
    gait = GaitParameters(n_steps=args.steps, step_length=args.step_length,
                          single_support=args.single_support, double_support=args.double_support)
    ref = plan_reference(gait)
    print(f"wrote {ref.save(args.out)}: {ref.n_knots} intervals, {ref.duration:.2f} s, "
          f"{ref.meta.get('wall_time', float('nan')):.2f} s of planning")
    return 0


if __name__ == "__main__":
    sys.exit(main())
