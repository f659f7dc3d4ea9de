"""Opening a saved policy: an SB3 ``PPO`` zip checked for its format and for the env's spaces
before it is used, so that a wrong file fails at once with its name in the message rather
than deep inside a rollout.

A policy knows its robot: ``scripts/train.py`` records its name as ``training_config["robot"]``
(a name of ``envs.robots.ROBOTS``); :func:`policy_robot` reads it from the zip without SB3 or
torch. A zip without it (``policies/pretrained/hrp2walk.zip``, trained before robots were data)
is HRP-2's.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

__all__ = ["PolicyFileError", "check_policy_file", "load_ppo", "check_spaces", "policy_robot",
           "DEFAULT_ROBOT"]

_SB3_MEMBERS = ("data", "policy.pth")
DEFAULT_ROBOT = "hrp2_legs"
"""The robot of a policy whose ``training_config`` names none (HRP-2's legs)."""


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


def _check_stored_shapes(path, archive: zipfile.ZipFile, observation_space, action_space) -> None:
    """The spaces' shapes as SB3 writes them in the zip's ``data`` JSON, checked before SB3 and
    torch are imported (seconds): a policy of another env fails at once."""
    import json
    try:
        data = json.loads(archive.read("data"))
    except (ValueError, KeyError) as exc:
        raise PolicyFileError(f"policy file {path} is a zip but its SB3 data is damaged: {exc}") from exc
    for what, want in (("observation", observation_space), ("action", action_space)):
        shape = getattr(want, "shape", None)
        stored = data.get(f"{what}_space", {}) if isinstance(data, dict) else {}
        stored_shape = stored.get("_shape") if isinstance(stored, dict) else None
        if shape is None or stored_shape is None:
            continue
        try:
            have = tuple(json.loads(stored_shape) if isinstance(stored_shape, str) else stored_shape)
        except (ValueError, TypeError):
            continue  # another SB3 layout: the full check after loading decides
        if have != tuple(shape):
            raise PolicyFileError(f"{path}: the policy's {what} space has shape {have}, the env's "
                                  f"{tuple(shape)}; it was trained for another env or another version of it")


def check_policy_file(path, observation_space=None, action_space=None) -> Path:
    """Check, without importing SB3 or torch (a fraction of a second), that ``path`` is an SB3
    zip and, where given, that the space shapes it stores are those of ``observation_space``
    and ``action_space``; :class:`PolicyFileError` naming the file and what is wrong."""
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
        _check_stored_shapes(path, archive, observation_space, action_space)
    return path


def policy_robot(path) -> str:
    """The robot a policy zip was trained for: its ``training_config["robot"]``, read from the
    zip's SB3 ``data`` JSON (no SB3, no torch), or :data:`DEFAULT_ROBOT` where it records none.
    Raises :class:`PolicyFileError` naming the file when it is no SB3 zip (:func:`check_policy_file`)
    or names a robot ``envs.robots.ROBOTS`` does not know."""
    import json
    path = check_policy_file(path)
    with zipfile.ZipFile(path) as archive:
        try:
            data = json.loads(archive.read("data"))
        except (ValueError, KeyError) as exc:
            raise PolicyFileError(f"policy file {path} is a zip but its SB3 data is damaged: "
                                  f"{exc}") from exc
    config = data.get("training_config") if isinstance(data, dict) else None
    robot = config.get("robot", DEFAULT_ROBOT) if isinstance(config, dict) else DEFAULT_ROBOT
    from envs.robots import ROBOTS
    if robot not in ROBOTS:
        raise PolicyFileError(f"policy file {path} was trained for robot {robot!r}, which is not "
                              f"one of {', '.join(ROBOTS)}")
    return robot


def load_ppo(path, observation_space=None, action_space=None):
    """The SB3 ``PPO`` model saved at ``path`` (on the CPU), after :func:`check_policy_file`
    and, once loaded, :func:`check_spaces` (bounds included) where the spaces are given.
    Raises :class:`PolicyFileError` naming the file and what is wrong."""
    path = check_policy_file(path, observation_space, action_space)
    from stable_baselines3 import PPO
    try:
        model = PPO.load(str(path), device="cpu")
    except Exception as exc:  # SB3 raises many types for a damaged or foreign zip
        raise PolicyFileError(f"policy file {path} could not be loaded as an SB3 PPO model: "
                              f"{type(exc).__name__}: {exc}") from exc
    check_spaces(path, model, observation_space, action_space)
    return model
