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

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (EXIT_BAD_ARGUMENT, EXIT_FAILED, ArgumentParser, fail,  # noqa: E402
                  nonnegative_float, output_file, positive_float, positive_int)
from envs.default_reference import DEFAULT_REFERENCE  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402
from planner.reference import WalkingReference  # noqa: E402


def plan_reference(gait: GaitParameters = GaitParameters()) -> WalkingReference:
    """The ADMM plan of ``gait`` for HRP-2 (the same call as ``scripts/plan.py``)."""
    from _hrp2 import hrp2_planner_arguments
    from planner.admm import PlannerSettings, plan_walk
    result = plan_walk(**hrp2_planner_arguments(), gait=gait, method="admm", settings=PlannerSettings())
    return result.reference


GAIT_FLAGS = {"n_steps": "--steps", "step_length": "--step-length",
              "single_support": "--single-support", "double_support": "--double-support"}
"""The GaitParameters field each gait flag sets (the gait's errors name fields)."""


def build_parser():
    default = GaitParameters()
    p = ArgumentParser(__doc__)
    p.add_argument("--out", type=output_file(".npz"), default=DEFAULT_REFERENCE,
                   help="the reference file to write (.npz)")
    p.add_argument("--steps", type=positive_int, default=default.n_steps, help="number of steps")
    p.add_argument("--step-length", type=nonnegative_float, default=default.step_length,
                   metavar="M", help="swing-foot displacement of a full step [m]")
    p.add_argument("--single-support", type=positive_float, default=default.single_support,
                   metavar="S", help="single-support duration [s]")
    p.add_argument("--double-support", type=positive_float, default=default.double_support,
                   metavar="S", help="double-support duration between steps [s]")
    return p


def main(argv=None) -> int:
    from plan import name_flags  # the gait's errors named by flag, as scripts/plan.py does
    from planner.errors import PlanningError
    from planner.gait import validate
    args = build_parser().parse_args(argv)
    gait = GaitParameters(n_steps=args.steps, step_length=args.step_length,
                          single_support=args.single_support, double_support=args.double_support)
    try:
        validate(gait)  # before any solve (the robot's reach is checked as the planner is built)
        ref = plan_reference(gait)
    except ValueError as exc:
        return fail("make_default_reference.py", name_flags(str(exc), GAIT_FLAGS),
                    EXIT_BAD_ARGUMENT)
    except PlanningError as exc:
        return fail("make_default_reference.py", f"planning failed, nothing written: {exc}",
                    EXIT_FAILED)
    print(f"wrote {ref.save(args.out)}: {ref.n_knots} intervals, {ref.duration:.2f} s, "
          f"{ref.meta.get('wall_time', float('nan')):.2f} s of planning")
    return 0


if __name__ == "__main__":
    sys.exit(main())
