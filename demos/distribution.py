"""The distribution of walks a dataset is sampled from.

:class:`WalkDistribution` holds one range per gait parameter of
:class:`planner.gait.GaitParameters`, under the same field name. The sampler is generic: it
draws every field of the distribution that names a ``GaitParameters`` field, so a new gait
parameter (a turn, a sideways step) is added by listing its range here, nothing else; a range
for a name ``GaitParameters`` does not have raises ``ValueError`` at construction, and
``tests/test_demos.py`` checks that every ``GaitParameters`` field but ``dt`` has a range.

Kinds of field (:data:`DURATION_FIELDS`, :data:`INTEGER_FIELDS`, the rest continuous):

- integers (``n_steps``): uniform over ``low..high`` inclusive;
- durations [s]: uniform over the multiples of ``dt`` in ``[low, high]`` (the planner needs each
  phase to be a whole number of time steps);
- the rest: uniform over ``[low, high]``, rounded to :attr:`WalkDistribution.resolution`
  (a sampled walk then prints and saves exactly).

A range ``(x, x)`` fixes the parameter. Draws use ``numpy.random.default_rng`` seeded by
``(seed, walk index)``: walk ``i`` of seed ``s`` is the same walk whatever else is sampled.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields

import numpy as np

from planner.gait import GaitParameters

DURATION_FIELDS = ("single_support", "double_support", "initial_double_support",
                   "final_double_support")
"""Gait parameters that are phase durations [s], sampled on the ``dt`` grid."""
INTEGER_FIELDS = ("n_steps",)
"""Gait parameters that are integers."""
_WALK_STREAM = 0x3A1C
"""Tag of the walk-parameter stream in the seed sequence (distinct from the episode streams)."""
DEFAULT_STEP_WIDTH = 0.20
"""[m] the step width the default range is centred on: HRP-2's (``Robot.step_width``, and
``GaitParameters``' default)."""
STEP_WIDTH_SPREAD = 0.02
"""[m] half width of the default step-width range around a robot's step width."""


def _width_range(width: float) -> tuple[float, float]:
    """``width`` ± :data:`STEP_WIDTH_SPREAD` [m], rounded to 1e-10 (0.20 − 0.02 is 0.18)."""
    return round(width - STEP_WIDTH_SPREAD, 10), round(width + STEP_WIDTH_SPREAD, 10)


@dataclass(frozen=True)
class WalkDistribution:
    """Ranges ``(low, high)`` (inclusive) of each gait parameter; see the module docstring.

    Defaults cover the walks the env's expert is known to walk (README, "expert, 20 noisy
    episodes on 3 ADMM walks": the paper's 3 × 0.40 m, 4 × 0.30 m and a fast 3 × 0.50 m with
    0.6 s single and 0.1 s double support) and what lies between them. Units as in
    :class:`planner.gait.GaitParameters`.
    """

    n_steps: tuple[int, int] = (2, 4)
    """Number of steps."""
    step_length: tuple[float, float] = (0.20, 0.50)
    """Forward displacement of a swing foot in the middle steps [m]."""
    step_width: tuple[float, float] = (0.18, 0.22)
    """Lateral distance between the soles [m]: HRP-2's default 0.20 m (``GaitParameters``,
    ``Robot.step_width``) ± 2 cm (:data:`STEP_WIDTH_SPREAD`); the HRP-2 model stands its soles
    0.19 m apart in half-sitting. This default range follows the robot (:meth:`for_robot`)."""
    step_height: tuple[float, float] = (0.03, 0.07)
    """Swing apex height [m]."""
    single_support: tuple[float, float] = (0.60, 0.80)
    """Single-support duration [s] (on the ``dt`` grid)."""
    double_support: tuple[float, float] = (0.10, 0.30)
    """Double support between steps [s] (on the ``dt`` grid)."""
    initial_double_support: tuple[float, float] = (0.50, 0.50)
    """Double support before the first step [s]."""
    final_double_support: tuple[float, float] = (0.50, 0.50)
    """Double support after the last step [s]."""
    turn: tuple[float, float] = (0.0, 0.0)
    """Heading change per step [deg], positive to the left (issue 8). Straight by default: the
    gait refuses turns the step width does not leave room for (``planner.gait``): with turn
    (-15, 15) keep the width at or above the default 0.20 m (e.g. (0.20, 0.22)); refused gaits
    are counted as ``invalid_gait`` walks."""
    lateral: tuple[float, float] = (0.0, 0.0)
    """Sideways displacement per step [m], positive to the left (issue 8). None by default, as
    ``turn``."""
    dt: float = 0.02
    """Time step of the plan [s] (fixed: the env's control grid is 20 ms)."""
    resolution: float = 1e-3
    """Continuous parameters are rounded to this [m]."""

    def __post_init__(self) -> None:
        gait_fields = {f.name for f in fields(GaitParameters)}
        for name, (low, high) in self.ranges().items():
            if name not in gait_fields:
                raise ValueError(f"walk distribution has a range for {name!r}, which is not a "
                                 f"field of planner.gait.GaitParameters ({sorted(gait_fields)})")
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(f"walk distribution range {name!r} = {(low, high)!r} must be "
                                 f"finite with low <= high")
            if name in INTEGER_FIELDS and not (float(low).is_integer() and float(high).is_integer()):
                raise ValueError(f"walk distribution range {name!r} = {(low, high)!r} must hold "
                                 f"integers")
            if name in DURATION_FIELDS and not self._grid(name):
                raise ValueError(f"walk distribution range {name!r} = {(low, high)!r} s holds "
                                 f"no multiple of dt = {self.dt} s")
        if not (self.dt > 0 and self.resolution > 0):
            raise ValueError(f"dt and resolution must be positive, got {self.dt}, {self.resolution}")

    # ------------------------------------------------------------------ queries
    def ranges(self) -> dict[str, tuple[float, float]]:
        """Every gait-parameter range, by ``GaitParameters`` field name."""
        return {f.name: tuple(getattr(self, f.name)) for f in fields(self)
                if f.name not in ("dt", "resolution")}

    def _grid(self, name: str) -> list[int]:
        low, high = getattr(self, name)
        first = math.ceil(low / self.dt - 1e-9)
        last = math.floor(high / self.dt + 1e-9)
        return list(range(first, last + 1))

    def sample(self, seed: int, index: int) -> GaitParameters:
        """The gait of walk ``index`` for ``seed`` (a pure function of the two)."""
        rng = np.random.default_rng(np.random.SeedSequence([_WALK_STREAM, int(seed), int(index)]))
        values: dict = {"dt": self.dt}
        for name, (low, high) in self.ranges().items():  # (field order: fixed)
            if name in INTEGER_FIELDS:
                values[name] = int(rng.integers(int(low), int(high) + 1))
            elif name in DURATION_FIELDS:
                grid = self._grid(name)
                values[name] = round(grid[int(rng.integers(len(grid)))] * self.dt, 10)
            else:
                x = float(rng.uniform(low, high))
                values[name] = round(round(x / self.resolution) * self.resolution, 10)
        return GaitParameters(**values)

    def for_robot(self, robot) -> "WalkDistribution":
        """This distribution for ``robot`` (a name of ``envs.robots.ROBOTS`` or a ``Robot``).

        The default step-width range, HRP-2's 0.20 m ± :data:`STEP_WIDTH_SPREAD`, is the one
        per-robot range: it becomes the robot's ``step_width`` ± the same spread (Talos legs:
        0.20 m, unchanged; G1 legs: 0.24 m, (0.22, 0.26)), its half-sitting sole spacing
        rounded up, which the gait validator accepts for that robot. Any other range was
        chosen by the caller (``--distribution`` files) and is kept as it is; so is every other
        parameter (lengths, heights, durations do not depend on the robot). A distribution
        already for the robot is returned unchanged: the method is idempotent for HRP-2 and
        Talos, and for others as long as the shifted range is not HRP-2's default again.
        """
        from envs.robots import get_robot
        width = get_robot(robot).step_width
        if tuple(self.step_width) != _width_range(DEFAULT_STEP_WIDTH) or width == DEFAULT_STEP_WIDTH:
            return self
        return dataclasses.replace(self, step_width=_width_range(width))

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict:
        return {key: (list(value) if isinstance(value, tuple) else value)
                for key, value in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> "WalkDistribution":
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"walk distribution has unknown keys {sorted(unknown)}; known: "
                             f"{sorted(known)}")
        return cls(**{key: (tuple(value) if isinstance(value, list) else value)
                      for key, value in data.items()})

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_file(cls, path) -> "WalkDistribution":
        """The defaults with the fields a JSON file names overridden (ranges as ``[low, high]``),
        the format of ``scripts/generate_dataset.py --distribution``; ``ValueError`` naming the
        file when it cannot be read, is not a JSON object, or holds a bad range."""
        from pathlib import Path
        path = Path(path)
        try:
            overrides = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"walk distribution file {str(path)!r}: {exc}") from exc
        if not isinstance(overrides, dict):
            raise ValueError(f"walk distribution file {str(path)!r} must hold a JSON object, "
                             f"got {type(overrides).__name__}")
        try:
            return cls.from_dict({**cls().to_dict(), **overrides})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"walk distribution file {str(path)!r}: {exc}") from exc


__all__ = ["WalkDistribution", "DURATION_FIELDS", "INTEGER_FIELDS", "DEFAULT_STEP_WIDTH",
           "STEP_WIDTH_SPREAD"]
