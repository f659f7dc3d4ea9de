"""Build a WalkingReference from planner.wholebody alone (no ADMM): a stop-gap default walk.

    python scripts/make_wholebody_reference.py --out /tmp/wb_walk.npz
"""
import time, numpy as np, pinocchio as pin, sys
from pathlib import Path; sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from envs.robot import *
from planner.gait import GaitParameters, build_gait
from planner.reference import WalkingReference
from planner.wholebody import WholeBodyProblem
model = load_pinocchio_model(); data = model.createData()
q0 = half_sitting_configuration()
pin.framesForwardKinematics(model, data, q0)
start = np.mean([data.oMf[model.getFrameId(f)].translation for f in SOLE_FRAMES], axis=0); start[2] = 0
gait = build_gait(GaitParameters(), leg_length=leg_length(model), start=start)
t0 = time.time()
sol = WholeBodyProblem(model, gait, LEFT_SOLE, RIGHT_SOLE, q0).solve(require_convergence=False)
print("solve", time.time() - t0, "converged", sol.converged, "iters", sol.iterations, flush=True)
c = sol.consensus
ref = WalkingReference(t=gait.t, q=sol.q, v=sol.v, tau=sol.tau, contacts=gait.contacts, wrenches=sol.wrenches,
    com=c.com, momentum=c.momentum, centroidal_com=c.com, centroidal_momentum=c.momentum, centroidal_wrenches=sol.wrenches,
    footsteps=gait.footsteps, sole_positions=gait.sole_positions, meta={"robot": {"file": "hrp2_legs.xml", "sha256": robot_sha256()}, "source": "planner.wholebody"})
import argparse; p = argparse.ArgumentParser(); p.add_argument("--out", default="wholebody_walk.npz"); print(ref.save(p.parse_args().out))
print("saved", flush=True)
