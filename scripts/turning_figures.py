#!/usr/bin/env python3
"""The README's pictures of the turning and sideways walks: their footsteps, and Fig. 3 of the 90-degree turn.

    python scripts/turning_figures.py --out docs

writes ``footsteps.png`` (the four turning and sideways walks of ``tests/test_walk_physics.py``:
footsteps as oriented sole rectangles numbered by step, the swing paths dotted, heading ticks
along each swing; geometry only, no planning) and ``fig3_turn90.png`` (the ADMM plan of the
90-degree turn in 6 steps: CoM in the XY plane, both models, iterations 1-3, over the footsteps;
~20 s of planning).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, output_dir  # noqa: E402


def main(argv=None) -> int:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--out", type=output_dir, default=Path("docs"), metavar="FOLDER",
                        help="folder for footsteps.png and fig3_turn90.png")
    parser.add_argument("--no-plan", action="store_true",
                        help="footsteps only (no Fig. 3, no planning)")
    args = parser.parse_args(argv)
    from _hrp2 import hrp2_planner_arguments
    from envs import robot
    from planner.admm import ConsensusPlanner
    from planner.plots import com_xy_figure, footsteps_figure
    from tests.test_walk_physics import TURNING_WALKS
    gaits = {}
    for name, params in TURNING_WALKS.items():
        planner = ConsensusPlanner(**hrp2_planner_arguments(), gait=params)  # the gait as planned
        gaits[f"{name}\n(step_width {params.step_width} m)"] = planner.gait
        if name == "turn90" and not args.no_plan:
            result = planner.plan("admm")
            print(f"wrote {com_xy_figure(result, args.out / 'fig3_turn90.png', sole_half_size=robot.SOLE_HALF_SIZE)}")
    print(f"wrote {footsteps_figure(gaits, args.out / 'footsteps.png', robot.SOLE_HALF_SIZE)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
