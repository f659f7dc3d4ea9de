#!/usr/bin/env python3
"""Plan a walk of a robot (by default the HRP-2 legs) with the ADMM consensus planner (or a baseline).

    python scripts/plan.py --steps 3 --step-length 0.4 --out out/walk.npz --plots out/figures
    python scripts/plan.py --robot g1_legs --out out/g1_walk.npz             # Unitree G1's legs
    python scripts/plan.py --steps 6 --turn 15 --out out/turn90.npz          # 90 deg to the left
    python scripts/plan.py --steps 4 --lateral 0.05 --out out/sideways.npz   # 0.2 m to the left

Prints one line per iteration (residuals and times; none with --quiet), writes the
WalkingReference (only once the plan has succeeded), prints its audit (recomputed with
Pinocchio from the saved file) and, with --plots, writes the paper's Figs. 2-4 (with --compare,
also the other methods' residuals beside this one's). A bad argument or gait stops the script
before any planning, with one line naming the flag.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (EXIT_BAD_ARGUMENT, EXIT_INTERRUPTED, ArgumentParser, fail,  # noqa: E402
                  finite_float, nonnegative_float, output_dir, output_file, positive_float,
                  positive_int)
from planner.admm import METHODS, ADMMSettings, ConsensusPlanner  # noqa: E402
from planner.errors import PlanningError  # noqa: E402
from planner.gait import GaitParameters, validate  # noqa: E402

from envs.robots import HRP2_LEGS, ROBOTS  # noqa: E402

DEFAULT = GaitParameters()
SCRIPT = "plan.py"
GAIT_FLAGS = {"n_steps": "--steps", "step_length": "--step-length", "step_width": "--step-width",
              "step_height": "--step-height", "single_support": "--single-support",
              "double_support": "--double-support", "dt": "--dt", "turn": "--turn",
              "lateral": "--lateral"}
"""The GaitParameters field each gait flag sets (the gait's errors name fields)."""


def name_flags(message: str, flags: dict[str, str]) -> str:
    """``message`` (a ``GaitParameters`` error) with each field that a flag sets named by that
    flag: ``gait parameter 'step_length' = ...`` -> ``--step-length = ...``; a bare field name
    with an underscore (``n_steps``) too. Fields with no flag keep their names."""
    for field, flag in flags.items():
        message = message.replace(f"gait parameter {field!r}", flag)
        if "_" in field:
            message = re.sub(rf"\b{field}\b", flag, message)
    return message


def writable(parser: argparse.ArgumentParser, flag: str, path: Path) -> None:
    """``parser.error`` unless ``path`` could be written: its nearest existing folder must be
    writable (nothing is created here)."""
    for parent in (path, *path.parents):
        if parent.exists():
            if parent.is_dir() and not os.access(parent, os.W_OK | os.X_OK):
                parser.error(f"argument {flag}: cannot write {path}: {parent} is not writable")
            return


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(__doc__)
    p.add_argument("--steps", type=positive_int, default=DEFAULT.n_steps, help="number of steps")
    p.add_argument("--step-length", type=nonnegative_float, default=DEFAULT.step_length,
                   metavar="M", help="swing-foot displacement of a full step [m] (first and last "
                                     "are halves)")
    p.add_argument("--robot", choices=sorted(ROBOTS), default=HRP2_LEGS.name,
                   help="the robot (envs.robots); its gait defaults, e.g. --step-width, follow it")
    p.add_argument("--step-width", type=positive_float, default=None, metavar="M",
                   help="lateral spacing of the soles [m] (default: the robot's, 0.20 for the HRP-2 legs)")
    p.add_argument("--step-height", type=positive_float, default=DEFAULT.step_height, metavar="M",
                   help="swing-foot apex above the floor [m]")
    p.add_argument("--single-support", type=positive_float, default=DEFAULT.single_support,
                   metavar="S", help="single-support duration [s], a whole number of --dt")
    p.add_argument("--double-support", type=positive_float, default=DEFAULT.double_support,
                   metavar="S", help="double-support duration between steps [s], a whole number "
                                     "of --dt")
    p.add_argument("--dt", type=positive_float, default=DEFAULT.dt, metavar="S",
                   help="time step of the plan's knots [s]")
    p.add_argument("--turn", type=finite_float, default=DEFAULT.turn, metavar="DEG",
                   help="heading change per step [deg], positive to the left: the walk ends facing "
                        "steps x DEG")
    p.add_argument("--lateral", type=finite_float, default=DEFAULT.lateral, metavar="M",
                   help="sideways displacement per step [m], positive to the left: the walk ends "
                        "steps x M to the side")
    p.add_argument("--max-admm-iterations", type=positive_int, metavar="N",
                   default=ADMMSettings().max_iterations,
                   help="most ADMM (or feedback) iterations; ADMM stops earlier at its stopping test")
    p.add_argument("--method", choices=METHODS, default="admm",
                   help="admm: Algorithm 1; hierarchical: a standalone centroidal plan holding the CoM "
                        "height, tracked once with strong weights; feedback: alternate without a dual, "
                        "strong tracking; first_iteration: ADMM's iteration 1 alone")
    p.add_argument("--dual-init", choices=("residual", "zero"), default="residual",
                   help="initial dual: Algorithm 1 line 3, or zero (the section IV-D variant)")
    p.add_argument("--out", type=output_file(".npz"), default=Path("out/walk.npz"),
                   help="the reference file to write (.npz)")
    p.add_argument("--plots", type=output_dir, default=None, metavar="FOLDER",
                   help="folder for the PNG figures (none: no figures)")
    others = ", ".join(m for m in METHODS if m != "admm")
    p.add_argument("--compare", action="store_true",
                   help=f"also plan the walk with every other method (of {', '.join(METHODS)}; "
                        f"with the default --method admm: {others}) and plot their residuals "
                        f"beside this one's; needs --plots")
    p.add_argument("--quiet", action="store_true",
                   help="print only the final lines: what was written and the audit")
    return p


def parse_args(argv=None) -> argparse.Namespace:
    """The arguments, every one checked (a bad one: one line naming it, exit status 2)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.compare and args.plots is None:
        parser.error("argument --compare: needs --plots FOLDER (the comparison is a figure)")
    writable(parser, "--out", args.out)
    if args.plots is not None:
        writable(parser, "--plots", args.plots)
    return args


def gait_from_args(args: argparse.Namespace) -> GaitParameters:
    """The gait the flags ask for, on the robot's defaults (its step width unless given)."""
    robot = ROBOTS[args.robot]
    return robot.gait(n_steps=args.steps, step_length=args.step_length,
                      step_width=args.step_width if args.step_width is not None else robot.step_width,
                      step_height=args.step_height, single_support=args.single_support,
                      double_support=args.double_support, dt=args.dt, turn=args.turn,
                      lateral=args.lateral)


def print_iteration(record) -> None:
    print(f"[{record.iteration:2d}] primal {record.primal:.3e}  dual {record.dual:.3e}  "
          f"CoM {1e3 * record.com:7.3f} mm  lin.mom {record.linear_momentum:.2e}  "
          f"AM {record.angular_momentum:.2e}  force {record.force:.2e} N  "
          f"t_c {1e3 * record.time_centroidal:6.1f} ms ({record.iterations_centroidal} it)  "
          f"t_wb {1e3 * record.time_wholebody:6.1f} ms ({record.iterations_wholebody} it)", flush=True)


def main(argv=None) -> int:
    args = parse_args(argv)
    say = (lambda *a, **k: None) if args.quiet else print
    callback = None if args.quiet else print_iteration
    robot = ROBOTS[args.robot]
    gait = gait_from_args(args)
    written: list[Path] = []
    try:
        # the gait, then its fit to the robot (leg reach, sole clearance), before any solve
        validate(gait)
        admm = {"dual_initialization": args.dual_init}
        if args.max_admm_iterations is not None:
            admm["max_iterations"] = args.max_admm_iterations
        settings = robot.planner_settings(admm=admm)  # the robot's own, then the flags
        arguments = robot.planner_arguments()
        planner = ConsensusPlanner(**arguments, gait=gait, settings=settings)
    except ValueError as exc:
        return fail(SCRIPT, name_flags(str(exc), GAIT_FLAGS), EXIT_BAD_ARGUMENT)
    try:
        say(f"planning {args.steps} steps of {args.step_length} m (turn {args.turn} deg, lateral "
            f"{args.lateral} m a step) of the {robot.title} with {args.method}", flush=True)
        result = planner.plan(args.method, callback=callback)
        baselines = {}
        if args.compare:
            for method in METHODS:
                if method != args.method:
                    say(f"baseline: {method}", flush=True)
                    baselines[method] = planner.plan(method, callback=callback)
        path = result.reference.save(args.out)
        written.append(path)
        print(f"wrote {path} ({result.wall_time:.2f} s of planning; "
              f"{result.reference.meta['stop_reason']})")
        from planner.audit import audit
        report = audit(arguments["model"], result.reference, robot.sole_frames,
                       robot.knee_joints, sole_half_size=robot.sole_half_size)
        print(f"audit (Pinocchio, from the saved q, v): knees >= {report.min_knee_flexion:.2f} rad, "
              f"CoM height within {100 * report.com_height_peak_to_peak:.1f} cm, stance soles "
              f"still to {1e3 * report.stance_sole_drift:.2f} mm, touch-down speed "
              f"{report.touchdown_speed:.3f} m/s, final rest {report.final_rest:.1e}, CoM gap "
              f"{1e3 * report.com_gap:.2f} mm")
        if args.plots is not None:
            from planner.plots import comparison_figure, write_figures
            figures = write_figures(result, args.plots)
            if baselines:
                figures.append(comparison_figure({args.method: result, **baselines},
                                                 args.plots / "methods_comparison.png"))
            for figure in figures:
                written.append(figure)
                print(f"wrote {figure}")
    except ValueError as exc:
        return fail(SCRIPT, str(exc))
    except PlanningError as exc:
        return fail(SCRIPT, f"planning failed, nothing written: {exc}")
    except KeyboardInterrupt:
        kept = ", ".join(str(p) for p in written) if written else "nothing written"
        return fail(SCRIPT, f"interrupted; {kept}", EXIT_INTERRUPTED)
    return 0


if __name__ == "__main__":
    sys.exit(main())
