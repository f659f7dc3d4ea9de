#!/usr/bin/env python3
"""`make demo`: plan the default walk with ADMM, compare it with the baselines, walk it in MuJoCo.

Writes under --out: the reference (walk.npz), the paper's Figs. 2-4 and the method comparison
(PNG), the expert's rollout video (expert.mp4) and its tracking plot (expert_tracking.png);
then plans evaluation walk 0 (``policies.walks.sample_gaits(1, seed=1)``, never trained on) and
rolls the shipped policy ``policies/pretrained/hrp2walk.zip`` and the expert out on it
(policy.mp4, policy_tracking.png, and expert_vs_policy.mp4: the two side by side). Videos are
640 × 480 a panel, from a camera that follows the robot, with the footsteps on the floor.
It ends with one walk per robot of ``envs.robots.ROBOTS``: the expert on the robot's default walk
(``envs.default_reference.load_default_reference``: HRP-2's shipped file; another robot's planned
at first use into the cache, 5-15 s), filmed to robots/NAME.mp4, with a summary line per robot.
summary.json holds every rollout's summary (under "policy" and "robots" for the later ones).
The exit status is 1 when the expert falls on the default walk or on a robot's default walk.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import EXIT_INTERRUPTED, ArgumentParser, fail, output_dir, positive_int  # noqa: E402
from planner.gait import GaitParameters  # noqa: E402

SHIPPED_POLICY = Path(__file__).resolve().parents[1] / "policies" / "pretrained" / "hrp2walk.zip"
"""The policy the demo rolls out (checked to exist before any planning)."""


def _policy_rollout(args, outputs: list) -> dict:
    """Roll the shipped policy out on evaluation walk 0 (planned here); its summary."""
    from _hrp2 import hrp2_planner_arguments
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import (expert_policy, plot_trajectory, rollout, sb3_policy, side_by_side,
                              write_video)
    from planner.admm import plan_walk
    from policies.walks import WHOLE_DISTRIBUTION, sample_gaits
    shipped = SHIPPED_POLICY
    gait = sample_gaits(1, seed=1, distribution=WHOLE_DISTRIBUTION)[0]
    print(f"== the shipped policy ({shipped.name}) on evaluation walk 0: {gait}", flush=True)
    walk = plan_walk(**hrp2_planner_arguments(), gait=gait).reference
    outputs.append(walk.save(args.out / "eval_walk.npz"))
    env = HRP2WalkEnv(reference=walk, render_mode=None if args.no_video else "rgb_array",
                      width=args.width, height=args.height)
    try:
        trajectory = rollout(env, sb3_policy(shipped), seed=0, render=not args.no_video)
        expert = rollout(env, expert_policy(env), seed=0, render=not args.no_video)
        fps = env.metadata["render_fps"]
    finally:
        env.close()
    outputs.append(plot_trajectory(trajectory, args.out / "policy_tracking.png",
                                   title="shipped policy on evaluation walk 0"))
    if not args.no_video:
        outputs.append(write_video(trajectory.frames, args.out / "policy.mp4", fps=fps))
        outputs.append(write_video(side_by_side(expert.frames, trajectory.frames,
                                                ("ID expert", "shipped policy")),
                                   args.out / "expert_vs_policy.mp4", fps=fps))
    summary = trajectory.summary()
    print(f"policy: {'fell' if summary['terminated'] else 'walked to the end'}, "
          f"CoM RMS error {100 * summary['com_rms_m']:.2f} cm", flush=True)
    return summary


ROBOT_VIDEO_STRIDE = 2
"""The robots' videos show every ROBOT_VIDEO_STRIDE-th control step (25 frames/s)."""


def _robot_walks(args, outputs: list) -> dict:
    """Roll the expert out on each robot's default walk, filmed to robots/NAME.mp4; the
    summaries by robot name (each with its rollout's wall time, rollout_wall_s)."""
    from envs.default_reference import load_default_reference
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.robots import ROBOTS
    from envs.rollout import expert_policy, rollout, write_video
    print("== one walk per robot: the expert on each robot's default walk", flush=True)
    summaries = {}
    for name, robot in ROBOTS.items():
        start = time.perf_counter()
        env = HRP2WalkEnv(robot=robot, reference=load_default_reference(robot),
                          render_mode=None if args.no_video else "rgb_array",
                          width=args.width, height=args.height)
        try:
            # every other frame at half the rate: software rendering of the robots' meshes
            # costs 0.1-0.3 s a frame, which at 50 frames/s added minutes to the demo
            trajectory = rollout(env, expert_policy(env), seed=0, render=not args.no_video,
                                 render_every=ROBOT_VIDEO_STRIDE)
            fps = env.metadata["render_fps"] / ROBOT_VIDEO_STRIDE
        finally:
            env.close()
        summary = trajectory.summary()
        if not args.no_video:
            video = write_video(trajectory.frames, args.out / "robots" / f"{name}.mp4", fps=fps)
            outputs.append(video)
            summary["video"] = str(video)
        summary["rollout_wall_s"] = time.perf_counter() - start
        summaries[name] = summary
        print(f"{robot.title}: {'fell' if summary['terminated'] else 'walked to the end'}, "
              f"CoM RMS error {100 * summary['com_rms_m']:.2f} cm "
              f"({summary['duration_s']:.1f} s of walk, {summary['rollout_wall_s']:.0f} s)",
              flush=True)
    return summaries


def build_parser():
    parser = ArgumentParser(__doc__)
    parser.add_argument("--out", type=output_dir, default=Path("out/demo"), metavar="FOLDER",
                        help="folder for every file the demo writes")
    parser.add_argument("--no-video", action="store_true", help="skip rendering the rollouts")
    parser.add_argument("--width", type=positive_int, default=640, help="video panel width [pixels]")
    parser.add_argument("--height", type=positive_int, default=480, help="video panel height [pixels]")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if not SHIPPED_POLICY.is_file():
        return fail("demo.py", f"the shipped policy {SHIPPED_POLICY} is missing: the demo rolls "
                               f"it out (a checkout has it under policies/pretrained/)")
    outputs: list[Path] = []
    try:
        return _demo(args, outputs)
    except KeyboardInterrupt:
        kept = f"kept {', '.join(str(p) for p in outputs)}" if outputs else "nothing written"
        return fail("demo.py", f"interrupted; {kept}", EXIT_INTERRUPTED)


def _demo(args, outputs: list) -> int:
    """The demo's work; each file it writes is appended to ``outputs`` as it is written."""
    from _hrp2 import hrp2_planner_arguments
    from plan import print_iteration  # the same progress line as scripts/plan.py
    from planner.admm import ConsensusPlanner, PlannerSettings
    from planner.plots import write_figures

    planner = ConsensusPlanner(**hrp2_planner_arguments(), gait=GaitParameters(), settings=PlannerSettings())
    print("== planning the default walk (3 steps of 0.40 m) with ADMM", flush=True)
    result = planner.plan("admm", callback=print_iteration)
    baselines = {}
    for method in ("hierarchical", "feedback"):
        print(f"== baseline: {method}", flush=True)
        baselines[method] = planner.plan(method, callback=print_iteration)
    args.out.mkdir(parents=True, exist_ok=True)
    outputs.append(result.reference.save(args.out / "walk.npz"))
    outputs.extend(write_figures(result, args.out, baselines))

    print("== the inverse-dynamics expert walks the plan in MuJoCo", flush=True)
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import expert_policy, plot_trajectory, rollout, write_video

    start = time.perf_counter()
    env = HRP2WalkEnv(reference=result.reference, render_mode=None if args.no_video else "rgb_array",
                      width=args.width, height=args.height)
    try:
        trajectory = rollout(env, expert_policy(env), seed=0, render=not args.no_video)
        fps = env.metadata["render_fps"]
    finally:
        env.close()
    summary = trajectory.summary()
    outputs.append(plot_trajectory(trajectory, args.out / "expert_tracking.png",
                                   title="ID expert on the ADMM plan"))
    if not args.no_video:
        outputs.append(write_video(trajectory.frames, args.out / "expert.mp4", fps=fps))
    summary["rollout_wall_s"] = time.perf_counter() - start
    print(f"expert: {'fell' if summary['terminated'] else 'walked to the end'}, "
          f"CoM RMS error {100 * summary['com_rms_m']:.2f} cm, "
          f"final base error {100 * summary['final_base_error_m']:.2f} cm")
    summary["policy"] = _policy_rollout(args, outputs)
    summary["robots"] = _robot_walks(args, outputs)
    summary["planning_wall_s"] = result.wall_time
    summary["final_primal_residual"] = result.history[-1].primal
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2))
    outputs.append(args.out / "summary.json")
    print(f"== done; outputs in {args.out.resolve()}:")
    for path in outputs:
        print(f"   {path}")
    fell = summary["terminated"] or any(r["terminated"] for r in summary["robots"].values())
    return 1 if fell else 0


if __name__ == "__main__":
    sys.exit(main())
