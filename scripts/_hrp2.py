"""The planner's arguments for the HRP-2 legs (``envs.robot.planner_arguments``), under the
name the scripts and tests import."""

from __future__ import annotations

from envs.robot import planner_arguments as hrp2_planner_arguments

__all__ = ["hrp2_planner_arguments"]
