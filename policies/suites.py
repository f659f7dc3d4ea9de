"""Shipped evaluation suites: fixed walks, one suite per walk family, that every user
evaluates on (``scripts/evaluate.py --suite NAME``).

A suite is a set of gait parameters fixed here, in the package, written for HRP-2's legs.
Each robot of ``envs.robots.ROBOTS`` has its own copy of every suite: the same gaits with the
robot's step width (:func:`suite_walks`, ``policies.walks.gait_for_robot``: Talos walks them
as HRP-2 does, G1 4 cm wider), planned for it. A suite's references are planned once with the
planner's default settings and cached under a key that hashes everything the plans depend on
(the robot's identity: its name, model file SHA-256 and Pinocchio fingerprint; the planner's
version, the robot's ``PlannerSettings`` and its gaits), so the repository holds no reference
files and a changed planner or robot plans the suites anew instead of evaluating on stale
walks.

**Disjoint from every training walk by construction.** ``demos.WalkDistribution`` rounds every
continuous parameter to its ``resolution`` (1 mm, 0.001°): each suite walk's ``step_length``
lies halfway between two such values (an odd multiple of half the resolution), so no walk the
sampler draws with a resolution of 1 mm (or a multiple of it), whatever its ranges and seed,
equals a suite walk. ``tests/test_suites.py`` checks it.

Cache folder: ``$HRP2WALK_CACHE/suites/<robot>/<suite>-<key>/`` (default
``~/.cache/hrp2-consensus-walk``).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from pathlib import Path

from planner.gait import GaitParameters

DEFAULT_ROBOT = "hrp2_legs"
"""The robot of the suites when none is named (``envs.robots.HRP2_LEGS``)."""


@dataclass(frozen=True)
class Suite:
    """A named set of evaluation walks of one family."""

    name: str
    """The walk family (``policies.evaluation.FAMILIES``)."""
    description: str
    walks: dict[str, GaitParameters]


G = GaitParameters
SUITES: dict[str, Suite] = {s.name: s for s in (
    Suite("straight", "straight walks over the timing and length ranges", {
        "straight_2x0.25": G(n_steps=2, step_length=0.2455, single_support=0.66, double_support=0.14),
        "straight_3x0.35": G(n_steps=3, step_length=0.3505, single_support=0.74, double_support=0.22),
        "straight_4x0.45": G(n_steps=4, step_length=0.4455, single_support=0.62, double_support=0.28,
                             step_height=0.06),
        "straight_3x0.30_slow": G(n_steps=3, step_length=0.2955, single_support=0.80,
                                  double_support=0.10, step_height=0.04),
    }),
    Suite("turning", "turns of up to 15 degrees a step, both ways", {
        "turn_left_90": G(n_steps=6, step_length=0.3005, turn=14.9995),
        "turn_right_90": G(n_steps=6, step_length=0.3005, turn=-14.9995),
        "turn_left_40": G(n_steps=4, step_length=0.2505, turn=9.9995, single_support=0.70,
                          double_support=0.20),
        "turn_right_30_sideways": G(n_steps=4, step_length=0.2005, turn=-7.4995, lateral=0.0205),
    }),
    Suite("sideways", "sideways steps of up to 5 cm a step, both ways", {
        "sideways_left_0.2": G(n_steps=4, step_length=0.2005, lateral=0.0495),
        "sideways_right_0.2": G(n_steps=4, step_length=0.2005, lateral=-0.0495),
        "sideways_left_0.09": G(n_steps=3, step_length=0.3505, lateral=0.0305),
        "sideways_right_0.04": G(n_steps=2, step_length=0.2505, lateral=-0.0205),
    }),
    Suite("out_of_distribution", "longer, faster, longer-lasting and sharper-turning walks "
          "than the training distributions", {
        "ood_long_steps": G(n_steps=3, step_length=0.6005),
        "ood_fast": G(n_steps=3, step_length=0.4005, single_support=0.50, double_support=0.10),
        "ood_eight_steps": G(n_steps=8, step_length=0.3005),
        "ood_sharp_turn_120": G(n_steps=6, step_length=0.2505, turn=19.9995, step_width=0.22),
    }),
)}
"""The suites, by name."""
del G


def cache_root() -> Path:
    """``$HRP2WALK_CACHE`` or ``~/.cache/hrp2-consensus-walk``."""
    return Path(os.environ.get("HRP2WALK_CACHE", Path.home() / ".cache" / "hrp2-consensus-walk"))


def suite(name: str) -> Suite:
    """The suite called ``name``, else ``ValueError`` listing the suites."""
    if name not in SUITES:
        raise ValueError(f"unknown suite {name!r}; the suites are {sorted(SUITES)}")
    return SUITES[name]


def suite_walks(s: Suite, robot: str = DEFAULT_ROBOT) -> dict[str, GaitParameters]:
    """The suite's gaits for ``robot`` (a name of ``envs.robots.ROBOTS``): each walk
    ``policies.walks.gait_for_robot`` (HRP-2's: the gaits as written)."""
    from policies.walks import gait_for_robot
    return {name: gait_for_robot(gait, robot) for name, gait in s.walks.items()}


def suite_key(s: Suite, robot: str = DEFAULT_ROBOT) -> str:
    """16 hex digits of the SHA-256 of what the suite's plans for ``robot`` depend on: the
    robot's identity (name, model file SHA-256, Pinocchio fingerprint), the planner's version
    and the robot's settings (``Robot.planner_settings()``), and the robot's gaits
    (:func:`suite_walks`)."""
    from envs.robots import get_robot
    from planner import __version__
    robot = get_robot(robot)
    payload = {"robot": {"name": robot.name, **robot.identity()}, "planner": __version__,
               "settings": robot.planner_settings().to_dict(),
               "walks": {k: asdict(g) for k, g in sorted(suite_walks(s, robot.name).items())}}
    text = json.dumps(payload, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def suite_folder(name: str, root: str | Path | None = None, robot: str = DEFAULT_ROBOT) -> Path:
    """Where the suite's references for ``robot`` are (or will be) cached."""
    from envs.robots import get_robot
    s, robot = suite(name), get_robot(robot).name
    return (Path(root if root is not None else cache_root()) / "suites" / robot
            / f"{s.name}-{suite_key(s, robot)}")


def suite_references(name: str, root: str | Path | None = None, progress: bool = False,
                     robot: str = DEFAULT_ROBOT) -> list[Path]:
    """The suite's references (``.npz``) for ``robot`` (a name of ``envs.robots.ROBOTS``),
    planned now for those not cached yet (each written atomically, so an interrupted run
    resumes)."""
    from policies.walks import plan_walks
    s = suite(name)
    return plan_walks(suite_walks(s, robot), suite_folder(name, root, robot), progress=progress,
                      robot=robot)


__all__ = ["SUITES", "Suite", "cache_root", "suite", "suite_folder", "suite_key",
           "suite_references", "suite_walks"]
