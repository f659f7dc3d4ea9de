"""Evaluate a policy (or a no-learning baseline) on a folder of walks: results.json, a table, plots.

    python scripts/evaluate.py --policy expert --references walks/eval --episodes 3 --out out/eval/expert
    python scripts/evaluate.py --policy runs/bc/model.zip --references walks/eval --out out/eval/bc \
        --compare out/eval/expert/results.json
    python scripts/evaluate.py --policy runs/bc/model.zip --references walks/eval --baselines \
        --domain-randomization --push --out out/eval/bc_push

``--suite NAME`` (straight, turning, sideways, out_of_distribution, or all) evaluates on the
shipped suites instead of ``--references`` (``policies.suites``: fixed walks, never trained
on, planned once and cached). ``--policy`` is a PPO zip or a baseline (``expert``,
``open_loop_pd``, ``stand_still``); ``--baselines`` evaluates the three baselines too, in the same run and on the same seeds.
Success = no fall, the walk's end reached, the final base within 5 cm and the final heading
within 10° of the reference's final ones (``policies.evaluation``). Writes
``OUT/results.json`` (the policy's: ``summary``, ``families``, ``walks``),
``OUT/baselines/NAME.json`` with ``--baselines``, ``OUT/results.md`` (one row per policy and
walk family: success count with its Wilson 95 % interval, survival, falls, final errors,
CoM RMS), ``OUT/per_walk.png`` and, with ``--video``, one MP4 per walk.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.evaluation import (BASELINES, condition_name, evaluate,  # noqa: E402
                                 markdown_table, plot_results)
from policies.suites import SUITES, suite_references  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True,
                        help=f"a PPO .zip, or a baseline: {', '.join(BASELINES)}")
    parser.add_argument("--references", type=Path, default=None,
                        help="a folder of walking references (.npz) or one .npz")
    parser.add_argument("--suite", action="append", default=[],
                        help=f"a shipped evaluation suite ({', '.join(SUITES)}, or 'all'; "
                             "repeatable): planned once, cached (policies.suites)")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per walk")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--video", action="store_true", help="one MP4 per walk (first episode)")
    parser.add_argument("--compare", type=Path, nargs="*", default=[],
                        help="other results.json to put in the table (e.g. the expert's)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--domain-randomization", action="store_true",
                        help="the env's domain randomisation at its default ranges")
    parser.add_argument("--push", action="store_true",
                        help="random pushes (needs --domain-randomization: the condition "
                             "'randomized_push')")
    parser.add_argument("--push-force", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                        help="push magnitudes [N] instead of the default range "
                             "(envs.robustness.PushSettings.force, 50-150 N); needs --push. "
                             "150 250 is the condition randomized_hard_push; another range is "
                             "labelled 'randomized_push (LOW-HIGH N)'")
    parser.add_argument("--baselines", action="store_true",
                        help=f"also evaluate {', '.join(BASELINES)} on the same walks and seeds")
    parser.add_argument("--family", default=None,
                        help="name every walk's family (e.g. out_of_distribution); default: "
                             "straight/turning/sideways from each walk's gait")
    args = parser.parse_args(argv)
    if args.push and not args.domain_randomization:
        parser.error("--push is evaluated with --domain-randomization (condition randomized_push)")
    if args.push_force is not None and not args.push:
        parser.error("--push-force needs --push")
    condition = condition_name(args.domain_randomization, args.push, args.push_force)
    env_kwargs = None
    if condition is None:  # a push range no condition names: the default pushes' condition
        condition = "randomized_push"
        from envs.robustness import PushSettings
        try:
            env_kwargs = {"push": PushSettings(force=tuple(args.push_force))}
        except ValueError as exc:
            parser.error(f"--push-force: {exc}")
    import torch
    torch.set_num_threads(args.threads)

    if (args.references is None) == (not args.suite):
        parser.error("give --references or --suite (one of them)")
    families = args.family
    if args.suite:
        names = list(SUITES) if "all" in args.suite else args.suite
        unknown = sorted(set(names) - set(SUITES))
        if unknown:
            parser.error(f"unknown suite(s) {unknown}; the suites are {sorted(SUITES)} or 'all'")
        references, families = [], {}
        for name in names:
            paths = suite_references(name, progress=True)
            references += paths
            families.update({str(p): name for p in paths})
    elif args.references.is_dir():
        references = sorted(args.references.glob("*.npz"))
        if not references:
            raise SystemExit(f"--references {args.references} holds no .npz file")
    elif args.references.exists():
        references = [args.references]
    else:
        raise SystemExit(f"--references {args.references} does not exist")
    args.out.mkdir(parents=True, exist_ok=True)
    common = dict(episodes=args.episodes, seed=args.seed, condition=condition,
                  families=families, env_kwargs=env_kwargs, progress=True)
    label = (None if env_kwargs is None else
             f"{condition} ({args.push_force[0]:g}-{args.push_force[1]:g} N)")

    def run(policy, **kwargs):
        out = evaluate(policy, references, **common, **kwargs)
        if label is not None:  # the condition with its non-default push range, in every table
            out["condition"] = label
            out["push_force_N"] = list(args.push_force)
        return out

    results = run(args.policy, video_dir=args.out if args.video else None)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    others = [json.loads(p.read_text()) for p in args.compare]
    if args.baselines:
        (args.out / "baselines").mkdir(exist_ok=True)
        for name in BASELINES:
            if name == results["policy"]:
                continue
            baseline = run(name)
            (args.out / "baselines" / f"{name}.json").write_text(json.dumps(baseline, indent=2) + "\n")
            others.append(baseline)
    table = markdown_table([results] + others)
    (args.out / "results.md").write_text(table)
    order = {name: i for i, name in enumerate(BASELINES)}
    plot_results(sorted([results] + others, key=lambda r: order.get(r["policy"], len(order))),
                 args.out / "per_walk.png")
    print(table)
    print(json.dumps(results["summary"], indent=2))
    return results


if __name__ == "__main__":
    main()
