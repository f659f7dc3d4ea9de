"""Which robot a plan is for: a fingerprint of the Pinocchio model it was planned on.

A walk only makes sense on the body it was planned for. The planner is given a Pinocchio
model, not a file, so it identifies the robot by what it used of that model: the kinematic
tree (joint names, types, parents, placements), the inertias, the joint limits and the
frames. Two models with the same fingerprint plan the same walks; a model loaded twice from
the same file, by any process, has the same fingerprint. It is written in every plan's
``meta["robot"]["model_fingerprint"]`` and compared when a reference is loaded for a model.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pinocchio as pin

__all__ = ["model_fingerprint"]


def model_fingerprint(model: pin.Model) -> str:
    """SHA-256 (hex) of ``model``'s kinematic tree, inertias, joint limits and frames.

    Floats enter as their exact float64 bytes: a different mass, length or limit, however
    small, is another robot. The model's ``name`` is left out (it is a label, not physics).
    """
    digest = hashlib.sha256()

    def add(*values) -> None:
        for value in values:
            if isinstance(value, str):
                digest.update(value.encode() + b"\0")
            else:
                digest.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())

    add(np.array([model.nq, model.nv, model.njoints, model.nframes]))
    for j in range(model.njoints):
        joint = model.joints[j]
        placement = model.jointPlacements[j]
        inertia = model.inertias[j]
        add(model.names[j], joint.shortname(), np.array([model.parents[j]]),
            placement.translation, placement.rotation,
            np.array([inertia.mass]), inertia.lever, inertia.inertia)
    add(model.lowerPositionLimit, model.upperPositionLimit, model.velocityLimit,
        model.effortLimit, model.rotorInertia, model.rotorGearRatio, model.armature)
    for frame in model.frames:
        add(frame.name, str(frame.type), np.array([frame.parentJoint]),
            frame.placement.translation, frame.placement.rotation)
    return digest.hexdigest()
