"""Is a robot description usable? :func:`check_description` tests the conventions of
:mod:`envs.robots.description` on a :class:`Robot` and its MJCF, and names the first one broken.

Run it on a new robot before planning on it (``docs/robots.md``): each failure here would
otherwise surface later as a planner that does not converge, an env that falls at once, or a
reference that no longer matches its model.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import pinocchio as pin

from envs.robots.description import Robot

__all__ = ["RobotDescriptionError", "DescriptionReport", "check_description"]

FLOOR_CONTYPE, FLOOR_CONAFFINITY = 1, 2
"""The floor's collision bits, as ``Robot.build_mujoco_model`` adds it."""


class RobotDescriptionError(ValueError):
    """A robot description or its MJCF breaks a convention; the message names it."""


@dataclass(frozen=True)
class DescriptionReport:
    """What :func:`check_description` measured on a robot that passed."""

    mass: float
    """[kg] total mass (MuJoCo and Pinocchio agree to 1e-9)."""
    leg_length: float
    """[m] hip-to-sole distance of the straight right leg."""
    stance_width: float
    """[m] lateral distance between the soles' centres in the keyframe."""
    base_height: float
    """[m] base height in the keyframe."""


def _collide(model: mujoco.MjModel, a: int, b: int) -> bool:
    return bool(model.geom_contype[a] & model.geom_conaffinity[b]
                or model.geom_contype[b] & model.geom_conaffinity[a])


def _floor_collides(model: mujoco.MjModel, g: int) -> bool:
    return bool(model.geom_contype[g] & FLOOR_CONAFFINITY or FLOOR_CONTYPE & model.geom_conaffinity[g])


def check_description(robot: Robot, sole_height_tolerance: float = 1e-5,
                      sole_tilt_tolerance: float = 5e-3) -> DescriptionReport:
    """Check ``robot`` against the conventions; raise :class:`RobotDescriptionError` naming the
    first one broken, or return what was measured.

    Checked: the file loads in MuJoCo and Pinocchio; a free joint on ``base_body`` followed by
    exactly ``joint_names``, in that order; the knees among them; a positive torque limit on
    every joint; the sole sites and boxes exist, each box of ``sole_half_size`` with its site at
    the centre of its bottom face; the keyframe stands both soles on z = 0 (within
    ``sole_height_tolerance`` [m]) and flat (within ``sole_tilt_tolerance`` [rad]); the leg
    geoms collide with the floor and with the other leg's, never with their own leg's; and
    the two simulators agree on the mass and the CoM at the keyframe.
    """
    where = f"robot {robot.name!r} ({robot.mjcf_path()})"
    try:
        model = robot.raw_mujoco_model()
        pinocchio = robot.pinocchio_model()
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotDescriptionError(f"{where}: the MJCF does not load: {exc}") from exc

    def named(kind, name: str, what: str) -> int:
        index = mujoco.mj_name2id(model, kind, name)
        if index < 0:
            raise RobotDescriptionError(f"{where}: no {what} named {name!r}")
        return index

    # the joints: a free joint on the base, then exactly the leg joints, in order
    if model.njnt < 1 or model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise RobotDescriptionError(f"{where}: the first joint must be a free joint on {robot.base_body!r}")
    base = named(mujoco.mjtObj.mjOBJ_BODY, robot.base_body, "base body")
    if model.jnt_bodyid[0] != base:
        raise RobotDescriptionError(f"{where}: the free joint is not on base_body {robot.base_body!r}")
    names = tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, model.njnt))
    if names != robot.joint_names:
        raise RobotDescriptionError(f"{where}: the file's joints after the free joint are {names}, "
                                    f"not joint_names {robot.joint_names}")
    for knee in robot.knee_joints:
        if knee not in robot.joint_names:
            raise RobotDescriptionError(f"{where}: knee joint {knee!r} is not one of joint_names")
    limits = robot.torque_limits()
    if not np.all(limits > 0):
        bad = [n for n, t in zip(robot.joint_names, limits) if not t > 0]
        raise RobotDescriptionError(f"{where}: joints without a torque limit (actuatorfrcrange): {bad}")

    # the soles: sites at the centre of the bottom face of boxes of sole_half_size
    data = mujoco.MjData(model)
    key = named(mujoco.mjtObj.mjOBJ_KEY, robot.keyframe, "keyframe")
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    centres = []
    for side, (site_name, geom_name) in enumerate(zip(robot.sole_frames, robot.sole_geoms)):
        site = named(mujoco.mjtObj.mjOBJ_SITE, site_name, "sole site")
        geom = named(mujoco.mjtObj.mjOBJ_GEOM, geom_name, "sole geom")
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
            raise RobotDescriptionError(f"{where}: sole geom {geom_name!r} is not a box")
        half = model.geom_size[geom]
        if not np.allclose(half[:2], robot.sole_half_size, atol=1e-9):
            raise RobotDescriptionError(f"{where}: sole box {geom_name!r} has half size {tuple(half[:2])}, "
                                        f"not sole_half_size {robot.sole_half_size}")
        rotation = data.geom_xmat[geom].reshape(3, 3)
        bottom = data.geom_xpos[geom] - rotation[:, 2] * half[2]
        if np.linalg.norm(data.site_xpos[site] - bottom) > 1e-9:
            raise RobotDescriptionError(f"{where}: sole site {site_name!r} is not at the centre of the "
                                        f"bottom face of {geom_name!r}")
        height = float(data.site_xpos[site][2])
        tilt = float(np.arccos(np.clip(data.site_xmat[site].reshape(3, 3)[2, 2], -1.0, 1.0)))
        if abs(height) > sole_height_tolerance or tilt > sole_tilt_tolerance:
            raise RobotDescriptionError(
                f"{where}: in keyframe {robot.keyframe!r} sole {site_name!r} is at z = {height:.2e} m "
                f"and tilted {tilt:.2e} rad: the keyframe must stand both soles flat on z = 0")
        centres.append(data.site_xpos[site].copy())

    # collisions: every leg geom with the floor and the other leg, never with its own leg
    legs = [[named(mujoco.mjtObj.mjOBJ_GEOM, g, "leg geom") for g in leg] for leg in robot.leg_geoms]
    for leg in legs:
        for g in leg:
            if not _floor_collides(model, g):
                raise RobotDescriptionError(f"{where}: leg geom {model.geom(g).name!r} does not collide "
                                            "with the floor")
        for i, a in enumerate(leg):
            for b in leg[i + 1:]:
                if _collide(model, a, b):
                    raise RobotDescriptionError(f"{where}: geoms {model.geom(a).name!r} and "
                                                f"{model.geom(b).name!r} of one leg collide")
    if not any(_collide(model, a, b) for a in legs[0] for b in legs[1]):
        raise RobotDescriptionError(f"{where}: no geom of the left leg collides with the right leg's")

    # the two simulators agree
    from envs.robot import mj_to_pin
    q, _ = mj_to_pin(data.qpos, data.qvel)
    pin_data = pinocchio.createData()
    mass = float(pin.computeTotalMass(pinocchio))
    com = pin.centerOfMass(pinocchio, pin_data, q)
    if abs(mass - model.body_subtreemass[0]) > 1e-9 or np.linalg.norm(com - data.subtree_com[0]) > 1e-9:
        raise RobotDescriptionError(f"{where}: MuJoCo and Pinocchio disagree on the mass or the CoM "
                                    f"({model.body_subtreemass[0]} / {mass} kg)")
    return DescriptionReport(mass=mass, leg_length=robot.leg_length(),
                             stance_width=float(centres[0][1] - centres[1][1]),
                             base_height=float(data.qpos[2]))
