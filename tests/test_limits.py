"""Joint-range and torque-limit barriers of the whole-body problem, on a test model whose
knee limits are lowered below what the unbounded solution uses (recomputed from the saved
q and tau against the lowered model)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.admm import _leg_length
from planner.centroidal import CentroidalProblem
from planner.gait import GaitParameters, build_gait
from planner.wholebody import WholeBodyProblem, WholeBodySettings

KNEES = ("RLEG_JOINT3", "LLEG_JOINT3")
KNEE_TORQUE = 45.0
"""[N m]: the unbounded two-step walk's knees need ~63 N m."""
KNEE_UPPER = 1.0
"""[rad]: its swing knee bends to ~1.15 rad."""


@pytest.fixture(scope="module")
def lowered():
    model = robot.load_pinocchio_model()
    q0 = robot.half_sitting_configuration()
    data = model.createData()
    pin.framesForwardKinematics(model, data, q0)
    left = data.oMf[model.getFrameId(robot.LEFT_SOLE)].translation
    right = data.oMf[model.getFrameId(robot.RIGHT_SOLE)].translation
    gait = build_gait(GaitParameters(n_steps=2), start=0.5 * (left + right), initial_width=abs(left[1] - right[1]))
    centroidal = CentroidalProblem(gait, pin.computeTotalMass(model), pin.centerOfMass(model, data, q0),
                                   robot.SOLE_HALF_SIZE, _leg_length(model, data, robot.RIGHT_SOLE))
    reference = centroidal.solve_initial().consensus
    low = pin.Model(model)
    for name in KNEES:
        joint = low.joints[low.getJointId(name)]
        low.effortLimit[joint.idx_v] = KNEE_TORQUE
        low.upperPositionLimit[joint.idx_q] = KNEE_UPPER
    solutions = {}
    for label, settings in (("unbounded", WholeBodySettings(torque_limit_weight=0.0, joint_limit_weight=0.0)),
                            ("bounded", WholeBodySettings())):
        problem = WholeBodyProblem(low, gait, robot.LEFT_SOLE, robot.RIGHT_SOLE, q0, settings)
        solutions[label] = problem.solve(reference)
    return low, solutions


def _margins(model: pin.Model, q: np.ndarray, tau: np.ndarray) -> tuple[float, float]:
    """(joint-range margin [rad], torque margin [N m]) of saved q, tau; negative: outside."""
    qj = q[:, 7:]
    joint = min((qj - model.lowerPositionLimit[7:]).min(), (model.upperPositionLimit[7:] - qj).min())
    return float(joint), float((model.effortLimit[6:] - np.abs(tau)).min())


@pytest.mark.slow
def test_unbounded_solution_exceeds_the_lowered_limits(lowered):
    model, solutions = lowered
    joint, torque = _margins(model, solutions["unbounded"].q, solutions["unbounded"].tau)
    assert joint < -0.05 and torque < -10.0  # the test could fail: both limits are needed


@pytest.mark.slow
def test_bounded_solution_stays_within_them(lowered):
    model, solutions = lowered
    bounded = solutions["bounded"]
    assert bounded.converged
    joint, torque = _margins(model, bounded.q, bounded.tau)
    assert joint > 0.0 and torque > 0.0
    # and the knees work at the limits (the barriers bind, they do not just stiffen the walk)
    knee_v = [model.joints[model.getJointId(name)].idx_v - 6 for name in KNEES]
    assert np.abs(bounded.tau[:, knee_v]).max() > KNEE_TORQUE - 5.0
