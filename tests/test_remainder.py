"""The discretisation remainder δ added to the centroidal dynamics: recorded per ADMM
iteration in the plan's meta, and bounded (PlanningError above
``CentroidalSettings.max_remainder_fraction`` of m g)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.admm import PlannerSettings, plan_walk
from planner.centroidal import GRAVITY, CentroidalSettings
from planner.errors import PlanningError
from planner.gait import GaitParameters


@pytest.fixture(scope="module")
def default_plan():
    from tests.plans import admm_plan
    return admm_plan(GaitParameters())


def test_default_walk_records_remainder_below_the_bound(default_plan):
    result = default_plan
    records = result.reference.meta["iterations"]
    assert np.isnan(records[0]["remainder_force"])  # iteration 1 adds none
    mass, dt = result.reference.meta["mass"], result.reference.dt
    for k, record in enumerate(records[1:], start=1):
        # iteration k+1 adds the remainder of iteration k's whole-body iterate: recomputed here
        # from its momentum and wrenches (the Euler step of the linear momentum)
        phi_l = result.consensus_history[k - 1][1]
        h = phi_l.momentum[:, :3]
        dh = h[1:] - h[:-1] - dt * (phi_l.wrenches[:, :, :3].sum(axis=1) + mass * GRAVITY)
        force = np.linalg.norm(dh, axis=1).max() / dt
        assert record["remainder_force"] == pytest.approx(force, rel=1e-9)
        assert record["remainder_weight_fraction"] == pytest.approx(force / (mass * 9.81), rel=1e-9)
        assert record["remainder_weight_fraction"] < 0.01  # the 1 % (measured ≤ 0.4 %)


def test_remainder_above_the_bound_raises():
    from scripts._hrp2 import hrp2_planner_arguments
    settings = PlannerSettings(centroidal=CentroidalSettings(max_remainder_fraction=1e-5))
    with pytest.raises(PlanningError, match="discretisation remainder") as info:
        plan_walk(**hrp2_planner_arguments(), gait=GaitParameters(n_steps=1), settings=settings)
    assert info.value.iteration == 2 and info.value.subproblem == "centroidal"
    assert "% of m g" in str(info.value) and "max_remainder_fraction" in str(info.value)
