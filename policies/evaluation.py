"""Evaluate a policy, the ID expert or a no-learning baseline on fixed walks.

**Success tells walking from standing.** An episode succeeds when the robot did not fall,
walked to the reference's end, and ended with its base within ``position_tolerance_m``
(5 cm) of the reference's *final* base position and its heading within
``heading_tolerance_deg`` (10°) of the reference's final heading. A controller that holds the
start posture survives but does not succeed (it ends a walk's length away). Survival (no
fall, end reached) is reported apart, with the tracking errors.

Each walk (a reference ``.npz``) is walked ``episodes`` times from its start (reference time
0, the env's reset noise), episode ``e`` of walk ``w`` reset with seed ``seed + 1000 w + e``.
Per walk, per walk family and over all walks:

================================  ==========================================================
``success_rate``                  fraction of successful episodes, with ``success_count``,
                                  ``episodes`` and ``success_ci95`` (Wilson score interval)
``completion_rate``               fraction that survived: no fall and the reference's end
                                  reached (``survival`` in the tables)
``falls``                         episodes terminated (base too low, tilted, non-sole contact)
``final_position_error_m``        ‖base − reference's final base‖ at the last step [m]
``final_heading_error_deg``       |heading − reference's final heading| at the last step [°]
``com_rms_m``                     RMS over the episode of ‖CoM − reference CoM‖ [m]
``mean_return``                   undiscounted return (reward per step in [0, 1])
``joint_error_rad``               mean over steps of the RMS joint-angle error [rad]
``sole_error_m``                  mean over steps of the mean sole position error [m]
``base_orientation_error_rad``    mean over steps of the base orientation error [rad]
``duration_s``                    mean reference time walked [s]
================================  ==========================================================

**Controllers** (:func:`load_policy`): an SB3 PPO zip (torque mode), or the no-learning
baselines of :data:`BASELINES`:

- ``expert``: the inverse-dynamics QP (:meth:`envs.hrp2_walk.HRP2WalkEnv.expert_action`);
- ``open_loop_pd``: ``action_mode="pd"`` with a zero action, i.e. the reference's joint
  targets and feed-forward torques under the env's joint PD, no feedback on the base;
- ``stand_still``: a torque-mode joint PD (the env's ``K_p``, ``K_d``) holding the joint
  angles of the episode's first state: it never steps.

**Conditions** (:data:`CONDITIONS`): ``nominal``; ``randomized`` (the env's domain
randomisation at its default ranges); ``randomized_push`` (the same and random pushes at
their defaults: 50-150 N for 0.1 s every 1-2 s); ``randomized_hard_push`` (pushes of 150-250 N,
what ``scripts/evaluate.py --push-force 150 250`` runs: the expert itself survives ~160-340 N
depending on the phase and direction, ``scripts/bench_push.py``).

**Walk families**: ``straight``, ``turning`` (the gait turns), ``sideways`` (it steps
sideways and does not turn), from the reference's ``meta["gait"]``; a caller may name the
family instead (e.g. ``out_of_distribution``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

METRICS = ("success_rate", "completion_rate", "falls", "final_position_error_m",
           "final_heading_error_deg", "com_rms_m", "mean_return", "joint_error_rad",
           "sole_error_m", "base_orientation_error_rad", "duration_s")
BASELINES = ("expert", "open_loop_pd", "stand_still")
"""The controllers that use no learning, by name (see the module docstring)."""
CONDITIONS: dict[str, dict] = {
    "nominal": {},
    "randomized": {"domain_randomization": True},
    "randomized_push": {"domain_randomization": True, "push": True},
    "randomized_hard_push": {"domain_randomization": True, "push": {"force": (150.0, 250.0)}},
}
"""Evaluation conditions: extra ``HRP2WalkEnv`` keywords (defaults of
:class:`envs.robustness.DomainRandomization` and :class:`envs.robustness.PushSettings`, but
the hard pushes' force range)."""


def condition_name(domain_randomization: bool, push: bool,
                   push_force: tuple[float, float] | None = None) -> str | None:
    """The :data:`CONDITIONS` key whose env keywords the flags ``--domain-randomization``,
    ``--push`` and ``--push-force LOW HIGH`` [N] give, or None where no condition has them
    (pushes without randomisation, a push range no condition names)."""
    kwargs: dict = {}
    if domain_randomization:
        kwargs["domain_randomization"] = True
    if push:
        kwargs["push"] = True if push_force is None else {"force": tuple(map(float, push_force))}
    return next((name for name, value in CONDITIONS.items() if value == kwargs), None)


FAMILIES = ("straight", "turning", "sideways", "out_of_distribution")


@dataclass(frozen=True)
class SuccessCriteria:
    """When an episode counts as a walk: no fall, end reached, and the final base close to the
    reference's final base."""

    position_tolerance_m: float = 0.05
    """Largest ‖base − reference's final base‖ at the last step [m]."""
    heading_tolerance_deg: float = 10.0
    """Largest |heading − reference's final heading| at the last step [°]."""

    def __post_init__(self) -> None:
        for name in ("position_tolerance_m", "heading_tolerance_deg"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.96).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n
    successes (Wilson 1927; Brown, Cai & DasGupta 2001 recommend it for small n).
    """
    if trials <= 0:
        raise ValueError(f"trials must be >= 1, got {trials!r}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, {trials}], got {successes!r}")
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def walk_family(reference) -> str:
    """``"turning"``, ``"sideways"`` or ``"straight"`` from a reference's ``meta["gait"]``."""
    gait = (reference.meta or {}).get("gait") or {}
    if abs(float(gait.get("turn", 0.0))) > 1e-9:
        return "turning"
    if abs(float(gait.get("lateral", 0.0))) > 1e-9:
        return "sideways"
    return "straight"


def _heading_wxyz(quaternion: np.ndarray) -> float:
    """Yaw [rad] of a (w, x, y, z) quaternion: the heading of the frame's x axis."""
    w, x, y, z = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _angle_difference(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


# ------------------------------------------------------------------ controllers
@dataclass(frozen=True)
class Controller:
    """A named controller: the env's action mode it acts in and, per episode, its policy.

    ``start(env, obs)`` is called after each reset and returns ``act(obs) -> action``.
    """

    name: str
    action_mode: str
    start: Callable


def _expert_start(env, obs):
    unwrapped = env.unwrapped
    return lambda _obs: unwrapped.expert_action()


def _open_loop_start(env, obs):
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda _obs: zero


def _stand_still_start(env, obs):
    unwrapped = env.unwrapped
    data = unwrapped.data
    q_hold = data.qpos[7:].copy()
    kp, kd, tau_max = unwrapped.kp, unwrapped.kd, unwrapped.tau_max

    def act(_obs):
        tau = kp * (q_hold - data.qpos[7:]) - kd * data.qvel[6:]
        return np.clip(tau / tau_max, -1.0, 1.0).astype(np.float32)
    return act


def _model_controller(name: str, model) -> Controller:
    def start(env, obs):
        return lambda o: model.predict(o, deterministic=True)[0]
    return Controller(name, "torque", start)


_BASELINE_CONTROLLERS = {
    "expert": Controller("expert", "torque", _expert_start),
    "open_loop_pd": Controller("open_loop_pd", "pd", _open_loop_start),
    "stand_still": Controller("stand_still", "torque", _stand_still_start),
}


def load_policy(spec) -> Controller:
    """A :class:`Controller` for a baseline name (:data:`BASELINES`), a path to an SB3 PPO zip,
    an already loaded SB3 model, or a :class:`Controller`."""
    if isinstance(spec, Controller):
        return spec
    if isinstance(spec, str) and spec in _BASELINE_CONTROLLERS:
        return _BASELINE_CONTROLLERS[spec]
    if isinstance(spec, (str, Path)):
        path = Path(spec)
        if not path.exists():
            raise FileNotFoundError(f"policy {path} does not exist (give a PPO .zip or one of "
                                    f"{BASELINES})")
        from stable_baselines3 import PPO
        name = path.parent.name if path.stem == "model" else path.stem  # runs/NAME/model.zip
        return _model_controller(name, PPO.load(str(path), device="cpu"))
    if hasattr(spec, "predict"):
        return _model_controller(type(spec).__name__, spec)
    raise ValueError(f"policy must be one of {BASELINES}, a PPO .zip path, an SB3 model or a "
                     f"Controller, got {spec!r}")


# ------------------------------------------------------------------ episodes
def run_episode(env, controller: Controller, seed: int, criteria: SuccessCriteria = SuccessCriteria(),
                record_frames: bool = False) -> tuple[dict, list]:
    """One episode of ``controller`` in ``env`` (whose action mode must be the controller's)."""
    u = env.unwrapped
    if u.action_mode != controller.action_mode:
        raise ValueError(f"controller {controller.name!r} acts in {controller.action_mode!r} mode, "
                         f"the env in {u.action_mode!r}")
    obs, info = env.reset(seed=seed)
    act = controller.start(env, obs)
    frames = [env.render()] if record_frames else []
    com_sq, joint, sole, orient, ret, steps = [], [], [], [], 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        ret += float(reward)
        steps += 1
        com_sq.append(info["com_error_m"] ** 2)
        joint.append(info["joint_error_rad"])
        sole.append(info["sole_error_m"])
        orient.append(info["base_orientation_error_rad"])
        if record_frames:
            frames.append(env.render())
    reference = u.reference
    q_end = np.asarray(reference.q[-1], dtype=float)
    final_position_error = float(np.linalg.norm(u.data.qpos[:3] - q_end[:3]))
    heading_ref = _heading_wxyz(q_end[[6, 3, 4, 5]])  # Pinocchio (x, y, z, w) -> (w, x, y, z)
    final_heading_error = math.degrees(_angle_difference(_heading_wxyz(u.data.qpos[3:7]),
                                                         heading_ref))
    # the end is reached when less than one control step of the reference is left
    reached_end = bool(truncated and not terminated
                       and info["time"] > reference.duration - u.dt - 1e-9)
    completed = reached_end
    success = (completed and final_position_error <= criteria.position_tolerance_m
               and final_heading_error <= criteria.heading_tolerance_deg)
    return {"seed": int(seed), "success": bool(success), "completed": bool(completed),
            "fell": bool(terminated), "steps": steps,
            "duration_s": float(info["time"] - info["start_time"]),
            "final_position_error_m": final_position_error,
            "final_heading_error_deg": float(final_heading_error),
            "com_rms_m": float(math.sqrt(np.mean(com_sq))),
            "return": ret, "joint_error_rad": float(np.mean(joint)),
            "sole_error_m": float(np.mean(sole)),
            "base_orientation_error_rad": float(np.mean(orient))}, frames


def summarise(episodes: Sequence[dict]) -> dict:
    """Rates with the success count and its Wilson 95 % interval, and mean errors."""
    if not episodes:
        raise ValueError("no episodes to summarise")
    n = len(episodes)
    k = int(sum(e["success"] for e in episodes))
    low, high = wilson_interval(k, n)

    def mean(key):
        return float(np.mean([e[key] for e in episodes]))
    return {"episodes": n, "success_count": k, "success_rate": k / n,
            "success_ci95": [low, high],
            "completion_rate": mean("completed"),
            "falls": int(sum(e["fell"] for e in episodes)),
            "final_position_error_m": mean("final_position_error_m"),
            "final_heading_error_deg": mean("final_heading_error_deg"),
            "com_rms_m": mean("com_rms_m"), "mean_return": mean("return"),
            "joint_error_rad": mean("joint_error_rad"), "sole_error_m": mean("sole_error_m"),
            "base_orientation_error_rad": mean("base_orientation_error_rad"),
            "duration_s": mean("duration_s")}


def evaluate(policy, references: Sequence[str | Path], episodes: int = 1, seed: int = 0,
             condition: str = "nominal", env_kwargs: dict | None = None,
             families: Mapping[str, str] | str | None = None,
             criteria: SuccessCriteria = SuccessCriteria(),
             video_dir: str | Path | None = None, progress: bool = False) -> dict:
    """Results ``{"policy", "condition", "summary", "families", "walks": [...]}``.

    Args:
        policy: a baseline name (:data:`BASELINES`), a PPO zip path, an SB3 model or a
            :class:`Controller`.
        references: the walks (``.npz``), each evaluated ``episodes`` times.
        condition: a key of :data:`CONDITIONS` (nominal, randomized, randomized_push).
        env_kwargs: more ``HRP2WalkEnv`` keywords. By default the expert's QP has no
            wall-clock limit (``expert_solver={"time_limit": 1e6}``, only its iteration caps,
            as the datasets use), so results do not depend on the machine's load.
        families: one family name for every walk, or ``{reference path: family}``; walks not
            named get :func:`walk_family`.
        video_dir: write the first episode of each walk as ``<walk>.mp4`` there (None: none).
    """
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import write_video
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not references:
        raise ValueError("no references to evaluate on")
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {tuple(CONDITIONS)}")
    controller = load_policy(policy)
    kwargs = {"expert_solver": {"time_limit": 1e6}, **CONDITIONS[condition], **(env_kwargs or {}),
              "action_mode": controller.action_mode}
    walks, all_eps, by_family = [], [], {}
    items = list(enumerate(references))
    if progress:
        from tqdm import tqdm
        items = tqdm(items, desc=f"evaluate {controller.name} ({condition})")
    for w, ref in items:
        env = HRP2WalkEnv(reference=str(ref), render_mode="rgb_array" if video_dir is not None
                          else None, **kwargs)
        if isinstance(families, str):
            family = families
        elif families is not None and str(ref) in families:
            family = families[str(ref)]
        else:
            family = walk_family(env.unwrapped.reference)
        eps = []
        for e in range(episodes):
            result, frames = run_episode(env, controller, seed + 1000 * w + e, criteria,
                                         record_frames=video_dir is not None and e == 0)
            if frames:
                result["video"] = str(write_video(frames, Path(video_dir) / f"{Path(ref).stem}.mp4",
                                                  fps=env.metadata["render_fps"]))
            eps.append(result)
        env.close()
        walks.append({"reference": str(ref), "family": family, "summary": summarise(eps),
                      "episodes": eps})
        by_family.setdefault(family, []).extend(eps)
        all_eps += eps
    return {"policy": controller.name, "condition": condition, "seed": seed,
            "episodes_per_walk": episodes,
            "criteria": {"position_tolerance_m": criteria.position_tolerance_m,
                         "heading_tolerance_deg": criteria.heading_tolerance_deg},
            "summary": summarise(all_eps),
            "families": {f: summarise(eps) for f, eps in by_family.items()},
            "walks": walks}


def _percent(summary: dict) -> str:
    low, high = summary["success_ci95"]
    return (f"{100 * summary['success_rate']:.0f} % ({summary['success_count']}/"
            f"{summary['episodes']}; {100 * low:.0f}-{100 * high:.0f} %)")


def markdown_table(results: Sequence[dict]) -> str:
    """One row per (policy, condition, family), the baselines first; success with its count and
    Wilson 95 % interval, survival apart."""
    order = {name: i for i, name in enumerate(BASELINES)}
    results = sorted(results, key=lambda r: order.get(r["policy"], len(order)))
    head = ("| policy | condition | family | success (95 % CI) | survival | falls | final base "
            "err. [cm] | final heading err. [°] | CoM RMS [cm] |")
    lines = [head, "|" + "---|" * 9]
    for r in results:
        rows = sorted(r["families"].items(), key=lambda kv: FAMILIES.index(kv[0])
                      if kv[0] in FAMILIES else len(FAMILIES))
        if len(rows) > 1:
            rows.append(("all", r["summary"]))
        for family, s in rows:
            lines.append(f"| {r['policy']} | {r.get('condition', 'nominal')} | {family} | "
                         f"{_percent(s)} | {100 * s['completion_rate']:.0f} % | {s['falls']} | "
                         f"{100 * s['final_position_error_m']:.1f} | "
                         f"{s['final_heading_error_deg']:.1f} | {100 * s['com_rms_m']:.2f} |")
    return "\n".join(lines) + "\n"


def plot_results(results: Sequence[dict], path: str | Path) -> Path:
    """PNG: success rate and final base error per walk, one bar group per policy."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from planner.plots import save_figure
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    n = len(results)
    for i, r in enumerate(results):
        x = np.arange(len(r["walks"])) + (i - (n - 1) / 2) * 0.8 / max(n, 1)
        label = f"{r['policy']} ({r.get('condition', 'nominal')})"
        axes[0].bar(x, [w["summary"]["success_rate"] for w in r["walks"]], 0.8 / n, label=label)
        axes[1].bar(x, [100 * w["summary"]["final_position_error_m"] for w in r["walks"]],
                    0.8 / n, label=label)
    axes[0].set_ylabel("success rate")
    axes[1].set_ylabel("final base error [cm]")
    axes[1].axhline(100 * SuccessCriteria().position_tolerance_m, color="k", ls=":", lw=1,
                    label="success tolerance")
    for ax in axes:
        ax.set_xlabel("walk")
        ax.legend(fontsize=8)
    return save_figure(fig, path, dpi=100)


__all__ = ["BASELINES", "CONDITIONS", "Controller", "FAMILIES", "METRICS", "SuccessCriteria",
           "condition_name", "evaluate", "load_policy", "markdown_table", "plot_results", "run_episode",
           "summarise", "walk_family", "wilson_interval"]
