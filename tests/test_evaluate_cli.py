"""scripts/evaluate.py, select_policy.py and seed_table.py as a user meets them: a bad argument
or policy file ends the command before any work with one line naming the flag (exit 2, no
traceback, no folder created); each finished episode is on disk as it ends, a rerun resumes
from them to the same results, a folder of other settings is refused, and Ctrl-C keeps the
finished episodes (exit 130, partial results marked partial)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from envs.default_reference import default_reference_path, standing_reference

REPO = Path(__file__).resolve().parents[1]


def _script(name: str):
    if str(REPO / "scripts") not in sys.path:
        sys.path.insert(0, str(REPO / "scripts"))
    return __import__(name)


def _run(script: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "scripts" / script), *map(str, args)],
                          capture_output=True, text=True, cwd=REPO, timeout=120)


def _error_line(proc: subprocess.CompletedProcess, script: str) -> str:
    """The one error line of a refused command (argparse's usage lines aside)."""
    assert "Traceback" not in proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, proc.stderr
    assert errors[0].startswith(f"{script}: error: "), proc.stderr
    return errors[0]


@pytest.fixture(scope="module")
def walks(tmp_path_factory) -> Path:
    """Two short standing walks (15 and 20 control steps): episodes of milliseconds."""
    folder = tmp_path_factory.mktemp("walks")
    standing_reference(0.3).save(folder / "a_short.npz")
    standing_reference(0.4).save(folder / "b_longer.npz")
    return folder


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory) -> dict[str, Path]:
    """Files a user may pass by mistake: text named .zip, a zip that is no SB3 model, a PPO
    model of another env's spaces, text named .npz, non-JSON and partial results."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    folder = tmp_path_factory.mktemp("bad")
    files = {"text_zip": folder / "notes.zip", "plain_zip": folder / "archive.zip",
             "other_env": folder / "other_env.zip", "text_npz": folder / "walk.npz",
             "text": folder / "notes.txt", "partial": folder / "partial.json"}
    files["text_zip"].write_text("not a zip\n")
    with zipfile.ZipFile(files["plain_zip"], "w") as z:
        z.writestr("readme.txt", "hello")

    class Small(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    PPO("MlpPolicy", Small(), n_steps=8, batch_size=8, device="cpu",
        policy_kwargs={"net_arch": [4]}).save(str(files["other_env"]))
    files["text_npz"].write_text("not an npz\n")
    files["text"].write_text("not JSON\n")
    files["partial"].write_text(json.dumps({"policy": "p", "condition": "nominal", "summary": None,
                                            "families": {}, "walks": [], "partial": True}))
    return files


# ---------------------------------------------------------------------- bad arguments: evaluate.py
BAD_EVALUATE = {
    "episodes_zero": (["--episodes", "0"], "--episodes", "got 0"),
    "episodes_fraction": (["--episodes", "1.5"], "--episodes", "'1.5'"),
    "seed_negative": (["--seed", "-1"], "--seed", "got -1"),
    "threads_zero": (["--threads", "0"], "--threads", "got 0"),
    "out_is_a_file": (["--out", "{text}"], "--out", "is a file"),
    "policy_missing": (["--policy", "{missing}"], "--policy", "does not exist"),
    "policy_text_zip": (["--policy", "{text_zip}"], "--policy", "notes.zip is not a zip file"),
    "policy_plain_zip": (["--policy", "{plain_zip}"], "--policy", "archive.zip is a zip but not"),
    "policy_other_env": (["--policy", "{other_env}"], "--policy", "other_env.zip: the policy's "
                                                                    "observation space"),
    "references_missing": (["--references", "{missing}"], "--references", "does not exist"),
    "references_empty": (["--references", "{empty}"], "--references", "holds no walking reference"),
    "references_text": (["--references", "{text}"], "--references", "not a walking reference"),
    "references_corrupt": (["--references", "{text_npz}"], "--references", "walk.npz"),
    "push_alone": (["--push"], "--push", "--domain-randomization"),
    "push_force_alone": (["--domain-randomization", "--push-force", "100", "200"], "--push-force",
                         "needs --push"),
    "push_force_reversed": (["--domain-randomization", "--push", "--push-force", "200", "100"],
                            "--push-force", "low <= high"),
    "push_force_negative": (["--domain-randomization", "--push", "--push-force", "-1", "100"],
                            "--push-force", "got -1"),
    "compare_missing": (["--compare", "{missing}"], "--compare", "does not exist"),
    "compare_not_json": (["--compare", "{text}"], "--compare", "notes.txt is not JSON"),
    "compare_partial": (["--compare", "{partial}"], "--compare", "partial"),
    "suite_unknown": (["--suite", "windy"], "--suite", "invalid choice"),
}


@pytest.mark.parametrize("case", sorted(BAD_EVALUATE))
def test_evaluate_refuses_a_bad_argument_before_any_work(case, walks, bad_files, tmp_path):
    args, flag, fragment = BAD_EVALUATE[case]
    (tmp_path / "empty").mkdir()
    names = {**{k: str(v) for k, v in bad_files.items()}, "missing": str(tmp_path / "missing.zip"),
             "empty": str(tmp_path / "empty")}
    out = tmp_path / "out"
    base = {"--policy": "stand_still", "--references": str(walks), "--out": str(out)}
    given = [a.format(**names) for a in args]
    for key in list(base):
        if key in given:
            base.pop(key)
    proc = _run("evaluate.py", *[x for kv in base.items() for x in kv], *given)
    assert proc.returncode == 2, proc.stderr
    line = _error_line(proc, "evaluate.py")
    assert line.startswith(f"evaluate.py: error: argument {flag}"), line
    assert fragment in line, line
    assert not out.exists()


def test_evaluate_needs_references_or_a_suite_and_documents_every_flag(tmp_path):
    proc = _run("evaluate.py", "--policy", "expert", "--out", tmp_path / "out")
    assert proc.returncode == 2
    assert "give --references or --suite" in _error_line(proc, "evaluate.py")
    assert not (tmp_path / "out").exists()
    evaluate = _script("evaluate")
    for action in evaluate.build_parser()._actions:
        assert action.help and action.help.strip(), action.option_strings
    helps = {a.option_strings[0]: a.help for a in evaluate.build_parser()._actions}
    assert "[N]" in helps["--push-force"]
    assert "two" not in helps["--compare"] and "not run again" in helps["--compare"]
    text = _run("evaluate.py", "--help").stdout
    assert "(default: 1)" in text and "results.partial.json" in text


def test_load_policy_checks_a_zip_against_the_env(bad_files, tmp_path):
    from policies.evaluation import PolicyFileError, PolicyNotFoundError, load_policy
    with pytest.raises(PolicyFileError, match="other_env.zip: the policy's observation space"):
        load_policy(bad_files["other_env"])
    with pytest.raises(PolicyFileError, match="notes.zip is not a zip file"):
        load_policy(bad_files["text_zip"])
    with pytest.raises(PolicyNotFoundError, match="gone.zip does not exist") as missing:
        load_policy(tmp_path / "gone.zip")
    assert isinstance(missing.value, FileNotFoundError)


# ---------------------------------------------------------------------- resume, Ctrl-C
def _evaluate(out: Path, walks: Path, *more) -> list[str]:
    return ["--policy", "stand_still", "--references", str(walks), "--episodes", "2",
            "--seed", "5", "--out", str(out), "--quiet", *more]


@pytest.fixture
def seeds_run(monkeypatch):
    """The reset seeds of the episodes run in this process, in order."""
    import policies.evaluation as evaluation
    seeds, original = [], evaluation.run_episode

    def recording(env, controller, seed, *args, **kwargs):
        seeds.append(seed)
        return original(env, controller, seed, *args, **kwargs)

    monkeypatch.setattr(evaluation, "run_episode", recording)
    return seeds


def test_rerun_reads_finished_episodes_back_and_runs_only_the_missing_one(walks, tmp_path,
                                                                         seeds_run, capsys):
    evaluate = _script("evaluate")
    out = tmp_path / "eval"
    evaluate.main(_evaluate(out, walks))
    assert seeds_run == [5, 6, 1005, 1006]
    files = sorted(p.name for p in (out / "episodes").glob("*__*.json"))
    assert files == ["a_short__5.json", "a_short__6.json", "b_longer__1005.json",
                     "b_longer__1006.json"]
    first = (out / "results.json").read_text()
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[0].startswith("stand_still (nominal): success ")
    assert printed[-1].startswith("wrote ") and str(out / "results.json") in printed[-1]
    assert not any(line.lstrip().startswith("{") for line in printed)  # no unlabelled JSON
    kept = {p: p.stat().st_mtime_ns for p in (out / "episodes").glob("a_*.json")}

    (out / "episodes" / "b_longer__1005.json").unlink()
    seeds_run.clear()
    evaluate.main(_evaluate(out, walks))
    assert seeds_run == [1005]
    assert (out / "results.json").read_text() == first
    assert {p: p.stat().st_mtime_ns for p in kept} == kept

    # other settings are refused, naming the flag, and nothing in the folder changes
    for more, flag in ((["--episodes", "3"], "--episodes"), (["--seed", "6"], "--seed"),
                       (["--domain-randomization"], "--domain-randomization"),
                       (["--policy", "expert"], "--policy")):
        args = _evaluate(out, walks)
        for i in range(0, len(more), 2):
            if more[i] in args:
                args[args.index(more[i]) + 1] = more[i + 1]
            else:
                args += more[i:i + 2]
        seeds_run.clear()
        with pytest.raises(SystemExit) as exit_:
            evaluate.main(args)
        assert exit_.value.code == 2 and seeds_run == []
        error = capsys.readouterr().err.strip().splitlines()[-1]
        assert error.startswith("evaluate.py: error: argument ") and flag in error, error
        assert "other settings" in error
    assert (out / "results.json").read_text() == first


def test_ctrl_c_keeps_finished_episodes_and_the_same_command_completes(walks, tmp_path,
                                                                      monkeypatch, capsys):
    """Ctrl-C during the third episode: exit 130, two episodes on disk, results.partial.json
    says 2 of 4; the same command then runs the other two, to an uninterrupted run's results."""
    import policies.evaluation as evaluation
    evaluate = _script("evaluate")
    original, calls = evaluation.run_episode, []

    def interrupted_at_the_third(*args, **kwargs):
        calls.append(args[2])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return original(*args, **kwargs)

    out, reference = tmp_path / "eval", tmp_path / "uninterrupted"
    monkeypatch.setattr(evaluation, "run_episode", interrupted_at_the_third)
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(_evaluate(out, walks))
    assert exit_.value.code == 130
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert "kept 2 of 4 episodes" in message and "the same command resumes" in message
    partial = json.loads((out / "results.partial.json").read_text())
    assert partial["partial"] is True
    assert (partial["episodes_done"], partial["episodes_planned"]) == (2, 4)
    assert partial["results"][0]["summary"]["episodes"] == 2
    assert not (out / "results.json").exists()
    assert len(list((out / "episodes").glob("*__*.json"))) == 2

    monkeypatch.setattr(evaluation, "run_episode", original)
    evaluate.main(_evaluate(out, walks))
    evaluate.main(_evaluate(reference, walks))
    assert (out / "results.json").read_text() == (reference / "results.json").read_text()
    assert not (out / "results.partial.json").exists()


def test_ctrl_c_before_the_first_episode_leaves_no_folder(walks, tmp_path, monkeypatch, capsys):
    import policies.evaluation as evaluation
    evaluate = _script("evaluate")

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluation, "run_episode", interrupt)
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(_evaluate(tmp_path / "eval", walks, "--baselines"))
    assert exit_.value.code == 130
    assert "nothing kept" in capsys.readouterr().err
    assert not (tmp_path / "eval").exists()


def test_sigint_to_the_command_keeps_its_episodes_and_a_rerun_completes(tmp_path):
    """The real signal to a real process: SIGINT once the first episode file is written."""
    folder = tmp_path / "walks"
    folder.mkdir()
    for name in ("a.npz", "b.npz"):  # the expert on the default walk: ~0.3 s an episode
        (folder / name).write_bytes(default_reference_path().read_bytes())
    out = tmp_path / "eval"
    command = [sys.executable, str(REPO / "scripts" / "evaluate.py"), "--policy", "expert",
               "--references", str(folder), "--episodes", "5", "--out", str(out), "--quiet"]
    # SIGINT at its default disposition in the child, as under a terminal: a shell without job
    # control starts background jobs (e.g. `make test &`) with SIGINT ignored, which Python keeps
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        while proc.poll() is None and not list((out / "episodes").glob("*__*.json")):
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "the same command resumes" in err
    partial = json.loads((out / "results.partial.json").read_text())
    done = len(list((out / "episodes").glob("*__*.json")))
    assert partial["partial"] is True and partial["episodes_planned"] == 10
    assert 1 <= partial["episodes_done"] == done < 10

    again = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    evaluate = _script("evaluate")
    evaluate.main([*command[2:-3], "--out", str(tmp_path / "uninterrupted"), "--quiet"])
    assert (out / "results.json").read_text() == \
        (tmp_path / "uninterrupted" / "results.json").read_text()


def test_per_walk_plot_has_one_named_tick_per_walk():
    from policies.evaluation import per_walk_figure

    def result(policy, walk_names, rate):
        return {"policy": policy, "walks": [
            {"reference": f"walks/{n}.npz", "summary": {"success_rate": rate,
                                                       "final_position_error_m": 0.01}}
            for n in walk_names]}

    names = ["straight_2x0.25", "turn_left_90", "sideways_left_0.2"]
    fig = per_walk_figure([result("expert", names, 1.0), result("ppo", names[1:], 0.5)])
    for ax in fig.axes:
        np.testing.assert_array_equal(ax.get_xticks(), [0, 1, 2])
        assert [t.get_text() for t in ax.get_xticklabels()] == names
        assert ax.get_xticklabels()[0].get_rotation() == 45  # long names
    # the second policy's bars stand at its own walks' ticks, right of the first policy's
    bars = fig.axes[0].patches
    assert [round(b.get_x() + b.get_width() / 2, 6) for b in bars[3:]] == [1.2, 2.2]


# ---------------------------------------------------------------------- select_policy, seed_table
def test_select_policy_refuses_bad_arguments(walks, bad_files, tmp_path):
    out = tmp_path / "selection.json"
    base = ["--references", walks, "--out", out]
    cases = ((["--candidates", bad_files["text_zip"]], "--candidates", "not a zip file"),
             (["--candidates", bad_files["other_env"]], "--candidates", "observation space"),
             (["--candidates", tmp_path / "none.zip"], "--candidates", "does not exist"),
             (["--candidates", bad_files["other_env"], "--episodes", "0"], "--episodes", "got 0"),
             (["--candidates", bad_files["other_env"], "--workers", "0"], "--workers", "got 0"),
             (["--candidates", bad_files["other_env"], "--ship", tmp_path / "best.pt"], "--ship",
              "must end in .zip"))
    for args, flag, fragment in cases:
        proc = _run("select_policy.py", *base, *args)
        line = _error_line(proc, "select_policy.py")
        assert proc.returncode == 2 and f"argument {flag}" in line and fragment in line, line
    proc = _run("select_policy.py", "--references", walks, "--out", tmp_path / "sel.txt",
                "--candidates", bad_files["other_env"])
    assert proc.returncode == 2 and "must end in .json" in _error_line(proc, "select_policy.py")
    assert not out.exists()


def test_seed_table_refuses_bad_inputs(bad_files, tmp_path):
    cases = ((["--method", "m", str(tmp_path / "none*.json")], "--method", "no file matches"),
             (["--method", "m", str(bad_files["text"])], "--method", "is not JSON"),
             (["--method", "m", str(bad_files["partial"])], "--method", "partial"),
             (["--baselines", str(tmp_path)], "--baselines", "results.json not found"),
             (["--baselines", str(tmp_path / "nowhere")], "--baselines", "does not exist"),
             (["--method", "m", str(bad_files["partial"]), "--out", str(tmp_path / "t.txt")],
              "--out", "must end in .md"))
    for args, flag, fragment in cases:
        proc = _run("seed_table.py", *args)
        line = _error_line(proc, "seed_table.py")
        assert proc.returncode == 2 and f"argument {flag}" in line and fragment in line, line
    proc = _run("seed_table.py")
    assert proc.returncode == 2 and "--method or --baselines" in _error_line(proc, "seed_table.py")
