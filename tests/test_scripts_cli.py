"""The scripts' command lines, without planning or rollouts: every flag documented with its
default shown, a bad value stopped when the command line is read (exit status 2, one error
line naming the flag, no traceback, nothing written), and the reference files they write
readable by others and refused with a message naming the file when damaged.

Most cases run a script's ``main(argv)`` in this process (fast); a few run it as a user does,
in a subprocess, where the exit status and the exact stderr are the contract.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from envs.default_reference import default_reference_path, load_default_reference
from planner.errors import ReferenceFileError
from planner.reference import WalkingReference

REPO = Path(__file__).resolve().parents[1]
SCRIPTS = REPO / "scripts"
PUBLIC_SCRIPTS = sorted(path.stem for path in SCRIPTS.glob("*.py") if not path.name.startswith("_"))
_MODULES: dict[str, object] = {}


def load(name: str):
    """``scripts/<name>.py`` as a module of its own (imported once, from the checkout's root:
    ``compare_env_rollouts.py`` puts the working folder on ``sys.path``)."""
    if name not in _MODULES:
        spec = importlib.util.spec_from_file_location(f"cli_{name}", SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # (dataclasses look their module up there)
        with contextlib.chdir(REPO):
            spec.loader.exec_module(module)
        _MODULES[name] = module
    return _MODULES[name]


def files_under(folder: Path) -> set[Path]:
    return {path for path in folder.rglob("*")}


def error_lines(stderr: str, script: str) -> list[str]:
    """The lines of ``stderr`` that report an error; every other line must be argparse's usage."""
    errors = [line for line in stderr.splitlines() if line.startswith(f"{script}.py: error:")]
    others = [line for line in stderr.splitlines() if line not in errors]
    assert all(line.startswith("usage:") or line.startswith(" ") for line in others), stderr
    return errors


def names(line: str, flag: str) -> bool:
    """Whether ``line`` names ``flag`` as a whole word (``--out`` is not named by ``--out-dir``)."""
    return re.search(rf"(?<![\w-]){re.escape(flag)}(?![\w-])", line) is not None


# ---------------------------------------------------------------------- fixtures
@pytest.fixture
def paths(tmp_path, monkeypatch) -> dict[str, str]:
    """Files to point flags at, in ``tmp_path/fixtures``; the script runs in ``tmp_path/run``
    (its relative default outputs land there) and writes under ``tmp_path/run/work``."""
    fixtures = tmp_path / "fixtures"
    fixtures.mkdir()
    (fixtures / "a_file").write_text("not a folder\n")
    (fixtures / "corrupt.npz").write_bytes(np.random.default_rng(0).bytes(4096))
    (fixtures / "corrupt.zip").write_bytes(np.random.default_rng(1).bytes(4096))
    np.savez(fixtures / "other.npz", a=np.zeros(3), b=np.ones(2))
    (fixtures / "bad.json").write_text("{")
    run = tmp_path / "run"
    run.mkdir()
    monkeypatch.chdir(run)
    return {"file": str(fixtures / "a_file"), "corrupt": str(fixtures / "corrupt.npz"),
            "corrupt_zip": str(fixtures / "corrupt.zip"), "other": str(fixtures / "other.npz"),
            "bad_json": str(fixtures / "bad.json"), "work": str(run / "work"),
            "walk": str(default_reference_path()), "run": str(run)}


def run_main(name: str, argv: list[str]) -> int:
    """``main(argv)`` of the script, run as ``scripts/<name>.py`` (argparse names the program
    after ``sys.argv[0]``): its exit status, whether it returns it or raises it."""
    module = load(name)
    saved = sys.argv
    sys.argv = [str(SCRIPTS / f"{name}.py"), *argv]
    try:
        result = module.main(argv)
    except SystemExit as exc:
        return exc.code
    finally:
        sys.argv = saved
    return result if isinstance(result, int) else 0


# ---------------------------------------------------------------------- bad values, in process
BAD = [  # (script, argv, the flag the error must name)
    ("plan", ["--steps", "0"], "--steps"),
    ("plan", ["--steps", "1.5"], "--steps"),
    ("plan", ["--step-length", "-0.1"], "--step-length"),
    ("plan", ["--step-width", "0"], "--step-width"),
    ("plan", ["--step-height", "-1"], "--step-height"),
    ("plan", ["--dt", "nan"], "--dt"),
    ("plan", ["--turn", "inf"], "--turn"),
    ("plan", ["--lateral", "x"], "--lateral"),
    ("plan", ["--max-admm-iterations", "0"], "--max-admm-iterations"),
    ("plan", ["--max-iters", "3"], "--max-iters"),  # the old name: no alias
    ("plan", ["--method", "newton"], "--method"),
    ("plan", ["--out", "{work}/somedir/"], "--out"),
    ("plan", ["--out", "{work}/walk.txt"], "--out"),
    ("plan", ["--out", "{file}/walk.npz"], "--out"),
    ("plan", ["--plots", "{file}"], "--plots"),
    ("plan", ["--compare"], "--compare"),  # the comparison is a figure: needs --plots
    # the gait's own checks, before any solve, naming the flag rather than the field
    ("plan", ["--single-support", "0.81"], "--single-support"),  # not a whole number of --dt
    ("plan", ["--steps", "1", "--turn", "10"], "--turn"),  # a turn needs two steps
    ("plan", ["--step-length", "3"], "--step-length"),  # beyond the legs' reach
    ("rollout", ["--seed", "-1"], "--seed"),
    ("rollout", ["--width", "0"], "--width"),
    ("rollout", ["--height", "x"], "--height"),
    ("rollout", ["--action-mode", "force"], "--action-mode"),
    ("rollout", ["--out", "{file}"], "--out"),
    ("rollout", ["--out-dir", "{work}"], "--out-dir"),  # the old name: no alias
    ("rollout", ["--reference", "{work}/missing.npz"], "--reference"),
    ("rollout", ["--reference", "{corrupt}"], "--reference"),
    ("rollout", ["--reference", "{other}"], "--reference"),
    ("rollout", ["--policy", "{work}/missing.zip"], "--policy"),
    ("rollout", ["--policy", "{corrupt_zip}", "--no-video"], "--policy"),
    ("generate_dataset", [], "--walks"),
    ("generate_dataset", ["--walks", "0"], "--walks"),
    ("generate_dataset", ["--walks", "two"], "--walks"),
    ("generate_dataset", ["--walks", "1", "--seed", "-1"], "--seed"),
    ("generate_dataset", ["--walks", "1", "--episodes", "0"], "--episodes"),
    ("generate_dataset", ["--walks", "1", "--workers", "0"], "--workers"),
    ("generate_dataset", ["--walks", "1", "--noise-std", "nan"], "--noise-std"),
    ("generate_dataset", ["--walks", "1", "--noise-std", "-1"], "--noise-std"),
    ("generate_dataset", ["--walks", "1", "--random-start", "1.5"], "--random-start"),
    ("generate_dataset", ["--walks", "1", "--reset-noise", "-0.1"], "--reset-noise"),
    ("generate_dataset", ["--walks", "1", "--max-admm-iterations", "0"], "--max-admm-iterations"),
    ("generate_dataset", ["--walks", "1", "--out", "{file}"], "--out"),
    ("generate_dataset", ["--walks", "1", "--distribution", "{work}/missing.json"], "--distribution"),
    ("generate_dataset", ["--walks", "1", "--distribution", "{bad_json}"], "--distribution"),
    ("generate_dataset", ["--walks", "1", "--backend", "slurm"], "--backend"),
    ("generate_dataset", ["--walks", "1", "--ray-address", "head:1"], "--ray-address"),
    ("generate_dataset", ["--walks", "1", "--dataset-id", "notversioned"], "--dataset-id"),
    ("make_walks", ["--train", "-1"], "--train"),
    ("make_walks", ["--val-seed", "x"], "--val-seed"),
    ("make_walks", ["--workers", "0"], "--workers"),
    ("make_walks", ["--out", "{file}"], "--out"),
    ("make_walks", ["--distribution", "{work}/missing.json"], "--distribution"),
    ("make_walks", ["--distribution", "{bad_json}"], "--distribution"),
    ("make_walks", ["--val-seed", "0"], "--val-seed"),  # the same seed as --train-seed
    ("demo", ["--width", "0"], "--width"),
    ("demo", ["--height", "-5"], "--height"),
    ("demo", ["--out", "{file}"], "--out"),
    ("audit", [], "REFERENCE"),
    ("audit", ["{work}/missing.npz"], "REFERENCE"),
    ("audit", ["{corrupt}"], "REFERENCE"),
    ("audit", ["{walk}", "{other}"], "REFERENCE"),  # every file read before any is audited
    ("audit", ["{walk}", "--json", "{work}/audit.txt"], "--json"),
    ("audit", ["{walk}", "--json", "{file}/audit.json"], "--json"),
    ("make_default_reference", ["--out", "{work}/walk.txt"], "--out"),
    ("make_default_reference", ["--out", "{work}/w.npz", "--steps", "0"], "--steps"),
    ("make_default_reference", ["--out", "{work}/w.npz", "--step-length", "-1"], "--step-length"),
    ("make_default_reference", ["--out", "{work}/w.npz", "--double-support", "0"], "--double-support"),
    ("make_default_reference", ["--out", "{work}/w.npz", "--single-support", "0.81"],
     "--single-support"),
    ("turning_figures", ["--out", "{file}"], "--out"),
    ("compare_env_rollouts", ["replay", "{other}"], "mode"),
    ("compare_env_rollouts", ["record", "{work}/golden.txt"], "PATH"),
    ("compare_env_rollouts", ["record", "{file}/golden.npz"], "PATH"),
    ("compare_env_rollouts", ["compare", "{work}/missing.npz"], "PATH"),
    ("compare_env_rollouts", ["compare", "{corrupt}"], "PATH"),
    ("compare_env_rollouts", ["compare", "{other}"], "PATH"),
    ("compare_env_rollouts", ["record", "{work}/golden.npz", "--tol", "-1"], "--tol"),
    ("check_ppo", ["--steps", "0"], "--steps"),
    ("check_ppo", ["--seed", "-1"], "--seed"),
    ("check_ppo", ["--eval-seeds", "-1"], "--eval-seeds"),
    ("check_ppo", ["--threads", "0"], "--threads"),
    ("check_ppo", ["--out", "{work}/ppo.txt"], "--out"),
    ("bench_dataset", ["--walks", "0"], "--walks"),
    ("bench_dataset", ["--seed", "-1"], "--seed"),
    ("bench_dataset", ["--rounds", "0"], "--rounds"),
    ("bench_dataset", ["--assembly-memory", "8", "0"], "--assembly-memory"),
    ("bench_dataset", ["--out", "{work}/bench.txt"], "--out"),
    ("bench_dataset", ["--distribution", "{work}/missing.json"], "--distribution"),
    ("bench_env", ["--steps", "0"], "--steps"),
    ("bench_env", ["--frame-skip", "0"], "--frame-skip"),
    ("bench_env", ["--out", "{file}/bench.json"], "--out"),
    ("bench_expert", ["--episodes", "0"], "--episodes"),
    ("bench_expert", ["--noise", "-1"], "--noise"),
    ("bench_planner", ["--out", "{work}/bench.txt"], "--out"),
    ("bench_planner", ["--out", "{work}/bench.json", "--repeats", "0"], "--repeats"),
    ("bench_planner", ["--out", "{work}/bench.json", "--stop-limit", "0"], "--stop-limit"),
    ("bench_policy", ["--policy", "{work}/missing.zip"], "--policy"),
    ("bench_policy", ["--episodes", "0"], "--episodes"),
    ("robots_report", ["--out", "{work}/r", "--episodes", "0"], "--episodes"),
    ("robots_report", ["--out", "{work}/r", "--workers", "0"], "--workers"),
    ("robots_report", ["--out", "{work}/r", "--robot", "asimo"], "--robot"),
    ("robots_report", ["--out", "{work}/r", "--walk", "backwards"], "--walk"),
    ("robots_report", ["--out", "{file}"], "--out"),
    ("bench_push", ["--duration", "0"], "--duration"),
    ("bench_push", ["--seed", "-1"], "--seed"),
    ("bench_push", ["--reference", "{work}/missing.npz"], "--reference"),
]


@pytest.mark.parametrize("script, argv, flag", BAD,
                         ids=[f"{s}:{' '.join(a) or '(none)'}" for s, a, _ in BAD])
def test_a_bad_argument_stops_the_script_naming_its_flag_and_writing_nothing(
        script, argv, flag, paths, capsys):
    argv = [arg.format(**paths) for arg in argv]
    before = files_under(Path(paths["run"]).parent)
    status = run_main(script, argv)
    out, err = capsys.readouterr()
    assert status == 2, err
    assert out == ""  # stopped before any work
    assert "Traceback" not in err
    lines = error_lines(err, script)
    assert len(lines) == 1 and names(lines[0], flag), err
    assert "allow_pickle" not in err
    assert files_under(Path(paths["run"]).parent) == before  # no file, no folder


def test_dataset_settings_errors_name_the_flags_not_the_config_fields():
    """The config's own checks (reached by a value the parser lets through, or a caller of
    ``build_config``) name fields: the script names the flag that sets each."""
    from demos.walk import GenerationConfig
    generate_dataset = load("generate_dataset")
    for field, value in (("n_walks", 0), ("episodes_per_walk", 0), ("seed", -1), ("noise_std", -1.0),
                         ("reset_noise_scale", -1.0), ("random_start", 2.0),
                         ("max_admm_iterations", 0)):
        with pytest.raises(ValueError) as info:
            GenerationConfig(**{"n_walks": 1, field: value})
        message = generate_dataset.name_flags(str(info.value))
        flag = generate_dataset.SETTING_FLAGS[field]
        assert message.startswith(f"{flag} must ") and not names(message, field), message
        assert flag in generate_dataset.build_parser()._option_string_actions


@pytest.mark.parametrize("argv", [
    ["--walks", "0"], ["--seed", "-1"], ["--episodes", "0"], ["--workers", "0"],
    ["--noise-std", "nan"], ["--noise-std", "-1"], ["--random-start", "1.5"],
    ["--reset-noise", "-0.1"], ["--max-admm-iterations", "0"],
], ids=lambda argv: " ".join(argv))
def test_dataset_values_are_refused_by_the_parser_itself(argv, capsys):
    """The argument types refuse them as the command line is read (not the config later)."""
    argv = argv if argv[0] == "--walks" else ["--walks", "1", *argv]
    with pytest.raises(SystemExit) as info:
        load("generate_dataset").build_parser().parse_args(argv)
    assert info.value.code == 2
    assert f"argument {argv[-2]}: " in capsys.readouterr().err


# ---------------------------------------------------------------------- --help
def _parsers(parser: argparse.ArgumentParser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _parsers(sub)


@pytest.mark.parametrize("script", PUBLIC_SCRIPTS)
def test_help_documents_every_flag_and_shows_its_default(script, monkeypatch, capsys):
    seen = []
    original = argparse.ArgumentParser.parse_args

    def recording(self, *args, **kwargs):
        seen.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", recording)
    assert run_main(script, ["--help"]) == 0
    text = capsys.readouterr().out
    assert seen and text.startswith("usage:")
    for parser in _parsers(seen[0]):
        assert issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter), \
            f"{script}.py: --help does not show the defaults"
        for action in parser._actions:
            if action.help == argparse.SUPPRESS:
                continue
            name = "/".join(action.option_strings) or action.dest
            assert action.help and action.help.strip(), f"{script}.py: {name} has no help text"
            if parser is seen[0]:
                shown = action.option_strings[-1] if action.option_strings else action.metavar or action.dest
                assert str(shown) in text, f"{script}.py: {name} is not in its --help"


# ---------------------------------------------------------------------- as a user runs them
def _run(script: str, *argv: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPTS / f"{script}.py"), *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("script, argv, flag", [
    ("plan", ["--out", "walk.txt"], "--out"),
    ("plan", ["--single-support", "0.81"], "--single-support"),
    ("generate_dataset", ["--walks", "0"], "--walks"),
    ("rollout", ["--reference", "{corrupt}"], "--reference"),
])
def test_a_bad_argument_from_the_shell_is_one_line_and_exit_status_2(script, argv, flag, paths):
    argv = [arg.format(**paths) for arg in argv]
    run = Path(paths["run"])
    done = _run(script, *argv, cwd=run)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr and "allow_pickle" not in done.stderr
    lines = error_lines(done.stderr, script)
    assert len(lines) == 1 and names(lines[0], flag), done.stderr
    assert done.stdout == "" and not list(run.iterdir())


def test_a_gait_error_is_exactly_one_line(paths):
    """Found after parsing (it needs the gait's time grid), so without argparse's usage."""
    done = _run("plan", "--single-support", "0.81", cwd=Path(paths["run"]))
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "plan.py: error: --single-support = 0.81 s is not a whole number of time steps dt = 0.02 s"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write into any folder")
def test_plan_refuses_an_output_folder_it_cannot_write_before_planning(paths, capsys):
    locked = Path(paths["run"]) / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert run_main("plan", ["--out", str(locked / "walk.npz")]) == 2
    finally:
        locked.chmod(0o700)
    assert names(error_lines(capsys.readouterr().err, "plan")[0], "--out")
    assert not list(locked.iterdir())


# ---------------------------------------------------------------------- reference files
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)],
                         ids=["umask 022", "umask 077", "umask 002"])
def test_a_saved_reference_has_the_mode_open_would_give_it(tmp_path, umask, mode):
    """0o666 less the umask (readable by others under the usual 022), not mkstemp's 0o600;
    and no temporary file left beside it."""
    reference = load_default_reference()
    old = os.umask(umask)
    try:
        path = reference.save(tmp_path / "walk.npz")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == mode
    assert sorted(p.name for p in tmp_path.iterdir()) == ["walk.npz"]
    assert WalkingReference.load(path).equals(reference)


def _damaged(path: Path, kind: str) -> None:
    real = default_reference_path().read_bytes()
    if kind == "random bytes":
        path.write_bytes(np.random.default_rng(2).bytes(4096))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "truncated reference":
        path.write_bytes(real[: len(real) // 2])
    elif kind == "other arrays":
        np.savez(path, a=np.zeros(3), b=np.ones((2, 2)))
    elif kind == "one .npy array":
        with open(path, "wb") as f:
            np.save(f, np.zeros(3))
    elif kind == "object array":  # a reference whose q would need unpickling
        with np.load(default_reference_path()) as data:
            arrays = {key: data[key] for key in data.files}
        arrays["q"] = np.array([{"q": 1}], dtype=object)
        np.savez(path, **arrays)
    elif kind == "meta not an object":
        with np.load(default_reference_path()) as data:
            arrays = {key: data[key] for key in data.files}
        arrays["meta"] = np.array("[1, 2]")
        np.savez(path, **arrays)
    elif kind == "wrong shapes":
        with np.load(default_reference_path()) as data:
            arrays = {key: data[key] for key in data.files}
        arrays["wrenches"] = np.zeros((3, 2, 6))
        np.savez(path, **arrays)


@pytest.mark.parametrize("kind", ["random bytes", "empty", "truncated reference", "other arrays",
                                  "one .npy array", "object array", "meta not an object",
                                  "wrong shapes"])
def test_a_damaged_reference_is_refused_naming_the_file(tmp_path, kind):
    path = tmp_path / "walk.npz"
    _damaged(path, kind)
    with pytest.raises(ReferenceFileError) as info:
        WalkingReference.load(path)
    message = str(info.value)
    assert str(path) in message and "allow_pickle" not in message, message
    assert "not a WalkingReference" in message or "truncated or corrupt" in message, message
