"""ADMM plans shared by the test modules (planned once per test session, on first use).

``tests/test_walk_physics.py`` audits and ``tests/test_expert.py`` walks several of the same
gaits; planning each once saves about a minute of ``make test`` on two cores. Planning is
deterministic, so sharing changes no result.
"""

from __future__ import annotations

from functools import lru_cache

from planner.admm import PlannerSettings, PlanResult, plan_walk
from planner.gait import GaitParameters


@lru_cache(maxsize=None)
def admm_plan(gait: GaitParameters) -> PlanResult:
    """The ADMM plan of ``gait`` for HRP-2 with the default settings (cached)."""
    from scripts._hrp2 import hrp2_planner_arguments
    return plan_walk(**hrp2_planner_arguments(), gait=gait, method="admm", settings=PlannerSettings())
