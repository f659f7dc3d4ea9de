#!/usr/bin/env python3
"""Receding-horizon consensus (``planner.mpc``): cycle time against a whole-body-only MPC on the
same horizon, and the consensus kept from cycle to cycle with shifted and with zeroed duals.

    python scripts/bench_mpc.py --out out/bench/bench_mpc.json --figure docs/mpc_consensus.png

The default walk is planned (ADMM to its stopping test), its horizons are built
(``ConsensusMPC.prepare``, timed apart), then the walk is re-planned every period in a closed
loop in the planner's own model: each cycle starts from the state its predecessor planned one
period later, with a base-velocity jump (``--push``, m/s, world) at ``--push-time``. The
cycles of the consensus MPC (K ADMM iterations, each one IPOPT solve and capped FDDP) and of a
whole-body-only MPC (``ConsensusMPC.wholebody_only_cycle``: 1 FDDP iteration a cycle from its
shifted solution, tracking the offline plan, as sobec's MPC) alternate in one process, so the
two are measured on the same machine state. Times are this process's CPU time of one core.
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, finite_float, nonnegative_float, output_file, positive_int  # noqa: E402

import numpy as np  # noqa: E402


def _percentile(values, q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def closed_loop(mpc, push: np.ndarray, push_time: float, peer: bool) -> dict:
    """One closed loop over the walk (see the module docstring); returns per-cycle rows."""
    import pinocchio as pin

    reference = mpc.plan.reference
    mpc.reset()
    q, v = reference.q[0].copy(), reference.v[0].copy()
    qp, vp = q.copy(), v.copy()
    rows = {"time": [], "cpu_ms": [], "wall_ms": [], "peer_cpu_ms": [], "com": [], "wrench": [],
            "angular_momentum": [], "executed_com": [], "executed_wrench": [], "knots": [],
            "iterations_centroidal": [], "iterations_wholebody": []}
    pushed = False
    for start in mpc.window_starts():
        t = float(reference.t[start])
        if not pushed and t >= push_time and np.any(push):
            pushed = True
            for state in ((q, v), (qp, vp)):
                rotation = pin.Quaternion(state[0][6], state[0][3], state[0][4], state[0][5]).toRotationMatrix()
                state[1][:3] += rotation.T @ push
        cycle = mpc.cycle(q, v, t)
        if peer:
            import time
            began = time.process_time()
            solution = mpc.wholebody_only_cycle(qp, vp, t)
            rows["peer_cpu_ms"].append(1e3 * (time.process_time() - began))
            if mpc.period_knots < len(solution.q) - 1:
                qp, vp = solution.q[mpc.period_knots].copy(), solution.v[mpc.period_knots].copy()
        period = min(mpc.period_knots, cycle.n_knots)
        difference = cycle.centroidal.consensus - cycle.wholebody.consensus
        rows["time"].append(t)
        rows["cpu_ms"].append(1e3 * cycle.cpu_time)
        rows["wall_ms"].append(1e3 * cycle.wall_time)
        rows["com"].append(float(cycle.primal_gaps[-1, 0]))
        rows["angular_momentum"].append(float(cycle.primal_gaps[-1, 2]))
        rows["wrench"].append(float(cycle.primal_gaps[-1, 3]))
        rows["executed_com"].append(float(np.linalg.norm(difference.com[:period + 1], axis=1).max()))
        rows["executed_wrench"].append(float(np.abs(difference.wrenches[:period]).max()))
        rows["knots"].append(cycle.n_knots)
        rows["iterations_centroidal"].append(int(sum(cycle.iterations_centroidal)))
        rows["iterations_wholebody"].append(int(sum(cycle.iterations_wholebody)))
        if period < cycle.n_knots:
            q, v = cycle.q[period].copy(), cycle.v[period].copy()
    return rows


def summary(rows: dict) -> dict:
    out = {"cycles": len(rows["time"]),
           "cpu_ms_median": statistics.median(rows["cpu_ms"]), "cpu_ms_p99": _percentile(rows["cpu_ms"], 99),
           "cpu_ms_max": max(rows["cpu_ms"]),
           "com_gap_max_m": max(rows["com"]), "com_gap_median_m": statistics.median(rows["com"]),
           "wrench_gap_max_n": max(rows["wrench"]), "wrench_gap_median_n": statistics.median(rows["wrench"]),
           "angular_momentum_gap_max": max(rows["angular_momentum"]),
           "executed_com_gap_max_m": max(rows["executed_com"]),
           "executed_wrench_gap_max_n": max(rows["executed_wrench"])}
    if rows["peer_cpu_ms"]:
        out.update(peer_cpu_ms_median=statistics.median(rows["peer_cpu_ms"]),
                   peer_cpu_ms_p99=_percentile(rows["peer_cpu_ms"], 99),
                   ratio_to_peer_median=statistics.median(rows["cpu_ms"]) / statistics.median(rows["peer_cpu_ms"]))
    return out


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--horizon", type=nonnegative_float, default=0.0,
                        help="horizon [s]; 0: 1.5 step periods (MPCSettings.horizon)")
    parser.add_argument("--period", type=finite_float, default=0.1, help="time between re-plans [s]")
    parser.add_argument("--admm-iterations", type=positive_int, default=1, help="ADMM iterations a cycle")
    parser.add_argument("--push", type=finite_float, nargs=3, default=[0.0, 0.3, 0.0], metavar=("VX", "VY", "VZ"),
                        help="base-velocity jump of the push [m/s, world]; 0 0 0: none")
    parser.add_argument("--push-time", type=nonnegative_float, default=1.2, help="walk time of the push [s]")
    parser.add_argument("--out", type=output_file(".json"), default=Path("out/bench/bench_mpc.json"),
                        help="JSON report")
    parser.add_argument("--figure", type=output_file(".png"), default=None,
                        help="figure of the consensus per cycle, shifted against zeroed duals (PNG)")
    args = parser.parse_args(argv)

    from scripts._hrp2 import hrp2_planner_arguments

    from planner.admm import ConsensusPlanner
    from planner.mpc import ConsensusMPC, MPCSettings

    planner = ConsensusPlanner(**hrp2_planner_arguments())
    plan = planner.plan("admm")
    settings = MPCSettings(horizon=args.horizon or None, period=args.period, admm_iterations=args.admm_iterations)
    mpc = ConsensusMPC(planner, plan, settings)
    build_s = mpc.prepare()
    push = np.asarray(args.push, dtype=float)
    report = {"walk": "default", "horizon_knots": mpc.horizon_knots, "period_knots": mpc.period_knots,
              "admm_iterations": settings.admm_iterations, "wholebody_iterations": settings.wholebody_iterations,
              "build_s": build_s, "windows": len(mpc.window_starts()), "push_m_s": push.tolist(),
              "push_time_s": args.push_time,
              "offline_iteration10": {"com": plan.history[9].com, "wrench": plan.history[9].wrench,
                                      "angular_momentum": plan.history[9].angular_momentum}}
    loops = {}
    for name, shift, peer in (("nominal, shifted duals", True, True), ("nominal, zeroed duals", False, False),
                              ("pushed, shifted duals", True, True)):
        mpc.settings = MPCSettings(horizon=settings.horizon, period=settings.period,
                                   admm_iterations=settings.admm_iterations, shift_duals=shift)
        rows = closed_loop(mpc, push if name.startswith("pushed") else np.zeros(3), args.push_time, peer)
        loops[name] = rows
        report[name] = {"summary": summary(rows), "cycles": rows}
        s = report[name]["summary"]
        line = (f"{name:24s} {s['cycles']} cycles: CPU median {s['cpu_ms_median']:.1f} ms, p99 {s['cpu_ms_p99']:.1f} ms; "
                f"gaps over the horizon CoM <= {1e3 * s['com_gap_max_m']:.3f} mm, wrench <= {s['wrench_gap_max_n']:.2f} N; "
                f"executed CoM <= {1e3 * s['executed_com_gap_max_m']:.3f} mm")
        if "peer_cpu_ms_median" in s:
            line += f"; whole-body-only MPC {s['peer_cpu_ms_median']:.1f} ms ({s['ratio_to_peer_median']:.2f}x)"
        print(line)
    print(f"horizon {mpc.horizon_knots} knots, a re-plan every {mpc.period_knots} knots; "
          f"{report['windows']} horizons built in {build_s:.1f} s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}")
    if args.figure is not None:
        from planner.plots import mpc_consensus_figure
        mpc_consensus_figure({name: loops[name] for name in ("nominal, shifted duals", "nominal, zeroed duals")},
                             report["offline_iteration10"], args.figure)
        print(f"wrote {args.figure}")
    return report


if __name__ == "__main__":
    main()
