"""How hard a push the expert survives: single and double support, four directions.

For the default walk (or ``--reference``), a push of ``--duration`` (0.1 s) on the base starts
in the middle of the first single-support phase minus half the duration, and in the middle of
the first double-support phase between two steps; for each direction (forward +x, backward −x,
left +y, right −y, world frame: the walk goes along +x) the largest magnitude after which the
expert still walks the reference to its end is found by bisection (5 N). ``--experts id mpc
mpc-stepping`` measures the inverse-dynamics expert on the walk's fixed plan, the consensus-MPC
expert re-planning every 0.1 s (``HRP2WalkEnv(expert="mpc")``) and the same with step
adjustment (``MPCSettings.step_adjustment``) on the same pushes, in one run;
``mpc-centroidal`` is the MPC expert tracking only the re-planned CoM, momentum and wrenches
(``mpc_tracks="centroidal"``: the walk's joint motion). The expert's QP runs without its
wall-clock limit, so the table does not depend on the machine's load. Prints a Markdown table
per expert and writes JSON (``--out``).

    python scripts/bench_push.py --out out/bench_push.json
    python scripts/bench_push.py --experts id mpc mpc-stepping mpc-centroidal --out out/bench_push_mpc.json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import (ArgumentParser, existing_file, nonnegative_int, output_file,  # noqa: E402
                  positive_float)
from envs.hrp2_walk import HRP2WalkEnv  # noqa: E402
from envs.rollout import max_survived_push  # noqa: E402

DIRECTIONS = {"forward": (1, 0, 0), "backward": (-1, 0, 0), "left": (0, 1, 0), "right": (0, -1, 0)}
EXPERTS = {"id": {"expert": "id"}, "mpc": {"expert": "mpc", "mpc": {"step_adjustment": False}},
           "mpc-stepping": {"expert": "mpc", "mpc": {"step_adjustment": True}},
           "mpc-centroidal": {"expert": "mpc", "mpc": {"step_adjustment": False}, "mpc_tracks": "centroidal"}}
"""``--experts`` names and the env arguments of each."""


def phase_midpoints(reference) -> dict[str, float]:
    """Mid-times [s] of the first single-support phase and of the first double-support phase
    that lies between two steps (not the initial or final stance)."""
    both = np.asarray(reference.contacts).all(axis=1)
    t = np.asarray(reference.t)
    edges = np.flatnonzero(np.diff(both.astype(int))) + 1  # knots where the phase changes
    phases = np.split(np.arange(len(t)), edges)
    single = next(p for p in phases if not both[p[0]])
    double = next(p for p in phases[1:-1] if both[p[0]])
    return {"single support": 0.5 * (t[single[0]] + t[single[-1] + 1]),
            "double support": 0.5 * (t[double[0]] + t[double[-1] + 1])}


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--reference", type=existing_file, default=None,
                        help="reference .npz (none: the default walk)")
    parser.add_argument("--duration", type=positive_float, default=0.1, help="push duration [s]")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="reset seed (reset noise)")
    parser.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                        help="write the results as JSON here (none: print only)")
    parser.add_argument("--experts", nargs="+", choices=tuple(EXPERTS), default=["id"],
                        help="experts to push, in this order (id: the walk's fixed plan; mpc: re-planned online; "
                             "mpc-stepping: also moving the swinging foot's landing; mpc-centroidal: "
                             "tracking only the re-planned CoM, momentum and wrenches)")
    args = parser.parse_args(argv)
    results = {"duration_s": args.duration, "seed": args.seed, "experts": {}}
    for expert in dict.fromkeys(args.experts):
        # no wall-clock limit on the QP (its iteration caps only): the table does not depend
        # on the machine's load
        env = HRP2WalkEnv(reference=args.reference, expert_solver={"time_limit": 1e6}, **EXPERTS[expert])
        table = {}
        for phase, mid in phase_midpoints(env.reference).items():
            start = env.dt * round((mid - 0.5 * args.duration) / env.dt)
            row = {name: max_survived_push(env, d, start, args.duration, seed=args.seed)
                   for name, d in DIRECTIONS.items()}
            table[phase] = {"push_start_s": start, **row}
        results["experts"][expert] = {"table_N": table}
        env.close()
        print(f"expert {expert}:")
        print(f"| phase (push start) | {' | '.join(DIRECTIONS)} |")
        print(f"|---|{'---|' * len(DIRECTIONS)}")
        for phase, row in table.items():
            print(f"| {phase} ({row['push_start_s']:.2f} s) | "
                  + " | ".join(f"{row[d]:.0f} N" for d in DIRECTIONS) + " |")
    results["table_N"] = results["experts"][args.experts[0]]["table_N"]
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
