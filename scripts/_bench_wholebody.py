"""Benchmark: this project's WholeBodyProblem vs Crocoddyl's SimpleBipedGaitProblem on talos_legs.

The walk is the one of Crocoddyl's examples/bipedal_walk.py: two steps (right half step
0.3 m, then left full step 0.6 m), step height 0.1 m, dt 0.03 s, 25 swing knots, 2 double
support knots. Crocoddyl's problem has 55 running models (its two impulse nodes included);
ours has the same contact sequence on a uniform grid (2 DS + 25 SS + 2 DS + 25 SS + 1 DS =
55 intervals, plus an impulse node at each of the two touch-downs). Crocoddyl's problem tracks
a CoM path with weight 1e6; ours, as the planner's hierarchical pipeline does, tracks the
centroidal plan of the same gait (``CentroidalProblem.solve_initial``) with
``ADMMSettings.hierarchical_weights``, from the kinematic fit of its CoM.
"""

from __future__ import annotations

import time

import numpy as np


def _talos_gait(rmodel, q0, left, right, step_length=0.6, step_height=0.1, dt=0.03,
                step_knots=25, support_knots=2):
    import pinocchio as pin

    from planner.gait import GaitParameters, Phase, gait_from_phases

    data = rmodel.createData()
    pin.framesForwardKinematics(rmodel, data, q0)
    feet = np.array([data.oMf[rmodel.getFrameId(left)].translation,
                     data.oMf[rmodel.getFrameId(right)].translation])
    steps = [feet.copy()]
    feet[1, 0] += 0.5 * step_length   # right half step
    steps.append(feet.copy())
    feet[0, 0] += step_length         # left full step
    steps.append(feet.copy())
    steps = np.array(steps)
    phases, k = [], 0
    for swing in (1, 0):
        phases.append(Phase(k, k + support_knots, (True, True)))
        k += support_knots
        phases.append(Phase(k, k + step_knots, (swing == 1, swing == 0)))
        k += step_knots
    phases.append(Phase(k, k + 1, (True, True)))
    params = GaitParameters(n_steps=2, step_length=step_length, step_height=step_height, dt=dt)
    return gait_from_phases(params, phases, steps)


def bench_talos_legs(max_iterations: int = 100) -> dict:
    """Cold and warm solve times [ms] of both problems on talos_legs, in the same process."""
    import crocoddyl
    import example_robot_data
    from crocoddyl.utils.biped import SimpleBipedGaitProblem

    from planner.wholebody import WholeBodyProblem, WholeBodySettings, fddp_iteration_count

    robot = example_robot_data.load("talos_legs")
    rmodel = robot.model
    q0 = rmodel.referenceConfigurations["half_sitting"].copy()
    left, right = "left_sole_link", "right_sole_link"
    out: dict = {}

    # --- ours
    import pinocchio as pin

    from planner.admm import ADMMSettings, _leg_length
    from planner.centroidal import CentroidalProblem

    gait = _talos_gait(rmodel, q0, left, right)
    data = rmodel.createData()
    centroidal = CentroidalProblem(gait, pin.computeTotalMass(rmodel), pin.centerOfMass(rmodel, data, q0),
                                   (0.05, 0.025), _leg_length(rmodel, data, right))
    plan = centroidal.solve_initial().consensus
    settings = WholeBodySettings(sole_half_size=(0.05, 0.025), max_iterations=max_iterations)
    t = time.perf_counter()
    ours = WholeBodyProblem(rmodel, gait, left, right, q0, settings, ADMMSettings().hierarchical_weights)
    out["ours_build_ms"] = 1e3 * (time.perf_counter() - t)
    cold = ours.solve(plan, warm_start=None, require_convergence=False)
    out["ours_cold_ms"] = 1e3 * cold.solve_time
    out["ours_cold_iterations"] = cold.iterations
    out["ours_cold_converged"] = cold.converged
    out["ours_cold_stop"] = float(ours.solver.stop)
    warm = ours.solve(plan, warm_start=cold, require_convergence=False)
    out["ours_warm_ms"] = 1e3 * warm.solve_time
    out["ours_warm_iterations"] = warm.iterations
    out["ours_knots"] = gait.n_knots

    # --- Crocoddyl's own
    x0 = np.concatenate([q0, np.zeros(rmodel.nv)])
    gp = SimpleBipedGaitProblem(rmodel, right, left)
    problem = gp.createWalkingProblem(x0, 0.6, 0.1, 0.03, 25, 2)
    solver = crocoddyl.SolverFDDP(problem)
    solver.th_stop = 1e-9
    xs = [x0] * (problem.T + 1)
    us = problem.quasiStatic([x0] * problem.T)
    t = time.perf_counter()
    ok = solver.solve(xs, us, max_iterations, False)
    out["crocoddyl_cold_ms"] = 1e3 * (time.perf_counter() - t)
    out["crocoddyl_cold_iterations"] = fddp_iteration_count(solver, max_iterations)
    out["crocoddyl_cold_converged"] = bool(ok)
    xs, us = list(solver.xs), list(solver.us)
    t = time.perf_counter()
    ok = solver.solve(xs, us, max_iterations, True)
    out["crocoddyl_warm_ms"] = 1e3 * (time.perf_counter() - t)
    out["crocoddyl_warm_iterations"] = fddp_iteration_count(solver, max_iterations)
    out["crocoddyl_knots"] = problem.T
    out["crocoddyl_ms_per_knot_iteration"] = out["crocoddyl_cold_ms"] / (problem.T * out["crocoddyl_cold_iterations"])
    out["ours_ms_per_knot_iteration"] = out["ours_cold_ms"] / (ours.problem.T * out["ours_cold_iterations"])
    return out


if __name__ == "__main__":
    for key, value in bench_talos_legs().items():
        print(f"{key}: {value}")
