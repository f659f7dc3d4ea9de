"""Benchmark the expert off and on the plan: the worst ``expert_action()`` call time.

Drives HRP2Walk-v0 for ``--episodes`` episodes each by

- ``noisy``: the expert's action plus Gaussian noise of std ``--noise`` (1 by default);
- ``uniform``: uniform random actions in [-1, 1];
- ``expert``: the expert's own action (on the plan, reset noise only),

timing every ``expert_action()`` call (``perf_counter``, the env's cache not involved: one call
per state) and counting the statuses the expert reports (optimal / relaxed / failed). Prints
and writes JSON (``--out``). The goal: no call over 20 ms.

    python scripts/bench_expert.py --out out/bench_expert.json
"""

from __future__ import annotations

import json
import platform
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _cli import ArgumentParser, nonnegative_float, output_file, positive_int  # noqa: E402
from envs.hrp2_walk import HRP2WalkEnv  # noqa: E402


def drive(env: HRP2WalkEnv, driver: str, episodes: int, noise: float, seed: int = 0) -> dict:
    """Statistics of the expert's calls over ``episodes`` episodes driven by ``driver``."""
    rng = np.random.default_rng(seed)
    times, statuses, lengths, falls = [], Counter(), [], 0
    max_outer = max_inner = 0
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        steps = 0
        while True:
            start = time.perf_counter()
            action = env.expert_action()
            times.append(time.perf_counter() - start)
            status = env.expert.last_status
            statuses[status.status] += 1
            max_outer = max(max_outer, status.outer_iterations)
            max_inner = max(max_inner, status.iterations)
            assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
            if driver == "noisy":
                action = np.clip(action + rng.normal(0.0, noise, action.shape), -1.0, 1.0)
            elif driver == "uniform":
                action = rng.uniform(-1.0, 1.0, action.shape)
            _, _, terminated, truncated, _ = env.step(action)
            steps += 1
            if terminated or truncated:
                falls += bool(terminated)
                break
        lengths.append(steps)
    times = np.array(times)
    return {"calls": int(len(times)), "worst_call_ms": 1e3 * float(times.max()),
            "p99_call_ms": 1e3 * float(np.percentile(times, 99)),
            "mean_call_ms": 1e3 * float(times.mean()),
            "statuses": {k: int(statuses[k]) for k in ("optimal", "relaxed", "failed")},
            "max_outer_iterations": int(max_outer), "max_inner_iterations": int(max_inner),
            "episodes": episodes, "falls": falls, "mean_episode_steps": float(np.mean(lengths))}


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--episodes", type=positive_int, default=20, help="episodes per driver")
    parser.add_argument("--noise", type=nonnegative_float, default=1.0,
                        help="std of the noisy driver's Gaussian noise [normalised action, "
                             "actions in [-1, 1]]")
    parser.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                        help="write the results as JSON here (none: print only)")
    args = parser.parse_args(argv)
    env = HRP2WalkEnv()
    settings = env.expert.solver
    results = {"solver": {k: getattr(settings, k) for k in settings.__dataclass_fields__}}
    for driver in ("noisy", "uniform", "expert"):
        results[driver] = drive(env, driver, args.episodes, args.noise)
        r = results[driver]
        print(f"{driver:8s} {r['calls']:5d} calls, worst {r['worst_call_ms']:.2f} ms, p99 "
              f"{r['p99_call_ms']:.2f} ms, mean {r['mean_call_ms']:.3f} ms, statuses "
              f"{r['statuses']}, max iterations {r['max_outer_iterations']} outer / "
              f"{r['max_inner_iterations']} inner, falls {r['falls']}/{r['episodes']}")
    results["worst_call_ms"] = max(results[d]["worst_call_ms"] for d in ("noisy", "uniform", "expert"))
    results["goal_20ms_met"] = results["worst_call_ms"] <= 20.0
    results["machine"] = platform.platform()
    print(f"worst call {results['worst_call_ms']:.2f} ms (goal 20 ms: "
          f"{'met' if results['goal_20ms_met'] else 'NOT met'})")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
    return results


if __name__ == "__main__":
    main()
