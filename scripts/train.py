"""Train a policy: behaviour cloning, DAgger or PPO fine-tuning (``policies/``).

    # BC on DART demonstrations collected here on the training walks (or --dataset ID|.npz)
    python scripts/train.py --algo bc --references walks/train --demo-episodes 96 --out runs/bc --seed 0
    # BC on a Minari dataset of scripts/generate_dataset.py (a folder, or an id with its root);
    # the training walks default to the dataset's own references/
    python scripts/train.py --algo bc --dataset out/datasets/hrp2walk/admm-expert-v0 --out runs/bc
    # DAgger from the clone, the BC data as the initial aggregate; the round kept is the best on
    # validation walks of the training distribution (never evaluation walks)
    python scripts/train.py --algo dagger --init runs/bc/model.zip --dataset runs/bc/dataset.npz \
        --references walks/train --validation-references walks/val --rounds 4 --out runs/dagger --seed 0
    # PPO fine-tuning from the DAgger policy (SubprocVecEnv, random starts)
    python scripts/train.py --algo ppo --init runs/dagger/model.zip --references walks/train \
        --timesteps 100000 --out runs/ppo --seed 0

Writes ``OUT/model.zip`` (an SB3 PPO zip: ``PPO.load`` opens it; normalisation and
``training_config`` inside), ``OUT/metrics.json``, ``OUT/learning_curve.png`` and TensorBoard
logs under ``OUT/tb``. DAgger rounds are under ``OUT/rounds`` and a killed run resumes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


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


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", required=True, choices=["bc", "dagger", "ppo"])
    parser.add_argument("--dataset", default=None,
                        help="demonstrations: a Minari dataset folder, a Minari dataset id (under "
                             "--dataset-root) or a .npz (policies.data)")
    parser.add_argument("--dataset-root", type=Path, default=None,
                        help="root of Minari dataset ids (generate_dataset.py's --out; default "
                             "MINARI_DATASETS_PATH)")
    parser.add_argument("--references", type=Path, default=None,
                        help="training walks: a folder of .npz or one .npz (default: a Minari "
                             "--dataset's references/, else the shipped walk)")
    parser.add_argument("--validation-references", type=Path, default=None,
                        help="held-out walks of the training distribution: DAgger keeps the round "
                             "that does best on them")
    parser.add_argument("--validation-episodes", type=int, default=1)
    parser.add_argument("--validation-condition",
                        choices=("nominal", "randomized", "randomized_push", "randomized_hard_push"),
                        default=None,
                        help="condition of DAgger's validation episodes (default: randomized_push "
                             "with --domain-randomization --push, randomized with "
                             "--domain-randomization alone, else nominal)")
    parser.add_argument("--domain-randomization", action="store_true",
                        help="domain randomisation in DAgger's and PPO's rollouts")
    parser.add_argument("--push", action="store_true", help="random pushes in DAgger's and PPO's rollouts")
    parser.add_argument("--push-force", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                        help="push magnitudes [N] of the rollouts instead of the default range "
                             "(envs.robustness.PushSettings.force); needs --push")
    parser.add_argument("--init", type=Path, default=None, help="PPO zip to start from (dagger, ppo)")
    parser.add_argument("--out", type=Path, required=True, help="run folder, e.g. runs/NAME")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    g = parser.add_argument_group("BC (and the DAgger refit)")
    g.add_argument("--demo-episodes", type=int, default=0,
                   help="collect this many DART episodes of the expert on --references (bc)")
    g.add_argument("--noise-std", type=float, default=0.05, help="DART noise of collected demos")
    g.add_argument("--demo-random-start", type=float, default=0.5)
    g.add_argument("--net-arch", type=int, nargs="+", default=[256, 256])
    g.add_argument("--max-epochs", type=int, default=200)
    g.add_argument("--patience", type=int, default=20)
    g.add_argument("--lr", type=float, default=1e-3)
    g.add_argument("--batch-size", type=int, default=256)
    g = parser.add_argument_group("DAgger")
    g.add_argument("--rounds", type=int, default=4)
    g.add_argument("--episodes-per-round", type=int, default=12)
    g.add_argument("--beta0", type=float, default=0.5)
    g.add_argument("--beta-decay", type=float, default=0.5)
    g.add_argument("--refit-epochs", type=int, default=60)
    g = parser.add_argument_group("PPO")
    g.add_argument("--timesteps", type=int, default=100_000)
    g.add_argument("--n-envs", type=int, default=2)
    g.add_argument("--n-steps", type=int, default=1024)
    g.add_argument("--ppo-lr", type=float, default=1e-5)
    g.add_argument("--warmup-updates", type=int, default=10)
    g.add_argument("--warmup-critic-lr", type=float, default=1e-3,
                   help="extra critic regression during the warm-up (0: PPO's updates only)")
    g.add_argument("--warmup-critic-epochs", type=int, default=10)
    g.add_argument("--random-start", type=float, default=0.5)
    args = parser.parse_args(argv)

    import torch
    from envs.hrp2_walk import HRP2WalkEnv
    from policies.bc import BCConfig, train_bc
    from policies.data import (collect_demonstrations, dataset_sha256, load_demonstrations,
                               minari_dataset_folder)

    torch.set_num_threads(args.threads)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    dataset_record = None
    if args.dataset is not None:
        if str(args.dataset).endswith(".npz"):
            import hashlib
            path = Path(args.dataset)
            if not path.exists():
                raise SystemExit(f"--dataset {path} does not exist")
            dataset_record = {"source": str(args.dataset), "file": str(path.resolve()),
                              "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
        else:
            try:
                folder = minari_dataset_folder(args.dataset, args.dataset_root)
            except FileNotFoundError as exc:
                raise SystemExit(f"--dataset: {exc}") from None
            dataset_record = {"source": str(args.dataset), "folder": str(folder),
                              "sha256": dataset_sha256(folder)}
            if args.references is None and (folder / "references").is_dir():
                args.references = folder / "references"
    reference = None if args.references is None else str(args.references)
    validation = (None if args.validation_references is None else
                  sorted(args.validation_references.glob("*.npz")) if args.validation_references.is_dir()
                  else [args.validation_references])
    if validation is not None and not validation:
        raise SystemExit(f"--validation-references {args.validation_references} holds no .npz file")
    if args.push_force is not None and not args.push:
        raise SystemExit("--push-force needs --push")
    push = args.push or None
    if args.push_force is not None:
        from envs.robustness import PushSettings
        try:
            push = PushSettings(force=tuple(args.push_force))
        except ValueError as exc:
            raise SystemExit(f"--push-force: {exc}") from exc
    robustness = {"domain_randomization": args.domain_randomization or None, "push": push}
    if args.algo in ("dagger", "ppo") and args.init is None:
        raise SystemExit(f"--algo {args.algo} needs --init (a BC or DAgger model.zip)")
    bc_config = BCConfig(net_arch=tuple(args.net_arch), max_epochs=args.max_epochs,
                         patience=args.patience, learning_rate=args.lr,
                         batch_size=args.batch_size, seed=args.seed)
    extra = {"command": " ".join(["scripts/train.py"] + (argv if argv is not None else sys.argv[1:])),
             "seed": args.seed, "references": reference, "dataset": dataset_record,
             "validation_references": None if validation is None else [str(v) for v in validation],
             "domain_randomization": args.domain_randomization, "push": args.push,
             "push_force": args.push_force}
    start = time.perf_counter()
    metrics: dict = {"algo": args.algo, **extra}

    if args.algo == "bc":
        if args.dataset is not None:
            demos = load_demonstrations(args.dataset, args.dataset_root)
        elif args.demo_episodes > 0:
            env = HRP2WalkEnv(reference=reference, random_start=args.demo_random_start,
                              expert_solver={"time_limit": 1e6})
            demos = collect_demonstrations(env, args.demo_episodes, args.noise_std,
                                           seed=args.seed * 100_000, progress=True)
            demos.save(out / "dataset.npz")
            extra.update(demo_episodes=args.demo_episodes, noise_std=args.noise_std,
                         demo_random_start=args.demo_random_start)
        else:
            raise SystemExit("--algo bc needs --dataset or --demo-episodes N with --references")
        collect_s = time.perf_counter() - start
        result = train_bc(demos.observations, demos.labels, demos.episode_ids, bc_config,
                          env=HRP2WalkEnv(reference=reference), tensorboard_log=out / "tb" / "bc",
                          progress=True, extra_config=extra)
        result.model.save(str(out / "model.zip"))
        epochs = list(range(1, len(result.train_loss) + 1))
        _plot(out / "learning_curve.png", {"train": (epochs, result.train_loss),
                                           "validation": (epochs, result.val_loss)},
              "epoch", "MSE of the Gaussian mean", "behaviour cloning", logy=True)
        metrics.update(samples=len(demos), episodes=demos.n_episodes, collect_s=collect_s,
                       fit_s=result.wall_s, best_epoch=result.best_epoch,
                       initial_val_mse=result.initial_val_loss,
                       best_val_mse=min(result.val_loss), train_loss=result.train_loss,
                       val_loss=result.val_loss)
    elif args.algo == "dagger":
        from policies.dagger import DAggerConfig, run_dagger
        from torch.utils.tensorboard import SummaryWriter
        initial = load_demonstrations(args.dataset, args.dataset_root) if args.dataset else None
        config = DAggerConfig(rounds=args.rounds, episodes_per_round=args.episodes_per_round,
                              beta0=args.beta0, beta_decay=args.beta_decay, seed=args.seed)
        refit = BCConfig(**{**asdict(bc_config), "max_epochs": args.refit_epochs})
        env = HRP2WalkEnv(reference=reference, expert_solver={"time_limit": 1e6}, **robustness)
        from policies.evaluation import condition_name
        # (the default pushes' condition also for --push-force; pushes alone: nominal)
        condition = (args.validation_condition
                     or condition_name(args.domain_randomization, args.push) or "nominal")
        extra["validation_condition"] = metrics["validation_condition"] = condition
        result = run_dagger(env, args.init, out / "rounds", config, refit, initial=initial,
                            progress=True, extra_config=extra, validation_references=validation,
                            validation_episodes=args.validation_episodes,
                            validation_condition=condition)
        result.model.save(str(out / "model.zip"))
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
                  if validation is not None else {})},
              "round", "", f"DAgger (kept: round {result.best_round})")
        metrics.update(rounds=result.rounds, aggregate_states=len(result.dataset),
                       best_round=result.best_round)
    else:
        from policies.finetune import PPOConfig, finetune
        config = PPOConfig(total_timesteps=args.timesteps, n_envs=args.n_envs,
                           n_steps=args.n_steps, learning_rate=args.ppo_lr,
                           warmup_updates=args.warmup_updates,
                           warmup_critic_lr=args.warmup_critic_lr,
                           warmup_critic_epochs=args.warmup_critic_epochs,
                           random_start=args.random_start,
                           domain_randomization=args.domain_randomization, push=args.push,
                           push_force=None if args.push_force is None else tuple(args.push_force),
                           seed=args.seed)
        result = finetune(args.init, reference, config, tensorboard_log=out / "tb",
                          progress=True, extra_config=extra)
        result.model.save(str(out / "model.zip"))
        eps = result.episodes
        if eps:
            _plot_ppo(out / "learning_curve.png", eps)
        metrics.update(episodes=len(eps), completed=int(sum(e[3] for e in eps)),
                       train_wall_s=result.wall_s, episode_log=eps)
    metrics["wall_s"] = time.perf_counter() - start
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=float) + "\n")
    print(json.dumps({k: v for k, v in metrics.items()
                      if k not in ("train_loss", "val_loss", "episode_log")}, indent=2, default=float))
    return metrics


if __name__ == "__main__":
    main()
