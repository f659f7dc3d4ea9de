"""The planner's arguments for the HRP-2 legs: the one place the scripts and tests get them.

The planner takes a Pinocchio model and sole-frame names and knows nothing of ``envs``; the
scripts join the two here.
"""

from __future__ import annotations

from envs import robot


def hrp2_planner_arguments() -> dict:
    """Keyword arguments of ``ConsensusPlanner`` / ``plan_walk`` for the HRP-2 legs standing in
    half-sitting (add ``gait``, ``settings`` and, for ``plan_walk``, ``method``)."""
    return dict(model=robot.load_pinocchio_model(), left_sole=robot.LEFT_SOLE,
                right_sole=robot.RIGHT_SOLE, q0=robot.half_sitting_configuration(),
                sole_half_size=robot.SOLE_HALF_SIZE,
                robot_meta={"file": robot.ROBOT_XML.name, "sha256": robot.robot_sha256()})
