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

from _cli import (EXIT_BAD_ARGUMENT, ArgumentParser, existing_dir, fail,  # noqa: E402
                  output_file)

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
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")  # the suffix picks the format
    try:
        fig.savefig(tmp, dpi=100)
        tmp.replace(path)
    finally:
        plt.close(fig)
    return path


class BadInput(SystemExit):
    """Exit status 2 (a bad argument) whose text is its one-line message, printed before it
    is raised."""

    def __init__(self, prog: str, message: str):
        fail(prog, message, EXIT_BAD_ARGUMENT)
        super().__init__(EXIT_BAD_ARGUMENT)
        self.message = message

    def __str__(self) -> str:
        return self.message


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(__doc__, prog=Path(__file__).name)
    parser.add_argument("--method", nargs=2, action="append", default=[], metavar=("NAME", "GLOB"),
                        help="a method's name and the glob of its seeds' results.json "
                             "(repeatable; quote the glob)")
    parser.add_argument("--baselines", type=existing_dir, action="append", default=[],
                        help="an evaluate.py --baselines output folder (repeatable)")
    parser.add_argument("--out", type=output_file(".md"), default=None,
                        help="write the markdown table to this file (it is printed either way)")
    parser.add_argument("--plot", type=output_file(".png"), default=None,
                        help="bar chart (PNG) of the table")
    return parser


def _read_results(prog: str, flag: str, path: Path) -> dict:
    """A results.json of evaluate.py, refused (exit 2, naming the flag and the file) unless
    it is one of a finished run."""
    try:
        r = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise BadInput(prog, f"argument {flag}: {path} is not JSON ({exc})") from None
    missing = [k for k in ("policy", "condition", "summary", "families")
               if not isinstance(r, dict) or k not in r]
    if missing:
        raise BadInput(prog, f"argument {flag}: {path} is not a results.json of evaluate.py "
                             f"(it has no {', '.join(missing)})")
    if r.get("partial") or r["summary"] is None:
        raise BadInput(prog, f"argument {flag}: {path} holds the partial results of an "
                             "interrupted evaluate.py run; finish that run first")
    return r


def main(argv=None) -> str:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    for name, _ in args.method:
        if not name.strip():
            parser.error("argument --method: NAME must not be empty")
    if not args.method and not args.baselines:
        raise BadInput(prog, "give at least one --method or --baselines")
    groups: list[tuple[str, list[dict]]] = []
    families = (*FAMILIES, "all")
    lines = ["| policy | condition | family | success per seed | mean | min | pooled (95 % CI) |",
             "|---|---|---|---|---|---|---|"]
    conditions = set()
    for folder in args.baselines:
        files = [folder / "results.json", *sorted((folder / "baselines").glob("*.json"))]
        if not files[0].is_file():
            raise BadInput(prog, f"argument --baselines: {files[0]} not found (give the --out "
                                 "folder of an evaluate.py --baselines run)")
        seen = set()
        for f in files:
            r = _read_results(prog, "--baselines", f)
            if r["policy"] in seen:
                continue
            seen.add(r["policy"])
            conditions.add(r["condition"])
            lines += seed_rows(r["policy"], [r], families)
            groups.append((r["policy"], [r]))
    for name, pattern in args.method:
        paths = sorted(glob.glob(pattern))
        if not paths:
            raise BadInput(prog, f"argument --method: {name}: no file matches {pattern!r}")
        results = [_read_results(prog, "--method", Path(p)) for p in paths]
        conditions |= {r["condition"] for r in results}
        groups.append((name, results))
        lines += seed_rows(f"{name} ({len(results)} seed{'s' if len(results) != 1 else ''})",
                           results, families)
    if len(conditions) > 1:
        raise BadInput(prog, f"argument --method/--baselines: results of different conditions: "
                             f"{sorted(conditions)}; tabulate one condition at a time")
    table = "\n".join(lines) + "\n"
    print(table, end="")
    written = []
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_name(f".{args.out.name}.tmp")
        tmp.write_text(table)
        tmp.replace(args.out)
        written.append(args.out)
    if args.plot is not None:
        written.append(plot_seeds(groups, args.plot,
                                  f"success on the shipped suites, {sorted(conditions)[0]}"))
    if written:
        print("wrote", ", ".join(map(str, written)))
    return table


if __name__ == "__main__":
    main()
