"""Train a policy: behaviour cloning, DAgger or PPO fine-tuning (``policies/``).

    # BC on DART demonstrations collected here on the training walks (or --dataset ID|.npz)
    python scripts/train.py --algo bc --references walks/train --demo-episodes 96 --out runs/bc --seed 0
    # BC on a Minari dataset of scripts/generate_dataset.py (a folder, or an id with its root);
    # the training walks default to the dataset's own references/
    python scripts/train.py --algo bc --dataset out/datasets/hrp2walk/admm-expert-v0 --out runs/bc
    # DAgger from the clone, the BC data as the initial aggregate; the round kept is the best on
    # validation walks of the training distribution (never evaluation walks)
    python scripts/train.py --algo dagger --init runs/bc/model.zip --dataset runs/bc/dataset.npz \\
        --references walks/train --validation-references walks/val --rounds 4 --out runs/dagger --seed 0
    # PPO fine-tuning from the DAgger policy (SubprocVecEnv, random starts)
    python scripts/train.py --algo ppo --init runs/dagger/model.zip --references walks/train \\
        --timesteps 100000 --out runs/ppo --seed 0
    # another robot (envs.robots): read from a dataset of generate_dataset.py --robot
    python scripts/train.py --algo bc --dataset out/datasets/talos_legs/admm-expert-v0 --out runs/bc_talos

The robot is the one the data names: a Minari dataset's metadata (HRP-2's legs where it names
none), a ``--demo-episodes`` run's ``dataset.npz``, the ``--init`` policy's ``training_config``
(HRP-2's where it names none), else ``--robot``, else HRP-2's legs; ``--robot`` or an input
naming another robot than the others is refused. The envs are the robot's, every walk must be
planned for it, and the policy records it as ``training_config["robot"]``.

Writes ``OUT/model.zip`` (an SB3 PPO zip: ``PPO.load`` opens it; normalisation and
``training_config`` inside), ``OUT/metrics.json``, ``OUT/learning_curve.png`` and TensorBoard
logs under ``OUT/tb``, and prints what it wrote. Every argument and file (the datasets, the
walks, the ``--init`` policy and its spaces, what ``--out`` already holds) is checked before
any work: a bad one ends the command with one line naming the flag and exit status 2, and
nothing written. A flag of another algorithm (``--timesteps`` with ``--algo bc``) is refused,
not ignored; ``--n-envs`` is PPO's number of envs, not a ``--workers`` count (it changes the
rollouts, so the result).

Ctrl-C keeps what is done and exits with status 130; the same command run again resumes:

- BC: ``OUT/model.zip`` is the best validation epoch so far at any time, and
  ``OUT/bc_checkpoint.pt`` the whole training state after the last finished epoch (weights,
  Adam's moments, the shuffling generator, the curves). Ctrl-C writes ``OUT/metrics.json``
  (``"interrupted": true``, the epochs run); the resumed run continues from the last
  finished epoch and ends as an uninterrupted one would. Demonstrations collected with
  ``--demo-episodes`` are saved per episode in ``OUT/demonstrations/`` as they finish, and
  gathered in ``OUT/dataset.npz`` at the end of the collection. A larger ``--max-epochs``
  or ``--patience`` continues a finished run; other settings or data are refused (another
  ``--out``, or delete it).
- DAgger: each round is kept under ``OUT/rounds`` as it finishes.
- PPO: nothing is kept (no checkpoints); the run starts again.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.robots import ROBOTS  # noqa: E402
from _cli import (EXIT_FAILED, EXIT_INTERRUPTED, ArgumentParser, existing_dir,  # noqa: E402
                  existing_file, fail, nonnegative_float, nonnegative_int, output_dir,
                  positive_float, positive_int, probability, walking_references)

SCRIPT = "train.py"
DEFAULT_ROBOT = "hrp2_legs"
"""The robot of a run whose inputs name none (``envs.robots.HRP2_LEGS``)."""
CHECKPOINT = "bc_checkpoint.pt"
DEMONSTRATIONS = "demonstrations"
ROBUSTNESS_CONDITIONS = ("nominal", "randomized", "randomized_push", "randomized_hard_push")
EXPERT_SOLVER = {"time_limit": 1e6}
"""The expert's QP with iteration caps only: its labels do not depend on the machine's load."""
ONLY_FOR = {"init": ("dagger", "ppo"),
            **dict.fromkeys(("dataset", "patience", "lr", "batch_size"), ("bc", "dagger")),
            **dict.fromkeys(("demo_episodes", "noise_std", "demo_random_start", "max_epochs"),
                            ("bc",)),
            **dict.fromkeys(("validation_references", "validation_episodes",
                             "validation_condition", "rounds", "episodes_per_round", "beta0",
                             "beta_decay", "refit_epochs"), ("dagger",)),
            **dict.fromkeys(("domain_randomization", "push", "push_force"), ("dagger", "ppo")),
            **dict.fromkeys(("timesteps", "n_envs", "n_steps", "ppo_lr", "warmup_updates",
                             "warmup_critic_lr", "warmup_critic_epochs", "random_start"),
                            ("ppo",))}
"""Flags that mean something for some algorithms only: given another value than the default
with another algorithm, they are refused rather than silently ignored. (``--net-arch`` is
documented as BC's: DAgger and PPO keep the ``--init`` policy's.)"""


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(__doc__, prog=SCRIPT)
    parser.add_argument("--algo", required=True, choices=["bc", "dagger", "ppo"],
                        help="bc: behaviour cloning of the expert's labels; dagger: DAgger rounds "
                             "from --init; ppo: PPO fine-tuning of --init")
    parser.add_argument("--dataset", default=None, metavar="FOLDER|ID|NPZ",
                        help="demonstrations: a Minari dataset folder (the one holding data/), a "
                             "Minari dataset id under --dataset-root, or a .npz of policies.data "
                             "(e.g. a BC run's dataset.npz); bc: the data to clone, dagger: the "
                             "initial aggregate")
    parser.add_argument("--dataset-root", type=existing_dir, default=None, metavar="FOLDER",
                        help="root folder of Minari dataset ids (generate_dataset.py's --out); "
                             "without it, MINARI_DATASETS_PATH")
    parser.add_argument("--references", type=walking_references, default=None, metavar="WALKS",
                        help="training walks: a folder of .npz or one .npz; without it, a Minari "
                             "--dataset's references/, else the shipped walk")
    parser.add_argument("--validation-references", type=walking_references, default=None, metavar="WALKS",
                        help="held-out walks of the training distribution (a folder of .npz or "
                             "one .npz): DAgger keeps the round that does best on them")
    parser.add_argument("--validation-episodes", type=positive_int, default=1,
                        help="episodes per validation walk and DAgger round")
    parser.add_argument("--validation-condition", choices=ROBUSTNESS_CONDITIONS, default=None,
                        help="condition of DAgger's validation episodes; without it, "
                             "randomized_push with --domain-randomization --push, randomized with "
                             "--domain-randomization alone, else nominal")
    parser.add_argument("--domain-randomization", action="store_true",
                        help="domain randomisation in DAgger's and PPO's rollouts")
    parser.add_argument("--push", action="store_true",
                        help="random pushes in DAgger's and PPO's rollouts")
    parser.add_argument("--push-force", type=nonnegative_float, nargs=2, default=None,
                        metavar=("LOW", "HIGH"),
                        help="push magnitudes [N] of the rollouts instead of the default range "
                             "(envs.robustness.PushSettings.force, 50-150 N); needs --push")
    parser.add_argument("--init", type=existing_file, default=None, metavar="ZIP",
                        help="SB3 PPO zip to start from (dagger, ppo): a BC or DAgger model.zip, "
                             "checked against the env's spaces")
    parser.add_argument("--robot", choices=sorted(ROBOTS), default=None,
                        help="the robot trained for (envs.robots); none: the one --dataset or "
                             "--init names, else hrp2_legs. Refused when they name another")
    parser.add_argument("--out", type=output_dir, required=True, metavar="FOLDER",
                        help="run folder, e.g. runs/NAME (created when the first file is written; "
                             "a folder of an interrupted run is resumed)")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="seed of the validation split, the initialisation, the shuffling and "
                             "the rollouts")
    parser.add_argument("--threads", type=positive_int, default=1,
                        help="torch threads of this process (CPU)")
    parser.add_argument("--quiet", action="store_true",
                        help="no progress bars and no summary JSON: only the result and what was "
                             "written")
    g = parser.add_argument_group("BC (and the DAgger refit)")
    g.add_argument("--demo-episodes", type=nonnegative_int, default=0,
                   help="bc: collect this many DART episodes of the expert on --references "
                        "(instead of --dataset)")
    g.add_argument("--noise-std", type=nonnegative_float, default=0.05,
                   help="DART noise of collected demos: standard deviation [normalised torque] "
                        "added to the executed actions (the labels stay clean)")
    g.add_argument("--demo-random-start", type=probability, default=0.5,
                   help="probability that a collected episode starts at a random time of its walk "
                        "(else at its start)")
    g.add_argument("--net-arch", type=positive_int, nargs="+", default=[256, 256],
                   metavar="WIDTH",
                   help="hidden layers [units] of the actor and of the critic (bc; dagger and ppo "
                        "keep --init's)")
    g.add_argument("--max-epochs", type=positive_int, default=200,
                   help="at most this many BC epochs [passes over the training split]")
    g.add_argument("--patience", type=positive_int, default=20,
                   help="early stopping: stop after this many epochs without a lower validation "
                        "MSE (the best epoch is kept)")
    g.add_argument("--lr", type=positive_float, default=1e-3,
                   help="Adam learning rate of BC and of the DAgger refit")
    g.add_argument("--batch-size", type=positive_int, default=256,
                   help="samples per Adam step of BC and of the DAgger refit")
    g = parser.add_argument_group("DAgger")
    g.add_argument("--rounds", type=positive_int, default=4,
                   help="DAgger rounds (a larger count extends a finished run)")
    g.add_argument("--episodes-per-round", type=positive_int, default=12,
                   help="episodes collected with the β-mixture per round")
    g.add_argument("--beta0", type=probability, default=0.5,
                   help="β of round 0: probability that a step executes the expert's action "
                        "rather than the policy's")
    g.add_argument("--beta-decay", type=probability, default=0.5,
                   help="β of round i is beta0 · beta_decay^i")
    g.add_argument("--refit-epochs", type=positive_int, default=60,
                   help="at most this many epochs of each round's refit (with --patience)")
    g = parser.add_argument_group("PPO")
    g.add_argument("--timesteps", type=positive_int, default=100_000,
                   help="env steps of PPO fine-tuning [control steps of 20 ms], all envs together")
    g.add_argument("--n-envs", type=positive_int, default=2,
                   help="parallel envs (one process each); also the rollout's size, "
                        "n_envs × n_steps steps, so it changes the result (unlike a --workers)")
    g.add_argument("--n-steps", type=positive_int, default=1024,
                   help="env steps per env and rollout [control steps of 20 ms]")
    g.add_argument("--ppo-lr", type=positive_float, default=1e-5,
                   help="PPO's Adam learning rate (small: the actor starts from a good clone)")
    g.add_argument("--warmup-updates", type=nonnegative_int, default=10,
                   help="first PPO updates with the actor frozen: only the critic learns "
                        "(0: none)")
    g.add_argument("--warmup-critic-lr", type=nonnegative_float, default=1e-3,
                   help="learning rate of the extra critic regression during the warm-up "
                        "(0: PPO's updates only)")
    g.add_argument("--warmup-critic-epochs", type=nonnegative_int, default=10,
                   help="epochs of that regression per warm-up rollout [passes over the rollout]")
    g.add_argument("--random-start", type=probability, default=0.5,
                   help="probability that a PPO episode starts at a random time of its walk")
    return parser


@dataclass
class _Inputs:
    """What the checks found, for the work that follows."""

    robot: str
    """The robot trained for (a name of ``envs.robots.ROBOTS``)."""
    reference: str | None
    """The training walks (a file or a folder), None: the shipped walk."""
    validation: list[Path] | None
    dataset_record: dict | None
    demos: object | None
    """The demonstrations to clone (bc) or to start the aggregate from (dagger)."""
    env: object
    """An ``HRP2WalkEnv`` on the training walks (for DAgger: its rollout env)."""
    bc_config: object
    demo_settings: dict | None
    """How --demo-episodes' episodes are made (saved with them)."""
    resumed: object | None
    """The BC checkpoint this run resumes from."""


def _check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> _Inputs:
    """Every check that can fail before any work: each failure is ``parser.error`` (one line
    naming the flag, exit status 2), nothing is written."""
    for dest, algos in ONLY_FOR.items():
        if args.algo not in algos and getattr(args, dest) != parser.get_default(dest):
            parser.error(f"argument --{dest.replace('_', '-')}: applies to --algo "
                         f"{' and '.join(algos)}, not {args.algo}")
    if args.algo in ("dagger", "ppo") and args.init is None:
        parser.error(f"argument --init: --algo {args.algo} needs --init (a BC or DAgger model.zip)")
    if args.algo == "bc" and (args.dataset is None) == (args.demo_episodes == 0):
        parser.error("argument --dataset: --algo bc needs --dataset or --demo-episodes N "
                     "(one of them)")
    if args.push_force is not None and not args.push:
        parser.error("argument --push-force: needs --push")
    if args.dataset_root is not None and args.dataset is None:
        parser.error("argument --dataset-root: needs --dataset (a Minari dataset id under it)")
    push = args.push or None
    if args.push_force is not None:
        from envs.robustness import PushSettings
        try:
            push = PushSettings(force=tuple(args.push_force))
        except ValueError as exc:
            parser.error(f"argument --push-force: {exc}")

    demos, dataset_record, dataset_walks = None, None, None
    if args.dataset is not None:
        demos, dataset_record, dataset_walks = _load_dataset(parser, args)
    walks = args.references or dataset_walks  # (a Minari dataset's own walks by default)
    reference = None if walks is None else str(walks)
    validation = (None if args.validation_references is None
                  else sorted(args.validation_references.glob("*.npz"))
                  if args.validation_references.is_dir() else [args.validation_references])
    init, init_robot = None, None
    if args.init is not None:  # its format first: a file that is no SB3 zip fails at once
        from policies.policy_file import PolicyFileError, load_ppo, policy_robot
        try:
            init_robot = policy_robot(args.init)
        except PolicyFileError as exc:
            parser.error(f"argument --init: {exc}")
    robot = _robot(parser, args, None if dataset_record is None else dataset_record.get("robot"),
                   init_robot)

    from envs.hrp2_walk import HRP2WalkEnv
    from planner.errors import ReferenceFileError
    robustness = {"domain_randomization": args.domain_randomization or None, "push": push}
    try:
        env = (HRP2WalkEnv(reference=reference, expert_solver=EXPERT_SOLVER, robot=robot,
                           **robustness)
               if args.algo == "dagger" else HRP2WalkEnv(reference=reference, robot=robot))
    except ReferenceFileError as exc:
        parser.error(f"argument {'--references' if args.references else '--dataset'}: {exc}"
                     f"{_other_robot(walks, robot)}")
    if validation is not None:
        try:
            HRP2WalkEnv(reference=args.validation_references, robot=robot).close()
        except ReferenceFileError as exc:
            parser.error(f"argument --validation-references: {exc}"
                         f"{_other_robot(args.validation_references, robot)}")
    if demos is not None:
        _check_dims(parser, "--dataset", args.dataset, demos, env)
    if args.init is not None:  # the spaces: from the zip's stored shapes before SB3 loads it
        try:
            init = load_ppo(args.init, env.observation_space, env.action_space)
        except PolicyFileError as exc:
            parser.error(f"argument --init: {exc}")

    from policies.bc import BCConfig
    bc_config = BCConfig(net_arch=tuple(args.net_arch), max_epochs=args.max_epochs,
                         patience=args.patience, learning_rate=args.lr,
                         batch_size=args.batch_size, seed=args.seed)
    demo_settings, resumed = None, None
    if args.algo == "bc":
        if args.demo_episodes:
            demo_settings = {"noise_std": args.noise_std, "seed": args.seed * 100_000,
                             "random_start": args.demo_random_start, "references": reference,
                             "expert_solver": EXPERT_SOLVER,
                             # (HRP-2's: none, as before robots, so that those runs resume)
                             **({} if robot == DEFAULT_ROBOT else {"robot": robot})}
            demos = _collected_demos(parser, args, demo_settings, env)
        if demos is not None:
            resumed = _check_checkpoint(parser, args, bc_config, demos)
    elif args.algo == "dagger":
        from policies.dagger import RunMismatchError, check_run_folder
        try:
            check_run_folder(args.out / "rounds", args.init, _dagger_config(args),
                             0 if demos is None else len(demos), validation,
                             args.validation_episodes, _validation_condition(args))
        except RunMismatchError as exc:
            parser.error(f"argument --out: {exc}")
    return _Inputs(robot, reference, validation, dataset_record, demos, env, bc_config,
                   demo_settings, resumed)


def _other_robot(walks, robot: str) -> str:
    """For a message: ``" (these walks name robot X, this run trains Y)"`` where the walks
    (a file or folder) name another robot than the run's, else nothing."""
    from policies.walks import walks_robot
    named = None if walks is None else walks_robot(walks)
    return "" if named in (None, robot) else f" (these walks name robot {named}, this run " \
                                              f"trains {robot})"


def _robot(parser, args, dataset_robot: str | None, init_robot: str | None) -> str:
    """The robot of the run: the one --robot, --dataset and --init name (each may name none),
    HRP-2's legs where none does; two that differ are refused (``parser.error`` naming them)."""
    named = [(flag, robot) for flag, robot in (("--robot", args.robot),
                                               ("--dataset", dataset_robot),
                                               ("--init", init_robot)) if robot is not None]
    what = {"--robot": lambda r: r, "--dataset": lambda r: f"{args.dataset} holds demonstrations "
            f"of {r}", "--init": lambda r: f"{args.init} is a policy of {r}"}
    for flag, robot in named[1:]:
        if robot != named[0][1]:
            first, value = named[0]
            parser.error(f"argument {first}: {what[first](value)}, but {flag} "
                         f"{what[flag](robot)}; give inputs of one robot")
    return named[0][1] if named else DEFAULT_ROBOT


def _load_dataset(parser, args) -> tuple:
    """The --dataset's demonstrations, its record (path, SHA-256 and the robot it names, None
    for an .npz without settings) for the run's config, and a Minari dataset's references/
    folder (the default training walks; None: none)."""
    import hashlib
    from policies.data import (DatasetFileError, dataset_robot, dataset_sha256,
                               demonstrations_robot, load_demonstrations, minari_dataset_folder)
    try:
        if str(args.dataset).endswith(".npz"):
            path = Path(args.dataset)
            demos = load_demonstrations(path)
            record = {"source": str(args.dataset), "file": str(path.resolve()),
                      "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                      "robot": demonstrations_robot(path)}
            walks = None
        else:
            demos = load_demonstrations(args.dataset, args.dataset_root)
            folder = minari_dataset_folder(args.dataset, args.dataset_root)
            record = {"source": str(args.dataset), "folder": str(folder),
                      "sha256": dataset_sha256(folder), "robot": dataset_robot(folder)["name"]}
            walks = folder / "references" if (folder / "references").is_dir() else None
    except (FileNotFoundError, DatasetFileError) as exc:
        parser.error(f"argument --dataset: {exc}")
    if len(demos) == 0:
        parser.error(f"argument --dataset: {args.dataset} holds no samples")
    if record["robot"] is not None and record["robot"] not in ROBOTS:
        parser.error(f"argument --dataset: {args.dataset} holds demonstrations of robot "
                     f"{record['robot']!r}, which is not one of {', '.join(ROBOTS)}")
    return demos, record, walks


def _check_dims(parser, flag: str, source, demos, env) -> None:
    obs, act = env.observation_space.shape[0], env.action_space.shape[0]
    if demos.observations.shape[1] != obs or demos.labels.shape[1] != act:
        parser.error(f"argument {flag}: {source} has observations of {demos.observations.shape[1]} "
                     f"and labels of {demos.labels.shape[1]} entries, the env's spaces {obs} and "
                     f"{act}: demonstrations of another env or another version of it")


def _collected_demos(parser, args, settings: dict, env):
    """The run folder's demonstrations if it holds the complete collection this run asks for
    (None: they are to be collected), after refusing episodes collected with other settings."""
    from policies.data import (DatasetFileError, Demonstrations, settings_difference,
                               stored_episodes)
    try:
        stored_episodes(args.out / DEMONSTRATIONS, settings)
    except DatasetFileError as exc:
        parser.error(f"argument --out: {exc}")
    path = args.out / "dataset.npz"
    want = {**settings, "episodes": args.demo_episodes}
    have = Demonstrations.read_settings(path) if path.is_file() else None
    if have == want:
        try:
            demos = Demonstrations.load(path)
        except DatasetFileError as exc:
            parser.error(f"argument --out: {exc}")
        _check_dims(parser, "--out", path, demos, env)
        return demos
    if (args.out / CHECKPOINT).exists():
        what = ("are missing" if not path.is_file() else
                f"were collected with other settings: {settings_difference(have, want)}")
        parser.error(f"argument --out: {args.out} holds a BC run whose demonstrations "
                     f"({path.name}) {what}; use another --out, or the same settings to resume")
    return None


BC_FLAGS = {"net_arch": "--net-arch", "learning_rate": "--lr", "batch_size": "--batch-size",
            "seed": "--seed"}
"""The flag of each :class:`policies.bc.BCConfig` field that train.py sets and a resumed run
must keep (``max_epochs`` and ``patience`` may change)."""


def _check_checkpoint(parser, args, bc_config, demos):
    """The BC checkpoint in --out this run resumes (None: none); one of another run is refused."""
    from policies.bc import CheckpointMismatchError, check_checkpoint, data_fingerprint
    path = args.out / CHECKPOINT
    try:
        return check_checkpoint(path, bc_config, data_fingerprint(
            demos.observations, demos.labels, demos.episode_ids))
    except CheckpointMismatchError as exc:
        if exc.key is None:
            what = "other demonstrations than this run's"
        else:
            def flag(value):
                shown = " ".join(map(str, value)) if isinstance(value, list) else value
                return f"{BC_FLAGS.get(exc.key, exc.key)} {shown}"
            what = f"{flag(exc.saved)} (this run: {flag(exc.wanted)})"
        parser.error(f"argument --out: {args.out} holds a BC run ({path.name}) with {what}: "
                     "use another --out, or the same settings to resume")
    except ValueError as exc:  # not a checkpoint
        parser.error(f"argument --out: {exc}")


def _dagger_config(args):
    from policies.dagger import DAggerConfig
    return DAggerConfig(rounds=args.rounds, episodes_per_round=args.episodes_per_round,
                        beta0=args.beta0, beta_decay=args.beta_decay, seed=args.seed)


def _validation_condition(args) -> str:
    from policies.evaluation import condition_name
    # (the default pushes' condition also for --push-force; pushes alone: nominal)
    return (args.validation_condition
            or condition_name(args.domain_randomization, args.push) or "nominal")


def _plot(path: Path, curves: dict[str, tuple[list, list]], xlabel: str, ylabel: str, title: str,
          logy: bool = False) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from planner.plots import save_figure
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, (x, y) in curves.items():
        ax.plot(x, y, marker="." if len(x) < 30 else None, label=label)
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    save_figure(fig, path, dpi=100)


def _plot_bc(path: Path, train_loss: list, val_loss: list) -> None:
    epochs = list(range(1, len(train_loss) + 1))
    _plot(path, {"train": (epochs, train_loss), "validation": (epochs, val_loss)},
          "epoch", "MSE of the Gaussian mean", "behaviour cloning", logy=True)


def _plot_ppo(path: Path, episodes: list) -> None:
    """Completion and return of the training episodes, moving means over ~1/20 of them (no
    padding at the ends)."""
    import numpy as np
    window = max(1, len(episodes) // 20)
    kernel = np.ones(window) / window
    steps = [e[0] for e in episodes][window - 1:]
    completed = np.convolve([float(e[3]) for e in episodes], kernel, mode="valid").tolist()
    returns = np.convolve([e[1] / 200 for e in episodes], kernel, mode="valid").tolist()
    _plot(path, {f"completed (moving mean of {window} episodes)": (steps, completed),
                 "return / 200": (steps, returns)}, "timestep", "", "PPO fine-tuning")


def _write_json(path: Path, obj: dict) -> Path:
    """``obj`` as JSON at ``path``, atomically (a temporary file, then renamed)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=float) + "\n")
    os.replace(tmp, path)
    return path


def _bc_metrics(train_loss: list, val_loss: list, best_epoch: int, initial_val_loss: float
                ) -> dict:
    """The BC fields of metrics.json (``best_epoch`` 0-based, −1: the initial weights)."""
    return {"epochs": len(train_loss), "best_epoch": best_epoch,
            "initial_val_mse": initial_val_loss,
            "best_val_mse": min([initial_val_loss] + list(val_loss)),
            "train_loss": list(train_loss), "val_loss": list(val_loss)}


Written = list[tuple[Path, str]]
"""What a run wrote: each path and what it holds (printed at the end)."""


def _run_bc(args, inputs: _Inputs, config: dict, metrics: dict, progress: bool) -> Written:
    from policies.bc import save_model, train_bc
    from policies.data import collect_demonstrations
    out = args.out
    start = time.perf_counter()
    demos = inputs.demos
    written = []
    if demos is None:  # --demo-episodes, not (completely) collected yet
        from envs.hrp2_walk import HRP2WalkEnv
        env = HRP2WalkEnv(reference=inputs.reference, random_start=args.demo_random_start,
                          expert_solver=EXPERT_SOLVER, robot=inputs.robot)
        demos = collect_demonstrations(env, args.demo_episodes, args.noise_std,
                                       seed=args.seed * 100_000, progress=progress,
                                       episodes_dir=out / DEMONSTRATIONS,
                                       settings=inputs.demo_settings)
        demos.save(out / "dataset.npz", settings={**inputs.demo_settings,
                                                  "episodes": args.demo_episodes})
        shutil.rmtree(out / DEMONSTRATIONS, ignore_errors=True)  # now in dataset.npz
    if args.demo_episodes:
        written.append((out / "dataset.npz", f"the {demos.n_episodes} demonstration episodes "
                                             f"({len(demos)} samples; --dataset of DAgger)"))
    metrics.update(samples=len(demos), episodes=demos.n_episodes,
                   collect_s=time.perf_counter() - start,
                   resumed_from_epoch=0 if inputs.resumed is None else inputs.resumed.epochs)
    result = train_bc(demos.observations, demos.labels, demos.episode_ids, inputs.bc_config,
                      env=inputs.env, tensorboard_log=out / "tb" / "bc", progress=progress,
                      extra_config=config, checkpoint=out / CHECKPOINT,
                      best_model=out / "model.zip")
    save_model(result.model, out / "model.zip")
    _plot_bc(out / "learning_curve.png", result.train_loss, result.val_loss)
    metrics.update(fit_s=result.wall_s, resumed_from_epoch=result.resumed_from_epoch,
                   **_bc_metrics(result.train_loss, result.val_loss, result.best_epoch,
                                 result.initial_val_loss))
    best = ("the initial weights" if result.best_epoch < 0
            else f"epoch {result.best_epoch + 1} of {len(result.train_loss)}")
    written[:0] = [(out / "model.zip", f"the policy: the best validation epoch ({best}, "
                                       f"validation MSE {metrics['best_val_mse']:.4g})"),
                   (out / CHECKPOINT, "the training state (resumes the run; a larger "
                                      "--max-epochs continues it)")]
    written.append((out / "learning_curve.png", "training and validation MSE per epoch"))
    return written


def _run_dagger(args, inputs: _Inputs, config: dict, metrics: dict, progress: bool) -> Written:
    from policies.bc import BCConfig, save_model
    from policies.dagger import run_dagger
    out = args.out
    condition = _validation_condition(args)
    metrics["validation_condition"] = config["validation_condition"] = condition
    refit = BCConfig(**{**asdict(inputs.bc_config), "max_epochs": args.refit_epochs})
    result = run_dagger(inputs.env, args.init, out / "rounds", _dagger_config(args), refit,
                        initial=inputs.demos, progress=progress, extra_config=config,
                        validation_references=inputs.validation,
                        validation_episodes=args.validation_episodes,
                        validation_condition=condition)
    save_model(result.model, out / "model.zip")
    from torch.utils.tensorboard import SummaryWriter
    writer = SummaryWriter(str(out / "tb" / "dagger"))
    for r in result.rounds:
        for key in ("val_mse", "completed", "aggregate_states", "beta"):
            writer.add_scalar(f"dagger/{key}", r[key], r["round"])
    writer.close()
    rounds = [r["round"] for r in result.rounds]
    _plot(out / "learning_curve.png",
          {"episodes completed during collection / episodes":
           (rounds, [r["completed"] / r["episodes"] for r in result.rounds]),
           "refit validation MSE × 100": (rounds, [100 * r["val_mse"] for r in result.rounds]),
           **({"success on the validation walks": (
               rounds, [r["validation"]["success_rate"] for r in result.rounds])}
              if inputs.validation is not None else {})},
          "round", "", f"DAgger (kept: round {result.best_round})")
    metrics.update(rounds=result.rounds, aggregate_states=len(result.dataset),
                   best_round=result.best_round)
    kept = ("the best on the validation walks" if inputs.validation is not None
            else "the last (no --validation-references)")
    return [(out / "model.zip", f"the policy of round {result.best_round} of "
                                f"{len(result.rounds)}: {kept}"),
            (out / "rounds", "each round's new states, policy and round.json (resumes the run)"),
            (out / "learning_curve.png", "completion and refit MSE per round")]


def _run_ppo(args, inputs: _Inputs, config: dict, metrics: dict, progress: bool) -> Written:
    from policies.bc import save_model
    from policies.finetune import PPOConfig, finetune
    out = args.out
    ppo = PPOConfig(total_timesteps=args.timesteps, n_envs=args.n_envs,
                       n_steps=args.n_steps, learning_rate=args.ppo_lr,
                       warmup_updates=args.warmup_updates,
                       warmup_critic_lr=args.warmup_critic_lr,
                       warmup_critic_epochs=args.warmup_critic_epochs,
                       random_start=args.random_start,
                       domain_randomization=args.domain_randomization, push=args.push,
                       push_force=None if args.push_force is None else tuple(args.push_force),
                       seed=args.seed)
    result = finetune(args.init, inputs.reference, ppo, tensorboard_log=out / "tb",
                      progress=progress, extra_config=config, robot=inputs.robot)
    save_model(result.model, out / "model.zip")
    eps = result.episodes
    written = [(out / "model.zip", f"the fine-tuned policy ({args.timesteps} timesteps)")]
    if eps:
        _plot_ppo(out / "learning_curve.png", eps)
        written.append((out / "learning_curve.png", "completion and return of the training "
                                                    "episodes"))
    metrics.update(episodes=len(eps), completed=int(sum(e[3] for e in eps)),
                   train_wall_s=result.wall_s, episode_log=eps)
    return written


def _remove_empty_folders(folder: Path) -> None:
    """Remove ``folder`` and the folders under it that hold no file (a failed run's leftovers)."""
    if not folder.is_dir():
        return
    for sub in sorted((p for p in folder.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
        if not any(sub.iterdir()):
            sub.rmdir()
    if not any(folder.iterdir()):
        folder.rmdir()


def _interrupted(args, metrics: dict, out_existed: bool) -> int:
    """Ctrl-C during the work: say what was kept (writing BC's metrics.json and curve from its
    checkpoint), remove what this run created if it is empty, and return exit status 130."""
    out = args.out
    kept: list[str] = []
    if args.algo == "bc" and (out / CHECKPOINT).exists():
        from policies.bc import read_checkpoint
        checkpoint = read_checkpoint(out / CHECKPOINT)
        metrics.update(interrupted=True, resumed_from_epoch=metrics.get("resumed_from_epoch", 0),
                       **_bc_metrics(checkpoint.train_loss, checkpoint.val_loss,
                                     checkpoint.best_epoch, checkpoint.initial_val_loss))
        _write_json(out / "metrics.json", metrics)
        if checkpoint.train_loss:
            _plot_bc(out / "learning_curve.png", checkpoint.train_loss, checkpoint.val_loss)
        best = ("the initial weights" if checkpoint.best_epoch < 0
                else f"epoch {checkpoint.best_epoch + 1}")
        kept.append(f"{out / 'model.zip'} (the best validation epoch so far: {best}, validation "
                    f"MSE {metrics['best_val_mse']:.4g}), {out / 'metrics.json'} and "
                    f"{out / CHECKPOINT} after {checkpoint.epochs} of at most "
                    f"{args.max_epochs} epochs")
    elif args.algo == "bc" and (out / DEMONSTRATIONS).is_dir():
        n = len(list((out / DEMONSTRATIONS).glob("episode_*.npz")))
        kept.append(f"{n} of {args.demo_episodes} demonstration episodes in {out / DEMONSTRATIONS}")
    elif args.algo == "dagger" and (out / "rounds").is_dir():
        n = len(list((out / "rounds").glob("round_???")))
        if n:
            kept.append(f"{n} finished DAgger round{'s' if n != 1 else ''} in {out / 'rounds'}")
    if not out_existed:
        _remove_empty_folders(out)
    if args.algo == "ppo":
        logs = f" but the TensorBoard logs in {out / 'tb'}" if (out / "tb").is_dir() else ""
        print(f"{SCRIPT}: interrupted: PPO fine-tuning keeps no checkpoint, nothing kept{logs}; "
              "the same command starts it again", file=sys.stderr)
    elif kept:
        print(f"{SCRIPT}: interrupted: kept {'; '.join(kept)}; the same command resumes",
              file=sys.stderr)
    else:
        print(f"{SCRIPT}: interrupted before anything was finished; nothing kept", file=sys.stderr)
    return EXIT_INTERRUPTED


def main(argv=None) -> dict:
    """Parse and check the arguments, train, write the run folder; returns the metrics.
    A bad argument raises ``SystemExit(2)``, Ctrl-C ``SystemExit(130)``, a failure of the
    work ``SystemExit(1)`` (each after one line on stderr)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    out_existed = args.out.exists()
    try:
        inputs = _check(parser, args)
    except KeyboardInterrupt:
        print(f"{SCRIPT}: interrupted while checking the inputs; nothing written", file=sys.stderr)
        raise SystemExit(EXIT_INTERRUPTED) from None

    import torch
    torch.set_num_threads(args.threads)
    progress = not args.quiet
    config = {"command": shlex.join(["scripts/train.py", *argv]), "seed": args.seed,
              "robot": inputs.robot, "references": inputs.reference,
              "dataset": inputs.dataset_record,
              "validation_references": (None if inputs.validation is None
                                        else [str(v) for v in inputs.validation]),
              "domain_randomization": args.domain_randomization, "push": args.push,
              "push_force": args.push_force}
    if args.algo == "bc" and args.demo_episodes:
        config.update(demo_episodes=args.demo_episodes, noise_std=args.noise_std,
                      demo_random_start=args.demo_random_start)
    metrics: dict = {"algo": args.algo, **config}
    start = time.perf_counter()
    run = {"bc": _run_bc, "dagger": _run_dagger, "ppo": _run_ppo}[args.algo]
    from policies.data import DatasetFileError
    from policies.policy_file import PolicyFileError
    try:
        written = run(args, inputs, config, metrics, progress)
    except KeyboardInterrupt:
        raise SystemExit(_interrupted(args, metrics, out_existed)) from None
    except (PolicyFileError, DatasetFileError, OSError) as exc:
        if not out_existed:
            _remove_empty_folders(args.out)
        raise SystemExit(fail(SCRIPT, str(exc), EXIT_FAILED)) from None
    except BaseException:
        if not out_existed:
            _remove_empty_folders(args.out)
        raise
    metrics.update(interrupted=False, wall_s=time.perf_counter() - start)
    _write_json(args.out / "metrics.json", metrics)
    written.append((args.out / "metrics.json",
                    "settings, timings and the learning curve's numbers"))
    if (args.out / "tb").is_dir():
        written.append((args.out / "tb",
                        f"TensorBoard logs (tensorboard --logdir {args.out / 'tb'})"))
    if not args.quiet:
        print(json.dumps({k: v for k, v in metrics.items()
                          if k not in ("train_loss", "val_loss", "episode_log", "rounds")},
                         indent=2, default=float))
    print(_result_line(args, metrics))
    width = max(len(str(p)) + (1 if p.is_dir() else 0) for p, _ in written)
    print("wrote:")
    for path, what in written:
        name = f"{path}/" if path.is_dir() else str(path)
        print(f"  {name:<{width}}  {what}")
    return metrics


def _result_line(args, metrics: dict) -> str:
    if args.algo == "bc":
        best = (f"epoch {metrics['best_epoch'] + 1}" if metrics["best_epoch"] >= 0
                else "no epoch beat the initial weights")
        return (f"BC: {metrics['epochs']} epochs on {metrics['samples']} samples of "
                f"{metrics['episodes']} episodes; validation MSE {metrics['initial_val_mse']:.4g} "
                f"-> {metrics['best_val_mse']:.4g} ({best})")
    if args.algo == "dagger":
        return (f"DAgger: {len(metrics['rounds'])} rounds, {metrics['aggregate_states']} states "
                f"aggregated; kept round {metrics['best_round']}")
    return (f"PPO: {args.timesteps} timesteps, {metrics['episodes']} training episodes, "
            f"{metrics['completed']} completed")


if __name__ == "__main__":
    main()
