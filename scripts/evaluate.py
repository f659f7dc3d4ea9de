"""Evaluate a policy (or the ID expert) on a folder of walks: results.json, a table, plots.

    python scripts/evaluate.py --policy expert --references walks/eval --episodes 3 --out out/eval/expert
    python scripts/evaluate.py --policy runs/bc/model.zip --references walks/eval --out out/eval/bc \
        --compare out/eval/expert/results.json

Writes ``OUT/results.json`` (``summary``: completion rate, falls, CoM RMS error, final position
error, mean return, tracking errors; ``walks``: one entry per walk with its episodes),
``OUT/results.md`` (a markdown table, the expert first when ``--compare`` gives it),
``OUT/per_walk.png`` and, with ``--video``, one MP4 per walk. Metrics: ``policies.evaluation``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.evaluation import evaluate, markdown_table, plot_results  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="a PPO .zip, or 'expert'")
    parser.add_argument("--references", required=True, type=Path,
                        help="a folder of walking references (.npz) or one .npz")
    parser.add_argument("--episodes", type=int, default=1, help="episodes per walk")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--video", action="store_true", help="one MP4 per walk (first episode)")
    parser.add_argument("--compare", type=Path, nargs="*", default=[],
                        help="other results.json to put in the table (e.g. the expert's)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)
    import torch
    torch.set_num_threads(args.threads)

    if args.references.is_dir():
        references = sorted(args.references.glob("*.npz"))
        if not references:
            raise SystemExit(f"--references {args.references} holds no .npz file")
    elif args.references.exists():
        references = [args.references]
    else:
        raise SystemExit(f"--references {args.references} does not exist")
    args.out.mkdir(parents=True, exist_ok=True)
    results = evaluate(args.policy, references, episodes=args.episodes, seed=args.seed,
                       video_dir=args.out if args.video else None, progress=True)
    (args.out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    others = [json.loads(p.read_text()) for p in args.compare]
    table = markdown_table([results] + others)
    (args.out / "results.md").write_text(table)
    plot_results(sorted([results] + others, key=lambda r: r["policy"] != "expert"),
                 args.out / "per_walk.png")
    print(table)
    print(json.dumps(results["summary"], indent=2))
    return results


if __name__ == "__main__":
    main()
