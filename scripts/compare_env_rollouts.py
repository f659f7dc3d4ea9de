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
import os
import sys
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path.cwd()))  # the checkout this is run from, not this file's
sys.path.insert(1, str(Path(__file__).resolve().parent))  # _cli, this file's own
from _cli import EXIT_FAILED, ArgumentParser, existing_file, nonnegative_float, output_file  # noqa: E402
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


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(__doc__)
    parser.add_argument("mode", choices=("record", "compare"),
                        help="record: write this checkout's rollouts to PATH; compare: replay "
                             "PATH's actions here and report the differences")
    parser.add_argument("path", type=Path, metavar="PATH",
                        help="the recorded rollouts (.npz): written by record, read by compare")
    parser.add_argument("--tol", type=nonnegative_float, default=1e-10,
                        help="largest difference allowed, relative to 1 + |recorded value| "
                             "(dimensionless)")
    return parser


def parse_args(argv=None) -> argparse.Namespace:
    """The arguments; PATH checked for its mode (a file to write, or one to read)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    check = output_file(".npz") if args.mode == "record" else existing_file
    try:
        args.path = check(str(args.path))
    except argparse.ArgumentTypeError as exc:
        parser.error(f"argument PATH: {exc}")
    if args.mode == "compare":
        try:
            data = np.load(args.path)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):  # (numpy's ValueError
            data = None                                           # would suggest allow_pickle=)
        if not isinstance(data, np.lib.npyio.NpzFile):
            parser.error(f"argument PATH: {args.path} is not a recording of this script (not an "
                         f".npz archive)")
        with data:
            missing = [f"{name}/action" for name in ROLLOUTS if f"{name}/action" not in data.files]
        if missing:
            parser.error(f"argument PATH: {args.path} is not a recording of this script (it "
                         f"lacks {missing})")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.mode == "record":
        data = {f"{name}/{key}": value for name, (kwargs, policy, steps) in ROLLOUTS.items()
                for key, value in rollout(kwargs, policy, steps).items()}
        args.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.path.with_name(f".{args.path.stem}.tmp.npz")
        np.savez_compressed(tmp, **data)
        os.replace(tmp, args.path)
        print(f"recorded {len(ROLLOUTS)} rollouts; wrote {args.path}")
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
    return 0 if ok else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
