"""What every command-line script shares: its parser, argument types that check their value
when the command line is read (before any work), and the project's flag conventions.

Conventions, the same in every script:

- ``--out`` is a folder a script writes its files into, except where the script writes one
  file (``plan.py``): there it is that file, and its suffix is checked.
- ``--seed`` is an integer >= 0; ``--workers`` an integer >= 1; ``--max-admm-iterations``
  caps the planner's ADMM loop; ``--quiet`` prints only the result and what was written.
- A bad argument ends the script before any work with one line naming the flag and exit
  status 2 (argparse's own convention); a failure during the work, with one line and exit
  status 1; Ctrl-C, with a line saying what was kept and exit status 130.
- Each script ends by printing what it wrote and where.

The types raise ``argparse.ArgumentTypeError``, which argparse turns into
``script.py: error: argument --flag: <message>`` and exit status 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["ArgumentParser", "positive_int", "nonnegative_int", "positive_float",
           "nonnegative_float", "probability", "finite_float", "existing_file", "existing_dir",
           "walking_references",
           "output_dir", "output_file", "fail", "EXIT_BAD_ARGUMENT", "EXIT_FAILED",
           "EXIT_INTERRUPTED"]

EXIT_BAD_ARGUMENT = 2
EXIT_FAILED = 1
EXIT_INTERRUPTED = 130


class _HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The module docstring as written, and every flag's default after its help text (none
    for a required flag, a flag without a default, or a switch)."""

    def _get_help_string(self, action):
        if action.required or action.default is None or action.default is False \
                or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """argparse's parser whose errors are one line: ``script.py: error: message (see
    --help)``, without the usage block argparse prints before it."""

    def error(self, message: str):
        self.exit(EXIT_BAD_ARGUMENT, f"{self.prog}: error: {message} (see --help)\n")


def ArgumentParser(description: str | None, **kwargs) -> argparse.ArgumentParser:  # noqa: N802
    """argparse's parser with the scripts' help format (the docstring kept as written, and
    each flag's default shown after its help text) and one-line errors."""
    return _Parser(description=description, formatter_class=_HelpFormatter, **kwargs)


def _number(text: str, kind, what: str):
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
    if isinstance(value, float) and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not finite; expected {what}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _number(text, int, "an integer")
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def nonnegative_int(text: str) -> int:
    """An integer >= 0 (seeds, counts that may be zero)."""
    value = _number(text, int, "an integer")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {value}")
    return value


def finite_float(text: str) -> float:
    """Any finite real number."""
    return _number(text, float, "a finite number")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, float, "a number")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {value:g}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite number >= 0."""
    value = _number(text, float, "a number")
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {value:g}")
    return value


def probability(text: str) -> float:
    """A number in [0, 1]."""
    value = _number(text, float, "a number")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1], got {value:g}")
    return value


def existing_file(text: str) -> Path:
    """A path to a file that exists."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a folder, not a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{path} does not exist")
    return path


def existing_dir(text: str) -> Path:
    """A path to a folder that exists."""
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is not a folder" if path.exists()
                                         else f"{path} does not exist")
    return path


def _creatable(path: Path) -> None:
    """Raise when ``path`` could not be created: a file stands where a folder above it must be."""
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise argparse.ArgumentTypeError(f"{parent} is a file, so {path} cannot be created")
            return


def walking_references(text: str) -> Path:
    """A walking reference (.npz), or a folder holding at least one, that exists."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{path} does not exist")
    if path.is_dir() and not any(path.glob("*.npz")):
        raise argparse.ArgumentTypeError(f"folder {path} holds no walking reference (.npz file)")
    if path.is_file() and path.suffix != ".npz":
        raise argparse.ArgumentTypeError(f"{path} is not a walking reference (.npz) nor a folder")
    return path


def output_dir(text: str) -> Path:
    """A folder to write into: it exists as a folder, or it can be created (nothing is
    created here: a run that fails its other checks leaves nothing behind)."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path} is a file, not a folder")
    _creatable(path)
    return path


def output_file(*suffixes: str):
    """An argument type for a file to write, whose suffix must be one of ``suffixes``
    (e.g. ``".npz"``): ``somedir/`` or ``walk.txt`` is refused, not silently renamed."""

    def check(text: str) -> Path:
        path = Path(text)
        if text.endswith(("/", "\\")) or path.is_dir():
            raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name ending in "
                                             f"{' or '.join(suffixes)}")
        if path.suffix not in suffixes:
            raise argparse.ArgumentTypeError(f"{text} must end in {' or '.join(suffixes)}")
        _creatable(path)
        return path

    check.__name__ = "output_file"
    return check


def fail(script: str, message: str, status: int = EXIT_FAILED) -> int:
    """Print ``script: error: message`` on stderr and return ``status`` (for ``sys.exit``)."""
    print(f"{script}: error: {message}", file=sys.stderr)
    return status
