"""Opening a saved policy: an SB3 ``PPO`` zip checked for its format and for the env's spaces
before it is used, so that a wrong file fails at once with its name in the message rather
than deep inside a rollout.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

__all__ = ["PolicyFileError", "load_ppo", "check_spaces"]

_SB3_MEMBERS = ("data", "policy.pth")


class PolicyFileError(ValueError):
    """A policy file that is missing, not an SB3 zip, not a model, or made for other spaces."""


def check_spaces(path, model, observation_space, action_space) -> None:
    """Raise :class:`PolicyFileError` unless ``model``'s spaces are the env's (same shape and,
    for the action space, the same bounds)."""
    for what, have, want in (("observation", model.observation_space, observation_space),
                             ("action", model.action_space, action_space)):
        if want is None:
            continue
        if type(have) is not type(want) or getattr(have, "shape", None) != getattr(want, "shape", None):
            raise PolicyFileError(f"{path}: the policy's {what} space is {have}, the env's is {want}; "
                                  "it was trained for another env or another version of it")
        if what == "action" and hasattr(want, "low") and not (
                np.array_equal(have.low, want.low) and np.array_equal(have.high, want.high)):
            raise PolicyFileError(f"{path}: the policy's action bounds differ from the env's "
                                  f"({have} against {want})")


def load_ppo(path, observation_space=None, action_space=None):
    """The SB3 ``PPO`` model saved at ``path`` (on the CPU), after checking that the file is an
    SB3 zip and, where given, that the model's spaces are ``observation_space`` and
    ``action_space``. Raises :class:`PolicyFileError` naming the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy file {path} does not exist" if not path.exists()
                              else f"policy {path} is a folder, not an SB3 .zip file")
    if not zipfile.is_zipfile(path):
        raise PolicyFileError(f"policy file {path} is not a zip file (an SB3 model saved by "
                              "model.save() is expected)")
    with zipfile.ZipFile(path) as archive:
        missing = [m for m in _SB3_MEMBERS if m not in archive.namelist()]
    if missing:
        raise PolicyFileError(f"policy file {path} is a zip but not an SB3 model (it has no "
                              f"{', '.join(missing)})")
    from stable_baselines3 import PPO
    try:
        model = PPO.load(str(path), device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged or foreign zip
        raise PolicyFileError(f"policy file {path} could not be loaded as an SB3 PPO model: "
                              f"{type(exc).__name__}: {exc}") from exc
    check_spaces(path, model, observation_space, action_space)
    return model
