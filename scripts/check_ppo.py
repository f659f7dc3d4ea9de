""""PPO learns": Stable-Baselines3's default PPO in residual mode, default ``residual_scale``.

Trains ``PPO("MlpPolicy", env)`` with every PPO setting at SB3's default (exploration std 1,
2048-step rollouts, ...) on ``HRP2Walk-v0`` with ``action_mode="residual"`` for ``--steps``
(20k) env steps, one env, CPU, then rolls the deterministic policy out on ``--eval-seeds``
seeds. Reports the training rate (env steps per second, wall clock, PPO updates included),
the longest time any rollout chunk of 256 steps took (a stalled expert would show here), the
episodes' lengths and completions early and late in training, and the evaluation; prints and
writes JSON (``--out``). With an earlier expert, whose solves had no bound, training stalled
at 2,048 steps.

    python scripts/check_ppo.py --steps 20000 --out out/check_ppo.json
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import ArgumentParser, nonnegative_int, output_file, positive_int  # noqa: E402


def build_parser():
    parser = ArgumentParser(__doc__)
    parser.add_argument("--steps", type=positive_int, default=20_000, help="env steps of training")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="PPO's seed")
    parser.add_argument("--eval-seeds", type=nonnegative_int, default=3,
                        help="evaluation episodes (reset seeds 1000, 1001, ...)")
    parser.add_argument("--threads", type=positive_int, default=1, help="torch threads")
    parser.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                        help="write the results as JSON here (none: print only)")
    return parser


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    import envs  # noqa: F401  (registers HRP2Walk-v0)
    torch.set_num_threads(args.threads)

    class Record(BaseCallback):
        """Episode lengths/outcomes and the wall time of each chunk of 256 env steps."""

        def __init__(self):
            super().__init__()
            self.episodes: list[tuple[int, int, bool]] = []  # (end step, length, completed)
            self.chunk_times: list[float] = []
            self._t = time.perf_counter()

        def _on_step(self) -> bool:
            for info, done in zip(self.locals["infos"], self.locals["dones"]):
                if done and "episode" in info:
                    self.episodes.append((self.num_timesteps, int(info["episode"]["l"]),
                                          bool(info.get("TimeLimit.truncated", False)
                                               or not info.get("fell", True))))
            if self.num_timesteps % 256 == 0:
                now = time.perf_counter()
                self.chunk_times.append(now - self._t)
                self._t = now
            return True

    env = gym.make("HRP2Walk-v0", action_mode="residual")
    model = PPO("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0)
    record = Record()
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=record)
    wall = time.perf_counter() - start
    eps = record.episodes
    half = args.steps // 2
    early = [e for e in eps if e[0] <= half]
    late = [e for e in eps if e[0] > half]

    def summary(items):
        return {"episodes": len(items), "completed": sum(e[2] for e in items),
                "mean_length": float(np.mean([e[1] for e in items])) if items else 0.0}

    evaluation = []
    eval_env = gym.make("HRP2Walk-v0", action_mode="residual")
    for seed in range(args.eval_seeds):
        obs, _ = eval_env.reset(seed=1000 + seed)
        steps, done = 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = eval_env.step(action)
            steps, done = steps + 1, terminated or truncated
        evaluation.append({"seed": 1000 + seed, "steps": steps, "fell": bool(terminated),
                           "com_error_m": info["com_error_m"]})
    results = {
        "steps": args.steps, "wall_s": wall, "steps_per_s": args.steps / wall,
        "worst_256_step_chunk_s": max(record.chunk_times) if record.chunk_times else None,
        "episode_length_max_steps": round(
            eval_env.unwrapped.track.duration / eval_env.unwrapped.dt),
        "first_half": summary(early), "second_half": summary(late),
        "evaluation": evaluation,
        "evaluation_walked": sum(not e["fell"] for e in evaluation),
        "residual_scale": eval_env.unwrapped.residual_scale,
        "torch_threads": args.threads, "machine": platform.platform(),
    }
    print(json.dumps(results, indent=2))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_name(f".{args.out.name}.tmp")
        tmp.write_text(json.dumps(results, indent=2) + "\n")
        os.replace(tmp, args.out)
        print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
