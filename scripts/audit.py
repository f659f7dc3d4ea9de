#!/usr/bin/env python3
"""Audit walking references with Pinocchio: knees, CoM height, still soles, soft touch-downs,
rest at the end, consensus gaps, wrench cones, joint and torque limits, lift-off and touch-down
forces and torque jumps, recomputed from each file's own q, v, tau and wrenches.

    python scripts/audit.py out/walk.npz [more.npz ...] [--json out/audit.json]
    python scripts/audit.py out/g1_walk.npz --robot g1_legs

Each walk is audited on the robot it was planned for (``--robot``, or else the robot of
``envs.robots`` whose model the walk records). Prints one JSON object per file (see
planner/audit.py for each quantity and its unit).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, existing_file, output_file  # noqa: E402

ROBOT_NAMES = ("g1_legs", "hrp2_legs", "talos_legs")
"""``envs.robots.ROBOTS``' names (listed here so that --help needs no import; a test checks)."""


def build_parser():
    p = ArgumentParser(__doc__)
    p.add_argument("references", type=existing_file, nargs="+", metavar="REFERENCE",
                   help="WalkingReference .npz files")
    p.add_argument("--robot", choices=ROBOT_NAMES, default=None,
                   help="the robot the walks are for (default: the one whose model each walk records)")
    p.add_argument("--json", type=output_file(".json"), default=None, metavar="FILE",
                   help="also write the reports here, keyed by file (none: print only)")
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from envs.robots import ROBOTS
    from planner.audit import audit
    from planner.errors import ReferenceFileError
    from planner.reference import WalkingReference

    candidates = [ROBOTS[args.robot]] if args.robot else list(ROBOTS.values())
    references = {}
    for path in args.references:  # every file read before any is audited
        try:
            reference = WalkingReference.load(path)
        except ReferenceFileError as exc:
            parser.error(f"argument REFERENCE: {exc}")
        errors = []
        for robot in candidates:
            try:
                reference.check_robot(**robot.identity(), source=f"walking reference {path}")
                references[str(path)] = (robot, reference)
                break
            except ReferenceFileError as exc:
                errors.append(str(exc))
        else:
            parser.error(f"argument REFERENCE: {errors[0]}" if len(errors) == 1 else
                         f"argument REFERENCE: walking reference {path} was planned for none of the "
                         f"robots {', '.join(r.name for r in candidates)}")
    reports = {}
    for name, (robot, reference) in references.items():
        reports[name] = {"robot": robot.name, **audit(
            robot.pinocchio_model(), reference, robot.sole_frames, robot.knee_joints,
            sole_half_size=robot.sole_half_size).to_dict()}
        print(json.dumps({"reference": name, **reports[name]}))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_name(f".{args.json.name}.tmp")
        tmp.write_text(json.dumps(reports, indent=2))
        os.replace(tmp, args.json)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
