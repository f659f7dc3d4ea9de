"""The generated Talos and G1 leg models (``envs/assets/{talos_legs,g1_legs}.xml`` and their
``.json`` facts): the committed files are the generator's output, and each file is the same
robot for MuJoCo, for Pinocchio, and as example-robot-data's URDF model.

References:
- MuJoCo (the file compiled with the package's meshes) against Pinocchio (``buildModelFromMJCF``
  of the same file): mass, CoM, joint-space mass matrix, sole placements at random states.
- Pinocchio from the MJCF against Pinocchio from the URDF (``buildModelFromUrdf``): Talos, the
  free-flyer and leg joints of the URDF model with their bodies, as
  ``example_robot_data.load("talos_legs")`` builds it; G1, ``buildReducedModel`` of the URDF model
  with the waist and arm joints locked at the file's posture. Joint order mapped by name.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import math
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from example_robot_data.robots_loader import ROBOTS as ERD_LOADERS
from example_robot_data.robots_loader import getModelPath, readParamsFromSrdf

from envs.robot import mj_to_pin

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "envs" / "assets"


def model_file(name: str, suffix: str = ".xml") -> Path:
    """The robot's MJCF (or its facts, ``.json``): shipped in envs/assets, or generated into the
    cache at first use (Talos, whose licence allows no redistributed derivative)."""
    from envs.robots import ROBOTS
    return ROBOTS[name].mjcf_path().with_suffix(suffix)
NAMES = ("talos_legs", "g1_legs")
TOL = 1e-10
FLOOR_CONTYPE, FLOOR_CONAFFINITY = 1, 2
"""The floor's collision bits, as ``envs.robot.build_mujoco_model`` adds it."""


@functools.cache
def _generator():
    """scripts/make_robot_mjcf.py as a module."""
    spec = importlib.util.spec_from_file_location("make_robot_mjcf", ROOT / "scripts" / "make_robot_mjcf.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def load_facts(name: str) -> dict:
    return json.loads(model_file(name, ".json").read_text())


def mesh_dir(facts: dict) -> Path:
    """The installed example-robot-data folder the file's mesh names are relative to."""
    return Path(getModelPath(facts["mesh_dir"])) / facts["mesh_dir"]


def load_mujoco_model(name: str, floor: bool = False) -> mujoco.MjModel:
    """The model compiled by MuJoCo with its visual meshes resolved (and a floor plane with
    the HRP-2 floor's collision bits if ``floor``)."""
    spec = mujoco.MjSpec.from_file(str(model_file(name)))
    spec.meshdir = str(mesh_dir(load_facts(name)))
    if floor:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                contype=FLOOR_CONTYPE, conaffinity=FLOOR_CONAFFINITY)
    return spec.compile()


def urdf_path(facts: dict) -> Path:
    return Path(getModelPath(facts["source"]["urdf"])) / facts["source"]["urdf"]


def urdf_reference(facts: dict) -> pin.Model:
    """The URDF's Pinocchio model of the same robot (see the module docstring)."""
    full = pin.buildModelFromUrdf(str(urdf_path(facts)), pin.JointModelFreeFlyer())
    if facts["removed_joints"]:  # Talos: keep the free-flyer and the legs, as the loader does
        keep = [j for j in range(1, full.njoints) if full.names[j] in ["root_joint", *facts["joint_names"]]]
        assert keep == list(range(1, len(keep) + 1)), "the kept joints are not a prefix"
        model = pin.Model()
        for j in keep:
            jid = model.addJoint(full.parents[j], full.joints[j], full.jointPlacements[j], full.names[j])
            model.appendBodyToJoint(jid, full.inertias[j], pin.SE3.Identity())
        for frame in full.frames:
            if 0 < frame.parentJoint <= keep[-1]:
                model.addFrame(frame, False)  # the frame's inertia is in its joint's already
        model.lowerPositionLimit = full.lowerPositionLimit[:model.nq]
        model.upperPositionLimit = full.upperPositionLimit[:model.nq]
        model.effortLimit = full.effortLimit[:model.nv]
        model.velocityLimit = full.velocityLimit[:model.nv]
    else:  # G1: the whole robot with the locked joints welded at their posture
        q = pin.neutral(full)
        locked = [full.getJointId(name) for name in facts["locked_joints"]]
        for name, value in facts["locked_joints"].items():
            q[full.joints[full.getJointId(name)].idx_q] = value
        model = pin.buildReducedModel(full, locked, q)
        # the URDF gives no rotor inertia: the recipe's armature, stated in the file's header, is
        # the one number added to the URDF's model (mujoco_menagerie's value for G1's motors)
        model.armature = np.array(model.armature)
        model.armature[6:] = 0.01
    if facts["source"]["srdf"]:
        srdf = Path(getModelPath(facts["source"]["srdf"])) / facts["source"]["srdf"]
        model.referenceConfigurations["srdf_half_sitting"] = readParamsFromSrdf(
            model, str(srdf), False, True, "half_sitting")  # also sets model.armature
    return model


class Robot(NamedTuple):
    name: str
    facts: dict
    mj: mujoco.MjModel
    mj_data: mujoco.MjData
    pin: pin.Model
    pin_data: pin.Data
    ref: pin.Model
    ref_data: pin.Data


@pytest.fixture(scope="module", params=NAMES)
def robot(request) -> Robot:
    name = request.param
    facts = load_facts(name)
    mj_model = load_mujoco_model(name)
    pin_model = pin.buildModelFromMJCF(str(model_file(name)))
    ref = urdf_reference(facts)
    return Robot(name, facts, mj_model, mujoco.MjData(mj_model), pin_model, pin_model.createData(),
                 ref, ref.createData())


def random_configuration(model: pin.Model, rng) -> np.ndarray:
    """A Pinocchio configuration: random base pose, joints uniform within their limits."""
    q = np.empty(model.nq)
    q[:3] = rng.uniform(-1, 1, 3) + [0, 0, 1]
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.uniform(model.lowerPositionLimit[7:], model.upperPositionLimit[7:])
    return q


def _sym(mass: np.ndarray) -> np.ndarray:
    """crba fills the upper triangle only."""
    return np.triu(mass) + np.triu(mass, 1).T


# ---------------------------------------------------------------- the committed files
@pytest.mark.parametrize("name", NAMES)
def test_model_files_are_the_generators_output(name):
    generated = _generator().generate(name)
    assert model_file(name).read_text() == generated.xml
    assert model_file(name, ".json").read_text() == generated.json
    assert _generator().generate(name) == generated  # deterministic


def test_check_flag_exits_1_on_a_stale_file_and_0_on_the_committed_one(tmp_path, capsys):
    generator = _generator()
    out = tmp_path / "talos_legs.xml"
    out.write_text(model_file("talos_legs").read_text())
    (tmp_path / "talos_legs.json").write_text(model_file("talos_legs", ".json").read_text())
    assert generator.main(["talos_legs", "--check", "--out", str(out)]) == 0
    out.write_text(out.read_text().replace('mass="13.5381"', 'mass="13.5382"'))
    assert generator.main(["talos_legs", "--check", "--out", str(out)]) == 1
    assert "talos_legs.xml" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        generator.main(["talos_legs", "--out", str(tmp_path / "model.urdf")])
    assert exc.value.code == 2


def test_the_script_writes_the_committed_bytes(tmp_path):
    out = tmp_path / "g1.xml"
    assert _generator().main(["g1_legs", "--out", str(out)]) == 0
    assert out.read_bytes() == (ASSETS / "g1_legs.xml").read_bytes()
    assert (tmp_path / "g1.json").read_bytes() == (ASSETS / "g1_legs.json").read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g1.json", "g1.xml"]  # no temp file left


@pytest.mark.parametrize("name", NAMES)
def test_the_source_is_the_file_example_robot_datas_loader_reads(name):
    source = load_facts(name)["source"]
    loader = ERD_LOADERS[source["loader"]]
    assert source["urdf"] == f"{loader.path}/{loader.urdf_subpath}/{loader.urdf_filename}"
    assert source["srdf"] == (f"{loader.path}/{loader.srdf_subpath}/{loader.srdf_filename}"
                              if loader.srdf_filename else None)


def test_meshes_are_referenced_not_copied():
    for name in NAMES:
        root = ET.parse(model_file(name)).getroot()
        files = [m.get("file") for m in root.iter("mesh")]
        assert files and all(not Path(f).is_absolute() and ".." not in f for f in files)
        assert root.find("compiler").get("meshdir") is None
        assert all((mesh_dir(load_facts(name)) / f).is_file() for f in files)
        with pytest.raises(ValueError, match="opening file"):  # the loader must set meshdir
            mujoco.MjModel.from_xml_path(str(model_file(name)))


# ---------------------------------------------------------------- structure
def test_structure_free_base_then_the_legs_in_order(robot):
    names = robot.facts["joint_names"]
    assert len(names) == 12
    assert robot.mj.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert all(t == mujoco.mjtJoint.mjJNT_HINGE for t in robot.mj.jnt_type[1:])
    mj_names = [mujoco.mj_id2name(robot.mj, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(robot.mj.njnt)]
    assert mj_names == [robot.facts["free_joint"], *names]
    assert list(robot.pin.names) == ["universe", robot.facts["free_joint"], *names]
    assert (robot.mj.nq, robot.mj.nv, robot.pin.nq, robot.pin.nv) == (19, 18, 19, 18)
    assert all("left" in n for n in names[:6]) and all("right" in n for n in names[6:])
    for leg in (names[:6], names[6:]):  # hip to ankle: each joint moves the next
        ids = [robot.pin.getJointId(n) for n in leg]
        assert [robot.pin.parents[j] for j in ids] == [1, *ids[:-1]]
    assert robot.facts["sole_sites"] == ["LLEG_SOLE", "RLEG_SOLE"]
    base = mujoco.mj_name2id(robot.mj, mujoco.mjtObj.mjOBJ_BODY, robot.facts["base_body"])
    assert robot.mj.jnt_bodyid[0] == base and robot.mj.body_parentid[base] == 0
    for site in robot.facts["sole_sites"]:
        assert robot.pin.existFrame(site)
        assert mujoco.mj_name2id(robot.mj, mujoco.mjtObj.mjOBJ_SITE, site) >= 0


def test_facts_file_agrees_with_the_models(robot):
    facts, mj_model, model = robot.facts, robot.mj, robot.pin
    assert pin.computeTotalMass(model) == pytest.approx(facts["total_mass"], abs=1e-12)
    assert mj_model.body_mass.sum() == pytest.approx(facts["total_mass"], abs=1e-12)
    np.testing.assert_array_equal(model.effortLimit[6:], facts["torque_limits"])
    np.testing.assert_array_equal(mj_model.jnt_actfrcrange[1:, 1], facts["torque_limits"])
    np.testing.assert_array_equal(model.armature[6:], facts["armature"])
    np.testing.assert_array_equal(mj_model.dof_armature[6:], facts["armature"])
    key = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_KEY, "half_sitting")
    q, _ = mj_to_pin(mj_model.key_qpos[key], np.zeros(mj_model.nv))
    np.testing.assert_array_equal(q, facts["half_sitting"])
    soles = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in facts["sole_geoms"]]
    sites = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s) for s in facts["sole_sites"]]
    for sole, site in zip(soles, sites):
        np.testing.assert_array_equal(mj_model.geom_size[sole, :2], facts["sole_half_size"])
        # the site is the centre of the box's bottom face, in the same (foot) body
        assert mj_model.geom_bodyid[sole] == mj_model.site_bodyid[site]
        bottom = mj_model.geom_pos[sole] - [0, 0, mj_model.geom_size[sole, 2]]
        np.testing.assert_allclose(bottom, mj_model.site_pos[site], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(mj_model.geom_quat[sole], [1, 0, 0, 0])
    data = model.createData()  # leg length as envs.robot.leg_length defines it, on the right leg
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    hip = data.oMi[model.getJointId(facts["joint_names"][6])].translation
    sole = data.oMf[model.getFrameId(facts["sole_sites"][1])].translation
    assert np.linalg.norm(hip - sole) == pytest.approx(facts["leg_length"], abs=1e-12)


def test_every_body_has_the_urdf_links_mass_and_com(robot):
    """MuJoCo's bodies carry exactly the URDF's <inertial> masses and CoMs: no mass from the
    visual or collision geoms."""
    urdf = ET.parse(urdf_path(robot.facts)).getroot()
    links = {link.get("name"): link.find("inertial") for link in urdf.findall("link")}
    for body in range(1, robot.mj.nbody):
        inertial = links[mujoco.mj_id2name(robot.mj, mujoco.mjtObj.mjOBJ_BODY, body)]
        assert robot.mj.body_mass[body] == float(inertial.find("mass").get("value"))
        xyz = [float(v) for v in inertial.find("origin").get("xyz").split()]
        np.testing.assert_allclose(robot.mj.body_ipos[body], xyz, rtol=0, atol=1e-15)


# ---------------------------------------------------------------- MuJoCo = Pinocchio
def test_pinocchio_and_mujoco_agree_at_random_states(robot):
    mj_model, mj_data, model, data = robot.mj, robot.mj_data, robot.pin, robot.pin_data
    rng = np.random.default_rng(0)
    base = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot.facts["base_body"])
    sites = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s) for s in robot.facts["sole_sites"]]
    frames = [model.getFrameId(s) for s in robot.facts["sole_sites"]]
    assert pin.computeTotalMass(model) == pytest.approx(mj_model.body_mass.sum(), abs=1e-12)
    for _ in range(20):
        q = random_configuration(model, rng)
        mj_data.qpos[:] = np.concatenate([q[:3], [q[6]], q[3:6], q[7:]])
        mj_data.qvel[:] = 0
        mujoco.mj_forward(mj_model, mj_data)
        np.testing.assert_array_equal(mj_to_pin(mj_data.qpos, mj_data.qvel)[0], q)
        com = pin.centerOfMass(model, data, q)
        np.testing.assert_allclose(com, mj_data.subtree_com[base], rtol=0, atol=TOL)
        # MuJoCo's free-joint velocity is (world linear, local angular), Pinocchio's (local
        # linear, local angular): qvel = T v, so M_pin = T^T M_mj T (as envs.robot.mj_to_pin)
        mass_mj = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, mj_data, mass_mj)
        transform = np.eye(mj_model.nv)
        transform[:3, :3] = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
        mass_pin = _sym(pin.crba(model, data, q))
        np.testing.assert_allclose(mass_pin, transform.T @ mass_mj @ transform, rtol=0,
                                   atol=TOL * np.abs(mass_pin).max())
        pin.framesForwardKinematics(model, data, q)
        for site, frame in zip(sites, frames):
            np.testing.assert_allclose(data.oMf[frame].translation, mj_data.site_xpos[site], rtol=0, atol=TOL)
            np.testing.assert_allclose(data.oMf[frame].rotation, mj_data.site_xmat[site].reshape(3, 3),
                                       rtol=0, atol=TOL)


# ---------------------------------------------------------------- MJCF = URDF
def _to_reference(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q of the MJCF model -> q of the URDF model, and the velocity permutation (v_ref = v[perm])."""
    q_ref = pin.neutral(robot.ref)
    q_ref[:7] = q[:7]
    perm = np.arange(robot.ref.nv)
    for name in robot.facts["joint_names"]:
        mine = robot.pin.joints[robot.pin.getJointId(name)]
        theirs = robot.ref.joints[robot.ref.getJointId(name)]
        q_ref[theirs.idx_q] = q[mine.idx_q]
        perm[theirs.idx_v] = mine.idx_v
    return q_ref, perm


def test_the_mjcf_is_the_urdf_model(robot):
    model, data, ref, ref_data = robot.pin, robot.pin_data, robot.ref, robot.ref_data
    assert ref.nq == model.nq and ref.nv == model.nv
    assert pin.computeTotalMass(model) == pytest.approx(pin.computeTotalMass(ref), abs=1e-12)
    for name in robot.facts["joint_names"]:
        mine, theirs = model.joints[model.getJointId(name)], ref.joints[ref.getJointId(name)]
        for attr in ("lowerPositionLimit", "upperPositionLimit"):
            assert getattr(model, attr)[mine.idx_q] == getattr(ref, attr)[theirs.idx_q], (name, attr)
        assert model.effortLimit[mine.idx_v] == ref.effortLimit[theirs.idx_v], name
        assert model.armature[mine.idx_v] == ref.armature[theirs.idx_v], name
        velocity = robot.facts["velocity_limits"][robot.facts["joint_names"].index(name)]
        assert velocity == ref.velocityLimit[theirs.idx_v], name
    bodies = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY}
                    & {f.name for f in ref.frames if f.type == pin.FrameType.BODY})
    assert robot.facts["base_body"] in bodies and len(bodies) >= 13
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_configuration(model, rng)
        q_ref, perm = _to_reference(robot, q)
        np.testing.assert_allclose(pin.centerOfMass(model, data, q), pin.centerOfMass(ref, ref_data, q_ref),
                                   rtol=0, atol=TOL)
        mass, mass_ref = _sym(pin.crba(model, data, q)), _sym(pin.crba(ref, ref_data, q_ref))
        np.testing.assert_allclose(mass, mass_ref[np.ix_(perm, perm)], rtol=0, atol=TOL * np.abs(mass).max())
        pin.framesForwardKinematics(model, data, q)
        pin.framesForwardKinematics(ref, ref_data, q_ref)
        for body in bodies:  # every link, the locked ones included, at the same place
            placement = data.oMf[model.getFrameId(body, pin.FrameType.BODY)]
            placement_ref = ref_data.oMf[ref.getFrameId(body, pin.FrameType.BODY)]
            np.testing.assert_allclose(placement.homogeneous, placement_ref.homogeneous, rtol=0, atol=TOL)


def test_talos_legs_is_example_robot_datas_talos_legs_but_for_its_doubled_sole_links():
    """``example_robot_data.load("talos_legs")``: the same joints, placements, limits, armature
    and half-sitting as the file; its two ankle bodies weigh 0.01 kg more (the sole links'
    inertia appended twice: by the URDF parser and again by ``Model.addFrame``)."""
    import example_robot_data
    facts = load_facts("talos_legs")
    model = pin.buildModelFromMJCF(str(model_file("talos_legs")))
    loaded = example_robot_data.load("talos_legs")
    erd = loaded.model
    assert list(erd.names) == list(model.names)
    for attr in ("lowerPositionLimit", "upperPositionLimit"):
        np.testing.assert_array_equal(getattr(erd, attr)[7:], getattr(model, attr)[7:])
    np.testing.assert_array_equal(erd.effortLimit[6:], model.effortLimit[6:])
    np.testing.assert_array_equal(erd.armature, model.armature)
    np.testing.assert_array_equal(loaded.q0[7:], facts["half_sitting"][7:])
    for j in range(1, erd.njoints):
        np.testing.assert_allclose(erd.jointPlacements[j].homogeneous, model.jointPlacements[j].homogeneous,
                                   rtol=0, atol=1e-15)
        extra = erd.inertias[j].mass - model.inertias[j].mass
        doubled = erd.names[j] in ("leg_left_6_joint", "leg_right_6_joint")
        assert extra == pytest.approx(0.01 if doubled else 0.0, abs=1e-12), erd.names[j]


# ---------------------------------------------------------------- the keyframe stands
def _cross(a, b):
    """z of the cross product of 2-D vectors (rows)."""
    a, b = np.asarray(a), np.asarray(b)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull of 2-D points (Andrew's monotone chain)."""
    pts = sorted(map(tuple, points))

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and _cross(np.subtract(out[-1], out[-2]), np.subtract(p, out[-2])) <= 0:
                out.pop()
            out.append(p)
        return out[:-1]
    return np.array(half(pts) + half(reversed(pts)))


def test_half_sitting_stands_on_both_soles(robot):
    facts, model, data = robot.facts, robot.pin, robot.pin_data
    q = np.array(facts["half_sitting"])
    pin.framesForwardKinematics(model, data, q)
    hx, hy = facts["sole_half_size"]
    corners = []
    ankle_rolls = [abs(q[model.joints[model.getJointId(n)].idx_q]) for n in facts["joint_names"][5::6]]
    for site in facts["sole_sites"]:
        placement = data.oMf[model.getFrameId(site)]
        assert abs(placement.translation[2]) < 1e-9, site
        tilt = math.acos(min(1.0, placement.rotation[2, 2]))
        # flat, but for the ankle roll the posture itself has (Talos' SRDF: -0.001708 rad)
        assert tilt <= max(ankle_rolls) + 1e-9, (site, tilt)
        for sx in (-1, 1):
            for sy in (-1, 1):
                corners.append((placement.rotation @ [sx * hx, sy * hy, 0] + placement.translation)[:2])
    hull = _convex_hull(np.array(corners))
    com = pin.centerOfMass(model, data, q)[:2]
    edges = np.roll(hull, -1, axis=0) - hull
    inside = _cross(edges, com - hull)  # > 0: left of every counter-clockwise edge
    assert inside.min() > 0, inside
    if facts["source"]["srdf"]:  # the SRDF's own base height (5 decimals) puts its soles on the floor
        assert q[2] == pytest.approx(robot.ref.referenceConfigurations["srdf_half_sitting"][2], abs=5e-6)
        np.testing.assert_array_equal(q[7:], robot.ref.referenceConfigurations["srdf_half_sitting"][7:])


def test_half_sitting_touches_the_floor_with_the_soles_only(robot):
    mj_model = load_mujoco_model(robot.name, floor=True)
    mj_data = mujoco.MjData(mj_model)
    key = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_KEY, "half_sitting")
    mujoco.mj_resetDataKeyframe(mj_model, mj_data, key)
    mj_data.qpos[2] += 1e-3
    mujoco.mj_forward(mj_model, mj_data)
    assert mj_data.ncon == 0  # 1 mm above the floor nothing touches anything
    mj_data.qpos[2] -= 2e-3
    mujoco.mj_forward(mj_model, mj_data)
    touching = {frozenset(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in pair)
                for pair in mj_data.contact.geom[:mj_data.ncon]}
    assert touching == {frozenset(("floor", sole)) for sole in robot.facts["sole_geoms"]}


# ---------------------------------------------------------------- collision scheme
def test_collision_bits(robot):
    """Every collision geom collides with the floor; the two legs with each other; a leg never
    with itself; the trunk with the floor only; visual geoms with nothing."""
    mj_model = load_mujoco_model(robot.name, floor=True)
    facts = robot.facts
    name = {g: mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(mj_model.ngeom)}
    left, right = (set(leg) for leg in facts["leg_geoms"])
    trunk = set(facts["trunk_geoms"])
    visual = [g for g in range(mj_model.ngeom) if name[g] is None]
    assert visual and all(mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and mj_model.geom_group[g] == 2
                          for g in visual)
    assert {name[g] for g in range(mj_model.ngeom) if name[g]} == left | right | trunk | {"floor"}

    def collide(a, b):  # MuJoCo's filter: contype of one against conaffinity of the other
        return bool(mj_model.geom_contype[a] & mj_model.geom_conaffinity[b]
                    or mj_model.geom_contype[b] & mj_model.geom_conaffinity[a])
    floor = next(g for g in name if name[g] == "floor")
    robot_geoms = [g for g in name if g != floor]
    for a in robot_geoms:
        assert collide(a, floor) == (a not in visual), name[a]
        for b in robot_geoms:
            across = {name[a], name[b]} <= left | right and ((name[a] in left) != (name[b] in left))
            assert collide(a, b) == across, (name[a], name[b])


def test_talos_is_generated_locally_and_never_shipped():
    """Talos's URDF is CC BY-NC-ND: its MJCF is made from the installed package into the cache,
    and no Talos model file is in the repository's assets (nor, so, in the wheel)."""
    from envs.robots import TALOS_LEGS
    assert not list(ASSETS.glob("talos*"))
    path = TALOS_LEGS.mjcf_path()  # in the cache folder of the process's first use
    assert not path.is_relative_to(ASSETS.parents[1]) and path.parent.name == "robots"
