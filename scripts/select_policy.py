"""Choose the policy to ship among training seeds, on validation walks only.

    python scripts/select_policy.py --candidates runs/ppo_w0/model.zip runs/ppo_w1/model.zip \\
        --references walks_whole/val --out out/selection.json --ship policies/pretrained/hrp2walk.zip

Each candidate is evaluated on the same validation walks and reset seeds under each
``--conditions`` (default: randomised + pushes, then nominal); the best by
``policies.selection.validation_score`` is written to ``--out`` with every candidate's
summaries and, with ``--ship``, copied there. Every candidate file is checked (an SB3 PPO zip
for its robot's env's spaces) and every walk loaded before the first episode.

The candidates are of one robot, the one their ``training_config`` names (HRP-2's legs for a
zip that names none); the validation walks must be planned for it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _cli import (EXIT_INTERRUPTED, ArgumentParser, existing_file, nonnegative_int,  # noqa: E402
                  output_file, positive_int, walking_references)

from policies.evaluation import (CONDITIONS, PolicyFileError, load_policy,  # noqa: E402
                                 load_references, write_json)
from policies.selection import select_best  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(__doc__, prog=Path(__file__).name)
    parser.add_argument("--candidates", type=existing_file, nargs="+", required=True,
                        metavar="ZIP", help="PPO zips (one per training seed or method)")
    parser.add_argument("--references", type=walking_references, required=True,
                        help="validation walks: a folder of .npz or one .npz (never the "
                             "evaluation walks)")
    parser.add_argument("--conditions", nargs="+", default=["randomized_push", "nominal"],
                        choices=tuple(CONDITIONS),
                        help="evaluation conditions, the first deciding the score, the others "
                             "breaking ties (policies.selection.validation_score)")
    parser.add_argument("--episodes", type=positive_int, default=2,
                        help="episodes per walk and condition")
    parser.add_argument("--seed", type=nonnegative_int, default=500,
                        help="reset seed of the first episode (episode e of walk w: SEED + "
                             "1000 w + e), the same for every candidate")
    parser.add_argument("--workers", type=positive_int, default=1,
                        help="candidates evaluated in parallel processes")
    parser.add_argument("--out", type=output_file(".json"), required=True,
                        help="the selection: every candidate's score and summaries, and the best")
    parser.add_argument("--ship", type=output_file(".zip"), default=None,
                        help="copy the best candidate's zip to this file")
    return parser


def main(argv=None) -> dict:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.references.is_dir():
        references = sorted(args.references.glob("*.npz"))
    else:
        references = [args.references]
    if args.ship is not None:
        ship = args.ship.resolve()
        if any(ship == c.resolve() for c in args.candidates):
            parser.error(f"argument --ship: {args.ship} is one of the --candidates; it would be "
                         "overwritten")
    robots = {}
    for candidate in args.candidates:
        try:
            robots[candidate] = load_policy(candidate).robot
        except PolicyFileError as exc:
            parser.error(f"argument --candidates: {exc}")
    if len(set(robots.values())) > 1:
        parser.error("argument --candidates: policies of different robots ("
                     + ", ".join(f"{c}: {r}" for c, r in robots.items()) + "); select among "
                     "policies of one robot")
    robot = next(iter(robots.values()))
    from planner.reference import ReferenceFileError
    try:
        load_references(references, robot)
    except ReferenceFileError as exc:
        parser.error(f"argument --references: {exc}")
    try:
        result = select_best(args.candidates, references, args.conditions, args.episodes,
                             args.seed, progress=args.workers == 1, workers=args.workers)
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted before every candidate was evaluated; nothing "
              "written (the selection is written at the end)", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None
    result["robot"] = robot
    write_json(args.out, result)
    written = [args.out]
    if args.ship is not None:
        args.ship.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.ship.with_name(f".{args.ship.name}.tmp")
        shutil.copyfile(result["best"], tmp)
        tmp.replace(args.ship)
        written.append(args.ship)
    for row in result["candidates"]:
        print(row["policy"], [round(x, 4) for x in row["score"]])
    print("best:", result["best"])
    print("wrote", ", ".join(map(str, written)) + (f" (a copy of {result['best']})"
                                                   if args.ship is not None else ""))
    return result


if __name__ == "__main__":
    main()
