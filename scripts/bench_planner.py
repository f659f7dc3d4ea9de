#!/usr/bin/env python3
"""Benchmark the planner on the default walk; prints and writes JSON.

    python scripts/bench_planner.py --out out/bench_planner.json [--repeats 5] [--quick]

Measured in one run, on this process's core:
- one centroidal solve (CasADi + IPOPT), cold and warm-started, with its knot count;
- one whole-body solve (Crocoddyl FDDP), cold and warm-started;
- the same whole-body problem built on example-robot-data's talos_legs for the two steps of
  Crocoddyl's own bipedal example, next to Crocoddyl's SimpleBipedGaitProblem (the peer);
- the full ADMM plan: total wall time, per-iteration split, residual after 3 and 10 iterations,
  the section IV-D dual initialisation, and (unless --quick) ADMM against the two baselines on
  the default walk and two others.
Times are wall-clock medians over --repeats runs; the machines here are shared, so compare
figures of the same run only.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _hrp2 import hrp2_planner_arguments  # noqa: E402
from planner.admm import METHODS, ADMMSettings, ConsensusPlanner, PlannerSettings  # noqa: E402
from planner.errors import PlanningError  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402


def _planner(gait: GaitParameters = GaitParameters(), settings: PlannerSettings = PlannerSettings()):
    return ConsensusPlanner(**hrp2_planner_arguments(), gait=gait, settings=settings)


def _median_ms(values) -> float:
    return 1e3 * statistics.median(values)


def bench_subproblems(repeats: int) -> dict:
    """Cold solves of each subproblem, and warm solves as the ADMM loop makes them.

    Warm: iterations 2-10 of an ADMM plan, where each subproblem starts from its previous
    solution (primal and, for IPOPT, dual) toward the new ADMM target; the median is reported.
    """
    t0 = time.perf_counter()
    planner = _planner()
    build = time.perf_counter() - t0
    centroidal, wholebody = planner.centroidal, planner.wholebody
    out = {"knots": planner.gait.n_knots, "build_both_ms": 1e3 * build}
    cold_initial, cold_c, cold_l, warm_c, warm_l = [], [], [], [], []
    it = {}
    for _ in range(repeats):
        centroidal.reset()
        initial = centroidal.solve_initial()          # cold, feasibility-proxy costs
        cold_initial.append(initial.solve_time)
        centroidal.reset()
        cold = centroidal.solve(initial.consensus)    # cold ALM solve
        cold_c.append(cold.solve_time)
        wholebody.reset()
        cold_wb = wholebody.solve(initial.consensus)  # cold whole-body solve tracking it
        cold_l.append(cold_wb.solve_time)
        it.update(centroidal_initial_iterations=initial.iterations, centroidal_cold_iterations=cold.iterations,
                  wholebody_cold_iterations=cold_wb.iterations)
        history = planner.plan("admm").history[1:]
        warm_c += [h.time_centroidal for h in history]
        warm_l += [h.time_wholebody for h in history]
        it.update(centroidal_warm_iterations_median=statistics.median(h.iterations_centroidal for h in history),
                  wholebody_warm_iterations_median=statistics.median(h.iterations_wholebody for h in history))
    out.update(centroidal_initial_cold_ms=_median_ms(cold_initial), centroidal_cold_ms=_median_ms(cold_c),
               centroidal_warm_ms=_median_ms(warm_c), wholebody_cold_ms=_median_ms(cold_l),
               wholebody_warm_ms=_median_ms(warm_l), **it)
    return out


def bench_talos() -> dict:
    from _bench_wholebody import bench_talos_legs

    out = bench_talos_legs()
    if out.get("crocoddyl_cold_ms") and out.get("ours_cold_ms"):
        out["cold_ratio_ours_over_crocoddyl"] = out["ours_cold_ms"] / out["crocoddyl_cold_ms"]
        out["iteration_ratio_ours_over_crocoddyl"] = out["ours_cold_iterations"] / out["crocoddyl_cold_iterations"]
    return out


def _plan_summary(result) -> dict:
    history = result.history
    total_c = sum(h.time_centroidal for h in history)
    total_l = sum(h.time_wholebody for h in history)
    return {
        "wall_s": result.wall_time,
        "iterations": len(history),
        "centroidal_s": total_c,
        "wholebody_s": total_l,
        "other_s": result.wall_time - total_c - total_l,
        "primal": [h.primal for h in history],
        "primal_after_3": history[2].primal if len(history) >= 3 else None,
        "primal_final": history[-1].primal,
        "com_max_m_final": history[-1].com,
        "linear_momentum_max_final": history[-1].linear_momentum,
        "angular_momentum_max_final": history[-1].angular_momentum,
        "force_max_final": history[-1].force,
        "per_iteration": [{"iteration": h.iteration, "centroidal_ms": 1e3 * h.time_centroidal,
                           "wholebody_ms": 1e3 * h.time_wholebody,
                           "centroidal_iterations": h.iterations_centroidal,
                           "wholebody_iterations": h.iterations_wholebody} for h in history],
    }


def bench_admm(quick: bool) -> dict:
    t0 = time.perf_counter()
    planner = _planner()
    out: dict = {"build_s": time.perf_counter() - t0}
    ten = planner.plan("admm", max_iterations=10)
    out["admm_10_iterations"] = _plan_summary(ten)
    hierarchical = planner.plan("hierarchical")
    out["hierarchical"] = _plan_summary(hierarchical)
    out["ratio_admm10_over_hierarchical"] = ten.wall_time / hierarchical.wall_time
    result = planner.plan("admm")
    out["admm"] = _plan_summary(result)
    out["admm"]["stop_reason"] = result.reference.meta["stop_reason"]
    out["ratio_admm_over_hierarchical"] = result.wall_time / hierarchical.wall_time
    momentum = result.reference.momentum
    out["admm"]["linear_momentum_scale"] = float(abs(momentum[:, :3]).max())
    out["admm"]["angular_momentum_scale"] = float(abs(momentum[:, 3:]).max())
    zero = _planner(settings=PlannerSettings(admm=ADMMSettings(dual_initialization="zero"))).plan("admm")
    out["admm_dual_init_zero"] = _plan_summary(zero)
    walks = {"default": GaitParameters()}
    if not quick:
        walks["step0.8"] = GaitParameters(step_length=0.8)
        walks["4x0.30m"] = GaitParameters(n_steps=4, step_length=0.30)
        walks["3x0.50m-fast"] = GaitParameters(step_length=0.50, single_support=0.6, double_support=0.1)
    comparison = {}
    for name, gait in walks.items():
        p = planner if name == "default" else _planner(gait)
        comparison[name] = {}
        for method in METHODS:
            r = {"admm": result, "hierarchical": hierarchical}.get(method) if name == "default" else None
            try:
                r = r if r is not None else p.plan(method)
            except PlanningError as exc:  # a baseline that fails is a result too
                comparison[name][method] = {"failed": str(exc)}
                continue
            comparison[name][method] = {"primal_final": r.history[-1].primal,
                                        "com_max_m_final": r.history[-1].com,
                                        "iterations": len(r.history), "wall_s": r.wall_time}
    out["methods"] = comparison
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("out/bench_planner.json"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="default walk only, no talos peer")
    args = parser.parse_args(argv)
    report = {"subproblems": bench_subproblems(args.repeats)}
    print(json.dumps(report["subproblems"], indent=2), flush=True)
    if not args.quick:
        report["talos_legs"] = bench_talos()
        print(json.dumps(report["talos_legs"], indent=2), flush=True)
    report["plan"] = bench_admm(args.quick)
    plan = report["plan"]
    admm = plan["admm_10_iterations"]
    print(f"ADMM, 10 iterations: {admm['wall_s']:.2f} s wall (centroidal {admm['centroidal_s']:.2f} s, "
          f"whole-body {admm['wholebody_s']:.2f} s, other {admm['other_s']:.2f} s); "
          f"primal {admm['primal'][0]:.3e} -> {admm['primal_after_3']:.3e} (it. 3) -> "
          f"{admm['primal_final']:.3e} (it. 10); {admm['wall_s'] / plan['hierarchical']['wall_s']:.2f}x "
          f"the hierarchical pipeline ({plan['hierarchical']['wall_s']:.2f} s)")
    print(f"ADMM to Boyd's test or {plan['admm']['iterations']} iterations: {plan['admm']['wall_s']:.2f} s, "
          f"{plan['admm']['stop_reason']}")
    print(json.dumps(plan["methods"], indent=2))
    from planner.plots import methods_figure
    figure = methods_figure(plan["methods"], args.out.with_name("methods_by_walk.png"))
    print(f"wrote {figure}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
