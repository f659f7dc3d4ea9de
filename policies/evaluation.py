"""Evaluate a policy (or the ID expert) on fixed walks: completion, falls, tracking.

Each walk (a reference ``.npz``) is walked ``episodes`` times from its start (reference time
0, the env's default reset noise), episode ``e`` of walk ``w`` reset with seed
``seed + 1000 w + e``. Per walk and over all walks:

==========================  ================================================================
``completion_rate``         fraction of episodes that reached the reference's end
``falls``                   episodes terminated (base too low, tilted, non-sole contact)
``com_rms_m``               RMS over the episode of ‖CoM − reference CoM‖ [m] (mean over eps.)
``final_position_error_m``  ‖base − reference base‖ at the episode's last step [m]
``mean_return``             undiscounted return (reward per step in [0, 1])
``joint_error_rad``         mean over steps of the RMS joint-angle error [rad]
``sole_error_m``            mean over steps of the mean sole position error [m]
``base_orientation_error_rad`` mean over steps of the base orientation error [rad]
``duration_s``              mean reference time walked [s]
==========================  ================================================================
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

METRICS = ("completion_rate", "falls", "com_rms_m", "final_position_error_m", "mean_return",
           "joint_error_rad", "sole_error_m", "base_orientation_error_rad", "duration_s")


def load_policy(spec) -> tuple[str, Callable | None]:
    """(name, model) for ``"expert"`` (model None) or a path to an SB3 PPO zip."""
    if isinstance(spec, str) and spec == "expert":
        return "expert", None
    if isinstance(spec, (str, Path)):
        from stable_baselines3 import PPO
        path = Path(spec)
        if not path.exists():
            raise FileNotFoundError(f"policy {path} does not exist (give a PPO .zip or 'expert')")
        name = path.parent.name if path.stem == "model" else path.stem  # runs/NAME/model.zip
        return name, PPO.load(str(path), device="cpu")
    return type(spec).__name__, spec  # an SB3 model already loaded


def run_episode(env, model, seed: int, record_frames: bool = False) -> tuple[dict, list]:
    """One episode of ``model`` (None: the expert) in ``env`` (torque mode)."""
    u = env.unwrapped
    obs, info = env.reset(seed=seed)
    frames = [env.render()] if record_frames else []
    com_sq, joint, sole, orient, ret, steps = [], [], [], [], 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        action = u.expert_action() if model is None else model.predict(obs, deterministic=True)[0]
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        steps += 1
        com_sq.append(info["com_error_m"] ** 2)
        joint.append(info["joint_error_rad"])
        sole.append(info["sole_error_m"])
        orient.append(info["base_orientation_error_rad"])
        if record_frames:
            frames.append(env.render())
    return {"seed": int(seed), "completed": bool(truncated and not terminated),
            "fell": bool(terminated), "steps": steps,
            "duration_s": float(info["time"] - info["start_time"]),
            "com_rms_m": float(math.sqrt(np.mean(com_sq))),
            "final_position_error_m": float(info["base_position_error_m"]),
            "return": ret, "joint_error_rad": float(np.mean(joint)),
            "sole_error_m": float(np.mean(sole)),
            "base_orientation_error_rad": float(np.mean(orient))}, frames


def _summarise(episodes: list[dict]) -> dict:
    return {"episodes": len(episodes),
            "completion_rate": float(np.mean([e["completed"] for e in episodes])),
            "falls": int(sum(e["fell"] for e in episodes)),
            "com_rms_m": float(np.mean([e["com_rms_m"] for e in episodes])),
            "final_position_error_m": float(np.mean([e["final_position_error_m"] for e in episodes])),
            "mean_return": float(np.mean([e["return"] for e in episodes])),
            "joint_error_rad": float(np.mean([e["joint_error_rad"] for e in episodes])),
            "sole_error_m": float(np.mean([e["sole_error_m"] for e in episodes])),
            "base_orientation_error_rad": float(np.mean([e["base_orientation_error_rad"]
                                                        for e in episodes])),
            "duration_s": float(np.mean([e["duration_s"] for e in episodes]))}


def evaluate(policy, references: Sequence[str | Path], episodes: int = 1, seed: int = 0,
             env_kwargs: dict | None = None, video_dir: str | Path | None = None,
             progress: bool = False) -> dict:
    """Results ``{"policy", "summary", "walks": [{"reference", "summary", "episodes"}]}``.

    Args:
        policy: ``"expert"``, a PPO zip path or a loaded SB3 model.
        references: the walks (``.npz``), each evaluated ``episodes`` times.
        env_kwargs: more ``HRP2WalkEnv`` keywords (torque mode always). By default the
            expert's QP has no wall-clock limit (``expert_solver={"time_limit": 1e6}``, only
            its iteration caps, as the datasets use), so results do not depend on the load.
        video_dir: write the first episode of each walk as ``<walk>.mp4`` there (None: none).
    """
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import write_video
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes!r}")
    if not references:
        raise ValueError("no references to evaluate on")
    name, model = load_policy(policy)
    env_kwargs = {"expert_solver": {"time_limit": 1e6}, **(env_kwargs or {})}
    walks, all_eps = [], []
    items = list(enumerate(references))
    if progress:
        from tqdm import tqdm
        items = tqdm(items, desc=f"evaluate {name}")
    for w, ref in items:
        env = HRP2WalkEnv(reference=str(ref), action_mode="torque",
                          render_mode="rgb_array" if video_dir is not None else None,
                          **env_kwargs)
        eps = []
        for e in range(episodes):
            result, frames = run_episode(env, model, seed + 1000 * w + e,
                                         record_frames=video_dir is not None and e == 0)
            if frames:
                result["video"] = str(write_video(frames, Path(video_dir) / f"{Path(ref).stem}.mp4",
                                                  fps=env.metadata["render_fps"]))
            eps.append(result)
        env.close()
        walks.append({"reference": str(ref), "summary": _summarise(eps), "episodes": eps})
        all_eps += eps
    return {"policy": name, "seed": seed, "episodes_per_walk": episodes,
            "summary": _summarise(all_eps), "walks": walks}


def markdown_table(results: Sequence[dict]) -> str:
    """One row per evaluation result (the expert's first if present)."""
    results = sorted(results, key=lambda r: r["policy"] != "expert")
    head = ("| policy | completion | falls | CoM RMS [cm] | final pos. err. [cm] | return | "
            "joint err. [rad] | sole err. [cm] |")
    lines = [head, "|" + "---|" * 8]
    for r in results:
        s = r["summary"]
        lines.append(f"| {r['policy']} | {100 * s['completion_rate']:.0f} % ({s['episodes']}) | "
                     f"{s['falls']} | {100 * s['com_rms_m']:.2f} | "
                     f"{100 * s['final_position_error_m']:.2f} | {s['mean_return']:.1f} | "
                     f"{s['joint_error_rad']:.3f} | {100 * s['sole_error_m']:.2f} |")
    return "\n".join(lines) + "\n"


def plot_results(results: Sequence[dict], path: str | Path) -> Path:
    """PNG: completion rate and CoM RMS per walk, one bar group per policy."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from planner.plots import save_figure
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    n = len(results)
    for i, r in enumerate(results):
        x = np.arange(len(r["walks"])) + (i - (n - 1) / 2) * 0.8 / max(n, 1)
        axes[0].bar(x, [w["summary"]["completion_rate"] for w in r["walks"]], 0.8 / n,
                    label=r["policy"])
        axes[1].bar(x, [100 * w["summary"]["com_rms_m"] for w in r["walks"]], 0.8 / n,
                    label=r["policy"])
    axes[0].set_ylabel("completion rate")
    axes[1].set_ylabel("CoM RMS error [cm]")
    for ax in axes:
        ax.set_xlabel("walk")
        ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=100)


__all__ = ["METRICS", "evaluate", "load_policy", "markdown_table", "plot_results", "run_episode"]
