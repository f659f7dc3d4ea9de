#!/usr/bin/env python3
"""The planner's time grid: the same walks planned at dt = 0.02, 0.03 and 0.04 s, compared on
the walk's physics, the expert's success and the consensus gaps, and on the planner's cost.

    python scripts/bench_time_grid.py --out out/bench/bench_time_grid.json
    python scripts/bench_time_grid.py --dts 0.02 0.04 --episodes 5 --walks default

The walks' phases are multiples of 0.12 s, so that every grid divides them (single support
0.84 s, double support 0.24 s, the first and last double supports 0.48 s: the default walk's
timing rounded to the nearest such multiple). For each dt and walk: the ADMM plan to its
stopping test (CPU time of this process, the FDDP iterations and the whole-body nodes), the
physics bounds of ``tests/test_walk_physics.py`` recomputed from the saved ``q``, ``v`` by
``planner.audit``, the consensus gaps at the stop, and the expert's episodes in the env with
reset noise (``policies.evaluation``'s success: no fall, the end reached, the final base within
5 cm and 10°). A coarser grid is worth adopting only if all three hold on every walk.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, nonnegative_int, output_file, positive_float, positive_int  # noqa: E402

from planner.gait import GaitParameters  # noqa: E402

TIMING = dict(single_support=0.84, double_support=0.24, initial_double_support=0.48,
              final_double_support=0.48)
"""[s] phases divisible by 0.02, 0.03 and 0.04 s."""
WALKS = {
    "default": GaitParameters(**TIMING),
    "step0.8": GaitParameters(step_length=0.8, **TIMING),
    "4x0.30m": GaitParameters(n_steps=4, step_length=0.30, **TIMING),
    "turn90": GaitParameters(n_steps=6, turn=15.0, **TIMING),
}


def measure(gait: GaitParameters, episodes: int, seed: int) -> dict:
    """One walk on one grid: plan, audit, consensus gaps, expert episodes."""
    from bench_planner import _planner, score

    from envs.hrp2_walk import HRP2WalkEnv
    from policies.evaluation import load_policy, run_episode

    t0 = time.process_time()
    planner = _planner(gait)
    result = planner.plan("admm")
    cpu = time.process_time() - t0
    row = score(planner, result)
    last = result.history[-1]
    row.update(cpu_s=cpu, knots=planner.gait.n_knots,
               fddp_iterations=int(sum(h.iterations_wholebody for h in result.history)),
               wholebody_nodes=len(planner.wholebody.problem.runningModels) + 1,
               primal_gaps=list(map(float, last.primal_gaps())))
    env = HRP2WalkEnv(reference=result.reference)
    expert = load_policy("expert")
    try:
        runs = [run_episode(env, expert, seed=seed + i)[0] for i in range(episodes)]
    finally:
        env.close()
    row["expert_success"] = int(sum(r["success"] for r in runs))
    row["expert_episodes"] = episodes
    row["expert_com_rms_m_max"] = max((r["com_rms_m"] for r in runs), default=None)
    return row


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--dts", type=positive_float, nargs="+", default=[0.02, 0.03, 0.04],
                        help="time steps of the planner's grid [s]; each must divide 0.12 s")
    parser.add_argument("--walks", nargs="+", choices=sorted(WALKS), default=list(WALKS),
                        help="the walks to plan")
    parser.add_argument("--episodes", type=positive_int, default=20,
                        help="expert episodes a walk and grid (reset noise 0.01)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="first episode seed")
    parser.add_argument("--out", type=output_file(".json"), default=Path("out/bench/bench_time_grid.json"),
                        help="the JSON report")
    args = parser.parse_args(argv)
    for dt in args.dts:
        if abs(round(0.12 / dt) * dt - 0.12) > 1e-9:
            parser.error(f"argument --dts: {dt} s does not divide the walks' 0.12 s phases")
    report: dict = {"timing": TIMING, "episodes": args.episodes, "walks": {}}
    for name in args.walks:
        report["walks"][name] = {}
        for dt in args.dts:
            gait = dataclasses.replace(WALKS[name], dt=dt)
            row = measure(gait, args.episodes, args.seed)
            report["walks"][name][f"{dt:g}"] = row
            print(f"{name:8s} dt {dt:.2f} s: {row['knots']:3d} knots, {row['iterations']:2d} ADMM it., "
                  f"{row['fddp_iterations']:3d} FDDP it., CPU {row['cpu_s']:5.2f} s; gaps CoM "
                  f"{1e3 * row['com_gap_m']:.3f} mm, AM {100 * row['angular_momentum_gap']:.3f} %, wrench "
                  f"{row['wrench_gap_N']:.3f} N; bounds {'met' if row['physics_bounds_met'] else 'MISSED'}; "
                  f"expert {row['expert_success']}/{row['expert_episodes']}", flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
