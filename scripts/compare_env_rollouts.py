"""Record fixed-seed HRP2Walk-v0 rollouts in one checkout and compare another checkout's with them.

For changes that must leave the env's behaviour alone (speed-ups): run ``record`` from the
reference checkout's root, then ``compare`` from the changed one's, with the same file. Eight
rollouts (torque mode with random, expert and noisy-expert actions; residual and PD modes;
random starts with pushes and domain randomisation; 1 and 20 physics steps per control step)
are recorded: observations, rewards, terminations, truncations, the numeric ``info`` entries,
the actions and the expert's action at every state. ``compare`` replays the recorded actions
(the physics is then the same step for step) and reports, per array, the largest difference
relative to 1 + |recorded value|; all but the expert's actions must stay within ``--tol``.

The expert's actions and its ``info`` entries (``expert_*``) are reported, not checked: where a
call falls back on proxsuite (off the plan), its iterates differ between two runs of the same
code by ~1e-11, and now and then the outcome (solved or capped) differs. The expert's time limit
is lifted (10 s) so that no call depends on the machine's speed.

    python scripts/compare_env_rollouts.py record /tmp/golden.npz      # in the reference checkout
    python scripts/compare_env_rollouts.py compare /tmp/golden.npz     # in the changed one
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path.cwd()))  # the checkout this is run from, not this file's
from envs.hrp2_walk import HRP2WalkEnv  # noqa: E402

ROLLOUTS = {  # name: (env keywords, policy, steps)
    "torque_random": ({}, "random", 300),
    "torque_expert": ({}, "expert", 250),
    "expert_noise": ({}, "expert_noise", 300),
    "residual": ({"action_mode": "residual"}, "random", 200),
    "pd": ({"action_mode": "pd"}, "random", 200),
    "robust": ({"random_start": True, "push": True, "domain_randomization": True}, "expert_noise", 300),
    "frame_skip_20": ({"frame_skip": 20}, "expert", 120),
    "frame_skip_1": ({"frame_skip": 1, "max_episode_steps": 150}, "expert_noise", 200),
}


def _info_vector(info: dict) -> list[float]:
    out = []
    for key in sorted(info):
        if key.startswith("expert_"):
            continue
        out.extend(np.asarray(info[key], dtype=float).ravel().tolist())
    return out


def rollout(kwargs: dict, policy: str, steps: int, actions=None) -> dict[str, np.ndarray]:
    env = HRP2WalkEnv(expert_solver={"time_limit": 10.0}, **kwargs)
    rng = np.random.default_rng(1)
    rec = {key: [] for key in ("obs", "reward", "terminated", "truncated", "info", "action", "expert")}
    obs, info = env.reset(seed=3)
    rec["obs"].append(obs)
    rec["info"].append(_info_vector(info))
    for i in range(steps):
        expert = env.expert_action()
        if actions is not None:
            action = actions[i].astype(np.float32)
        elif policy == "random":
            action = rng.uniform(-1, 1, 12).astype(np.float32)
        elif policy == "expert":
            action = expert
        else:
            action = np.clip(expert + 0.3 * rng.standard_normal(12), -1, 1).astype(np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        for key, value in (("obs", obs), ("reward", reward), ("terminated", terminated),
                           ("truncated", truncated), ("info", _info_vector(info)),
                           ("action", action), ("expert", expert)):
            rec[key].append(value)
        if terminated or truncated:
            obs, info = env.reset()
            rec["obs"].append(obs)
            rec["info"].append(_info_vector(info))
    env.close()
    width = max(len(row) for row in rec["info"])  # (reset infos lack the step's entries)
    rec["info"] = [row + [np.nan] * (width - len(row)) for row in rec["info"]]
    return {key: np.asarray(value, dtype=float) for key, value in rec.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("record", "compare"))
    parser.add_argument("path", type=Path, help="the recorded rollouts (.npz)")
    parser.add_argument("--tol", type=float, default=1e-10,
                        help="largest difference allowed, relative to 1 + |recorded value|")
    args = parser.parse_args(argv)
    if args.mode == "record":
        data = {f"{name}/{key}": value for name, (kwargs, policy, steps) in ROLLOUTS.items()
                for key, value in rollout(kwargs, policy, steps).items()}
        np.savez_compressed(args.path, **data)
        print(f"recorded {len(ROLLOUTS)} rollouts in {args.path}")
        return 0
    recorded = np.load(args.path)
    ok = True
    for name, (kwargs, policy, steps) in ROLLOUTS.items():
        now = rollout(kwargs, policy, steps, actions=recorded[f"{name}/action"])
        for key, value in now.items():
            gold = recorded[f"{name}/{key}"]
            if gold.shape != value.shape or not np.array_equal(np.isnan(gold), np.isnan(value)):
                print(f"{name}/{key}: shape or NaN pattern differs")
                ok = False
                continue
            worst = float(np.nanmax(np.abs(value - gold) / (1 + np.abs(gold)))) if gold.size else 0.0
            checked = key != "expert"
            verdict = ("ok" if worst <= args.tol else "DIFFERS") if checked else "(reported)"
            ok &= worst <= args.tol or not checked
            print(f"{name + '/' + key:28s} {worst:9.2e}  {verdict}")
    print("identical within the tolerance" if ok else "DIFFERENT")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
