#!/usr/bin/env python3
"""Write the benchmark tables of docs/benchmarks.md from the benchmark scripts' JSON.

    python scripts/report.py            # rewrite the tables from docs/benchmarks/*.json
    python scripts/report.py --check    # exit 1, naming the table, if one is out of date

Each table sits between ``<!-- report:NAME -->`` and ``<!-- /report -->`` in the page and is
made only from its JSON file (the output of ``bench_planner.py --out`` or
``bench_dataset.py --out``, ``bench_time_grid.py --out``, copied to ``docs/benchmarks/``), so that a figure in the docs and
its source cannot disagree: a test runs ``--check``. To refresh a table, run its benchmark,
copy its JSON over the one in docs/benchmarks/ and run this script.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"
DATA = ROOT / "docs" / "benchmarks"
SOURCES = ("planner", "dataset", "time_grid")
"""docs/benchmarks/bench_NAME.json: the output of scripts/bench_NAME.py --out."""
_MARKER = re.compile(r"(<!-- report:(?P<name>[a-z_]+) -->\n)(?P<body>.*?)(<!-- /report -->)", re.S)


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _f(value, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def planner_plans(data: dict) -> str:
    """Planning a walk from nothing, build included: CPU seconds of one core and their split."""
    rows = []
    for walk, entry in data["planner"]["plans"].items():
        a = entry["admm"]
        rows.append([walk, f"**{_f(a['total_cpu_s'])}**", _f(a["build_cpu_s"]), _f(a["centroidal_s"]),
                     _f(a["wholebody_s"]), _f(a["python_s"]), a["admm_iterations"], a["fddp_iterations"],
                     a["ipopt_iterations"], _f(entry.get("ratio_to_default")),
                     _f(entry["hierarchical_total_cpu_s"])])
    return _table(["walk", "ADMM total [s]", "build", "centroidal", "whole-body", "Python", "ADMM it.",
                   "FDDP it.", "IPOPT it.", "× default walk", "hierarchical [s]"], rows)


def planner_limit(data: dict) -> str:
    """The whole-body solve as FDDP iterations × nodes × cost a node, beside Crocoddyl's."""
    lim = data["planner"]["limit"]
    return _table(["FDDP iterations", "nodes", "ours [ms / node / it.]", "whole-body [s]",
                   "Crocoddyl's bipedal_walk [ms / node / it.]", "ours at Crocoddyl's cost [s]",
                   "everything else [s]"],
                  [[lim["fddp_iterations"], lim["wholebody_nodes"], _f(lim["ours_ms_per_node_iteration"], 3),
                    _f(lim["wholebody_s"]), _f(lim["crocoddyl_ms_per_node_iteration"], 3),
                    _f(lim["wholebody_s_at_crocoddyl_cost"]), _f(lim["rest_s"])]])


def planner_subproblems(data: dict) -> str:
    """One subproblem solve, cold and warm, on the default walk."""
    s = data["planner"]["subproblems"]
    return _table(["knots", "build both [ms]", "centroidal first [ms (it.)]", "centroidal warm [ms (it.)]",
                   "whole-body first [ms (it.)]", "whole-body warm [ms (it.)]"],
                  [[s["knots"], _f(s["build_both_ms"], 0),
                    f"{_f(s['centroidal_initial_cold_ms'], 0)} ({s['centroidal_initial_iterations']})",
                    f"{_f(s['centroidal_warm_ms'], 0)} ({s['centroidal_warm_iterations_median']})",
                    f"{_f(s['wholebody_cold_ms'], 0)} ({s['wholebody_cold_iterations']})",
                    f"{_f(s['wholebody_warm_ms'], 0)} ({s['wholebody_warm_iterations_median']})"]])


def planner_talos(data: dict) -> str:
    """Our whole-body solve against Crocoddyl's SimpleBipedGaitProblem on talos_legs."""
    t = data["planner"]["talos_legs"]
    return _table(["solver", "knots", "cold [ms]", "iterations", "converged", "ms / knot / it."],
                  [["ours", t["ours_knots"], _f(t["ours_cold_ms"], 0), t["ours_cold_iterations"],
                    "yes" if t["ours_cold_converged"] else "no", _f(t["ours_ms_per_knot_iteration"], 3)],
                   ["Crocoddyl's", t["crocoddyl_knots"], _f(t["crocoddyl_cold_ms"], 0),
                    t["crocoddyl_cold_iterations"], "yes" if t["crocoddyl_cold_converged"] else "no",
                    _f(t["crocoddyl_ms_per_knot_iteration"], 3)]])


def planner_methods(data: dict) -> str:
    """Every method on the five comparison walks: objective (3a), consensus gaps, physics, time."""
    rows = []
    for walk, methods in data["planner"]["methods"].items():
        for method, m in methods.items():
            if "failed" in m:
                rows.append([walk, method, f"**failed**: {m['failed']}"] + [""] * 11)
                continue
            o = m["objective"]
            missed = [name for name, ok in m["physics_bounds"].items() if not ok]
            rows.append([
                walk, method, f"{o['total']:.1f} ({o['centroidal']:.1f} / {o['wholebody']:.2f})",
                f"{o['admm_fixed_point']:.2f}", f"{1e3 * m['com_gap_m']:.2f}",
                f"{100 * m['angular_momentum_gap']:.3g}",
                f"{m['wrench_gap_N']:.2f}", f"{100 * m['com_height_peak_to_peak_m']:.2f}",
                f"{1e3 * m['stance_sole_drift_m']:.2f}", f"{m['touchdown_speed_m_s']:.3f}",
                f"{m['min_knee_flexion_rad']:.2f}", f"{m['peak_torque_Nm']:.0f} / {m['max_torque_jump_Nm']:.0f}",
                f"{m['wall_s']:.2f} ({m['iterations']} it.)",
                "met" if not missed else "missed: " + ", ".join(missed)])
    return _table(["walk", "method", "(3a) l_c + l_l (l_c / l_l)", "0.01 l_c + l_l", "CoM gap [mm]",
                   "AM gap [% of peak]", "wrench gap [N]", "CoM bob [cm]", "drift [mm]", "touch-down [m/s]",
                   "min knee [rad]", "peak / largest jump of τ [N m]", "wall [s]", "bounds"], rows)


def dataset_rounds(data: dict) -> str:
    """Dataset generation, 1 against 2 process workers, interleaved rounds."""
    dataset = data["dataset"]
    rows = []
    for r in dataset["results"]:
        rows.append([r["round"], r["backend"], r["workers"], r["walks_planned"], _f(r["wall_s"], 1),
                     _f(r["walks_per_min"], 1), f"**{_f(r['walks_per_min_per_core'], 1)}**",
                     _f(r["plan_s_per_walk"]), _f(r["rollout_s_per_walk"])])
    speedups = ", ".join(f"{s:.2f}x" for s in dataset["speedup_2_workers_rounds"])
    goals = dataset["goals"]
    return (_table(["round", "backend", "workers", "walks planned", "wall [s]", "walks/min",
                    "walks/min/core", "plan [s/walk]", "rollouts [s/walk]"], rows)
            + f"\n2 workers against 1: {speedups} (median {dataset['speedup_2_workers']:.2f}x; goal "
              f"{goals['speedup_2_workers']}x {'met' if dataset['goal_met_speedup'] else 'not met'}); "
              f"goal {goals['walks_per_min_per_core']:.0f} walks/min/core "
              f"{'met' if dataset['goal_met_per_core'] else 'not met'}.\n")


def time_grid(data: dict) -> str:
    """The same walks planned on 0.02, 0.03 and 0.04 s grids: cost, gaps, physics, expert."""
    rows = []
    for walk, grids in data["time_grid"]["walks"].items():
        for dt, r in grids.items():
            missed = [name for name, ok in r["physics_bounds"].items() if not ok]
            stopped = r["stop_reason"].startswith("converged")
            rows.append([walk, dt, r["knots"], f"{r['iterations']}{'' if stopped else ' (cap)'}",
                         r["fddp_iterations"], _f(r["cpu_s"]), f"{1e3 * r['com_gap_m']:.3f}",
                         f"{100 * r['angular_momentum_gap']:.3f}", f"{r['wrench_gap_N']:.3f}",
                         f"{1e3 * r['stance_sole_drift_m']:.2f}", f"{r['touchdown_speed_m_s']:.3f}",
                         "met" if not missed else "**missed**: " + ", ".join(missed),
                         f"{r['expert_success']}/{r['expert_episodes']}"])
    return _table(["walk", "dt [s]", "knots", "ADMM it.", "FDDP it.", "CPU [s]", "CoM gap [mm]",
                   "AM gap [% of peak]", "wrench gap [N]", "stance drift [mm]", "touch-down [m/s]",
                   "physics bounds", "expert"], rows)


TABLES = {f.__name__: f for f in (planner_plans, planner_limit, planner_subproblems, planner_talos,
                                   planner_methods, dataset_rounds, time_grid)}


def render(page: str, data: dict) -> tuple[str, list[str]]:
    """``page`` with every marked table rewritten, and the names of those that changed."""
    changed: list[str] = []

    def replace(match: re.Match) -> str:
        name = match["name"]
        if name not in TABLES:
            raise ValueError(f"{PAGE}: unknown table {name!r}; known: {sorted(TABLES)}")
        body = TABLES[name](data)
        if body != match["body"]:
            changed.append(name)
        return match.group(1) + body + match.group(4)

    return _MARKER.sub(replace, page), changed


def _load(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise SystemExit(f"report.py: error: {path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise SystemExit(f"report.py: error: {path} is not valid JSON: {exc}") from None


def main(argv=None) -> int:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 naming the tables that differ from their JSON")
    args = parser.parse_args(argv)
    data = {name: _load(DATA / f"bench_{name}.json") for name in SOURCES}
    page = PAGE.read_text()
    new, changed = render(page, data)
    if args.check:
        if changed:
            print(f"report.py: {PAGE.name} is out of date in {', '.join(changed)}: run scripts/report.py",
                  file=sys.stderr)
            return 1
        print(f"{PAGE.name}: every table matches its JSON")
        return 0
    if changed:
        PAGE.write_text(new)
    print(f"wrote {PAGE} ({', '.join(changed) or 'no table changed'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
