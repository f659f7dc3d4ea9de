#!/usr/bin/env python3
"""Benchmark dataset generation: walks per minute per core with 1 and 2 process workers and on a
local Ray instance (2 CPUs), in one run, and where a walk's time goes (planning vs rollouts).

Each configuration generates the same ``--walks`` walks (same seed: the same work) into its own
temporary folder, without the Minari assembly, which is timed once at the end. Per
configuration: the wall time of the walk phase (worker start-up included: spawning processes,
importing the planner, starting Ray), walks per minute, walks per minute per core (divided by
the workers), the speed-up over 1 worker, and the summed per-walk planning and rollout times
(measured inside each walk, so they exclude scheduling). Goals: >= 30 walks per
minute per core, 2 workers >= 1.8x one. The configurations run in ``--rounds`` interleaved
rounds and the speed-up is the median of the rounds' (this machine's speed drifts: the same
walks have planned 25 % faster or slower from one minute to the next); the 1-minute load
average before and after each configuration and the fraction of CPU time the hypervisor
gave to others meanwhile (``steal_fraction``, /proc/stat) are recorded.

    python scripts/bench_dataset.py --walks 16 --out bench_dataset.json

``--assembly-memory 8 32`` instead measures the Minari assembly's peak memory at each number of
walks: synthetic walks (the shipped default reference, K episodes of ``--steps`` random steps:
the real arrays' shapes and dtypes) are written to a temporary run folder, then assembled in a
fresh subprocess whose peak RSS (``resource.getrusage(RUSAGE_SELF).ru_maxrss``) is reported.
The assembly streams walk by walk, so the peaks should differ by far less than the data does.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _cli import (ArgumentParser, existing_file, nonnegative_int, output_file,  # noqa: E402
                  positive_int)
from demos.distribution import WalkDistribution  # noqa: E402
from demos.generate import generate, work_dir  # noqa: E402
from demos.walk import (INFO_FIELDS, WALK_OK, EpisodeRecord, GenerationConfig,  # noqa: E402
                        WalkRecord, finished_walks, read_walk, write_walk)

DATASET_ID = "bench/admm-expert-v0"


def parse_args(argv=None) -> argparse.Namespace:
    p = ArgumentParser(__doc__)
    p.add_argument("--walks", type=positive_int, default=16,
                   help="walks per configuration (the more walks, the less the pool's start-up "
                        "and its last walk weigh)")
    p.add_argument("--episodes", type=positive_int, default=4, help="episodes per walk (K)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the walks and episodes")
    p.add_argument("--distribution", type=existing_file, default=None, metavar="FILE",
                   help="JSON of WalkDistribution fields to override (none: the defaults)")
    p.add_argument("--max-admm-iterations", type=positive_int, default=None, metavar="N",
                   help="cap on ADMM iterations (none: the planner's, 30, with its stopping test)")
    p.add_argument("--no-ray", action="store_true", help="skip the Ray configuration")
    p.add_argument("--rounds", type=positive_int, default=3,
                   help="rounds of the configurations, interleaved (the speed-up reported is "
                        "the median of the rounds': this machine's speed drifts with its host)")
    p.add_argument("--out", type=output_file(".json"), default=None, metavar="FILE",
                   help="JSON file for the results (none: print only)")
    p.add_argument("--assembly-memory", type=positive_int, nargs="+", default=None, metavar="N",
                   help="measure the assembly's peak RSS [MB] at each N synthetic walks instead")
    p.add_argument("--steps", type=positive_int, default=500,
                   help="steps per synthetic episode (--assembly-memory)")
    p.add_argument("--assemble-child", type=Path, default=None, help=argparse.SUPPRESS)
    return p.parse_args(argv)


# ---------------------------------------------------------------------- assembly memory
def fake_config(n_walks: int, episodes: int) -> GenerationConfig:
    return GenerationConfig(n_walks=n_walks, seed=0, episodes_per_walk=episodes)


def write_fake_walks(root: Path, n_walks: int, episodes: int, steps: int) -> GenerationConfig:
    """``n_walks`` synthetic finished walks under ``root``'s run folder (shapes and dtypes of
    real ones; the default reference, its torques offset by 1e-9 N m per walk so each has its own hash)."""
    import dataclasses

    import numpy as np

    from envs.default_reference import load_default_reference
    from envs.hrp2_walk import OBS_DIM
    config = fake_config(n_walks, episodes)
    walks_dir = work_dir(root, DATASET_ID) / "walks"
    base = load_default_reference()
    rng = np.random.default_rng(0)
    for i in range(n_walks):
        reference = dataclasses.replace(base, tau=np.asarray(base.tau) + 1e-9 * i)
        eps = []
        for j in range(episodes):
            T = steps
            infos = {"time": np.arange(T + 1) * 0.02,
                     "expert_action": rng.uniform(-1, 1, (T + 1, 12)).astype(np.float32),
                     "expert_status": np.ones(T + 1, np.int8),
                     "expert_slack": np.zeros(T + 1),
                     "reference_contacts": np.ones((T + 1, 2), bool),
                     "sole_contacts": np.ones((T + 1, 2), bool),
                     "fell": np.zeros(T + 1, bool)}
            for key in INFO_FIELDS:
                infos.setdefault(key, rng.random(T + 1))
            truncations = np.zeros(T, bool)
            truncations[-1] = True
            eps.append(EpisodeRecord(seed=int(1000 * i + j),
                                     observations=rng.standard_normal((T + 1, OBS_DIM)),
                                     actions=rng.uniform(-1, 1, (T, 12)).astype(np.float32),
                                     rewards=rng.random(T), terminations=np.zeros(T, bool),
                                     truncations=truncations, infos=infos))
        gait = config.distribution.sample(config.seed, i)
        write_walk(walks_dir, WalkRecord(i, gait, WALK_OK, "", reference, eps))
    return config


def assembly_memory(sizes: list[int], episodes: int, steps: int) -> list[dict]:
    import subprocess
    results = []
    for n in sizes:
        root = Path(tempfile.mkdtemp(prefix="bench_assembly_"))
        try:
            write_fake_walks(root, n, episodes, steps)
            data_mb = sum(f.stat().st_size for f in (work_dir(root, DATASET_ID) / "walks").rglob("*")
                          if f.is_file()) / 2**20
            child = subprocess.run(
                [sys.executable, __file__, "--assemble-child", str(root), "--walks", str(n),
                 "--episodes", str(episodes)], check=True, capture_output=True, text=True)
            r = json.loads(child.stdout.strip().splitlines()[-1])
        finally:
            shutil.rmtree(root, ignore_errors=True)
        r.update(walks=n, episodes=n * episodes, steps=n * episodes * steps, walk_files_mb=data_mb)
        results.append(r)
        print(f"assembly of {n:4d} walks ({n * episodes * steps} steps, {data_mb:.0f} MB of "
              f"walk files): peak RSS {r['peak_rss_mb']:.0f} MB (before assembling "
              f"{r['rss_before_mb']:.0f} MB), {r['assembly_s']:.1f} s", flush=True)
    return results


def _rss_mb() -> float:
    """This process's resident memory now [MB] (Linux; NaN elsewhere)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _assemble_child(root: Path, n_walks: int, episodes: int) -> None:
    import resource

    from demos.export import assemble_dataset
    import minari  # noqa: F401  (imports counted in the baseline, not the assembly)
    import matplotlib.pyplot  # noqa: F401

    before = _rss_mb()
    t0 = time.perf_counter()
    assemble_dataset(root, DATASET_ID, fake_config(n_walks, episodes))
    print(json.dumps({"peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "rss_before_mb": before, "assembly_s": time.perf_counter() - t0}))


def _cpu_jiffies() -> tuple[int, int]:
    """(all, stolen) CPU time of this machine so far, in clock ticks (/proc/stat's steal: time
    the hypervisor gave this machine's CPUs to others; (0, 0) where it is not readable)."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    return sum(fields[:8]), fields[7] if len(fields) > 7 else 0


def measure(config: GenerationConfig, backend: str, workers: int) -> dict:
    root = Path(tempfile.mkdtemp(prefix="bench_dataset_"))
    load_before = os.getloadavg()[0]
    cpu_before = _cpu_jiffies()
    rss = []  # the driver's memory after each walk it wrote
    try:
        start = time.perf_counter()
        result = generate(config, root, DATASET_ID, backend=backend, workers=workers,
                          progress=False, assemble=False,
                          on_walk=lambda record: rss.append(_rss_mb()))["run"]
        wall = time.perf_counter() - start
        cpu_after = _cpu_jiffies()
        records = [read_walk(p) for p in finished_walks(work_dir(root, DATASET_ID) / "walks").values()]
        assembly = None
        if backend == "process" and workers == 1:
            from demos.export import assemble_dataset
            t0 = time.perf_counter()
            assemble_dataset(root, DATASET_ID, config)
            assembly = time.perf_counter() - t0
    finally:
        shutil.rmtree(root, ignore_errors=True)
    planned = [r for r in records if r.status == "ok"]
    episodes = [e for r in planned for e in r.episodes]
    steps = sum(e.n_steps for e in episodes)
    wpm = 60.0 * len(records) / wall
    return {
        "backend": backend, "workers": workers, "walks": len(records),
        "walks_planned": len(planned), "episodes": len(episodes), "env_steps": steps,
        "episodes_fallen": sum(e.fell for e in episodes),
        "wall_s": wall, "walks_per_min": wpm, "walks_per_min_per_core": wpm / workers,
        "plan_s_total": result["plan_seconds"], "rollout_s_total": result["rollout_seconds"],
        "plan_s_per_walk": result["plan_seconds"] / max(len(records), 1),
        "rollout_s_per_walk": result["rollout_seconds"] / max(len(planned), 1),
        "rollout_steps_per_s": steps / result["rollout_seconds"] if result["rollout_seconds"] else None,
        "overhead_s": wall - (result["plan_seconds"] + result["rollout_seconds"]) / workers,
        "assembly_s": assembly,
        "driver_rss_mb_first_last_walk": [rss[0], rss[-1]] if rss else None,
        "loadavg_1min_before_after": [load_before, os.getloadavg()[0]],
        "steal_fraction": ((cpu_after[1] - cpu_before[1]) / (cpu_after[0] - cpu_before[0])
                           if cpu_after[0] > cpu_before[0] else 0.0),
    }


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.assemble_child is not None:
        _assemble_child(args.assemble_child, args.walks, args.episodes)
        return 0
    if args.assembly_memory is not None:
        results = assembly_memory(args.assembly_memory, args.episodes, args.steps)
        peaks = [r["peak_rss_mb"] for r in results]
        out = {"results": results, "peak_ratio_max_min": max(peaks) / min(peaks)}
        print(json.dumps({"peak_ratio_max_min": out["peak_ratio_max_min"]}))
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(out, indent=1))
            print(f"wrote {args.out}")
        return 0
    distribution = WalkDistribution()
    if args.distribution is not None:
        distribution = WalkDistribution.from_file(args.distribution)
    config = GenerationConfig(n_walks=args.walks, seed=args.seed,
                              episodes_per_walk=args.episodes, distribution=distribution,
                              max_admm_iterations=args.max_admm_iterations)
    runs = [("process", 1), ("process", 2)] + ([] if args.no_ray else [("ray", 2)])
    results, rounds = [], []
    for round_index in range(args.rounds):
        this_round = []
        for backend, workers in runs:
            r = measure(config, backend, workers)
            r["round"] = round_index
            this_round.append(r)
            print(f"round {round_index} {backend:8s} x{workers}: {r['walks_per_min']:6.2f} walks/min "
                  f"({r['walks_per_min_per_core']:5.2f} per core), wall {r['wall_s']:.1f} s; "
                  f"per walk: plan {r['plan_s_per_walk']:.2f} s, rollouts "
                  f"{r['rollout_s_per_walk']:.2f} s ({r['episodes']} episodes, {r['env_steps']} "
                  f"steps); overhead {r['overhead_s']:.1f} s; stolen {r['steal_fraction']:.1%}",
                  flush=True)
        one = this_round[0]["walks_per_min"]
        rounds.append({"speedup_2_workers": this_round[1]["walks_per_min"] / one,
                       "speedup_ray_2": this_round[2]["walks_per_min"] / one if len(runs) > 2 else None})
        results += this_round
    speedups = [r["speedup_2_workers"] for r in rounds]
    ray_speedups = [r["speedup_ray_2"] for r in rounds if r["speedup_ray_2"] is not None]
    median = float(statistics.median(speedups))
    out = {
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "cpus": os.cpu_count()},
        "config": config.to_dict(), "results": results, "rounds": rounds,
        "speedup_2_workers": median,
        "speedup_2_workers_rounds": speedups,
        "speedup_ray_2": float(statistics.median(ray_speedups)) if ray_speedups else None,
        "goals": {"walks_per_min_per_core": 30.0, "speedup_2_workers": 1.8},
        "goal_met_per_core": max(r["walks_per_min_per_core"] for r in results) >= 30.0,
        "goal_met_speedup": median >= 1.8,
    }
    print(json.dumps({k: out[k] for k in ("speedup_2_workers", "speedup_2_workers_rounds",
                                          "speedup_ray_2", "goal_met_per_core", "goal_met_speedup")}))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(out, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
