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

``--robot NAME`` plans the walks for another robot of ``envs.robots`` (``gaits.json`` names
it): the distribution's default step-width range follows the robot, as a dataset's does
(``WalkDistribution.for_robot``), the gaits are checked against its legs, and the
out-of-distribution walks are walked at its step width (``policies.walks.gait_for_robot``).

    python scripts/make_walks.py --robot talos_legs --train 0 --val 4 --eval 20 --out walks_talos
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (EXIT_INTERRUPTED, ArgumentParser, existing_file, fail,  # noqa: E402
                  nonnegative_int, output_dir, positive_int)
from demos.distribution import WalkDistribution  # noqa: E402
from demos.walk import InvalidGait, check_gait  # noqa: E402
from envs.robots import HRP2_LEGS, ROBOTS  # noqa: E402
from policies.walks import (OUT_OF_DISTRIBUTION, gait_for_robot, plan_walks,  # noqa: E402
                            sample_gaits)

SCRIPT = "make_walks.py"


def valid_walks(n: int, seed: int, distribution: WalkDistribution, invalid: dict,
                robot: str = HRP2_LEGS.name) -> dict:
    """Walks ``0..n-1`` of ``seed`` that the gait validator accepts for ``robot``, named by
    index; the refused ones go to ``invalid`` (name: the validator's message)."""
    out = {}
    for i, gait in enumerate(sample_gaits(n, seed, distribution)):
        try:
            check_gait(gait, robot)
        except InvalidGait as exc:
            invalid[f"seed{seed}/walk_{i:03d}"] = str(exc)
            continue
        out[f"walk_{i:03d}"] = gait
    return out


def build_parser():
    parser = ArgumentParser(__doc__)
    parser.add_argument("--robot", choices=sorted(ROBOTS), default=HRP2_LEGS.name,
                        help="the robot the walks are planned for (envs.robots)")
    parser.add_argument("--train", type=nonnegative_int, default=12,
                        help="training walks (0: the training walks come from a dataset)")
    parser.add_argument("--val", type=nonnegative_int, default=0,
                        help="validation walks of the training distribution (model selection)")
    parser.add_argument("--eval", type=nonnegative_int, default=20,
                        help="evaluation walks (never trained on or selected with)")
    parser.add_argument("--train-seed", type=nonnegative_int, default=0,
                        help="seed of the training walks (a dataset's generate_dataset.py --seed)")
    parser.add_argument("--eval-seed", type=nonnegative_int, default=1,
                        help="seed of the evaluation walks")
    parser.add_argument("--val-seed", type=nonnegative_int, default=2,
                        help="seed of the validation walks")
    parser.add_argument("--distribution", type=existing_file, default=None, metavar="FILE",
                        help="JSON file of WalkDistribution fields to override (as "
                             "generate_dataset.py's); none: the straight defaults")
    parser.add_argument("--out", type=output_dir, default=Path("walks"), metavar="FOLDER",
                        help="folder for train/, val/, eval/, ood/ and gaits.json")
    parser.add_argument("--workers", type=positive_int, default=1,
                        help="walks planned at once, in worker processes (the files do not "
                             "depend on it)")
    return parser


def _write_json(path: Path, value) -> None:
    """``path`` written atomically (a temporary file renamed over it)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(value, indent=2) + "\n")
    os.replace(tmp, path)


def main(argv=None) -> dict:
    parser = build_parser()
    args = parser.parse_args(argv)
    if len({args.train_seed, args.eval_seed, args.val_seed}) < 3:
        parser.error("--train-seed, --val-seed and --eval-seed must differ (validation and "
                     "evaluation walks are held out)")
    try:
        distribution = (WalkDistribution() if args.distribution is None
                        else WalkDistribution.from_file(args.distribution))
    except ValueError as exc:
        parser.error(f"argument --distribution: {exc}")
    distribution = distribution.for_robot(args.robot)  # (a dataset's, for the same robot)
    ood = {name: gait_for_robot(gait, args.robot) for name, gait in OUT_OF_DISTRIBUTION.items()}
    invalid: dict[str, str] = {}
    train = valid_walks(args.train, args.train_seed, distribution, invalid, args.robot)
    val = valid_walks(args.val, args.val_seed, distribution, invalid, args.robot)
    evaluation = valid_walks(args.eval, args.eval_seed, distribution, invalid, args.robot)
    # a dataset of seed --train-seed may hold more walks than --train: check against 1000
    reserved = {repr(asdict(g))
                for g in sample_gaits(max(args.train, 1000), args.train_seed, distribution)}
    for name, flag, held_out in (("validation", "--val-seed", val),
                                 ("evaluation", "--eval-seed", evaluation)):
        overlap = reserved & {repr(asdict(g)) for g in held_out.values()}
        if overlap:
            parser.error(f"{flag}: {len(overlap)} {name} gaits are also training gaits of "
                         f"--train-seed (its first 1000 walks); choose another seed")
    if {repr(asdict(g)) for g in val.values()} & {repr(asdict(g)) for g in evaluation.values()}:
        parser.error("--val-seed and --eval-seed draw some of the same gaits; choose other seeds")
    gaits = {"train": {k: asdict(g) for k, g in train.items()},
             "val": {k: asdict(g) for k, g in val.items()},
             "eval": {k: asdict(g) for k, g in evaluation.items()},
             "ood": {k: asdict(g) for k, g in ood.items()},
             "distribution": distribution.to_dict(), "invalid": invalid, "robot": args.robot}
    args.out.mkdir(parents=True, exist_ok=True)
    _write_json(args.out / "gaits.json", gaits)
    written = {"gaits": args.out / "gaits.json"}
    try:
        for part, walks in (("train", train), ("val", val), ("eval", evaluation), ("ood", ood)):
            if walks:
                plan_walks(walks, args.out / part, progress=True, workers=args.workers,
                           robot=args.robot)
                written[part] = args.out / part
    except KeyboardInterrupt:
        raise SystemExit(fail(SCRIPT, f"interrupted; the walks planned so far are kept in "
                                      f"{args.out}: run the same command to plan the rest",
                              EXIT_INTERRUPTED)) from None
    print(f"wrote {written.pop('gaits')}")
    for part, folder in written.items():
        count = len(gaits[part])
        print(f"wrote {count} {part} walk{'' if count == 1 else 's'} to {folder}")
    if invalid:
        print(f"skipped {len(invalid)} gaits the validator refuses (listed in gaits.json)")
    return gaits


if __name__ == "__main__":
    main()
