"""Plan the training, evaluation and out-of-distribution walks of the learning pipeline.

    python scripts/make_walks.py --train 12 --val 4 --eval 20 --out walks
    python scripts/make_walks.py --train 0 --val 4 --eval 20 --out walks   # training walks from a dataset

writes ``OUT/train/walk_XXX.npz`` (walks 0..train-1 of seed ``--train-seed``, the seed a
dataset of ``scripts/generate_dataset.py --seed`` draws its walks with),
``OUT/val/walk_XXX.npz`` (seed ``--val-seed``: walks of the training distribution held out
from training, for model selection), ``OUT/eval/walk_XXX.npz`` (seed ``--eval-seed``; never
used for training or selection); the three seeds must differ, and the gaits are checked
disjoint; and
``OUT/ood/*.npz`` (``policies.walks.OUT_OF_DISTRIBUTION``), plus ``OUT/gaits.json``. Walks are
drawn from ``demos.WalkDistribution`` (``policies.walks.sample_gaits``): its defaults (straight
walks), or the fields ``--distribution FILE`` overrides, the file a dataset was generated with
(``policies/distributions/whole.json``: turns and sideways steps). Walk ``i`` keeps its index
in its name; a gait the validator refuses (``demos.walk.check_gait``) is skipped, as a dataset
skips it, and listed under ``"invalid"`` in ``gaits.json``.

    python scripts/make_walks.py --train 0 --val 8 --eval 0 --distribution policies/distributions/whole.json --out walks_whole
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demos.distribution import WalkDistribution  # noqa: E402
from demos.walk import InvalidGait, check_gait  # noqa: E402
from policies.walks import OUT_OF_DISTRIBUTION, plan_walks, sample_gaits  # noqa: E402


def valid_walks(n: int, seed: int, distribution: WalkDistribution, invalid: dict) -> dict:
    """Walks ``0..n-1`` of ``seed`` that the gait validator accepts, named by index; the
    refused ones go to ``invalid`` (name: the validator's message)."""
    out = {}
    for i, gait in enumerate(sample_gaits(n, seed, distribution)):
        try:
            check_gait(gait)
        except InvalidGait as exc:
            invalid[f"seed{seed}/walk_{i:03d}"] = str(exc)
            continue
        out[f"walk_{i:03d}"] = gait
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=int, default=12)
    parser.add_argument("--val", type=int, default=0,
                        help="validation walks of the training distribution (model selection)")
    parser.add_argument("--eval", type=int, default=20)
    parser.add_argument("--train-seed", type=int, default=0)
    parser.add_argument("--eval-seed", type=int, default=1)
    parser.add_argument("--val-seed", type=int, default=2)
    parser.add_argument("--distribution", type=Path, default=None,
                        help="JSON file of WalkDistribution fields to override (as "
                             "generate_dataset.py's); default: the straight defaults")
    parser.add_argument("--out", type=Path, default=Path("walks"))
    parser.add_argument("--workers", type=int, default=1,
                        help="walks planned at once, in worker processes (the files do not "
                             "depend on it)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        raise SystemExit(f"--workers must be a positive integer, got {args.workers}")
    try:
        distribution = (WalkDistribution() if args.distribution is None
                        else WalkDistribution.from_file(args.distribution))
    except ValueError as exc:
        raise SystemExit(f"--distribution: {exc}") from exc
    if len({args.train_seed, args.eval_seed, args.val_seed}) < 3:
        raise SystemExit("--train-seed, --val-seed and --eval-seed must differ (validation and "
                         "evaluation walks are held out)")
    invalid: dict[str, str] = {}
    train = valid_walks(args.train, args.train_seed, distribution, invalid)
    val = valid_walks(args.val, args.val_seed, distribution, invalid)
    evaluation = valid_walks(args.eval, args.eval_seed, distribution, invalid)
    # a dataset of seed --train-seed may hold more walks than --train: check against 1000
    reserved = {repr(asdict(g))
                for g in sample_gaits(max(args.train, 1000), args.train_seed, distribution)}
    for name, held_out in (("validation", val), ("evaluation", evaluation)):
        overlap = reserved & {repr(asdict(g)) for g in held_out.values()}
        if overlap:
            raise SystemExit(f"{name} gaits overlap the training gaits: {overlap}")
    if {repr(asdict(g)) for g in val.values()} & {repr(asdict(g)) for g in evaluation.values()}:
        raise SystemExit("validation gaits overlap the evaluation gaits")
    gaits = {"train": {k: asdict(g) for k, g in train.items()},
             "val": {k: asdict(g) for k, g in val.items()},
             "eval": {k: asdict(g) for k, g in evaluation.items()},
             "ood": {k: asdict(g) for k, g in OUT_OF_DISTRIBUTION.items()},
             "distribution": distribution.to_dict(), "invalid": invalid}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "gaits.json").write_text(json.dumps(gaits, indent=2) + "\n")
    if train:
        plan_walks(train, args.out / "train", progress=True, workers=args.workers)
    if val:
        plan_walks(val, args.out / "val", progress=True, workers=args.workers)
    if evaluation:
        plan_walks(evaluation, args.out / "eval", progress=True, workers=args.workers)
    plan_walks(OUT_OF_DISTRIBUTION, args.out / "ood", progress=True, workers=args.workers)
    return gaits


if __name__ == "__main__":
    main()
