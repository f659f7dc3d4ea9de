"""Robustness options of ``HRP2Walk-v0``: domain randomisation and random pushes on the base.

Both are off by default, drawn with the env's seeded ``np_random`` and reported in ``info``.

- :class:`DomainRandomization`: at every reset, the floor's sliding friction, each body's mass
  (its inertia scaled with it), each body's CoM position and each actuator's strength are drawn
  uniformly in the given ranges. The expert's Pinocchio model stays nominal: randomisation is
  model error for the expert, as a real robot's would be.
- :class:`PushSettings`: horizontal forces on the base body (the waist, at its CoM), of a
  random magnitude and direction, held for ``duration``, one every ``interval`` seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np


def _check_range(owner: str, name: str, value, low: float = -math.inf, high: float = math.inf
                 ) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} must be a (low, high) pair of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and low <= lo <= hi <= high):
        raise ValueError(f"{owner}.{name} must satisfy {low} <= low <= high <= {high}, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class DomainRandomization:
    """Ranges drawn uniformly at each reset (``domain_randomization=True`` uses these defaults,
    the ranges the expert still walks 20/20 in, see the README)."""

    floor_friction: tuple[float, float] = (0.7, 1.3)
    """Sliding friction coefficient of the floor (nominal 1.0; the expert assumes 0.7)."""
    mass_scale: tuple[float, float] = (0.95, 1.05)
    """Factor on each body's mass and inertia, drawn per body."""
    com_offset: float = 0.005
    """[m] each body's CoM moved by up to ± this along each axis of its frame."""
    actuator_strength: tuple[float, float] = (0.95, 1.05)
    """Factor on each actuator's torque (its gear), drawn per joint."""

    def __post_init__(self) -> None:
        _check_range("DomainRandomization", "floor_friction", self.floor_friction, 0.0)
        _check_range("DomainRandomization", "mass_scale", self.mass_scale, 1e-3)
        _check_range("DomainRandomization", "actuator_strength", self.actuator_strength, 0.0)
        if not (isinstance(self.com_offset, (int, float)) and 0.0 <= self.com_offset < 0.1):
            raise ValueError(f"DomainRandomization.com_offset must be in [0, 0.1) m, got "
                             f"{self.com_offset!r}")


@dataclass(frozen=True)
class PushSettings:
    """Random pushes on the base (``push=True`` uses these defaults)."""

    force: tuple[float, float] = (50.0, 150.0)
    """[N] range of the push magnitude (horizontal, direction uniform in [0, 2π))."""
    duration: float = 0.1
    """[s] how long each push lasts (rounded to whole control steps)."""
    interval: tuple[float, float] = (1.0, 2.0)
    """[s] range of the time from one push's start to the next (the first: from the reset)."""

    def __post_init__(self) -> None:
        _check_range("PushSettings", "force", self.force, 0.0)
        lo, _ = _check_range("PushSettings", "interval", self.interval, 0.0)
        if not (isinstance(self.duration, (int, float)) and 0.0 < self.duration <= lo):
            raise ValueError(f"PushSettings.duration must be in (0, interval low = {lo}] s, got "
                             f"{self.duration!r}")


def as_settings(cls, value, name: str):
    """``None``/``False`` -> None, ``True`` -> defaults, a dict -> ``cls(**dict)``, else ``cls``."""
    if value is None or value is False:
        return None
    if value is True:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        known = {f.name for f in fields(cls)}
        unknown = set(value) - known
        if unknown:
            raise ValueError(f"{name} has unknown keys {sorted(unknown)}; known: {sorted(known)}")
        try:
            return cls(**value)
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    raise ValueError(f"{name} must be None, a bool, a dict or a {cls.__name__}, got {value!r}")


class ModelRandomizer:
    """Applies :class:`DomainRandomization` draws to an ``MjModel`` (keeps its nominal values)."""

    def __init__(self, model: mujoco.MjModel, floor_geom: int):
        self.model = model
        self.floor = floor_geom
        self.friction0 = model.geom_friction[floor_geom].copy()
        self.mass0 = model.body_mass.copy()
        self.inertia0 = model.body_inertia.copy()
        self.ipos0 = model.body_ipos.copy()
        self.gear0 = model.actuator_gear[:, 0].copy()

    def apply(self, settings: DomainRandomization, rng: np.random.Generator) -> dict[str, Any]:
        """Draw and apply one randomisation; returns what was drawn (for ``info``)."""
        m = self.model
        nbody = m.nbody
        friction = rng.uniform(*settings.floor_friction)
        mass_scale = np.ones(nbody)
        mass_scale[1:] = rng.uniform(*settings.mass_scale, nbody - 1)  # body 0 is the world
        offset = np.zeros((nbody, 3))
        offset[1:] = rng.uniform(-settings.com_offset, settings.com_offset, (nbody - 1, 3))
        strength = rng.uniform(*settings.actuator_strength, m.nu)
        m.geom_friction[self.floor, 0] = friction
        m.body_mass[:] = self.mass0 * mass_scale
        m.body_inertia[:] = self.inertia0 * mass_scale[:, None]
        m.body_ipos[:] = self.ipos0 + offset
        m.actuator_gear[:, 0] = self.gear0 * strength
        return {"floor_friction": float(friction), "mass_scale": mass_scale,
                "com_offset_m": offset, "actuator_strength": strength}

    def restore(self) -> None:
        m = self.model
        m.geom_friction[self.floor] = self.friction0
        m.body_mass[:] = self.mass0
        m.body_inertia[:] = self.inertia0
        m.body_ipos[:] = self.ipos0
        m.actuator_gear[:, 0] = self.gear0


__all__ = ["DomainRandomization", "PushSettings", "ModelRandomizer", "as_settings"]
