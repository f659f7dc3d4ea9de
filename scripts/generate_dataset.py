#!/usr/bin/env python3
"""Generate a planner dataset: sample walks, plan them with ADMM, roll the expert out on each
with DART noise, and write a Minari dataset.

    python scripts/generate_dataset.py --walks 100 --seed 0 --workers 2 --out out/datasets
    MINARI_DATASETS_PATH=out/datasets python -c "import minari; print(minari.load_dataset('hrp2walk/admm-expert-v0'))"
    # another robot (envs.robots): its own default id, talos_legs/admm-expert-v0
    python scripts/generate_dataset.py --robot talos_legs --walks 100 --workers 2 --out out/datasets

Run again with the same arguments after a crash or ``kill -9``: finished walks are kept, the
rest are run, and the dataset is the one an uninterrupted run writes. ``--backend ray`` runs
the walks as Ray tasks (``pip install -e ".[cluster]"``), on ``--ray-address`` or locally.
The library is ``demos`` (``demos/generate.py`` documents the layout and the guarantees).
"""

from __future__ import annotations

import argparse
import json
import logging
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (EXIT_BAD_ARGUMENT, EXIT_FAILED, EXIT_INTERRUPTED, ArgumentParser,  # noqa: E402
                  existing_file, fail, nonnegative_float, nonnegative_int, output_dir,
                  positive_int, probability)
from demos.distribution import WalkDistribution  # noqa: E402
from demos.generate import (BACKENDS, Terminated, check_run_settings,  # noqa: E402
                            default_dataset_id, generate)
from demos.walk import GenerationConfig  # noqa: E402
from envs.robots import ROBOTS  # noqa: E402

DEFAULT = GenerationConfig(n_walks=1)
SCRIPT = "generate_dataset.py"
EXIT_TERMINATED = 143
"""Exit status on SIGTERM (128 + 15, the shell's convention)."""
SETTING_FLAGS = {"n_walks": "--walks", "episodes_per_walk": "--episodes", "seed": "--seed",
                 "noise_std": "--noise-std", "reset_noise_scale": "--reset-noise",
                 "random_start": "--random-start", "max_admm_iterations": "--max-admm-iterations",
                 "workers": "--workers", "domain_randomization": "--domain-randomization",
                 "push": "--push", "robot": "--robot"}
"""The flag that sets each ``GenerationConfig`` field or ``check_run_settings`` argument."""


def name_flags(message: str) -> str:
    """``message`` with the setting it opens with (``n_walks must be ...``, as the config's and
    ``check_run_settings``' errors do) named by its flag (``--walks must be ...``)."""
    for field, flag in SETTING_FLAGS.items():
        if re.match(rf"{field}\b", message):
            return flag + message[len(field):]
    return message


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(__doc__)
    p.add_argument("--walks", type=positive_int, required=True,
                   help="number of walks sampled (N, walk indices 0..N-1)")
    p.add_argument("--robot", choices=sorted(ROBOTS), default=DEFAULT.robot,
                   help="the robot planned and walked (envs.robots); the default step-width "
                        "range follows it (its step width +- 0.02 m)")
    p.add_argument("--seed", type=nonnegative_int, default=DEFAULT.seed,
                   help="seeds every walk's gait and episode")
    p.add_argument("--episodes", type=positive_int, default=DEFAULT.episodes_per_walk,
                   help="expert episodes per walk (K)")
    p.add_argument("--workers", type=positive_int, default=1,
                   help="worker processes (or local Ray CPUs); the dataset does not depend on it")
    p.add_argument("--out", type=output_dir, default=Path("out/datasets"), metavar="FOLDER",
                   help="root folder of the dataset (its MINARI_DATASETS_PATH)")
    p.add_argument("--dataset-id", default=None,
                   help="Minari dataset id, (namespace/)name-v<version>; none: the robot's, "
                        f"{default_dataset_id()} for HRP-2, ROBOT/admm-expert-v0 for another")
    p.add_argument("--backend", choices=BACKENDS, default="process",
                   help="process: a pool of --workers processes on this machine; ray: Ray tasks")
    p.add_argument("--ray-address", default=None,
                   help="address of a running Ray cluster (e.g. ray://head:10001 or auto), with "
                        "--backend ray; none: a local instance with --workers CPUs")
    p.add_argument("--distribution", type=existing_file, default=None, metavar="FILE",
                   help="JSON file of WalkDistribution fields to override (ranges as [low, high]); "
                        "none: the defaults")
    p.add_argument("--noise-std", type=nonnegative_float, default=DEFAULT.noise_std,
                   help="std of the DART noise on the executed action [normalised torque, "
                        "actions in [-1, 1]]")
    p.add_argument("--random-start", type=probability, default=DEFAULT.random_start,
                   help="probability that an episode starts at a random time of its walk")
    p.add_argument("--reset-noise", type=nonnegative_float, default=DEFAULT.reset_noise_scale,
                   help="env reset_noise_scale: uniform noise at reset on joint angles [rad] "
                        "and velocities [rad/s, m/s]")
    p.add_argument("--domain-randomization", action="store_true",
                   help="env domain randomisation at its default ranges")
    p.add_argument("--push", action="store_true", help="env random pushes at their defaults")
    p.add_argument("--max-admm-iterations", type=positive_int, default=None, metavar="N",
                   help="cap on the planner's ADMM iterations (none: the planner's, with its "
                        "stopping test)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def parse_args(argv=None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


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
                            domain_randomization=args.domain_randomization, push=args.push,
                            robot=args.robot)


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("demos").setLevel(logging.INFO)
    try:  # every setting, before any walk is planned
        config = build_config(args)
        if args.dataset_id is None:
            args.dataset_id = default_dataset_id(config.robot)
        check_run_settings(args.out, args.dataset_id, args.backend, args.workers, args.ray_address)
    except (ValueError, TypeError) as exc:
        return fail(SCRIPT, name_flags(str(exc)), EXIT_BAD_ARGUMENT)
    try:
        summary = generate(config, args.out, args.dataset_id, backend=args.backend,
                           workers=args.workers, ray_address=args.ray_address,
                           progress=not args.no_progress)
    except Terminated:
        print(f"{SCRIPT}: stopped by SIGTERM; finished walks are kept, run the same command to "
              f"resume", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"{SCRIPT}: interrupted; finished walks are kept, run the same command to resume",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except ConnectionError as exc:
        return fail(SCRIPT, str(exc), EXIT_FAILED)
    print(json.dumps({k: v for k, v in summary.items() if k != "versions"}, indent=1))
    print(f"dataset: {args.out / args.dataset_id} (MINARI_DATASETS_PATH={args.out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
