"""ADMM plans shared by the test modules (planned once per test session, on first use).

``tests/test_walk_physics.py`` audits and ``tests/test_expert.py`` walks several of the same
gaits; planning each once saves about a minute of ``make test`` on two cores, and
:func:`admm_plans` plans a fixture's gaits two at a time (spawned worker processes: the
suite's tests run one at a time, so the second core is otherwise idle). Planning is
deterministic, so neither sharing nor the workers change a result.
"""

from __future__ import annotations

from planner.admm import PlannerSettings, PlanResult, plan_walk
from planner.gait import GaitParameters

_PLANS: dict[GaitParameters, PlanResult] = {}


def _plan(gait: GaitParameters) -> PlanResult:
    from scripts._hrp2 import hrp2_planner_arguments
    return plan_walk(**hrp2_planner_arguments(), gait=gait, method="admm", settings=PlannerSettings())


def admm_plans(gaits, workers: int = 2) -> list[PlanResult]:
    """The ADMM plans of ``gaits`` for HRP-2 with the default settings (cached); those not yet
    planned are planned ``workers`` at a time."""
    gaits = list(gaits)
    missing = [g for g in dict.fromkeys(gaits) if g not in _PLANS]
    if len(missing) > 1 and workers > 1:
        from demos.generate import worker_pool
        with worker_pool(min(workers, len(missing))) as pool:
            _PLANS.update(zip(missing, pool.map(_plan, missing)))
    else:
        _PLANS.update((gait, _plan(gait)) for gait in missing)
    return [_PLANS[g] for g in gaits]


def admm_plan(gait: GaitParameters) -> PlanResult:
    """The ADMM plan of ``gait`` for HRP-2 with the default settings (cached)."""
    return admm_plans([gait])[0]
