"""Packaging: the wheel carries the package data and the metadata a user installs from, the
dependency ranges admit the pinned versions, the Makefile refuses a Python that
``requires-python`` excludes, and (slow) the wheel installed on its own walks and loads the
shipped policy.

The wheel is built from a copy of the working tree's files (``git ls-files``), so a build never
writes ``build/`` or ``*.egg-info`` into the repository and sees only the files a clone has.
"""

from __future__ import annotations

import email.parser
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import tomllib
import zipfile
from pathlib import Path
from typing import NamedTuple

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("demos", "envs", "planner", "policies")
DATA_FILES = ("envs/assets/*.xml", "envs/assets/*.npz", "policies/pretrained/*.zip",
              "demos/distributions/*.json", "policies/distributions/*.json")
"""Files a user of the installed package needs: the MJCF, the default reference, the shipped
policy and the walk distributions."""
DATA_FOLDERS = ("envs/assets", "policies/pretrained", "demos/distributions", "policies/distributions")
"""Folders that ship whole (an MJCF model's provenance file beside it, for one)."""
LICENCE = "BSD-3-Clause"


def _pyproject() -> dict:
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def _copy_tree(destination: Path) -> Path:
    """The files of a clone of the working tree (tracked, and untracked but not ignored)."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=REPO, capture_output=True, check=True).stdout.decode()
    for name in filter(None, listed.split("\0")):
        source = REPO / name
        if source.is_file():  # a tracked file deleted in the working tree is not copied
            (destination / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, destination / name)
    return destination


class Build(NamedTuple):
    wheel: Path
    log: str
    """pip's verbose output, the build backend's warnings included."""


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> Build:
    """The project's wheel, built without dependencies by the test interpreter's setuptools."""
    source = _copy_tree(tmp_path_factory.mktemp("source"))
    dist = tmp_path_factory.mktemp("dist")
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                             "--no-index", "-v", "-w", str(dist), str(source)],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    (built,) = dist.glob("*.whl")
    return Build(built, result.stdout + result.stderr)


@pytest.fixture(scope="module")
def wheel(build) -> Path:
    return build.wheel


def test_wheel_builds_without_setuptools_warnings(build):
    """No deprecated configuration (a licence table, licence classifiers beside an SPDX
    expression) and no importable folder left out of ``packages``."""
    warnings = [line.strip() for line in build.log.splitlines()
                if "Warning:" in line and ("Setuptools" in line or "BuildBackend" in line)]
    assert not warnings, warnings


def _metadata(wheel: Path):
    with zipfile.ZipFile(wheel) as archive:
        (name,) = [n for n in archive.namelist() if n.endswith(".dist-info/METADATA")]
        return email.parser.Parser().parsestr(archive.read(name).decode())


def test_wheel_holds_the_modules_data_and_licence(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        (dist_info,) = {n.split("/")[0] for n in names if n.split("/")[0].endswith(".dist-info")}
        licence = archive.read(f"{dist_info}/licenses/LICENSE")
    expected = {str(path.relative_to(REPO)) for pattern in DATA_FILES for path in REPO.glob(pattern)}
    for pattern in DATA_FILES:  # each kind of file exists in the tree, so the check is not empty
        assert any(Path(name).match(pattern) for name in expected), pattern
    expected |= {str(path.relative_to(REPO)) for folder in DATA_FOLDERS
                 for path in (REPO / folder).iterdir() if path.is_file()}
    expected |= {f"{package}/py.typed" for package in PACKAGES}
    expected |= {str(path.relative_to(REPO)) for package in PACKAGES
                 for path in (REPO / package).rglob("*.py") if "__pycache__" not in path.parts}
    assert not expected - names, f"missing from the wheel: {sorted(expected - names)}"
    assert licence == (REPO / "LICENSE").read_bytes()
    top_level = {name.split("/")[0] for name in names} - {dist_info}
    assert top_level == set(PACKAGES), "the wheel holds exactly the four packages"


def test_wheel_metadata(wheel):
    import planner
    metadata = _metadata(wheel)
    assert metadata["Name"] == "hrp2-consensus-walk"
    assert metadata["Version"] == planner.__version__
    assert metadata["License-Expression"] == LICENCE
    assert metadata.get_all("License-File") == ["LICENSE"]
    assert SpecifierSet(metadata["Requires-Python"]) == SpecifierSet(">=3.11,<3.13")
    assert "video" in metadata.get_all("Provides-Extra")
    requirements = [Requirement(line) for line in metadata.get_all("Requires-Dist")]
    video = [r for r in requirements if r.marker and r.marker.evaluate({"extra": "video"})
             and not r.marker.evaluate({"extra": ""})]
    assert [r.name for r in video] == ["moviepy"] and "2.2.1" in video[0].specifier
    base = [r for r in requirements if r.marker is None]
    assert {r.name for r in base} >= {"gymnasium", "mujoco", "torch", "stable-baselines3", "minari"}
    for forbidden in ("pytest", "ray", "moviepy", "mutmut"):  # extras, not what `make demo` needs
        assert forbidden not in {r.name for r in base}
    classifiers = metadata.get_all("Classifier")
    assert {"Programming Language :: Python :: 3.11", "Programming Language :: Python :: 3.12",
            "Operating System :: POSIX :: Linux"} <= set(classifiers)


def _constraints() -> dict[str, Requirement]:
    lines = (REPO / "constraints.txt").read_text().splitlines()
    pins = [Requirement(line) for line in lines if line.strip() and not line.startswith("#")]
    return {pin.name: pin for pin in pins}


def test_dependencies_are_ranges_that_admit_the_pins():
    """Every dependency has a lower and an upper bound and is no exact pin (a user's other
    packages must be able to share an environment with it); constraints.txt's exact pins lie
    inside those ranges, so that the Makefile's install can succeed."""
    project = _pyproject()["project"]
    lists = {"base": project["dependencies"], **project["optional-dependencies"]}
    ranges: dict[str, SpecifierSet] = {}
    for group, lines in lists.items():
        for requirement in map(Requirement, lines):
            operators = {spec.operator for spec in requirement.specifier}
            assert "==" not in operators and "===" not in operators, f"{group}: {requirement} is pinned"
            assert operators & {">=", ">", "~="} and operators & {"<", "<=", "~="}, \
                f"{group}: {requirement} needs a lower and an upper bound"
            ranges[requirement.name] = requirement.specifier
    pins = _constraints()
    for name, pin in pins.items():
        (spec,) = pin.specifier
        assert spec.operator == "==" and not pin.extras, f"constraints.txt: {pin} is no exact pin"
        assert name in ranges, f"constraints.txt pins {name}, which pyproject.toml does not list"
        assert ranges[name].contains(spec.version, prereleases=True), \
            f"constraints.txt's {pin} is outside pyproject.toml's {name}{ranges[name]}"
    assert {"minari", "moviepy", "ray", "torch"} <= set(pins)


def _makefile_python_versions() -> list[str]:
    (line,) = [line for line in (REPO / "Makefile").read_text().splitlines()
               if line.startswith("PYTHON_VERSIONS :=")]
    return line.split(":=")[1].split()


def test_makefile_and_classifiers_accept_exactly_requires_python():
    project = _pyproject()["project"]
    requires = SpecifierSet(project["requires-python"])
    candidates = [f"3.{minor}" for minor in range(8, 16)]
    accepted = [version for version in candidates if requires.contains(version)]
    assert _makefile_python_versions() == accepted
    prefix = "Programming Language :: Python :: 3."
    listed = [c.removeprefix("Programming Language :: Python :: ") for c in project["classifiers"]
              if c.startswith(prefix) and c.removeprefix(prefix).isdigit()]
    assert listed == accepted
    assert f"requires-python {project['requires-python']}" in (REPO / "Makefile").read_text()


def _fake_python(path: Path, version: str) -> Path:
    path.write_text(f"#!/bin/sh\necho {version}\n")
    path.chmod(0o755)
    return path


@pytest.fixture
def make_dir(tmp_path) -> Path:
    """A directory with the Makefile and the files its stamps depend on, and no .venv."""
    if shutil.which("make") is None:
        pytest.skip("GNU make is not installed")
    for name in ("Makefile", "pyproject.toml", "constraints.txt"):
        shutil.copy2(REPO / name, tmp_path / name)
    return tmp_path


_OUTER_MAKE = ("MAKEFLAGS", "MFLAGS", "MAKELEVEL", "MAKEFILES", "MAKEOVERRIDES", "SKIP_SLOW",
               "PYTHON", "VENV")
"""Variables through which a ``make test`` running this file would pass its own flags and
overrides to the make calls below."""


def _make(directory: Path, *arguments: str) -> subprocess.CompletedProcess:
    environment = {key: value for key, value in os.environ.items() if key not in _OUTER_MAKE}
    return subprocess.run(["make", "-C", str(directory), *arguments], capture_output=True,
                          text=True, timeout=60, env=environment)


@pytest.mark.parametrize("version", ["3.10", "3.13"])
@pytest.mark.parametrize("target", ["demo", "test", "install"])
def test_make_refuses_a_python_outside_requires_python(make_dir, version, target):
    python = _fake_python(make_dir / "fake-python", version)
    result = _make(make_dir, f"PYTHON={python}", target)
    assert result.returncode != 0
    message = result.stderr.splitlines()[0]
    assert f"is Python {version}" in message and "Python 3.11 or 3.12" in message
    assert "make PYTHON=python3.11" in message
    assert not (make_dir / ".venv").exists(), "nothing is installed before the check"


def test_make_names_an_interpreter_that_does_not_run(make_dir):
    result = _make(make_dir, "PYTHON=/nonexistent/python3", "demo")
    assert result.returncode != 0
    assert "PYTHON=/nonexistent/python3 is not a working Python interpreter" in result.stderr
    assert not (make_dir / ".venv").exists()


def test_make_checks_an_existing_venv_of_the_wrong_python(make_dir):
    (make_dir / ".venv" / "bin").mkdir(parents=True)
    _fake_python(make_dir / ".venv" / "bin" / "python", "3.10")
    result = _make(make_dir, f"PYTHON={sys.executable}", "demo")
    assert result.returncode != 0
    assert ".venv has Python 3.10" in result.stderr and "make clean" in result.stderr


def _installs(output: str) -> list[str]:
    """What each ``pip install -c constraints.txt`` line of ``make -n`` installs, in order."""
    return [line.split("-e ", 1)[1] for line in output.splitlines()
            if "pip install" in line and "-c constraints.txt" in line]


def test_make_accepts_this_python_and_installs_in_two_stages(make_dir):
    """The check passes with the test's own interpreter; `make demo` installs the package
    alone, `make test` the extras on top of it, and an edited pyproject.toml or constraints.txt
    installs again (read from ``make -n``, which runs no recipe)."""
    assert _make(make_dir, f"PYTHON={sys.executable}", "check-python").returncode == 0
    extras = '".[dev,cluster,video]"'
    assert _installs(_make(make_dir, "-n", "demo").stdout) == ["."]
    assert _installs(_make(make_dir, "-n", "test").stdout) == [".", extras]
    venv = make_dir / ".venv"
    venv.mkdir()
    for stamp in (".system-packages", ".installed-demo"):
        (venv / stamp).touch()
        os.utime(venv / stamp, (1000, 1000))
    for name in ("pyproject.toml", "constraints.txt"):
        os.utime(make_dir / name, (1, 1))
    assert _installs(_make(make_dir, "-n", "demo").stdout) == []
    assert _installs(_make(make_dir, "-n", "test").stdout) == [extras], \
        "after make demo, make test installs only the extras"
    for name in ("pyproject.toml", "constraints.txt"):
        os.utime(make_dir / name, (2000, 2000))
        assert _installs(_make(make_dir, "-n", "demo").stdout) == ["."], f"{name} edited"
        os.utime(make_dir / name, (1, 1))
    test = _make(make_dir, "-n", "test", "SKIP_SLOW=1").stdout
    assert "pytest -q --skip-slow" in test


def test_citation_matches_the_project():
    yaml = pytest.importorskip("yaml")
    import planner
    citation = yaml.safe_load((REPO / "CITATION.cff").read_text())
    assert citation["cff-version"] == "1.2.0"
    assert str(citation["version"]) == planner.__version__
    assert citation["license"] == LICENCE == _pyproject()["project"]["license"]
    paper = citation["preferred-citation"]
    assert paper["title"] == ("Dynamics Consensus between Centroidal and Whole-Body Models for "
                              "Locomotion of Legged Robots")
    assert [a["family-names"] for a in paper["authors"]] == ["Budhiraja", "Carpentier", "Mansard"]
    assert paper["year"] == 2019


INSTALLED_CHECK = textwrap.dedent('''
    """Run by the test venv's interpreter from outside the repository."""
    import importlib.metadata, importlib.resources, json, sys
    from pathlib import Path

    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import PPO

    import envs  # registers HRP2Walk-v0
    import demos, planner, policies
    from envs.default_reference import default_reference_path
    from envs.robot import ASSETS

    env = gym.make("HRP2Walk-v0")
    obs, info = env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(env.unwrapped.expert_action())
        steps += 1
    duration = float(env.unwrapped.reference.duration)

    policy_file = importlib.resources.files("policies") / "pretrained" / "hrp2walk.zip"
    with importlib.resources.as_file(policy_file) as path:
        model = PPO.load(str(path), device="cpu")
        policy_path = str(path)
    first, _ = env.reset(seed=0)
    action, _ = model.predict(first, deterministic=True)
    print(json.dumps({
        "files": {name: module.__file__ for name, module in
                  {"demos": demos, "envs": envs, "planner": planner, "policies": policies}.items()},
        "assets": str(ASSETS), "default_reference": str(default_reference_path()),
        "policy": policy_path, "version": importlib.metadata.version("hrp2-consensus-walk"),
        "steps": steps, "terminated": terminated, "truncated": truncated,
        "time": float(info["time"]), "duration": duration,
        "model_spaces": [str(model.observation_space), str(model.action_space)],
        "env_spaces": [str(env.observation_space), str(env.action_space)],
        "action": np.asarray(action, dtype=float).tolist(),
        "action_in_space": bool(env.action_space.contains(action.astype(env.action_space.dtype))),
        "editable_finders": [repr(f) for f in sys.meta_path
                             if getattr(f, "__module__", "").startswith("__editable__")],
    }))
''')

PROJECT_VENV_HOOK = textwrap.dedent('''
    """Imported by _project_venv.pth when this test venv starts: the project venv's site-packages
    (its third-party packages) become importable here, without its install of this project."""
    import site
    import sys

    SITE_PACKAGES = {site_packages!r}
    REPOSITORY = {repository!r}

    _meta_path, _path_hooks = list(sys.meta_path), list(sys.path_hooks)
    site.addsitedir(SITE_PACKAGES)  # runs its .pth files: cmeel's paths, the editable finder


    def _editable(hook) -> bool:
        return getattr(hook, "__module__", "").startswith("__editable__")


    sys.meta_path[:] = [f for f in sys.meta_path if f in _meta_path or not _editable(f)]
    sys.path_hooks[:] = [h for h in sys.path_hooks if h in _path_hooks or not _editable(h)]
    sys.path[:] = [p for p in sys.path if "__editable__" not in p and p.rstrip("/") != REPOSITORY]
''')


@pytest.mark.slow
def test_the_installed_wheel_walks_and_loads_the_shipped_policy(wheel, tmp_path):
    """The wheel in a venv of its own: ``gym.make("HRP2Walk-v0")``, the expert walks the default
    walk to its end, and the shipped policy, found through the installed package's resources,
    predicts an action in the env's action space.

    The venv reuses the project venv's third-party packages instead of installing them: it is
    made from the project venv's interpreter with ``--system-site-packages`` (which gives the
    base interpreter's site-packages, not the project venv's), then the wheel is installed into
    it alone, and only then is ``_project_venv.pth`` written into its site-packages, so pip never
    sees the project venv. That ``.pth`` imports a hook that adds the project venv's
    site-packages with ``site.addsitedir`` (which runs its ``.pth`` files, needed for cmeel's
    paths to Pinocchio and Crocoddyl), then removes what an editable install of this project
    put there: setuptools' ``__editable__`` finders on ``sys.meta_path`` and ``sys.path_hooks``
    (they map ``envs`` and the other packages to the working tree, and would otherwise fill in
    any module missing from the wheel) and any ``sys.path`` entry pointing at the repository (a
    legacy editable install). The check runs from ``tmp_path`` with ``PYTHONPATH`` unset, so the
    working tree is not on ``sys.path`` either, and asserts that every package, asset and the
    policy file come from the venv.
    """
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", "--without-pip", str(venv)],
                   check=True)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True)
    site_packages = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True).stdout.strip())
    assert (site_packages / "envs" / "__init__.py").is_file()
    (site_packages / "_project_venv.py").write_text(PROJECT_VENV_HOOK.format(
        site_packages=sysconfig.get_paths()["purelib"], repository=str(REPO)))
    (site_packages / "_project_venv.pth").write_text("import _project_venv\n")
    script = tmp_path / "check_installed.py"
    script.write_text(INSTALLED_CHECK)
    environment = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    environment.setdefault("MUJOCO_GL", "osmesa")
    result = subprocess.run([str(python), str(script)], cwd=tmp_path, env=environment,
                            capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-4000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])

    inside = str(venv.resolve())
    import planner
    for name, path in {**report["files"], "assets": report["assets"],
                       "default_reference": report["default_reference"],
                       "policy": report["policy"]}.items():
        assert str(Path(path).resolve()).startswith(inside), f"{name} comes from {path}, not the venv"
    assert report["editable_finders"] == []
    assert report["version"] == planner.__version__
    assert not report["terminated"] and report["truncated"], "the expert walks the default walk"
    assert report["time"] == pytest.approx(report["duration"]) and report["steps"] > 0
    assert report["model_spaces"] == report["env_spaces"]
    assert report["action_in_space"] and len(report["action"]) > 0
