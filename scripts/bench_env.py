"""Benchmark HRP2Walk-v0 env steps per second against Gymnasium's Humanoid-v5 and against
MuJoCo alone (the physics floor), in one run.

Measures (same machine, same process, one core): HRP2Walk-v0 with random actions, HRP2Walk-v0
with the inverse-dynamics expert choosing every action, and Humanoid-v5 with random actions;
and, for each HRP2Walk-v0 run, the **physics floor**: the same episodes replayed with
``mj_step`` alone (the recorded initial states and torques, so the very same physics steps
and contacts), whose rate is what an env with no Python at all would reach. Prints the ratios
(env / floor, env / Humanoid-v5) and writes them as JSON (``--out``). Also where an expert
step's time goes: the expert call, the physics (``frame_skip`` × ``mj_step``) and the rest of
``env.step`` (observation, reward, info). Each of ``--repeats`` rounds measures the env, its
floor and Humanoid-v5 back to back; rates are the best round's, ratios to the floor the median
of the rounds'. Every measurement reads two clocks: wall time (``perf_counter``, the rates and
``ratio_*``) and this process's CPU time (``process_time``, ``ratio_*_cpu``), which time shared
with other processes on a loaded machine does not count.
Goals: ≥ 80 % of the floor with random actions, ≥ 50 % with the expert, ≥ 1× Humanoid-v5.

    python scripts/bench_env.py --steps 5000 --out bench.json
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import envs  # noqa: E402,F401  (registers HRP2Walk-v0)
from _cli import ArgumentParser, output_file, positive_int  # noqa: E402


def random_actions(env, steps: int, seed: int = 0):
    """A policy replaying ``steps`` uniform random actions drawn up front (drawing them one by
    one with ``action_space.sample()`` costs ~50 µs a step here, which is not the env's time)."""
    low, high = env.action_space.low, env.action_space.high
    actions = np.random.default_rng(seed).uniform(low, high, (steps,) + low.shape).astype(low.dtype)
    return iter(actions).__next__


_CPU_RATES: list[float] = []
"""The CPU-time rate of each :func:`steps_per_second` and :func:`physics_steps_per_second` call,
in call order."""


def steps_per_second(env, steps: int, policy, seed: int = 0) -> float:
    env.reset(seed=seed)
    start, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(policy())
        if terminated or truncated:
            env.reset()
    _CPU_RATES.append(steps / (time.process_time() - cpu))
    return steps / (time.perf_counter() - start)


def record(env, steps: int, policy, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, list]]:
    """The episodes of :func:`steps_per_second` (same seeds, so the same trajectories): for
    each, the initial (qpos, qvel) and the torques (``ctrl``) of every step."""
    env.reset(seed=seed)
    d = env.unwrapped.data
    episodes = [(d.qpos.copy(), d.qvel.copy(), [])]
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(policy())
        episodes[-1][2].append(d.ctrl.copy())
        if terminated or truncated:
            env.reset()
            episodes.append((d.qpos.copy(), d.qvel.copy(), []))
    return episodes


def physics_steps_per_second(env, episodes) -> float:
    """Env steps per second of ``mj_step`` alone replaying ``episodes`` (see :func:`record`):
    per episode a reset to its initial state (``mj_forward``), per step the torques and
    ``frame_skip`` physics steps."""
    import mujoco
    m, d = env.unwrapped.model, env.unwrapped.data
    frame_skip = env.unwrapped.frame_skip
    n = sum(len(ctrls) for _, _, ctrls in episodes)
    start, cpu = time.perf_counter(), time.process_time()
    for qpos, qvel, ctrls in episodes:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        for ctrl in ctrls:
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d, nstep=frame_skip)
    _CPU_RATES.append(n / (time.process_time() - cpu))
    return n / (time.perf_counter() - start)


def breakdown(env, steps: int, repeats: int) -> dict:
    """Microseconds per expert-driven env step spent in the expert, in physics (``mj_step``,
    timed by wrapping it) and in the rest of ``env.step`` (observation, reward, info)."""
    import mujoco
    mj_step = mujoco.mj_step
    physics = [0.0]

    def timed_step(*args, **kwargs):
        t0 = time.perf_counter()
        mj_step(*args, **kwargs)
        physics[0] += time.perf_counter() - t0

    best = {"expert": np.inf, "physics": np.inf, "rest": np.inf}
    mujoco.mj_step = timed_step
    try:
        for _ in range(repeats):
            env.reset(seed=0)
            physics[0] = 0.0
            expert = rest = 0.0
            for _ in range(steps):
                t0 = time.perf_counter()
                action = env.expert_action()
                t1 = time.perf_counter()
                _, _, terminated, truncated, _ = env.step(action)
                expert += t1 - t0
                rest += time.perf_counter() - t1
                if terminated or truncated:
                    env.reset()
            for key, value in (("expert", expert), ("physics", physics[0]), ("rest", rest - physics[0])):
                best[key] = min(best[key], 1e6 * value / steps)
    finally:
        mujoco.mj_step = mj_step
    return {"expert_call_us": best["expert"], "physics_us_per_step": best["physics"],
            "env_step_overhead_us": best["rest"]}


def main(argv=None) -> dict:
    parser = ArgumentParser(__doc__)
    parser.add_argument("--steps", type=positive_int, default=5000, help="env steps per measurement")
    parser.add_argument("--expert-steps", type=positive_int, default=2000,
                        help="env steps with the expert")
    parser.add_argument("--repeats", type=positive_int, default=3, help="rounds of measurements")
    parser.add_argument("--frame-skip", type=positive_int, default=None, metavar="N",
                        help="HRP2Walk-v0 physics steps per env step (none: the env's)")
    parser.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                        help="write the results as JSON here (none: print only)")
    args = parser.parse_args(argv)

    kwargs = {} if args.frame_skip is None else {"frame_skip": args.frame_skip}
    hrp2 = gym.make("HRP2Walk-v0", **kwargs).unwrapped
    humanoid = gym.make("Humanoid-v5").unwrapped
    random_episodes = record(hrp2, args.steps, random_actions(hrp2, args.steps))
    expert_episodes = record(hrp2, args.expert_steps, hrp2.expert_action)
    # each repeat measures the env, its physics floor and Humanoid-v5 back to back, so that a
    # change in the machine's load affects all three alike; best of the repeats for each rate,
    # and the median of the per-repeat ratios to the floor
    keys = ("hrp2_random", "floor_random", "hrp2_expert", "floor_expert", "humanoid")
    runs = {key: [] for key in keys}
    cpu_runs = {key: [] for key in keys}
    for _ in range(args.repeats):
        _CPU_RATES.clear()
        runs["hrp2_random"].append(steps_per_second(hrp2, args.steps, random_actions(hrp2, args.steps)))
        runs["floor_random"].append(physics_steps_per_second(hrp2, random_episodes))
        runs["hrp2_expert"].append(steps_per_second(hrp2, args.expert_steps, hrp2.expert_action))
        runs["floor_expert"].append(physics_steps_per_second(hrp2, expert_episodes))
        runs["humanoid"].append(steps_per_second(humanoid, args.steps, random_actions(humanoid, args.steps)))
        for key, rate in zip(keys, _CPU_RATES):
            cpu_runs[key].append(rate)
    results = {
        "hrp2_random_steps_per_s": max(runs["hrp2_random"]),
        "hrp2_expert_steps_per_s": max(runs["hrp2_expert"]),
        "humanoid_v5_random_steps_per_s": max(runs["humanoid"]),
        "physics_floor_random_steps_per_s": max(runs["floor_random"]),
        "physics_floor_expert_steps_per_s": max(runs["floor_expert"]),
        "ratio_random_vs_physics": float(np.median(np.divide(runs["hrp2_random"], runs["floor_random"]))),
        "ratio_expert_vs_physics": float(np.median(np.divide(runs["hrp2_expert"], runs["floor_expert"]))),
        "ratio_random_vs_physics_cpu": float(np.median(np.divide(cpu_runs["hrp2_random"],
                                                                 cpu_runs["floor_random"]))),
        "ratio_expert_vs_physics_cpu": float(np.median(np.divide(cpu_runs["hrp2_expert"],
                                                                 cpu_runs["floor_expert"]))),
    }
    results["python_us_per_random_step"] = 1e6 * (1 / results["hrp2_random_steps_per_s"]
                                                  - 1 / results["physics_floor_random_steps_per_s"])
    results.update(breakdown(hrp2, args.expert_steps, args.repeats))
    results["ratio_random_vs_humanoid"] = results["hrp2_random_steps_per_s"] / results["humanoid_v5_random_steps_per_s"]
    results["ratio_expert_vs_humanoid"] = results["hrp2_expert_steps_per_s"] / results["humanoid_v5_random_steps_per_s"]
    results["goals_met"] = {"random_vs_physics_0.8": results["ratio_random_vs_physics"] >= 0.8,
                            "expert_vs_physics_0.5": results["ratio_expert_vs_physics"] >= 0.5,
                            "random_vs_humanoid_1": results["ratio_random_vs_humanoid"] >= 1.0}
    results["hrp2_control_dt_s"] = hrp2.dt
    results["humanoid_control_dt_s"] = humanoid.dt
    results["machine"] = platform.platform()
    results["python"] = platform.python_version()
    for key, value in results.items():
        print(f"{key:34s} {value:.4g}" if isinstance(value, float) else f"{key:34s} {value}")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
    hrp2.close()
    humanoid.close()
    return results


if __name__ == "__main__":
    main()
