"""The README as a user reads it: its Python quickstart runs as written, every command it shows
is accepted by its script's parser, its links resolve, and the docs' benchmark tables agree
with their JSON."""

from __future__ import annotations

import argparse
import importlib.util
import re
import shlex
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"


def _blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.S | re.M)


def _section(text: str, heading: str) -> str:
    start = text.index(f"\n## {heading}")
    end = text.find("\n## ", start + 1)
    return text[start:end if end > 0 else None]


def test_readme_is_a_guide_not_a_notebook():
    """Under 300 lines; outside tables and code, no line over 200 characters; the two commands
    on the first screen; no issue numbers in the README or the docs."""
    text = README.read_text()
    lines = text.splitlines()
    assert len(lines) < 300, len(lines)
    in_code = False
    for number, line in enumerate(lines, 1):
        if line.startswith("```"):
            in_code = not in_code
            continue
        if not in_code and not line.startswith("|"):
            assert len(line) <= 200, f"README.md:{number} has {len(line)} characters"
    first_screen = "\n".join(lines[:12])
    assert "make demo" in first_screen and "make test" in first_screen
    for page in [README, *DOCS.glob("*.md")]:
        found = re.findall(r"\bissues? \d+|\bissue #?\d+|(?<![\w/])#\d{1,3}\b", page.read_text())
        assert not found, f"{page.name} cites issue numbers: {found}"


def test_readme_links_and_images_exist():
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#]+)\)", text)
    assert targets
    for target in targets:
        if target.startswith("http"):
            continue
        assert (ROOT / target).exists(), f"README links to {target}, which does not exist"
    for page in DOCS.glob("*.md"):
        for target in re.findall(r"\]\(([^)#]+)\)", page.read_text()):
            if not target.startswith("http"):
                assert (page.parent / target).exists(), f"{page.name} links to {target}"


def test_quickstart_runs_as_written(tmp_path, monkeypatch):
    """The quickstart's code, taken from the README itself, plans a walk, saves it, and the
    expert walks it to its end in ``gym.make``'s env; the env section's snippet then runs on
    the same file."""
    text = README.read_text()
    quickstart = _blocks(_section(text, "Quickstart"), "python")
    env_snippet = _blocks(_section(text, "The env"), "python")
    assert len(quickstart) == 1 and len(env_snippet) == 1
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(quickstart[0], "README.md (quickstart)", "exec"), namespace)  # noqa: S102
    assert (tmp_path / "walk.npz").is_file()
    reference = namespace["result"].reference
    assert not namespace["terminated"] and namespace["truncated"]
    # the episode ran to the plan's end: less than one control step (20 ms) of it was left
    assert reference.t[-1] - namespace["info"]["time"] < 0.02 + 1e-9
    exec(compile(env_snippet[0], "README.md (env)", "exec"), namespace)  # noqa: S102
    frame = namespace["frame"]
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 0


def _commands(page: Path = README) -> list[tuple[str, list[str]]]:
    """(script, argv) of every ``scripts/NAME.py`` command in a page's bash blocks, with
    continuation lines joined and shell variables set earlier in the block substituted."""
    commands = []
    for block in _blocks(page.read_text(), "bash"):
        variables: dict[str, str] = {}
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            assignment = re.fullmatch(r"([A-Z_]+)=(\S+)", line)
            if assignment:
                variables[assignment[1]] = assignment[2]
                continue
            words = shlex.split(line, comments=True)
            if not words or words[0].endswith("=") or "=" in words[0]:
                continue
            if len(words) > 1 and words[1].startswith("scripts/") and words[1].endswith(".py"):
                argv = [expanded for w in words[2:] for expanded in _brace_expand(
                    re.sub(r"\$([A-Z_]+)", lambda m: variables[m[1]], w))]
                commands.append((words[1], argv))
    return commands


def _written_earlier(text: str, outputs: list[Path]) -> bool:
    """Whether ``text`` lies under the ``--out`` of an earlier command, numbers aside (a page
    shows the commands of seed 0 of runs made for several seeds)."""
    def numberless(path) -> Path:
        return Path(re.sub(r"\d+", "N", str(path)))
    return any(numberless(text).is_relative_to(numberless(out)) for out in outputs)


def _accept_earlier_outputs(module, outputs: list[Path], monkeypatch) -> None:
    """Let the script's input-path argument types accept a path that an earlier README
    command writes, so that the parser goes on to check the command's other values."""
    cli = sys.modules.get("_cli")
    for name in ("existing_file", "existing_dir"):
        strict = getattr(cli, name, None)
        if strict is None:
            continue

        def lenient(text, strict=strict):
            if _written_earlier(text, outputs):
                return Path(text)
            return strict(text)

        lenient.__name__ = name
        for owner in (module, cli):
            if getattr(owner, name, None) is strict:
                monkeypatch.setattr(owner, name, lenient)


def _brace_expand(word: str) -> list[str]:
    """The shell's brace expansion of one word: ``a{b,c}d`` -> ``abd acd`` (nested braces
    and several groups included)."""
    match = re.search(r"\{([^{}]*,[^{}]*)\}", word)
    if match is None:
        return [word]
    head, tail = word[:match.start()], word[match.end():]
    return [w for option in match[1].split(",") for w in _brace_expand(head + option + tail)]


class _Parsed(Exception):
    """Raised by the patched parser once the arguments are parsed: nothing else runs."""


@pytest.mark.parametrize("page", [README, *sorted(DOCS.glob("*.md"))], ids=lambda p: p.name)
def test_every_command_shown_is_accepted_by_its_parser(page, monkeypatch, capsys):
    """Each command the README (or a docs page) shows names only flags its script has, with values its parser
    accepts (the script's own parser, stopped right after parsing: no planning or training
    runs). An input that an earlier README command writes (under its ``--out``) cannot exist
    here: a refusal saying that such a path does not exist is accepted, and the command's
    flags are still checked against the parser's."""
    commands = _commands(page)
    if page == README:
        assert {script for script, _ in commands} >= {
            "scripts/plan.py", "scripts/generate_dataset.py", "scripts/train.py",
            "scripts/evaluate.py", "scripts/rollout.py", "scripts/make_walks.py"}
    original = argparse.ArgumentParser.parse_args
    flags_seen: list[set] = []

    def parse_then_stop(self, args=None, namespace=None):
        flags_seen.append(set(self._option_string_actions))
        raise _Parsed(original(self, args, namespace))

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)
    monkeypatch.chdir(ROOT)  # the commands are run from the repository's root
    outputs: list[Path] = []
    for script, argv in commands:
        path = ROOT / script
        spec = importlib.util.spec_from_file_location(f"readme_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        monkeypatch.setattr(sys, "argv", [str(path), *argv])
        monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look their module up
        spec.loader.exec_module(module)
        _accept_earlier_outputs(module, outputs, monkeypatch)
        flags_seen.clear()
        capsys.readouterr()
        try:
            module.main(argv)
        except _Parsed:
            pass
        except SystemExit as exc:
            error = capsys.readouterr().err.strip().splitlines()[-1]
            missing = re.search(r"(\S+) does not exist", error)
            earlier = missing and _written_earlier(missing[1], outputs)
            if not earlier:
                pytest.fail(f"{page.name}: {script} {' '.join(argv)} was refused by its parser "
                            f"(exit {exc.code}): {error}")
        else:
            pytest.fail(f"{script}: main() returned without parsing its arguments")
        assert flags_seen, f"{script} parsed no arguments"
        unknown = [w for w in argv if w.startswith("--") and w.split("=")[0] not in flags_seen[0]]
        assert not unknown, f"{page.name}: {script} has no flags {unknown}"
        if "--out" in argv:
            outputs.append(Path(argv[argv.index("--out") + 1]))


def test_benchmark_tables_agree_with_their_json():
    """docs/benchmarks.md's generated tables are what scripts/report.py makes of the JSON."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import report
    assert report.main(["--check"]) == 0
