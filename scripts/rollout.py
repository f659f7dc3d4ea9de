"""Roll the expert (or a saved SB3 policy) out in HRP2Walk-v0: write an MP4 and a tracking plot.

    MUJOCO_GL=osmesa python scripts/rollout.py --out-dir rollout/            # the ID expert
    python scripts/rollout.py --policy policies/ppo.zip --reference walk.npz --no-video
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from envs.hrp2_walk import HRP2WalkEnv  # noqa: E402
from envs.rollout import expert_policy, plot_trajectory, rollout, sb3_policy, write_video  # noqa: E402


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default=None, help="walking reference .npz (default: the shipped walk)")
    parser.add_argument("--policy", default=None, help="saved Stable-Baselines3 model (default: the ID expert)")
    parser.add_argument("--action-mode", default="torque", choices=["torque", "residual", "pd"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out-dir", type=Path, default=Path("rollout"))
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 (no rendering)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)

    env = HRP2WalkEnv(reference=args.reference, action_mode=args.action_mode,
                      render_mode=None if args.no_video else "rgb_array",
                      width=args.width, height=args.height)
    policy = expert_policy(env) if args.policy is None else sb3_policy(args.policy)
    name = "expert" if args.policy is None else Path(args.policy).stem
    traj = rollout(env, policy, seed=args.seed, render=not args.no_video)
    env.close()
    args.out_dir.mkdir(parents=True, exist_ok=True)
    summary = traj.summary()
    summary["plot"] = str(plot_trajectory(traj, args.out_dir / f"{name}_tracking.png", title=name))
    if not args.no_video:
        summary["video"] = str(write_video(traj.frames, args.out_dir / f"{name}.mp4",
                                           fps=env.metadata["render_fps"]))
    print(json.dumps(summary, indent=2))
    return summary


if __name__ == "__main__":
    main()
