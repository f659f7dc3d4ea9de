#!/usr/bin/env python3
"""Generate a planner dataset: sample walks, plan them with ADMM, roll the expert out on each
with DART noise, and write a Minari dataset.

    python scripts/generate_dataset.py --walks 100 --seed 0 --workers 2 --out out/datasets
    MINARI_DATASETS_PATH=out/datasets python -c "import minari; print(minari.load_dataset('hrp2walk/admm-expert-v0'))"

Run again with the same arguments after a crash or ``kill -9``: finished walks are kept, the
rest are run, and the dataset is the one an uninterrupted run writes. ``--backend ray`` runs
the walks as Ray tasks (``pip install -e ".[cluster]"``), on ``--ray-address`` or locally.
The library is ``demos`` (``demos/generate.py`` documents the layout and the guarantees).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from demos.distribution import WalkDistribution  # noqa: E402
from demos.generate import (BACKENDS, DEFAULT_DATASET_ID, Terminated,  # noqa: E402
                            check_run_settings, generate)
from demos.walk import GenerationConfig  # noqa: E402

DEFAULT = GenerationConfig(n_walks=1)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--walks", type=int, required=True, help="number of walks sampled (N)")
    p.add_argument("--seed", type=int, default=DEFAULT.seed, help="seeds every walk and episode")
    p.add_argument("--episodes", type=int, default=DEFAULT.episodes_per_walk,
                   help="expert episodes per walk (K)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (or local Ray CPUs)")
    p.add_argument("--out", type=Path, default=Path("out/datasets"),
                   help="root folder of the dataset (its MINARI_DATASETS_PATH)")
    p.add_argument("--dataset-id", default=DEFAULT_DATASET_ID, help="Minari dataset id")
    p.add_argument("--backend", choices=BACKENDS, default="process")
    p.add_argument("--ray-address", default=None,
                   help="address of a running Ray cluster (e.g. ray://head:10001 or auto); "
                        "none: a local instance with --workers CPUs")
    p.add_argument("--distribution", type=Path, default=None,
                   help="JSON file of WalkDistribution fields to override (ranges as [low, high])")
    p.add_argument("--noise-std", type=float, default=DEFAULT.noise_std,
                   help="DART noise on the executed action (normalised torque)")
    p.add_argument("--random-start", type=float, default=DEFAULT.random_start,
                   help="probability of a random start time")
    p.add_argument("--reset-noise", type=float, default=DEFAULT.reset_noise_scale,
                   help="env reset_noise_scale")
    p.add_argument("--domain-randomization", action="store_true",
                   help="env domain randomisation at its default ranges")
    p.add_argument("--push", action="store_true", help="env random pushes at their defaults")
    p.add_argument("--max-admm-iterations", type=int, default=None,
                   help="cap on ADMM iterations, >= 1 (default: the planner's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def build_config(args: argparse.Namespace) -> GenerationConfig:
    """The run's config from the arguments; ``ValueError`` naming a bad one."""
    distribution = WalkDistribution()
    if args.distribution is not None:
        try:
            distribution = WalkDistribution.from_file(args.distribution)
        except ValueError as exc:
            raise ValueError(f"--distribution: {exc}") from exc
    return GenerationConfig(n_walks=args.walks, seed=args.seed, episodes_per_walk=args.episodes,
                            distribution=distribution, noise_std=args.noise_std,
                            reset_noise_scale=args.reset_noise, random_start=args.random_start,
                            max_admm_iterations=args.max_admm_iterations,
                            domain_randomization=args.domain_randomization, push=args.push)


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("demos").setLevel(logging.INFO)
    try:  # every setting, before any walk is planned
        config = build_config(args)
        check_run_settings(args.out, args.dataset_id, args.backend, args.workers, args.ray_address)
    except (ValueError, TypeError) as exc:
        print(f"generate_dataset.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        summary = generate(config, args.out, args.dataset_id, backend=args.backend,
                           workers=args.workers, ray_address=args.ray_address,
                           progress=not args.no_progress)
    except Terminated:
        print("generate_dataset.py: stopped by SIGTERM; finished walks are kept, run the same "
              "command to resume", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("generate_dataset.py: interrupted; finished walks are kept, run the same command "
              "to resume", file=sys.stderr)
        return 130
    except ConnectionError as exc:
        print(f"generate_dataset.py: error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps({k: v for k, v in summary.items() if k != "versions"}, indent=1))
    print(f"dataset: {args.out / args.dataset_id} (MINARI_DATASETS_PATH={args.out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
