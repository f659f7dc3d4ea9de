#!/usr/bin/env python3
"""Plan a walk of the HRP-2 legs with the ADMM consensus planner (or a baseline).

    python scripts/plan.py --steps 3 --step-length 0.4 --out out/walk.npz --plots out/figures
    python scripts/plan.py --steps 6 --turn 15 --out out/turn90.npz          # 90 deg to the left
    python scripts/plan.py --steps 4 --lateral 0.05 --out out/sideways.npz   # 0.2 m to the left

Prints one line per iteration (residuals and times), writes the WalkingReference (only once the
plan has succeeded) and, with --plots, the paper's Figs. 2-4.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _hrp2 import hrp2_planner_arguments  # noqa: E402
from planner.admm import METHODS, ADMMSettings, PlannerSettings, plan_walk  # noqa: E402
from planner.errors import PlanningError  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402
from planner.plots import write_figures  # noqa: E402

DEFAULT = GaitParameters()


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=DEFAULT.n_steps, help="number of steps")
    p.add_argument("--step-length", type=float, default=DEFAULT.step_length,
                   help="swing-foot displacement of a full step [m] (first and last are halves)")
    p.add_argument("--step-width", type=float, default=DEFAULT.step_width, help="sole spacing [m]")
    p.add_argument("--step-height", type=float, default=DEFAULT.step_height, help="swing apex [m]")
    p.add_argument("--single-support", type=float, default=DEFAULT.single_support, help="[s]")
    p.add_argument("--double-support", type=float, default=DEFAULT.double_support, help="[s]")
    p.add_argument("--dt", type=float, default=DEFAULT.dt, help="time step [s]")
    p.add_argument("--turn", type=float, default=DEFAULT.turn, metavar="DEG",
                   help="heading change per step [deg], positive to the left: the walk ends facing "
                        "steps x DEG")
    p.add_argument("--lateral", type=float, default=DEFAULT.lateral, metavar="M",
                   help="sideways displacement per step [m], positive to the left: the walk ends "
                        "steps x M to the side")
    p.add_argument("--max-iters", type=int, default=ADMMSettings().max_iterations,
                   help="most ADMM (or feedback) iterations; ADMM stops earlier at its stopping test (default: %(default)s)")
    p.add_argument("--method", choices=METHODS, default="admm",
                   help="admm: Algorithm 1; hierarchical: a standalone centroidal plan holding the CoM "
                        "height, tracked once with strong weights; feedback: alternate without a dual, "
                        "strong tracking; first_iteration: ADMM's iteration 1 alone")
    p.add_argument("--dual-init", choices=("residual", "zero"), default="residual",
                   help="initial dual: Algorithm 1 line 3, or zero (the section IV-D variant)")
    p.add_argument("--out", type=Path, default=Path("out/walk.npz"), help="reference file (.npz)")
    p.add_argument("--plots", type=Path, default=None, help="folder for the PNG figures")
    p.add_argument("--compare", action="store_true",
                   help="also run the two baselines and plot the comparison (with --plots)")
    return p.parse_args(argv)


def print_iteration(record) -> None:
    print(f"[{record.iteration:2d}] primal {record.primal:.3e}  dual {record.dual:.3e}  "
          f"CoM {1e3 * record.com:7.3f} mm  lin.mom {record.linear_momentum:.2e}  "
          f"AM {record.angular_momentum:.2e}  force {record.force:.2e} N  "
          f"t_c {1e3 * record.time_centroidal:6.1f} ms ({record.iterations_centroidal} it)  "
          f"t_wb {1e3 * record.time_wholebody:6.1f} ms ({record.iterations_wholebody} it)", flush=True)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        gait = GaitParameters(n_steps=args.steps, step_length=args.step_length, step_width=args.step_width,
                              step_height=args.step_height, single_support=args.single_support,
                              double_support=args.double_support, dt=args.dt, turn=args.turn,
                              lateral=args.lateral)
        settings = PlannerSettings(admm=ADMMSettings(max_iterations=args.max_iters,
                                                     dual_initialization=args.dual_init))
        kwargs = dict(hrp2_planner_arguments(), gait=gait, settings=settings)
        print(f"planning {args.steps} steps of {args.step_length} m (turn {args.turn} deg, lateral "
              f"{args.lateral} m a step) with {args.method}", flush=True)
        result = plan_walk(method=args.method, callback=print_iteration, **kwargs)
        baselines = {}
        if args.compare:
            for method in METHODS:
                if method != args.method:
                    print(f"baseline: {method}", flush=True)
                    baselines[method] = plan_walk(method=method, callback=print_iteration, **kwargs)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except PlanningError as exc:
        print(f"planning failed: {exc}", file=sys.stderr)
        return 1
    path = result.reference.save(args.out)
    print(f"wrote {path} ({result.wall_time:.2f} s of planning; {result.reference.meta['stop_reason']})")
    from envs import robot
    from planner.audit import audit
    report = audit(kwargs["model"], result.reference, robot.SOLE_FRAMES, ("RLEG_JOINT3", "LLEG_JOINT3"),
                   sole_half_size=robot.SOLE_HALF_SIZE)
    print(f"audit (Pinocchio, from the saved q, v): knees >= {report.min_knee_flexion:.2f} rad, CoM height "
          f"within {100 * report.com_height_peak_to_peak:.1f} cm, stance soles still to "
          f"{1e3 * report.stance_sole_drift:.2f} mm, touch-down speed {report.touchdown_speed:.3f} m/s, "
          f"final rest {report.final_rest:.1e}, CoM gap {1e3 * report.com_gap:.2f} mm")
    if args.plots is not None:
        for figure in write_figures(result, args.plots, baselines or None):
            print(f"wrote {figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
