"""Roll the expert (or a saved SB3 policy) out in HRP2Walk-v0: write an MP4 and a tracking plot.

    MUJOCO_GL=osmesa python scripts/rollout.py --out rollout/              # the ID expert
    python scripts/rollout.py --policy policies/ppo.zip --reference walk.npz --no-video

Writes ``OUT/NAME_tracking.png`` and (unless --no-video) ``OUT/NAME.mp4``, NAME being
``expert`` or the policy file's stem; prints the episode's summary as JSON, then each file
written. The reference and the policy are loaded before the episode: a bad one stops the
script with one line naming its flag (exit status 2), and nothing is written.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (EXIT_INTERRUPTED, ArgumentParser, existing_file, fail,  # noqa: E402
                  nonnegative_int, output_dir, positive_int)

SCRIPT = "rollout.py"


def build_parser():
    parser = ArgumentParser(__doc__)
    parser.add_argument("--reference", type=existing_file, default=None,
                        help="walking reference .npz (none: the shipped default walk)")
    parser.add_argument("--policy", type=existing_file, default=None,
                        help="saved Stable-Baselines3 model .zip (none: the inverse-dynamics expert)")
    parser.add_argument("--action-mode", default="torque", choices=["torque", "residual", "pd"],
                        help="the env's action mode (the policy's; the expert drives any)")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the env's reset")
    parser.add_argument("--out", type=output_dir, default=Path("rollout"), metavar="FOLDER",
                        help="folder for the video and the tracking plot")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 (no rendering)")
    parser.add_argument("--width", type=positive_int, default=640, help="video width [pixels]")
    parser.add_argument("--height", type=positive_int, default=480, help="video height [pixels]")
    return parser


def main(argv=None) -> dict:
    parser = build_parser()
    args = parser.parse_args(argv)
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import expert_policy, plot_trajectory, rollout, sb3_policy, write_video
    from planner.errors import ReferenceFileError

    try:
        env = HRP2WalkEnv(reference=args.reference, action_mode=args.action_mode,
                          render_mode=None if args.no_video else "rgb_array",
                          width=args.width, height=args.height)
    except ReferenceFileError as exc:
        parser.error(f"argument --reference: {exc}")
    try:
        if args.policy is not None:  # an SB3 zip, made for this env's spaces
            from policies.policy_file import check_policy_file
            check_policy_file(args.policy, env.observation_space, env.action_space)
        policy = expert_policy(env) if args.policy is None else sb3_policy(args.policy)
    except ValueError as exc:  # PolicyFileError is one
        env.close()
        parser.error(f"argument --policy: {exc}")
    name = "expert" if args.policy is None else args.policy.stem
    try:
        traj = rollout(env, policy, seed=args.seed, render=not args.no_video)
    except KeyboardInterrupt:
        raise SystemExit(fail(SCRIPT, "interrupted during the episode; nothing written",
                              EXIT_INTERRUPTED)) from None
    finally:
        env.close()
    args.out.mkdir(parents=True, exist_ok=True)
    summary = traj.summary()
    summary["plot"] = str(plot_trajectory(traj, args.out / f"{name}_tracking.png", title=name))
    if not args.no_video:
        summary["video"] = str(write_video(traj.frames, args.out / f"{name}.mp4",
                                           fps=env.metadata["render_fps"]))
    print(json.dumps(summary, indent=2))
    for key in ("plot", "video"):
        if key in summary:
            print(f"wrote {summary[key]}")
    return summary


if __name__ == "__main__":
    main()
