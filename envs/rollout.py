"""Roll a policy out in HRP2Walk-v0 and record, plot and film what happened (used by
``scripts/rollout.py`` and the tests)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np


@dataclass
class Trajectory:
    """What one episode did: per env step (after the step), in SI units, world frame."""

    time: np.ndarray
    com: np.ndarray
    com_ref: np.ndarray
    soles: np.ndarray
    soles_ref: np.ndarray
    base: np.ndarray
    base_ref: np.ndarray
    rewards: np.ndarray
    terminated: bool
    truncated: bool
    frames: list = field(default_factory=list, repr=False)

    @property
    def com_rms_m(self) -> float:
        return float(np.sqrt(np.mean(np.sum((self.com - self.com_ref) ** 2, axis=1))))

    @property
    def final_base_error_m(self) -> float:
        return float(np.linalg.norm(self.base[-1] - self.base_ref[-1]))

    def summary(self) -> dict:
        return {"steps": len(self.time), "duration_s": float(self.time[-1]) if len(self.time) else 0.0,
                "terminated": self.terminated, "truncated": self.truncated,
                "return": float(self.rewards.sum()), "com_rms_m": self.com_rms_m,
                "final_base_error_m": self.final_base_error_m}


def expert_policy(env) -> Callable[[np.ndarray], np.ndarray]:
    """The env's inverse-dynamics expert as a policy ``obs -> action``."""
    return lambda obs: env.unwrapped.expert_action()


def sb3_policy(path: str | Path) -> Callable[[np.ndarray], np.ndarray]:
    """A saved Stable-Baselines3 policy (any algorithm), deterministic."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.base_class import BaseAlgorithm  # noqa: F401
    for name in ("PPO", "SAC", "TD3", "A2C", "DDPG"):
        try:
            model = getattr(sb3, name).load(str(path), device="cpu")
            break
        except Exception:  # noqa: BLE001  (wrong algorithm for this zip)
            continue
    else:
        raise ValueError(f"{path} is not a Stable-Baselines3 model of a known algorithm")
    return lambda obs: model.predict(obs, deterministic=True)[0]


def rollout(env, policy: Callable[[np.ndarray], np.ndarray], seed: int | None = 0,
            render: bool = False, max_steps: int | None = None, render_every: int = 1) -> Trajectory:
    """Run one episode; ``render`` collects ``env.render()`` frames (render_mode "rgb_array"):
    the reset's, then one every ``render_every`` steps (a video of them plays at
    ``render_fps / render_every``)."""
    if isinstance(render_every, bool) or not isinstance(render_every, int) or render_every < 1:
        raise ValueError(f"render_every must be an integer >= 1, got {render_every!r}")
    obs, info = env.reset(seed=seed)
    keys = ("time", "com", "com_ref", "soles", "soles_ref", "base_position", "base_position_ref")
    rec = {k: [] for k in keys}
    rewards, frames = [], []
    if render:
        frames.append(env.render())
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        for k in keys:
            rec[k].append(np.array(info[k], dtype=float))
        steps += 1
        if render and steps % render_every == 0:
            frames.append(env.render())
        if max_steps is not None and steps >= max_steps:
            break
    return Trajectory(np.array(rec["time"]), np.array(rec["com"]), np.array(rec["com_ref"]),
                      np.array(rec["soles"]), np.array(rec["soles_ref"]),
                      np.array(rec["base_position"]), np.array(rec["base_position_ref"]),
                      np.array(rewards), bool(terminated), bool(truncated), frames)


def plot_trajectory(traj: Trajectory, path: str | Path, title: str = "") -> Path:
    """PNG: tracked (solid) vs reference (dashed) CoM x, y, z and sole x, z over time."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from planner.plots import save_figure

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for j, axis in enumerate("xyz"):
        ax = axes[0, j]
        ax.plot(traj.time, traj.com[:, j], label="CoM tracked")
        ax.plot(traj.time, traj.com_ref[:, j], "--", label="CoM reference")
        ax.set_ylabel(f"CoM {axis} [m]")
        ax = axes[1, j]
        for i, side in enumerate(("left", "right")):
            line, = ax.plot(traj.time, traj.soles[:, i, j], label=f"{side} sole tracked")
            ax.plot(traj.time, traj.soles_ref[:, i, j], "--", color=line.get_color(),
                    label=f"{side} sole reference")
        ax.set_ylabel(f"sole {axis} [m]")
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    s = traj.summary()
    fig.suptitle(f"{title}  CoM RMS error {100 * s['com_rms_m']:.2f} cm, final base error "
                 f"{100 * s['final_base_error_m']:.2f} cm, {'fell' if s['terminated'] else 'ok'}")
    return save_figure(fig, path, dpi=100)


def write_video(frames: list, path: str | Path, fps: float) -> Path:
    """MP4 (H.264 via imageio-ffmpeg) of ``frames``."""
    import imageio.v2 as imageio
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)
    return path


def side_by_side(left: list, right: list, labels: tuple[str, str] = ("", "")) -> list:
    """Frames of two rollouts next to each other (left | right), each labelled in its top-left
    corner; the shorter one (a fall) holds its last frame to the longer one's end."""
    if not left or not right:
        raise ValueError("side_by_side needs frames on both sides")
    if left[0].shape != right[0].shape:
        raise ValueError(f"frame shapes differ: {left[0].shape} and {right[0].shape}")
    from PIL import Image, ImageDraw
    n = max(len(left), len(right))
    out = []
    for k in range(n):
        panels = []
        for frames, label in ((left, labels[0]), (right, labels[1])):
            image = Image.fromarray(np.ascontiguousarray(frames[min(k, len(frames) - 1)]))
            if label:
                ImageDraw.Draw(image).text((10, 8), label, fill=(255, 255, 255))
            panels.append(np.asarray(image))
        out.append(np.concatenate(panels, axis=1))
    return out


def survives_push(env, force, start_time: float, duration: float, seed: int = 0) -> bool:
    """Whether the expert walks ``env``'s reference to its end when the base is pushed with
    ``force`` (3,) [N, world] from ``start_time`` [s] for ``duration`` [s] (reset with ``seed``)."""
    env.reset(seed=seed)
    u = env.unwrapped
    while True:
        if abs(u.time - start_time) < 0.5 * u.dt:
            u.apply_push(force, duration)
        _, _, terminated, truncated, _ = env.step(u.expert_action())
        if terminated or truncated:
            return not terminated


def max_survived_push(env, direction, start_time: float, duration: float = 0.1,
                      high: float = 2000.0, resolution: float = 5.0, seed: int = 0) -> float:
    """The largest push magnitude [N] along the horizontal unit ``direction`` that the expert
    survives (bisection on [0, ``high``] to ``resolution``; assumes survival is monotonic in the
    magnitude, which bisection cannot check)."""
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    lo, hi = 0.0, float(high)
    if survives_push(env, hi * direction, start_time, duration, seed):
        return hi
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if survives_push(env, mid * direction, start_time, duration, seed):
            lo = mid
        else:
            hi = mid
    return lo
