"""Robustness options of ``HRP2Walk-v0``: domain randomisation and random pushes on the base.

Both are off by default, drawn with the env's seeded ``np_random`` and reported in ``info``.

The defaults were chosen on HRP-2 (58 kg, legs 0.71 m hip to sole). For another robot, the
settings with a quantity in absolute units left at its default (None) take HRP-2's figure
scaled to the robot (:meth:`DomainRandomization.for_robot`, :meth:`PushSettings.for_robot`,
which the env calls): push forces with the robot's mass, CoM offsets [m] with its leg length.
The ranges that are factors or coefficients (friction, mass scale, actuator strength) and the
times (push duration and interval) stay as they are. A value given explicitly is used as given.

- :class:`DomainRandomization`: at every reset, the floor's sliding friction, each body's mass
  (its inertia scaled with it), each body's CoM position and each actuator's strength are drawn
  uniformly in the given ranges. The expert's Pinocchio model stays nominal: randomisation is
  model error for the expert, as a real robot's would be.
- :class:`PushSettings`: horizontal forces on the base body (the waist, at its CoM), of a
  random magnitude and direction, held for ``duration``, one every ``interval`` seconds.
"""

from __future__ import annotations

import math
import dataclasses
import functools
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from envs.robots import HRP2_LEGS, Robot, get_robot

HRP2_PUSH_FORCE = (50.0, 150.0)
"""[N] the default range of push magnitudes on HRP-2 (58 kg); another robot's default is this
times its mass over HRP-2's (:meth:`PushSettings.for_robot`)."""
HRP2_COM_OFFSET = 0.005
"""[m] the default CoM offset bound on HRP-2; another robot's default is this times its leg
length over HRP-2's (:meth:`DomainRandomization.for_robot`)."""


@functools.lru_cache(maxsize=16)
def _ratios(robot: Robot) -> tuple[float, float]:
    """(m / m_HRP-2, l / l_HRP-2): ``robot``'s mass and leg length relative to HRP-2's
    (exactly 1 for HRP-2)."""
    return robot.mass() / HRP2_LEGS.mass(), robot.leg_length() / HRP2_LEGS.leg_length()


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
    com_offset: float | None = None
    """[m] each body's CoM moved by up to ± this along each axis of its frame. None: HRP-2's
    5 mm (:data:`HRP2_COM_OFFSET`) times the robot's leg length over HRP-2's (0.71 m)."""
    actuator_strength: tuple[float, float] = (0.95, 1.05)
    """Factor on each actuator's torque (its gear), drawn per joint."""

    def __post_init__(self) -> None:
        _check_range("DomainRandomization", "floor_friction", self.floor_friction, 0.0)
        _check_range("DomainRandomization", "mass_scale", self.mass_scale, 1e-3)
        _check_range("DomainRandomization", "actuator_strength", self.actuator_strength, 0.0)
        if self.com_offset is not None and not (
                isinstance(self.com_offset, (int, float)) and not isinstance(self.com_offset, bool)
                and 0.0 <= self.com_offset < 0.1):
            raise ValueError(f"DomainRandomization.com_offset must be None or in [0, 0.1) m, got "
                             f"{self.com_offset!r}")

    def for_robot(self, robot: str | Robot) -> "DomainRandomization":
        """These settings with the default ``com_offset`` (None) resolved for ``robot``
        (a name or a :class:`~envs.robots.Robot`): :data:`HRP2_COM_OFFSET` times its leg length
        over HRP-2's (5 mm on HRP-2 itself). An explicit value is kept."""
        if self.com_offset is not None:
            return self
        return dataclasses.replace(self, com_offset=HRP2_COM_OFFSET * _ratios(get_robot(robot))[1])


@dataclass(frozen=True)
class PushSettings:
    """Random pushes on the base (``push=True`` uses these defaults).

    Pushes scale with the robot: left at its default (None), ``force`` is HRP-2's 50-150 N
    (:data:`HRP2_PUSH_FORCE`, for its 58 kg) times the robot's mass over HRP-2's, so that every
    robot is pushed to the same change of velocity (Talos legs, 48.7 kg: 42-126 N; G1 legs,
    33.3 kg: 29-86 N). Forces given explicitly are used as given, on any robot. The env
    resolves the default with :meth:`for_robot`; its ``push_settings`` holds the forces used.
    """

    force: tuple[float, float] | None = None
    """[N] range of the push magnitude (horizontal, direction uniform in [0, 2π)); None: HRP-2's
    50-150 N times the robot's mass over HRP-2's."""
    duration: float = 0.1
    """[s] how long each push lasts (rounded to whole control steps)."""
    interval: tuple[float, float] = (1.0, 2.0)
    """[s] range of the time from one push's start to the next (the first: from the reset)."""

    def __post_init__(self) -> None:
        if self.force is not None:
            _check_range("PushSettings", "force", self.force, 0.0)
        lo, _ = _check_range("PushSettings", "interval", self.interval, 0.0)
        if not (isinstance(self.duration, (int, float)) and 0.0 < self.duration <= lo):
            raise ValueError(f"PushSettings.duration must be in (0, interval low = {lo}] s, got "
                             f"{self.duration!r}")

    def for_robot(self, robot: str | Robot) -> "PushSettings":
        """These settings with the default ``force`` (None) resolved for ``robot`` (a name or a
        :class:`~envs.robots.Robot`): :data:`HRP2_PUSH_FORCE` times its mass over HRP-2's
        (50-150 N on HRP-2 itself). Explicit forces are kept."""
        if self.force is not None:
            return self
        scale = _ratios(get_robot(robot))[0]
        return dataclasses.replace(self, force=(HRP2_PUSH_FORCE[0] * scale,
                                                HRP2_PUSH_FORCE[1] * scale))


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


__all__ = ["DomainRandomization", "PushSettings", "ModelRandomizer", "as_settings",
           "HRP2_PUSH_FORCE", "HRP2_COM_OFFSET"]
