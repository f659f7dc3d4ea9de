#!/usr/bin/env python3
"""Audit walking references with Pinocchio: knees, CoM height, still soles, soft touch-downs,
rest at the end, consensus gaps, wrench cones, joint and torque limits, lift-off and touch-down
forces and torque jumps, recomputed from each file's own q, v, tau and wrenches.

    python scripts/audit.py out/walk.npz [more.npz ...] [--json out/audit.json]

Prints one JSON object per file (see planner/audit.py for each quantity and its unit).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, existing_file, output_file  # noqa: E402

KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")


def build_parser():
    p = ArgumentParser(__doc__)
    p.add_argument("references", type=existing_file, nargs="+", metavar="REFERENCE",
                   help="WalkingReference .npz files")
    p.add_argument("--json", type=output_file(".json"), default=None, metavar="FILE",
                   help="also write the reports here, keyed by file (none: print only)")
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from envs import robot
    from planner.audit import audit
    from planner.errors import ReferenceFileError
    from planner.reference import WalkingReference

    references = {}
    for path in args.references:  # every file read before any is audited
        try:
            references[str(path)] = WalkingReference.load(path, **robot.robot_identity())
        except ReferenceFileError as exc:
            parser.error(f"argument REFERENCE: {exc}")
    model = robot.load_pinocchio_model()
    reports = {}
    for name, reference in references.items():
        reports[name] = audit(model, reference, robot.SOLE_FRAMES, KNEES,
                              sole_half_size=robot.SOLE_HALF_SIZE).to_dict()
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
