#!/usr/bin/env python3
"""Per-call cost of a learned policy against the expert's QP, measured in the same run.

    python scripts/bench_policy.py --policy policies/pretrained/hrp2walk.zip --out out/bench/policy.json

Walks the default reference with the expert (so that both are timed on the same states), and
at every state times: the expert's QP (``expert_action()`` on a fresh state: each call solves),
the policy through SB3's ``predict`` (deterministic; numpy in, numpy out), and the policy's
network alone (``torch.no_grad`` forward of the actor mean on a (1, obs) tensor). One torch
thread. Prints and writes JSON: median, p99 and max per call [µs] for each, and the ratios.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _cli import ArgumentParser, existing_file, output_file, positive_int  # noqa: E402


def _stats(samples_s: list[float]) -> dict:
    us = np.asarray(samples_s) * 1e6
    return {"calls": int(len(us)), "median_us": float(np.median(us)),
            "p99_us": float(np.percentile(us, 99)), "max_us": float(us.max())}


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--policy", type=existing_file,
                        default=Path(__file__).resolve().parents[1] / "policies" / "pretrained" / "hrp2walk.zip",
                        help="saved Stable-Baselines3 PPO model (.zip)")
    parser.add_argument("--episodes", type=positive_int, default=3,
                        help="episodes of the default walk, driven by the expert")
    parser.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                        help="write the results as JSON here (none: print only)")
    args = parser.parse_args(argv)
    import torch
    from stable_baselines3 import PPO
    from envs.hrp2_walk import HRP2WalkEnv
    torch.set_num_threads(1)
    model = PPO.load(str(args.policy), device="cpu")
    policy = model.policy
    env = HRP2WalkEnv(expert_solver={"time_limit": 1e6})
    expert_t, predict_t, forward_t = [], [], []
    for episode in range(args.episodes):
        obs, _ = env.reset(seed=episode)
        done = False
        while not done:
            t0 = time.perf_counter()
            action = env.expert_action()
            expert_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            model.predict(obs, deterministic=True)
            predict_t.append(time.perf_counter() - t0)
            x = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
            t0 = time.perf_counter()
            with torch.no_grad():
                policy.get_distribution(x).mode()
            forward_t.append(time.perf_counter() - t0)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
    result = {"policy": str(args.policy), "states": len(expert_t),
              "expert_qp": _stats(expert_t), "policy_predict": _stats(predict_t),
              "policy_forward": _stats(forward_t)}
    result["expert_over_predict_median"] = (result["expert_qp"]["median_us"]
                                            / result["policy_predict"]["median_us"])
    result["expert_over_forward_median"] = (result["expert_qp"]["median_us"]
                                            / result["policy_forward"]["median_us"])
    text = json.dumps(result, indent=2)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
        print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
