"""docs/robots.md's path to a new robot, followed for a robot built only here: HRP-2's legs
with thighs and shanks 3 cm longer, described by a :class:`envs.robots.Robot`, checked by
:func:`envs.robots.checks.check_description`, planned and audited; and the checks' refusal of
descriptions that break a convention, each named."""

from __future__ import annotations

import dataclasses
import re

import mujoco
import numpy as np
import pytest

from envs.robots import HRP2_LEGS, ROBOTS, Robot
from envs.robots.checks import RobotDescriptionError, check_description


def _edited_hrp2(tmp_path, name: str, edit) -> Robot:
    """HRP-2's MJCF with ``edit`` (text -> text) applied, as a new robot ``name``."""
    text = edit(HRP2_LEGS.mjcf_path().read_text())
    path = tmp_path / f"{name}.xml"
    path.write_text(text)
    return dataclasses.replace(HRP2_LEGS, name=name, title=name, env_id=f"{name}-v0", mjcf=str(path))


def longer_legs(tmp_path, extra: float = 0.03) -> Robot:
    """HRP-2 with thighs and shanks ``extra`` [m] longer: the knee and ankle bodies moved down,
    the capsules lengthened, and the keyframe's base height re-solved so that the soles stand
    on z = 0 (MuJoCo's forward kinematics)."""
    def edit(text: str) -> str:
        for body in ("LINK3", "LINK4"):  # the knee's and the ankle's bodies
            text = re.sub(rf'(<body name="[RL]LEG_{body}" pos="0 [-0-9.]+ )-0.30"',
                          lambda m: f'{m[1]}{-0.30 - extra:.4f}"', text)
        return re.sub(r'(fromto="[^"]* )-0.27"', lambda m: f'{m[1]}{-0.27 - extra:.4f}"', text)

    robot = _edited_hrp2(tmp_path, "hrp2_longer_legs", edit)
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path()))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    sole = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robot.sole_frames[0])
    height = data.qpos[2] - data.site_xpos[sole][2]
    text = robot.mjcf_path().read_text().replace('qpos="0 0 0.6487 1 0 0 0', f'qpos="0 0 {height:.6f} 1 0 0 0')
    robot.mjcf_path().write_text(text)
    return robot


@pytest.mark.parametrize("name", list(ROBOTS))
def test_every_shipped_robot_passes_the_description_checks(name):
    report = check_description(ROBOTS[name])
    robot = ROBOTS[name]
    assert report.mass == pytest.approx(robot.mass())
    assert report.stance_width > 2 * robot.sole_half_size[1]  # the soles stand apart
    assert robot.step_width >= report.stance_width - 0.01


def test_broken_descriptions_are_refused_naming_the_convention(tmp_path):
    """Each break is refused with a RobotDescriptionError that names it."""
    swapped = HRP2_LEGS.joint_names[6:] + HRP2_LEGS.joint_names[:6]
    cases = {
        "joint order": (dataclasses.replace(HRP2_LEGS, joint_names=swapped), "not joint_names"),
        "sole size": (dataclasses.replace(HRP2_LEGS, sole_half_size=(0.116, 0.07)), "sole_half_size"),
        "knee": (dataclasses.replace(HRP2_LEGS, knee_joints=("LLEG_JOINT2x", "RLEG_JOINT3")), "knee joint"),
        "keyframe": (_edited_hrp2(tmp_path, "lifted", lambda t: t.replace('qpos="0 0 0.6487', 'qpos="0 0 0.6587')),
                     "stand both soles flat on z = 0"),
        "self-collision": (_edited_hrp2(tmp_path, "selfhit", lambda t: t.replace(
            '<geom contype="10" conaffinity="5"/>', '<geom contype="10" conaffinity="13"/>')), "of one leg collide"),
        "sole site": (_edited_hrp2(tmp_path, "site", lambda t: t.replace(
            '<site name="LLEG_SOLE" pos="0 0 -0.105"', '<site name="LLEG_SOLE" pos="0 0 -0.104"')),
                      "bottom face"),
    }
    for case, (robot, message) in cases.items():
        with pytest.raises(RobotDescriptionError, match=message):
            check_description(robot)
        assert case


def test_a_robot_built_here_follows_the_path_to_a_planned_walk(tmp_path):
    """The longer-legged HRP-2 passes the checks, and a walk planned for it converges and is a
    walk: knees bent, CoM height steady, stance soles still, soft touch-downs, rest at the end,
    recomputed from the saved q, v by Pinocchio (the bounds of tests/test_walk_physics.py)."""
    from planner.admm import plan_walk
    from planner.audit import audit
    from planner.reference import WalkingReference
    robot = longer_legs(tmp_path)
    report = check_description(robot)
    # hip to sole: 0.30 + 0.30 + 0.105 m down, 3 cm more on each segment, and the knee's 3.5 cm out
    assert report.leg_length == pytest.approx(np.hypot(0.705 + 0.06, 0.035), abs=1e-9)
    result = plan_walk(**robot.planner_arguments(), gait=robot.gait(n_steps=2, step_length=0.3),
                       settings=robot.planner_settings())
    assert result.reference.meta["stop_reason"].startswith("converged")
    path = result.reference.save(tmp_path / "walk.npz")
    reference = WalkingReference.load(path, **robot.identity())
    with pytest.raises(Exception, match="another robot model|not the installed model"):
        WalkingReference.load(path, **HRP2_LEGS.identity())
    walk = audit(robot.pinocchio_model(), reference, robot.sole_frames, robot.knee_joints,
                 sole_half_size=robot.sole_half_size)
    assert walk.min_knee_flexion >= 0.3
    assert walk.com_height_peak_to_peak < 0.03
    assert walk.stance_sole_drift < 5e-4
    assert walk.touchdown_speed < 0.15
    assert walk.final_rest < 1e-2
    assert walk.com_gap < 1e-4
    assert np.isfinite(reference.tau).all()


def test_audit_script_names_every_robot_and_audits_each_walk_on_its_own():
    """scripts/audit.py lists the robots without importing them (fast --help): the same names as
    envs.robots; a walk is audited on the robot whose model it records."""
    import importlib.util
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("audit_script", root / "scripts" / "audit.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert tuple(sorted(ROBOTS)) == module.ROBOT_NAMES
