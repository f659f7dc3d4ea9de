"""The default robot (the HRP-2 legs, ``envs.robots.HRP2_LEGS``) under module names, and the
one tested place where states are converted between MuJoCo and Pinocchio (for every robot).

Robot facts live in ``envs.robots`` and the MJCF files; everything else looks things up by name.

Conventions (the one tested place where they are converted):

=============  ============================  =============================================
simulator      configuration                 velocity
=============  ============================  =============================================
MuJoCo         base xyz [m], quaternion      base linear velocity in the **world** frame,
               (w, x, y, z), 12 joints [rad] angular velocity in the base frame, joints
Pinocchio      base xyz [m], quaternion      base twist (linear, angular) in the **base**
               (x, y, z, w), 12 joints [rad] frame, joints [rad/s]
=============  ============================  =============================================

The free joint's origin is the waist body's origin in both, and the joints come in the same
order (the file's tree order: right leg, then left leg), which ``tests/test_robot.py`` checks.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from envs.robots import FLOOR_GEOM, HRP2_LEGS

ROBOT = HRP2_LEGS
"""The default robot, whose facts this module's names hold (other robots: ``envs.robots``)."""
ASSETS = ROBOT.mjcf_path().parent
ROBOT_XML = ROBOT.mjcf_path()

BASE_BODY = ROBOT.base_body
JOINT_NAMES = ROBOT.joint_names
"""right leg then left leg: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll."""
LEFT_SOLE, RIGHT_SOLE = ROBOT.sole_frames
SOLE_FRAMES = ROBOT.sole_frames
"""Sole frames (MuJoCo sites, Pinocchio frames), in the planner's order [left, right]."""
SOLE_GEOMS = ROBOT.sole_geoms
LEG_GEOMS = ROBOT.leg_geoms
"""Each leg's collision geoms, [left, right]. MuJoCo collides every robot geom with the floor
and one leg's geoms with the other leg's (contype/conaffinity, see ``assets/hrp2_legs.xml``);
no other pair of the robot's geoms collides."""
SOLE_HALF_SIZE = ROBOT.sole_half_size
"""Half length and half width of the rectangular sole [m]."""
FLOOR_GEOM = FLOOR_GEOM
HALF_SITTING = ROBOT.keyframe
NQ, NV, NJ = ROBOT.nq, ROBOT.nv, ROBOT.nj


def robot_sha256(path: Path = ROBOT_XML) -> str:
    """SHA-256 of the robot file: references store it to detect a changed model."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@functools.lru_cache(maxsize=4)
def _fingerprint(path: str) -> str:
    from planner.model_identity import model_fingerprint
    return model_fingerprint(pin.buildModelFromMJCF(path))


def robot_identity(path: Path = ROBOT_XML) -> dict[str, str]:
    """How a walk names the robot it is for: the model file's SHA-256 and the fingerprint of
    its Pinocchio model (``planner.model_identity``), as keywords of
    ``WalkingReference.load`` and ``WalkingReference.check_robot``."""
    return {"robot_sha256": robot_sha256(path), "model_fingerprint": _fingerprint(str(path))}


def load_pinocchio_model(path: Path = ROBOT_XML) -> pin.Model:
    """The robot as a Pinocchio model with a free-flyer base (read from the MJCF)."""
    return pin.buildModelFromMJCF(str(path))


@functools.lru_cache(maxsize=4)
def _raw_mujoco_model(path: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(path)


def torque_limits(path: Path = ROBOT_XML) -> np.ndarray:
    """(12,) joint torque limits [N m] in ``JOINT_NAMES`` order (the file's actuatorfrcrange)."""
    model = _raw_mujoco_model(str(path))
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in JOINT_NAMES]
    return model.jnt_actfrcrange[ids, 1].copy()


def build_mujoco_model(path: Path = ROBOT_XML, timestep: float = 0.002, floor_friction: float = 1.0
                       ) -> mujoco.MjModel:
    """The default robot (or its description with another MJCF at ``path``) on a floor with one
    torque actuator per joint (``envs.robots.Robot.build_mujoco_model``)."""
    robot = ROBOT if Path(path) == ROBOT_XML else dataclasses.replace(ROBOT, mjcf=str(path))
    return robot.build_mujoco_model(timestep=timestep, floor_friction=floor_friction)


def half_sitting_configuration(path: Path = ROBOT_XML) -> np.ndarray:
    """(19,) the half-sitting posture as a Pinocchio configuration (keyframe of the file)."""
    model = _raw_mujoco_model(str(path))
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HALF_SITTING)
    qpos = model.key_qpos[key].copy()
    q, _ = mj_to_pin(qpos, np.zeros(model.nv))
    return q


def leg_length(model: pin.Model, data: pin.Data | None = None) -> float:
    """Hip-to-sole distance [m] of the straight leg (neutral configuration)."""
    data = data or model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    hip = data.oMi[model.getJointId(JOINT_NAMES[0])].translation
    sole = data.oMf[model.getFrameId(RIGHT_SOLE)].translation
    return float(np.linalg.norm(hip - sole))


# ---------------------------------------------------------------- conversions
def _quat_wxyz_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=float) / np.linalg.norm(quat_wxyz))
    return mat.reshape(3, 3)


def mj_to_pin(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo (qpos, qvel) -> Pinocchio (q, v) for a free-flyer robot (see the module table)."""
    qpos = np.asarray(qpos, dtype=float)
    qvel = np.asarray(qvel, dtype=float)
    q = qpos.copy()
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    rotation = _quat_wxyz_to_matrix(qpos[3:7])
    v = qvel.copy()
    v[0:3] = rotation.T @ qvel[0:3]
    return q, v


def pin_to_mj(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pinocchio (q, v) -> MuJoCo (qpos, qvel): the inverse of :func:`mj_to_pin`."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    qpos = q.copy()
    qpos[3] = q[6]
    qpos[4:7] = q[3:6]
    rotation = _quat_wxyz_to_matrix(qpos[3:7])
    qvel = v.copy()
    qvel[0:3] = rotation @ v[0:3]
    return qpos, qvel


def planner_arguments() -> dict:
    """Keyword arguments of ``planner.admm.ConsensusPlanner`` / ``plan_walk`` for these legs
    standing in half-sitting (add ``gait``, ``settings`` and, for ``plan_walk``, ``method``):
    the one place where the planner, which knows nothing of the simulator, is given the robot."""
    return dict(model=load_pinocchio_model(), left_sole=LEFT_SOLE, right_sole=RIGHT_SOLE,
                q0=half_sitting_configuration(), sole_half_size=SOLE_HALF_SIZE,
                robot_meta={"file": ROBOT_XML.name, "sha256": robot_sha256()})
