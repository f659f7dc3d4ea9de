"""Choose the policy to ship among training seeds, on validation walks only.

    python scripts/select_policy.py --candidates runs/ppo_w0/model.zip runs/ppo_w1/model.zip \
        --references walks_whole/val --out out/selection.json --ship policies/pretrained/hrp2walk.zip

Each candidate is evaluated on the same validation walks and reset seeds under each
``--conditions`` (default: randomised + pushes, then nominal); the best by
``policies.selection.validation_score`` is written to ``--out`` with every candidate's
summaries and, with ``--ship``, copied there.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.evaluation import CONDITIONS  # noqa: E402
from policies.selection import select_best  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=Path, nargs="+", required=True,
                        help="PPO zips (one per training seed or method)")
    parser.add_argument("--references", type=Path, required=True,
                        help="validation walks: a folder of .npz (never the evaluation walks)")
    parser.add_argument("--conditions", nargs="+", default=["randomized_push", "nominal"],
                        choices=tuple(CONDITIONS))
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=500)
    parser.add_argument("--workers", type=int, default=1, help="candidates evaluated in parallel")
    parser.add_argument("--out", type=Path, required=True, help="selection JSON")
    parser.add_argument("--ship", type=Path, default=None, help="copy the best zip here")
    args = parser.parse_args(argv)
    missing = [str(c) for c in args.candidates if not c.is_file()]
    if missing:
        raise SystemExit(f"candidate policies not found: {missing}")
    references = (sorted(args.references.glob("*.npz")) if args.references.is_dir()
                  else [args.references])
    if not references:
        raise SystemExit(f"--references {args.references} holds no .npz file")
    result = select_best(args.candidates, references, args.conditions, args.episodes,
                         args.seed, progress=args.workers == 1, workers=args.workers)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, default=float) + "\n")
    if args.ship is not None:
        args.ship.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.ship.with_name(f".{args.ship.name}.tmp")
        shutil.copyfile(result["best"], tmp)
        tmp.replace(args.ship)
    for row in result["candidates"]:
        print(row["policy"], [round(x, 4) for x in row["score"]])
    print("best:", result["best"])
    return result


if __name__ == "__main__":
    main()
