#!/usr/bin/env python3
"""Audit walking references with Pinocchio: knees, CoM height, still soles, soft touch-downs,
rest at the end, consensus gaps, wrench cones, joint and torque limits, lift-off and touch-down
forces and torque jumps, recomputed from each file's own q, v, tau and wrenches.

    python scripts/audit.py out/walk.npz [more.npz ...] [--json out/audit.json]

Prints one JSON object per file (see planner/audit.py for each quantity and its unit).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs import robot  # noqa: E402
from planner.audit import audit  # noqa: E402
from planner.errors import ReferenceFileError  # noqa: E402
from planner.reference import WalkingReference  # noqa: E402

KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("references", type=Path, nargs="+", help="WalkingReference .npz files")
    p.add_argument("--json", type=Path, default=None, help="also write the reports here")
    args = p.parse_args(argv)
    model = robot.load_pinocchio_model()
    reports = {}
    for path in args.references:
        try:
            reference = WalkingReference.load(path, robot_sha256=robot.robot_sha256())
        except ReferenceFileError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        reports[str(path)] = audit(model, reference, robot.SOLE_FRAMES, KNEES,
                                   sole_half_size=robot.SOLE_HALF_SIZE).to_dict()
        print(json.dumps({"reference": str(path), **reports[str(path)]}))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(reports, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
