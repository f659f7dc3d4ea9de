#!/usr/bin/env python3
"""Benchmark the planner and compare every planning method; prints and writes JSON and a figure.

    python scripts/bench_planner.py --out out/bench/bench_planner.json [--repeats 3] [--quick]

Measured in one run, on this process's core:
- planning time from nothing, build included, in CPU seconds of one core, of the default walk,
  the 4-step walk and the 90° turn (``PLAN_WALKS``), split into build, centroidal, whole-body and
  Python, with their ADMM and FDDP iteration counts and the hierarchical pipeline beside each;
  and the whole-body floor (FDDP iterations x the cost per node and iteration) next to the same
  product at the cost of Crocoddyl's own ``bipedal_walk`` example (``limit``);
- one centroidal solve (CasADi + IPOPT), cold and warm-started, with its knot count;
- one whole-body solve (Crocoddyl FDDP), cold and warm-started;
- (unless --quick) the same whole-body problem built on example-robot-data's talos_legs for the
  two steps of Crocoddyl's own bipedal example, next to Crocoddyl's SimpleBipedGaitProblem;
- speed, default walk: ADMM's 10 iterations against the hierarchical pipeline, interleaved
  ``--repeats`` times (medians), and the iteration at which the planner's stopping test is met
  (run on to ``--stop-limit`` iterations);
- the comparison: every method (admm, hierarchical, feedback, first_iteration) on each walk
  (default, step 0.8, 4 x 0.30 m, 3 x 0.50 m fast, a 90° turn; --quick: default and the
  turn), scored on the paper's unscaled objective (3a) (:func:`planner.admm.paper_objective`),
  the consensus gaps, the walk's physics recomputed from its saved q, v (planner/audit.py,
  plus the peak torque and the largest torque change between knots) against the bounds of
  tests/test_walk_physics.py, and the wall time. ``methods_by_walk.png`` next to ``--out``, and
  ``gaps_against_time.png``: the consensus gaps after each iteration of ADMM, ``feedback`` and
  ``hierarchical`` against their solvers' time so far, on every walk.
Times are wall-clock; the machines here are shared, so compare figures of the same run only.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, output_file, positive_int  # noqa: E402
from _hrp2 import hrp2_planner_arguments  # noqa: E402
from planner.admm import METHODS, ADMMSettings, ConsensusPlanner, PlannerSettings  # noqa: E402
from planner.errors import PlanningError  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402
from planner.plots import gap_trajectory  # noqa: E402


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


WALKS = {
    "default": GaitParameters(),
    "step0.8": GaitParameters(step_length=0.8),
    "4x0.30m": GaitParameters(n_steps=4, step_length=0.30),
    "3x0.50m-fast": GaitParameters(step_length=0.50, single_support=0.6, double_support=0.1),
    # a 90 degree turn in 6 steps at the width at which its soles clear each other
    "turn90": GaitParameters(n_steps=6, turn=15.0, step_width=0.20),
}
QUICK_WALKS = ("default", "turn90")
GAP_METHODS = ("admm", "feedback", "hierarchical")
"""The methods of the gaps-against-time figure."""
KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")
PHYSICS_BOUNDS = {
    # the acceptance bounds of tests/test_walk_physics.py: (audit key, bound, "min" or "max")
    "knees_bent": ("min_knee_flexion", 0.3, "min"),
    "com_height_steady": ("com_height_peak_to_peak", 0.03, "max"),
    "stance_soles_still": ("stance_sole_drift", 5e-4, "max"),
    "soft_touchdowns": ("touchdown_speed", 0.15, "max"),
    "ends_at_rest": ("final_rest", 1e-2, "max"),
}


def score(planner, result) -> dict:
    """One method's output on one walk: objective (3a), consensus gaps, physics, time."""
    from envs import robot
    from planner.admm import paper_objective
    from planner.audit import audit

    reference = result.reference
    report = audit(planner.model, reference, robot.SOLE_FRAMES, KNEES,
                   sole_half_size=planner.sole_half_size).to_dict()
    tau = reference.tau
    last = result.history[-1]
    physics = {name: (report[key] >= bound if kind == "min" else report[key] < bound)
               for name, (key, bound, kind) in PHYSICS_BOUNDS.items()}
    return {
        "objective": paper_objective(planner, result),
        "primal_final": last.primal,
        "com_gap_m": report["com_gap"],
        "linear_momentum_gap": report["linear_momentum_gap"],
        "angular_momentum_gap": report["angular_momentum_gap"],
        "wrench_gap_N": last.force,
        "com_height_peak_to_peak_m": report["com_height_peak_to_peak"],
        "stance_sole_drift_m": report["stance_sole_drift"],
        "touchdown_speed_m_s": report["touchdown_speed"],
        "min_knee_flexion_rad": report["min_knee_flexion"],
        "final_rest": report["final_rest"],
        "cone_violation_N": report["cone_violation"],
        "peak_torque_Nm": float(np.abs(tau).max()),
        "max_torque_jump_Nm": float(np.abs(np.diff(tau, axis=0)).max()),
        "physics_bounds": physics,
        "physics_bounds_met": bool(all(physics.values())),
        "iterations": len(result.history),
        "wall_s": result.wall_time,
        "stop_reason": reference.meta["stop_reason"],
    }


def bench_speed(repeats: int, stop_limit: int) -> dict:
    """ADMM's 10 iterations and the hierarchical pipeline on the default walk, interleaved."""
    planner = _planner()
    planner.plan("hierarchical")  # builds the baseline's centroidal problem (not timed)
    ten, hierarchical = [], []
    for _ in range(repeats):
        ten.append(planner.plan("admm", max_iterations=10))
        hierarchical.append(planner.plan("hierarchical"))
    admm10 = statistics.median(r.wall_time for r in ten)
    hier = statistics.median(r.wall_time for r in hierarchical)
    out = {"admm_10_iterations": _plan_summary(ten[-1]), "hierarchical": _plan_summary(hierarchical[-1]),
           "admm_10_wall_s_median": admm10, "hierarchical_wall_s_median": hier,
           "admm_10_wall_s_all": [r.wall_time for r in ten],
           "hierarchical_wall_s_all": [r.wall_time for r in hierarchical],
           "ratio_admm10_over_hierarchical": admm10 / hier, "repeats": repeats}
    long = planner.plan("admm", max_iterations=stop_limit)
    met = long.reference.meta["stop_reason"].startswith("converged")
    out["stop"] = {"stopping_test": planner.settings.admm.stopping_test, "limit": stop_limit, "met": met,
                   "iteration": long.history[-1].iteration if met else None,
                   "stop_reason": long.reference.meta["stop_reason"],
                   "primal": [h.primal for h in long.history], "dual": [h.dual for h in long.history],
                   "primal_tolerance": [h.primal_tolerance for h in long.history],
                   "dual_tolerance": [h.dual_tolerance for h in long.history]}
    zero = _planner(settings=PlannerSettings(admm=ADMMSettings(dual_initialization="zero"))).plan(
        "admm", max_iterations=10)
    out["admm_10_dual_init_zero"] = _plan_summary(zero)
    return out


PLAN_WALKS = ("default", "4x0.30m", "turn90")
"""The walks of the planning-time section, first the default walk that the others are measured
against."""


def bench_plans(repeats: int) -> dict:
    """Each of ``PLAN_WALKS`` planned from nothing, build included, in CPU seconds of this
    process's one core (``time.process_time``; medians of ``repeats``), with the split of the
    time (build, centroidal IPOPT calls, whole-body FDDP calls, the Python rest), the ADMM and
    FDDP iteration counts and the whole-body cost per knot and FDDP iteration; the hierarchical
    pipeline on the same walk, build included, alternating with it."""
    out = {}
    for name in PLAN_WALKS:
        runs, hierarchical = [], []
        for _ in range(repeats):
            for method, into in (("admm", runs), ("hierarchical", hierarchical)):
                t0 = time.process_time()
                planner = _planner(WALKS[name])
                if method == "hierarchical":
                    planner.hierarchical_centroidal
                build = time.process_time() - t0
                t1 = time.process_time()
                result = planner.plan(method)
                plan = time.process_time() - t1
                history = result.history
                centroidal = sum(h.time_centroidal for h in history)
                wholebody = sum(h.time_wholebody for h in history)
                fddp = sum(h.iterations_wholebody for h in history)
                nodes = planner.wholebody.problem.T
                into.append({"total_cpu_s": build + plan, "build_cpu_s": build, "centroidal_s": centroidal,
                             "wholebody_s": wholebody, "python_s": plan - centroidal - wholebody,
                             "admm_iterations": len(history), "fddp_iterations": fddp,
                             "ipopt_iterations": sum(h.iterations_centroidal for h in history),
                             "wholebody_nodes": nodes,
                             "wholebody_ms_per_node_iteration": 1e3 * wholebody / (fddp * nodes),
                             "stop_reason": result.reference.meta["stop_reason"]})
        median = {key: statistics.median(r[key] for r in runs) for key in runs[0] if key != "stop_reason"}
        out[name] = {"admm": median, "admm_runs": runs, "stop_reason": runs[-1]["stop_reason"],
                     "hierarchical_total_cpu_s": statistics.median(r["total_cpu_s"] for r in hierarchical),
                     "hierarchical_fddp_iterations": hierarchical[-1]["fddp_iterations"]}
        row = out[name]["admm"]
        print(f"plan {name:8s} {row['total_cpu_s']:.2f} s of one core (build {row['build_cpu_s']:.2f}, "
              f"centroidal {row['centroidal_s']:.2f}, whole-body {row['wholebody_s']:.2f}, Python "
              f"{row['python_s']:.2f}); {row['admm_iterations']:.0f} ADMM, {row['fddp_iterations']:.0f} FDDP "
              f"iterations at {row['wholebody_ms_per_node_iteration']:.3f} ms a node; hierarchical "
              f"{out[name]['hierarchical_total_cpu_s']:.2f} s", flush=True)
    default = out[PLAN_WALKS[0]]["admm"]["total_cpu_s"]
    for name in PLAN_WALKS[1:]:
        out[name]["ratio_to_default"] = out[name]["admm"]["total_cpu_s"] / default
    return out


def limit(plans: dict, talos: dict | None) -> dict:
    """The whole-body floor of the default walk: its FDDP iterations times its cost per node and
    iteration times its nodes, next to the same product at Crocoddyl's own ``bipedal_walk``
    cost per node and iteration (measured in this run, on talos_legs), and what is left besides."""
    row = plans[PLAN_WALKS[0]]["admm"]
    out = {"fddp_iterations": row["fddp_iterations"], "wholebody_nodes": row["wholebody_nodes"],
           "ours_ms_per_node_iteration": row["wholebody_ms_per_node_iteration"],
           "wholebody_s": row["wholebody_s"], "rest_s": row["total_cpu_s"] - row["wholebody_s"]}
    if talos and talos.get("crocoddyl_ms_per_knot_iteration"):
        per = talos["crocoddyl_ms_per_knot_iteration"]
        out["crocoddyl_ms_per_node_iteration"] = per
        out["wholebody_s_at_crocoddyl_cost"] = 1e-3 * per * row["fddp_iterations"] * row["wholebody_nodes"]
    return out


def bench_methods(walks: dict) -> dict:
    """Every method on every walk, each scored by :func:`score` (a failure is a result too)."""
    comparison = {}
    for name, gait in walks.items():
        planner = _planner(gait)
        comparison[name] = {}
        for method in METHODS:
            try:
                result = planner.plan(method)
            except PlanningError as exc:
                comparison[name][method] = {"failed": str(exc)}
                continue
            comparison[name][method] = score(planner, result)
            row = comparison[name][method]
            row["gap_trajectory"] = gap_trajectory(result)
            print(f"{name:13s} {method:15s} (3a) {row['objective']['total']:8.2f} (l_c {row['objective']['centroidal']:7.2f}, "
                  f"l_l {row['objective']['wholebody']:6.3f})  CoM gap {1e3 * row['com_gap_m']:6.2f} mm  "
                  f"bob {100 * row['com_height_peak_to_peak_m']:4.2f} cm  drift {1e3 * row['stance_sole_drift_m']:4.2f} mm  "
                  f"touch {row['touchdown_speed_m_s']:.3f} m/s  tau {row['peak_torque_Nm']:5.1f} N m  "
                  f"jump {row['max_torque_jump_Nm']:5.1f} N m  {row['wall_s']:5.2f} s  "
                  f"bounds {'met' if row['physics_bounds_met'] else 'MISSED'}", flush=True)
    return comparison


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--out", type=output_file(".json"), default=Path("out/bench/bench_planner.json"),
                        metavar="FILE",
                        help="the results' JSON file; the two figures are written beside it")
    parser.add_argument("--repeats", type=positive_int, default=3,
                        help="repeats of each timed plan and solve (medians)")
    parser.add_argument("--stop-limit", type=positive_int, default=100,
                        help="iterations the default walk's ADMM may run to find where its stopping test is met")
    parser.add_argument("--quick", action="store_true", help="two walks (default, turn90), no talos peer")
    args = parser.parse_args(argv)
    report = {"plans": bench_plans(args.repeats)}
    report["subproblems"] = bench_subproblems(args.repeats)
    print(json.dumps(report["subproblems"], indent=2), flush=True)
    if not args.quick:
        report["talos_legs"] = bench_talos()
        print(json.dumps(report["talos_legs"], indent=2), flush=True)
    report["limit"] = limit(report["plans"], report.get("talos_legs"))
    print(json.dumps(report["limit"], indent=2), flush=True)
    speed = report["speed"] = bench_speed(args.repeats, args.stop_limit)
    admm = speed["admm_10_iterations"]
    print(f"ADMM, 10 iterations: {speed['admm_10_wall_s_median']:.2f} s wall, median of {args.repeats} "
          f"(last: centroidal {admm['centroidal_s']:.2f} s, whole-body {admm['wholebody_s']:.2f} s, other "
          f"{admm['other_s']:.2f} s); primal {admm['primal'][0]:.3e} -> {admm['primal_after_3']:.3e} (it. 3) -> "
          f"{admm['primal_final']:.3e} (it. 10); {speed['ratio_admm10_over_hierarchical']:.2f}x the hierarchical "
          f"pipeline ({speed['hierarchical_wall_s_median']:.2f} s) in the same run", flush=True)
    stop = speed["stop"]
    print(f"stopping test ({stop['stopping_test']}): "
          f"{'met at iteration ' + str(stop['iteration']) if stop['met'] else 'not met'} "
          f"(limit {stop['limit']}): {stop['stop_reason']}", flush=True)
    walks = {name: WALKS[name] for name in (QUICK_WALKS if args.quick else WALKS)}
    report["methods"] = bench_methods(walks)
    from planner.plots import gaps_time_figure, methods_figure
    figure = methods_figure(report["methods"], args.out.with_name("methods_by_walk.png"))
    print(f"wrote {figure}")
    trajectories = {walk: {method: row["gap_trajectory"] for method, row in rows.items()
                           if method in GAP_METHODS and "gap_trajectory" in row}
                    for walk, rows in report["methods"].items()}
    figure = gaps_time_figure(trajectories, args.out.with_name("gaps_against_time.png"))
    print(f"wrote {figure}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.out}")
    return report


if __name__ == "__main__":
    main()
