"""Tabulate evaluation results over training seeds: per method, condition and walk family, the
success of each seed, their mean and minimum, beside single-run baselines.

    python scripts/seed_table.py --method dagger 'out/eval/nominal_dagger_s*/results.json' \
        --method ppo 'out/eval/nominal_ppo_s*/results.json' \
        --baselines out/eval/nominal_baselines --out out/eval/seeds.md

Each ``--method NAME GLOB`` names one method and the ``results.json`` of its seeds (from
``scripts/evaluate.py``); ``--baselines DIR`` adds the results of an ``evaluate.py
--baselines`` run (``DIR/results.json`` and ``DIR/baselines/*.json``). Results must share
their condition; counts are per episode, with the Wilson 95 % interval of the pooled seeds.
Writes a markdown table (``--out``) and prints it; ``--plot PNG`` draws the same as bars per
family (mean over seeds, the seeds' range as error bars).
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.evaluation import FAMILIES, wilson_interval  # noqa: E402


def _family_counts(result: dict, family: str) -> tuple[int, int]:
    if family == "all":
        s = result["summary"]
    elif family in result["families"]:
        s = result["families"][family]
    else:
        return 0, 0
    return int(s["success_count"]), int(s["episodes"])


def seed_rows(name: str, results: list[dict], families) -> list[str]:
    """Rows ``| name | condition | family | per seed | mean | min | pooled (CI) |``."""
    rows = []
    for family in families:
        counts = [_family_counts(r, family) for r in results]
        if not any(n for _, n in counts):
            continue
        rates = [k / n for k, n in counts if n]
        k, n = sum(c[0] for c in counts), sum(c[1] for c in counts)
        low, high = wilson_interval(k, n)
        rows.append(f"| {name} | {results[0]['condition']} | {family} | "
                    f"{' / '.join(f'{a}/{b}' for a, b in counts)} | {100 * sum(rates) / len(rates):.1f} % | "
                    f"{100 * min(rates):.0f} % | {k}/{n} ({100 * low:.0f}-{100 * high:.0f} %) |")
    return rows


def plot_seeds(groups: list[tuple[str, list[dict]]], path: Path, title: str) -> Path:
    """Bars of the mean success per family and method, the seeds' min-max as error bars."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    families = [f for f in (*FAMILIES, "all")
                if any(_family_counts(r, f)[1] for _, rs in groups for r in rs)]
    fig, ax = plt.subplots(figsize=(max(6.0, 1.6 * len(families)) + 1.6, 3.6))
    width = 0.8 / len(groups)
    for j, (name, results) in enumerate(groups):
        means, lows, highs = [], [], []
        for f in families:
            rates = [k / n for k, n in (_family_counts(r, f) for r in results) if n]
            means.append(100 * sum(rates) / len(rates))
            lows.append(means[-1] - 100 * min(rates))
            highs.append(100 * max(rates) - means[-1])
        x = np.arange(len(families)) + (j - (len(groups) - 1) / 2) * width
        ax.bar(x, means, width, yerr=[lows, highs], capsize=2, label=name)
    ax.set_xticks(np.arange(len(families)), [f.replace("_", " ") for f in families])
    ax.set_ylabel("success [%]")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(fontsize=7, bbox_to_anchor=(1.01, 1.0), loc="upper left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv=None) -> str:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--method", nargs=2, action="append", default=[], metavar=("NAME", "GLOB"),
                        help="a method and the glob of its seeds' results.json")
    parser.add_argument("--baselines", type=Path, action="append", default=[],
                        help="an evaluate.py --baselines output folder")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="bar chart (PNG) of the table")
    args = parser.parse_args(argv)
    groups: list[tuple[str, list[dict]]] = []
    if not args.method and not args.baselines:
        raise SystemExit("give at least one --method or --baselines")
    families = (*FAMILIES, "all")
    lines = ["| policy | condition | family | success per seed | mean | min | pooled (95 % CI) |",
             "|---|---|---|---|---|---|---|"]
    conditions = set()
    for folder in args.baselines:
        files = [folder / "results.json", *sorted((folder / "baselines").glob("*.json"))]
        seen = set()
        for f in files:
            if not f.is_file():
                raise SystemExit(f"{f} not found")
            r = json.loads(f.read_text())
            if r["policy"] in seen:
                continue
            seen.add(r["policy"])
            conditions.add(r["condition"])
            lines += seed_rows(r["policy"], [r], families)
            groups.append((r["policy"], [r]))
    for name, pattern in args.method:
        paths = sorted(glob.glob(pattern))
        if not paths:
            raise SystemExit(f"--method {name}: no file matches {pattern!r}")
        results = [json.loads(Path(p).read_text()) for p in paths]
        conditions |= {r["condition"] for r in results}
        groups.append((name, results))
        lines += seed_rows(f"{name} ({len(results)} seed{'s' if len(results) != 1 else ''})",
                           results, families)
    if len(conditions) > 1:
        raise SystemExit(f"results of different conditions: {sorted(conditions)}")
    table = "\n".join(lines) + "\n"
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(table)
    if args.plot is not None:
        plot_seeds(groups, args.plot, f"success on the shipped suites, {sorted(conditions)[0]}")
    print(table, end="")
    return table


if __name__ == "__main__":
    main()
