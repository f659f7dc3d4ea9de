#!/usr/bin/env python3
"""Every robot on the same three walks: plan, audit and walk them, and write the table of
``docs/robots.md``.

    python scripts/robots_report.py --out out/robots           # every robot, about 5 min on 2 cores
    python scripts/robots_report.py --robot talos_legs --walk turn90 --episodes 5 --out out/robots_talos

For each robot of ``envs.robots.ROBOTS`` (or ``--robot``) and each walk of :data:`WALKS` (the
robot's default gait; a 90-degree turn in 6 steps; 0.2 m to the left in 4 steps, each at the
robot's step width), it

- plans the walk with ADMM and the robot's planner settings (``Robot.planner_settings()``),
  from nothing, and records the planner's CPU time, its ADMM iterations, the FDDP iterations
  of the first whole-body solve and in all, and why it stopped;
- audits the saved ``q``, ``v`` with Pinocchio (``planner.audit``, which recomputes CoM,
  momentum and sole placements from the trajectory, not from the planner's variables): knee
  flexion, CoM height peak-to-peak, stance-sole drift, touch-down speed, final rest, joint and
  torque margins, and the consensus gaps (CoM, angular momentum as a fraction of its peak, and
  the largest wrench difference between the two models' saved wrenches);
- runs the env's inverse-dynamics expert on it for ``--episodes`` reset seeds (0, 1, ...) with
  the env's reset noise, and again with domain randomisation and pushes (their defaults, scaled
  to the robot's mass and leg length), counting the episodes that reach the walk's end.

Writes ``OUT/robots.json`` (every figure, per robot and walk) and ``OUT/robots.md`` (the table),
atomically, and prints the table. Plans and episodes run ``--workers`` at a time in spawned
processes; the figures do not depend on ``--workers`` (the CPU times excepted).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _cli import EXIT_INTERRUPTED, ArgumentParser, output_dir, positive_int  # noqa: E402

WALKS: dict[str, dict] = {
    "default": {},
    "turn90": dict(n_steps=6, turn=15.0),  # 90 degrees in 6 steps
    "lateral0.2": dict(n_steps=4, lateral=0.05),  # 0.2 m to the left in 4 steps
}
"""The walks, as ``robot.gait(**WALKS[name])`` (the gaits of ``tests/test_robots_env.py``)."""
CONDITIONS: dict[str, dict] = {
    "reset_noise": {},
    "randomized_push": dict(domain_randomization=True, push=True),
}
"""The expert's conditions: env keywords (the env's reset noise in both)."""


def plan_and_audit(key: tuple[str, str]) -> dict:
    """The plan of walk ``key[1]`` for robot ``key[0]`` and its audit, as a dict of figures with
    the reference under ``"reference"`` (``"error"`` instead when the planner fails)."""
    from envs.robots import get_robot
    from planner.admm import plan_walk
    from planner.audit import audit
    from planner.errors import PlanningError

    name, walk = key
    robot = get_robot(name)
    start = time.process_time()
    try:
        result = plan_walk(**robot.planner_arguments(), gait=robot.gait(**WALKS[walk]),
                           method="admm", settings=robot.planner_settings())
    except PlanningError as exc:
        return {"error": str(exc)}
    cpu = time.process_time() - start
    reference = result.reference
    iterations = reference.meta["iterations"]
    report = audit(robot.pinocchio_model(), reference, robot.sole_frames, robot.knee_joints,
                   sole_half_size=robot.sole_half_size)
    wrench_gap = float(np.abs(np.asarray(reference.centroidal_wrenches)
                              - np.asarray(reference.wrenches)).max())
    return {
        "reference": reference,
        "cpu_time_s": cpu,
        "admm_iterations": len(iterations),
        "fddp_first_solve": int(iterations[0]["iterations_wholebody"]),
        "fddp_total": int(sum(record["iterations_wholebody"] for record in iterations)),
        "stop_reason": reference.meta["stop_reason"],
        "knots": len(reference.t),
        "min_knee_flexion_rad": report.min_knee_flexion,
        "com_height_peak_to_peak_m": report.com_height_peak_to_peak,
        "stance_sole_drift_m": report.stance_sole_drift,
        "touchdown_speed_m_s": report.touchdown_speed,
        "final_rest": report.final_rest,
        "joint_range_margin_rad": report.joint_range_margin,
        "torque_limit_margin_nm": report.torque_limit_margin,
        "com_gap_m": report.com_gap,
        "angular_momentum_gap_of_peak": report.angular_momentum_gap,
        "wrench_gap_n": wrench_gap,
    }


def expert_episode(job: tuple) -> bool:
    """Whether the expert walks ``reference`` to its end from reset seed ``seed``."""
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.robots import get_robot

    name, _, reference, condition, seed = job
    env = HRP2WalkEnv(robot=get_robot(name), reference=reference, **CONDITIONS[condition])
    try:
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, _ = env.step(env.expert_action())
            if terminated or truncated:
                return not terminated
    finally:
        env.close()


def markdown_table(figures: dict) -> str:
    """One row per robot and walk."""
    lines = ["| robot | walk | CPU s | ADMM it. | FDDP first / all | knee min | CoM height p-p "
             "| drift | touch-down | CoM gap | ang. momentum gap | wrench gap "
             "| expert, reset noise | expert, randomised + pushes |",
             "|" + "---|" * 14]
    for name, walks in figures.items():
        for walk, f in walks.items():
            if "error" in f:
                lines.append(f"| {name} | {walk} | planner failed: {f['error']} |" + " |" * 11)
                continue
            expert = [f"{f['expert'][c]['walked']}/{f['expert'][c]['episodes']}" for c in CONDITIONS]
            lines.append(
                f"| {name} | {walk} | {f['cpu_time_s']:.1f} | {f['admm_iterations']} "
                f"| {f['fddp_first_solve']} / {f['fddp_total']} | {f['min_knee_flexion_rad']:.2f} rad "
                f"| {100 * f['com_height_peak_to_peak_m']:.1f} cm | {1e3 * f['stance_sole_drift_m']:.2f} mm "
                f"| {f['touchdown_speed_m_s']:.3f} m/s | {1e3 * f['com_gap_m']:.3f} mm "
                f"| {100 * f['angular_momentum_gap_of_peak']:.3f} % | {f['wrench_gap_n']:.3f} N "
                f"| {expert[0]} | {expert[1]} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    from envs.robots import ROBOTS

    parser = ArgumentParser(description=__doc__)
    parser.add_argument("--robot", choices=sorted(ROBOTS), action="append", default=None,
                        help="a robot of envs.robots (repeatable); none: every robot")
    parser.add_argument("--walk", choices=list(WALKS), action="append", default=None,
                        help="a walk of WALKS (repeatable); none: all three")
    parser.add_argument("--episodes", type=positive_int, default=20,
                        help="expert episodes per walk and condition (reset seeds 0, 1, ...)")
    parser.add_argument("--workers", type=positive_int, default=2,
                        help="processes planning and walking at once")
    parser.add_argument("--out", type=output_dir, required=True,
                        help="folder of robots.json and robots.md")
    args = parser.parse_args(argv)

    from demos.generate import worker_pool
    from envs.robots.from_urdf import write_atomic

    names = args.robot or list(ROBOTS)
    keys = [(name, walk) for name in names for walk in (args.walk or WALKS)]
    try:
        with worker_pool(min(args.workers, len(keys))) as pool:
            plans = dict(zip(keys, pool.map(plan_and_audit, keys)))
            jobs = [(name, walk, plans[(name, walk)]["reference"], condition, seed)
                    for name, walk in keys if "error" not in plans[(name, walk)]
                    for condition in CONDITIONS for seed in range(args.episodes)]
            walked = pool.map(expert_episode, jobs, chunksize=4)
    except KeyboardInterrupt:
        print("interrupted: nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    figures: dict = {name: {} for name in names}
    for (name, walk), plan in plans.items():
        plan.pop("reference", None)
        figures[name][walk] = plan
    for (name, walk, _, condition, _), ok in zip(jobs, walked):
        counts = figures[name][walk].setdefault("expert", {}).setdefault(
            condition, {"walked": 0, "episodes": 0})
        counts["walked"] += int(ok)
        counts["episodes"] += 1
    table = markdown_table(figures)
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "robots.json", json.dumps(figures, indent=2) + "\n")
    write_atomic(args.out / "robots.md", table)
    print(table)
    print(f"wrote {args.out / 'robots.json'} and {args.out / 'robots.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
