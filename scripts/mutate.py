#!/usr/bin/env python3
"""`make mutate`: mutation testing (mutmut 3) of the contract modules, each with its fast tests.

    python scripts/mutate.py                       # every module of MODULES
    python scripts/mutate.py reference_checks audit --max-children 2
    python scripts/mutate.py --report              # the scores of the runs already made

For each module, the tracked and untracked (not ignored) files of the repository are copied to
``out/mutate/<module>/`` with a ``[tool.mutmut]`` table that mutates that module only (the
functions matching its pattern) and selects its tests; mutmut then copies that tree into
``mutants/`` there, runs the tests once to learn which test calls which function, and runs,
for each mutant, the tests that call the mutated function (``pytest -x``, fork server). A
second run copies the tree again and resumes: mutmut re-tests the mutants whose function or
tests changed. String-literal mutants (error messages'
wording, docstrings) are not generated. ``out/mutate/summary.json`` and the table printed hold
each module's counts: killed (a test failed), timeout, survived, and the score
killed / (killed + timeout + survived); the README's "Mutation testing" section lists the
survivors judged equivalent.

Not part of ``make test`` or CI: a full pass takes hours on two cores.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
OUT = REPO / "out" / "mutate"

MODULES: dict[str, tuple[str, str, tuple[str, ...]]] = {
    # name: (file, mutant-name pattern (fnmatch), pytest arguments selecting its tests)
    "reference_checks": ("envs/reference_checks.py", "envs.reference_checks.*", (
        "tests/test_contracts.py", "-k", "nan_in_every or not_a_rotation or malformed or "
        "fewer_than_two or truncated_reference or hash_mismatch or round_trip or missing_key or "
        "edge_of_the_checks",
        "tests/test_env.py", "tests/test_reference.py")),
    "consensus": ("planner/consensus.py", "planner.consensus.*", (
        "tests/test_admm.py", "-k", "consensus_norms or consensus_arithmetic or "
        "residuals_are_boyds or boyd_tolerances or residual_balancing")),
    "audit": ("planner/audit.py", "planner.audit.*", (
        "tests/test_contracts.py", "tests/test_scripts_smoke.py", "tests/test_walk_physics.py", "-k",
        "audit")),
    "evaluation": ("policies/evaluation.py", "policies.evaluation.*", (
        "tests/test_contracts.py", "tests/test_evaluation.py", "-k",
        "falling_policy or evaluation or load_policy or wilson or family or success or "
        "stand_still or expert_succeeds or open_loop or modes or table")),
    "data": ("policies/data.py", "policies.data.*", (
        "tests/test_contracts.py", "tests/test_policies.py", "-k",
        "bc_demonstration or bc_normalisation or dagger_resume or minari or "
        "demonstrations_label or concatenate_save or from_episodes")),
    "dagger": ("policies/dagger.py", "policies.dagger.*", (
        "tests/test_contracts.py", "tests/test_policies.py", "-k", "dagger")),
    "walk": ("demos/walk.py", "demos.walk.*", (
        "tests/test_contracts.py", "tests/test_demos.py", "-k",
        "dataset or distribution or invalid_gait")),
    "export": ("demos/export.py", "demos.export.*", (
        "tests/test_contracts.py", "tests/test_demos.py", "-k",
        "export or dataset_with_a_fall or planning_error_is_logged")),
    # the env: its reward, observation and termination (HRP2WalkEnv._observe, _contacts, step:
    # action modes, pushes, the expert's report, termination and truncation)
    "hrp2_walk": ("envs/hrp2_walk.py", "envs.hrp2_walk.x*_observe*", (
        "tests/test_contracts.py", "tests/test_env.py", "tests/test_env_options.py",
        "tests/test_expert.py", "-k", "reward or shin or tilt or falling or observation or "
        "start_time or truncat or pd_mode or residual or push or expert_status or step_after or "
        "action or legs_touching or step_renders or sole_orientations or low_base or infos_are_copies")),
    # the expert's QP assembly: the cone, the KKT shortcut's check and the QP's rows
    "expert": ("envs/expert.py", "envs.expert.x*_feasible*", (
        "tests/test_contracts.py", "tests/test_expert.py", "-k",
        "expert_qp or wrench_cone or kkt or caps_hold")),
}
"""The contract modules, the functions mutated and their fast tests."""
EXTRA_PATTERNS = {"hrp2_walk": ("envs.hrp2_walk.x*_contacts__*", "envs.hrp2_walk.x*step__*"),
                  "expert": ("envs.expert.x*_solve_qp*", "envs.expert.x_wrench_cone*")}
"""More mutant-name patterns of the big modules (only these functions are mutation-tested)."""


def _config(file: str, tests: tuple[str, ...]) -> str:
    selection = json.dumps(list(tests))
    return f"""
[tool.mutmut]
source_paths = ["envs", "planner", "policies", "demos"]
only_mutate = ["{file}"]
also_copy = ["scripts", "tests"]
pytest_add_cli_args = ["--skip-slow", "-p", "no:cacheprovider"]
pytest_add_cli_args_test_selection = {selection}
disable_mutation_types = ["string.lower", "string.upper", "string.wrap", "string.method.swap"]
# a fork server: forking the main process, whose tests started thread pools (OpenMP, torch),
# leaves mutants waiting on a lock no thread holds
process_isolation = "forkserver"
"""


def _copy_repository(target: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=REPO,
                           check=True, capture_output=True).stdout.decode().split("\0")
    for name in filter(None, files):
        source = REPO / name
        if source.is_file() and not source.is_symlink():
            dest = target / name
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest)


def _results(folder: Path) -> dict:
    out = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"],
                         cwd=folder, capture_output=True, text=True)
    counts: dict[str, int] = {}
    survivors = []
    for line in out.stdout.splitlines():
        if ":" not in line:
            continue
        name, status = (s.strip() for s in line.rsplit(":", 1))
        counts[status] = counts.get(status, 0) + 1
        if status == "survived":
            survivors.append(name)
    killed, timeout, survived = (counts.get(k, 0) for k in ("killed", "timeout", "survived"))
    tested = killed + timeout + survived
    return {"counts": counts, "score": (killed + timeout) / tested if tested else None,
            "survivors": survivors}


def run_module(name: str, max_children: int) -> dict:
    file, pattern, tests = MODULES[name]
    folder = OUT / name
    _copy_repository(folder)  # this commit's code and tests (mutants/ keeps earlier results)
    with open(folder / "pyproject.toml", "a") as f:
        f.write(_config(file, tests))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa"),
           "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "osmesa")}
    patterns = (pattern, *EXTRA_PATTERNS.get(name, ()))
    subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(max_children),
                    *patterns], cwd=folder, env=env)
    return _results(folder)


def main(argv=None) -> int:
    from _cli import ArgumentParser, positive_int
    parser = ArgumentParser(__doc__)
    parser.add_argument("modules", nargs="*", help=f"names among {', '.join(MODULES)} (default: all)")
    parser.add_argument("--max-children", type=positive_int, default=2, help="mutants tested at once")
    parser.add_argument("--report", action="store_true", help="only report the runs made")
    args = parser.parse_args(argv)
    unknown = set(args.modules) - set(MODULES)
    if unknown:
        parser.error(f"unknown modules {sorted(unknown)}; known: {', '.join(MODULES)}")
    OUT.mkdir(parents=True, exist_ok=True)
    summary_path = OUT / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    for name in args.modules or list(MODULES):
        if args.report:
            if (OUT / name / "mutants").exists():
                summary[name] = _results(OUT / name)
        else:
            summary[name] = run_module(name, args.max_children)
        summary_path.write_text(json.dumps(summary, indent=1, sort_keys=True))
    print("| module | killed | timeout | survived | no tests | score |")
    print("|---|---|---|---|---|---|")
    for name, r in summary.items():
        c = r["counts"]
        score = "-" if r["score"] is None else f"{100 * r['score']:.0f} %"
        print(f"| {name} | {c.get('killed', 0)} | {c.get('timeout', 0)} | {c.get('survived', 0)} | "
              f"{c.get('no tests', 0)} | {score} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
