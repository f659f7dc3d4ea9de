"""Plan the training, evaluation and out-of-distribution walks of the learning pipeline.

    python scripts/make_walks.py --train 12 --val 4 --eval 20 --out walks

writes ``OUT/train/walk_XXX.npz`` (walks 0..train-1 of seed ``--train-seed``),
``OUT/val/walk_XXX.npz`` (the next ``--val`` walks of the same seed: held out from training
rollouts, for model selection), ``OUT/eval/walk_XXX.npz`` (seed ``--eval-seed``, checked
disjoint from the training and validation gaits; never used for training or selection) and
``OUT/ood/*.npz`` (``policies.walks.OUT_OF_DISTRIBUTION``), plus ``OUT/gaits.json``. Walks are
drawn from ``demos.WalkDistribution`` (``policies.walks.sample_gaits``).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from policies.walks import OUT_OF_DISTRIBUTION, plan_walks, sample_gaits  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=12)
    parser.add_argument("--val", type=int, default=0,
                        help="validation walks of the training distribution (model selection)")
    parser.add_argument("--eval", type=int, default=20)
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--eval-seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path("walks"))
    args = parser.parse_args(argv)
    if args.train_seed == args.eval_seed:
        raise SystemExit("--train-seed and --eval-seed must differ (evaluation walks are held out)")
    drawn = sample_gaits(args.train + args.val, args.train_seed)
    train = {f"walk_{i:03d}": g for i, g in enumerate(drawn[:args.train])}
    val = {f"walk_{i:03d}": g for i, g in enumerate(drawn[args.train:], start=args.train)}
    evaluation = {f"walk_{i:03d}": g for i, g in enumerate(sample_gaits(args.eval, args.eval_seed))}
    overlap = {asdict(g).__repr__() for g in [*train.values(), *val.values()]} & {
        asdict(g).__repr__() for g in evaluation.values()}
    if overlap:
        raise SystemExit(f"evaluation gaits overlap the training gaits: {overlap}")
    gaits = {"train": {k: asdict(g) for k, g in train.items()},
             "val": {k: asdict(g) for k, g in val.items()},
             "eval": {k: asdict(g) for k, g in evaluation.items()},
             "ood": {k: asdict(g) for k, g in OUT_OF_DISTRIBUTION.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "gaits.json").write_text(json.dumps(gaits, indent=2) + "\n")
    plan_walks(train, args.out / "train", progress=True)
    if val:
        plan_walks(val, args.out / "val", progress=True)
    plan_walks(evaluation, args.out / "eval", progress=True)
    plan_walks(OUT_OF_DISTRIBUTION, args.out / "ood", progress=True)
    return gaits


if __name__ == "__main__":
    main()
