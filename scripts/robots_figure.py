#!/usr/bin/env python3
"""The README's picture of the robots: each robot of ``envs.robots.ROBOTS`` on the same walk.

    python scripts/robots_figure.py --out docs/robots.png

plans the same gait for every robot (``robot.gait(n_steps=3, step_length=0.3)``: the same steps,
each robot at its own step width) with ADMM and the robot's planner settings, rolls the env's inverse-dynamics expert out on it
(``HRP2WalkEnv(robot=robot, reference=...)``, reset with ``--seed``) and writes one PNG: a row of
one frame per robot, at mid-walk, from the env's tracking camera with the footsteps drawn on the
floor, each titled with the robot's title, mass and leg length. A robot that falls before
mid-walk is shown as it falls, and its title says so. About 10 s of planning and rolling out
per robot. The PNG's colours are reduced to a 256-colour palette, which keeps the three
640 × 480 frames under 200 KB; it is written atomically.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import NamedTuple

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _cli import (EXIT_INTERRUPTED, ArgumentParser, fail, nonnegative_int, output_file,  # noqa: E402
                  positive_float, positive_int)

TITLE_HEIGHT = 0.2
"""The titles' band above the frames, as a fraction of a frame's height."""


class Panel(NamedTuple):
    """One robot's frame and what its title says."""

    frame: np.ndarray
    """(height, width, 3) uint8: the env's rgb frame."""
    title: str
    fell_at: float | None
    """[s] the time the expert fell, or None where it walked to the end."""
    com_rms_m: float
    """[m] RMS of the CoM tracking error over the steps rolled out."""


def robot_panel(robot, n_steps: int, step_length: float, width: int, height: int, seed: int,
                max_admm_iterations: int | None = None) -> Panel:
    """Plan ``robot.gait(n_steps=..., step_length=...)`` with the robot's planner settings
    (``robot.planner_settings()``, the ADMM loop capped at ``max_admm_iterations``), roll the
    expert out on it to the walk's end (or a fall), and keep the frame at mid-walk (or at the
    fall, if earlier)."""
    from envs.hrp2_walk import HRP2WalkEnv
    from planner.admm import plan_walk
    settings = (robot.planner_settings() if max_admm_iterations is None
                else robot.planner_settings(admm={"max_iterations": max_admm_iterations}))
    reference = plan_walk(**robot.planner_arguments(), method="admm", settings=settings,
                          gait=robot.gait(n_steps=n_steps, step_length=step_length)).reference
    env = HRP2WalkEnv(robot=robot, reference=reference, render_mode="rgb_array",
                      width=width, height=height)
    try:
        env.reset(seed=seed)
        u = env.unwrapped
        middle = round(0.5 * reference.duration / u.dt)
        frame, errors, step, fell_at = None, [], 0, None
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, info = env.step(u.expert_action())
            step += 1
            errors.append(np.subtract(info["com"], info["com_ref"]))
            if step == middle or (terminated and frame is None):
                frame = env.render()
            if terminated:
                fell_at = float(info["time"])
    finally:
        env.close()
    title = f"{robot.title}\n{robot.mass():.1f} kg, legs {robot.leg_length():.2f} m"
    if fell_at is not None:
        title += f" (fell at {fell_at:.1f} s)"
    com_rms = float(np.sqrt(np.mean(np.sum(np.square(errors), axis=1))))
    return Panel(frame, title, fell_at, com_rms)


def compose(panels: list[Panel], path: Path) -> Path:
    """Write the frames side by side under their titles as a palette PNG of exactly
    (len(panels) × width) × (height + the title band) pixels; atomically."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image
    height, width = panels[0].frame.shape[:2]
    band = max(24, round(TITLE_HEIGHT * height))
    dpi = 100
    fig = plt.figure(figsize=(len(panels) * width / dpi, (height + band) / dpi), dpi=dpi)
    for i, panel in enumerate(panels):
        ax = fig.add_axes((i / len(panels), 0.0, 1 / len(panels), height / (height + band)))
        ax.imshow(panel.frame, interpolation="nearest")
        ax.set_axis_off()
        fig.text((i + 0.5) / len(panels), 1.0 - 0.5 * band / (height + band), panel.title,
                 ha="center", va="center", fontsize=0.3 * band * 72 / dpi, linespacing=1.3)
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[..., :3]
    plt.close(fig)
    image = Image.fromarray(np.ascontiguousarray(rgb)).quantize(colors=256, dither=Image.Dither.NONE)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    try:
        image.save(tmp, format="PNG", optimize=True)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def build_parser():
    parser = ArgumentParser(__doc__)
    parser.add_argument("--out", type=output_file(".png"), default=Path("docs/robots.png"),
                        metavar="FILE", help="the PNG to write")
    parser.add_argument("--steps", type=positive_int, default=3, help="steps of the walk")
    parser.add_argument("--step-length", type=positive_float, default=0.3,
                        help="length of the walk's middle steps [m]")
    parser.add_argument("--width", type=positive_int, default=640, help="width of one frame [pixels]")
    parser.add_argument("--height", type=positive_int, default=480, help="height of one frame [pixels]")
    parser.add_argument("--seed", type=nonnegative_int, default=0, help="the env's reset seed")
    parser.add_argument("--max-admm-iterations", type=positive_int, metavar="N",
                        help="cap the planner's ADMM loop (default: the planner's own cap)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from envs.robots import ROBOTS
    panels = []
    try:
        for robot in ROBOTS.values():
            panel = robot_panel(robot, args.steps, args.step_length, args.width, args.height,
                                args.seed, args.max_admm_iterations)
            outcome = ("walked to the end" if panel.fell_at is None
                       else f"fell at {panel.fell_at:.2f} s")
            print(f"{robot.name}: {outcome}, CoM RMS error {100 * panel.com_rms_m:.2f} cm",
                  flush=True)
            panels.append(panel)
        path = compose(panels, args.out)
    except KeyboardInterrupt:
        return fail("robots_figure.py", "interrupted; nothing written", EXIT_INTERRUPTED)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
