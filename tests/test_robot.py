"""The one MJCF file seen by MuJoCo and by Pinocchio: same robot, and conversions between them."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from envs import robot


@pytest.fixture(scope="module")
def models():
    mj_model = robot.build_mujoco_model()
    pin_model = robot.load_pinocchio_model()
    return mj_model, mujoco.MjData(mj_model), pin_model, pin_model.createData()


def random_state(mj_model, pin_model, rng):
    """A random MuJoCo state within joint limits, random base pose and velocity."""
    qpos = np.zeros(mj_model.nq)
    qpos[:3] = rng.uniform(-1, 1, 3) + [0, 0, 0.7]
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    lo = pin_model.lowerPositionLimit[7:]
    hi = pin_model.upperPositionLimit[7:]
    qpos[7:] = rng.uniform(lo, hi)
    qvel = rng.normal(size=mj_model.nv)
    return qpos, qvel


def test_same_structure(models):
    mj_model, _, pin_model, _ = models
    assert (mj_model.nq, mj_model.nv, mj_model.nu) == (robot.NQ, robot.NV, robot.NJ)
    assert (pin_model.nq, pin_model.nv) == (robot.NQ, robot.NV)
    mj_joints = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, mj_model.njnt)]
    assert tuple(mj_joints) == robot.JOINT_NAMES
    assert tuple(pin_model.names[2:]) == robot.JOINT_NAMES
    for frame in robot.SOLE_FRAMES:
        assert pin_model.existFrame(frame)
        assert mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, frame) >= 0


def test_total_mass_is_hrp2(models):
    mj_model, _, pin_model, _ = models
    pin_mass = sum(inertia.mass for inertia in pin_model.inertias)
    assert pin_mass == pytest.approx(58.0, rel=1e-9)
    assert mj_model.body_mass.sum() == pytest.approx(pin_mass, rel=1e-9)


def test_torque_limits_agree(models):
    mj_model, _, pin_model, _ = models
    limits = robot.torque_limits()
    np.testing.assert_array_equal(pin_model.effortLimit[6:], limits)
    np.testing.assert_array_equal(mj_model.actuator_ctrlrange[:, 1], limits)
    assert np.all(limits >= 80.0)


def test_com_mass_matrix_and_soles_agree_at_random_configurations(models):
    mj_model, mj_data, pin_model, pin_data = models
    rng = np.random.default_rng(0)
    sole_sites = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f) for f in robot.SOLE_FRAMES]
    sole_frames = [pin_model.getFrameId(f) for f in robot.SOLE_FRAMES]
    for _ in range(20):
        qpos, qvel = random_state(mj_model, pin_model, rng)
        mj_data.qpos[:] = qpos
        mj_data.qvel[:] = qvel
        mujoco.mj_forward(mj_model, mj_data)
        q, v = robot.mj_to_pin(qpos, qvel)
        # CoM of the whole robot (MuJoCo: subtree of the base body)
        com = pin.centerOfMass(pin_model, pin_data, q)
        base = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, robot.BASE_BODY)
        np.testing.assert_allclose(com, mj_data.subtree_com[base], rtol=1e-6, atol=1e-9)
        # joint-space mass matrix. MuJoCo's free-joint velocity is (world linear, local angular),
        # Pinocchio's (local linear, local angular): M_pin = Tᵀ M_mj T with qvel = T v.
        mass_mj = np.zeros((mj_model.nv, mj_model.nv))
        mujoco.mj_fullM(mj_model, mj_data, mass_mj)
        rotation = pin.Quaternion(q[6], *q[3:6]).toRotationMatrix()
        transform = np.eye(mj_model.nv)
        transform[:3, :3] = rotation
        mass_pin = pin.crba(pin_model, pin_data, q)
        mass_pin = np.triu(mass_pin) + np.triu(mass_pin, 1).T
        np.testing.assert_allclose(mass_pin, transform.T @ mass_mj @ transform,
                                   rtol=1e-6, atol=1e-6 * np.abs(mass_pin).max())
        pin.framesForwardKinematics(pin_model, pin_data, q)
        for site, frame in zip(sole_sites, sole_frames):
            placement = pin_data.oMf[frame]
            np.testing.assert_allclose(placement.translation, mj_data.site_xpos[site], atol=1e-9)
            np.testing.assert_allclose(placement.rotation, mj_data.site_xmat[site].reshape(3, 3), atol=1e-9)


def test_conversions_are_inverse(models):
    mj_model, _, pin_model, _ = models
    rng = np.random.default_rng(1)
    for _ in range(20):
        qpos, qvel = random_state(mj_model, pin_model, rng)
        q, v = robot.mj_to_pin(qpos, qvel)
        assert np.isclose(np.linalg.norm(q[3:7]), 1.0)
        qpos2, qvel2 = robot.pin_to_mj(q, v)
        np.testing.assert_allclose(qpos2, qpos, atol=1e-12)
        np.testing.assert_allclose(qvel2, qvel, atol=1e-12)
        q3, v3 = robot.mj_to_pin(*robot.pin_to_mj(q, v))
        np.testing.assert_allclose(q3, q, atol=1e-12)
        np.testing.assert_allclose(v3, v, atol=1e-12)


def test_finite_difference_of_positions_matches_converted_velocity(models):
    """Integrate MuJoCo's qvel for a short time: the Pinocchio v must explain the displacement."""
    mj_model, _, pin_model, _ = models
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(20):
        qpos, qvel = random_state(mj_model, pin_model, rng)
        qpos_next = qpos.copy()
        mujoco.mj_integratePos(mj_model, qpos_next, qvel, eps)
        q, v = robot.mj_to_pin(qpos, qvel)
        q_next, _ = robot.mj_to_pin(qpos_next, qvel)
        v_fd = pin.difference(pin_model, q, q_next) / eps
        np.testing.assert_allclose(v_fd, v, rtol=1e-4, atol=1e-5)


def test_half_sitting_stands_on_the_floor(models):
    _, _, pin_model, pin_data = models
    q = robot.half_sitting_configuration()
    pin.framesForwardKinematics(pin_model, pin_data, q)
    for frame in robot.SOLE_FRAMES:
        placement = pin_data.oMf[pin_model.getFrameId(frame)]
        assert abs(placement.translation[2]) < 1e-4
        np.testing.assert_allclose(placement.rotation, np.eye(3), atol=1e-3)
    com = pin.centerOfMass(pin_model, pin_data, q)
    assert 0.6 < com[2] < 0.75
    joints = dict(zip(robot.JOINT_NAMES, q[7:]))
    assert joints["RLEG_JOINT2"] == pytest.approx(-0.4538)
    assert joints["LLEG_JOINT3"] == pytest.approx(0.8727)
    assert joints["LLEG_JOINT4"] == pytest.approx(-0.4189)


# ---------------------------------------------------------------- leg geometry and collisions
def _geom_ids(mj_model, names):
    return [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in names]


def _leg_contacts(mj_model, mj_data):
    """(left-leg geom, right-leg geom) name pairs of the current contacts between the legs."""
    left, right = (set(_geom_ids(mj_model, leg)) for leg in robot.LEG_GEOMS)
    pairs = []
    for g1, g2 in mj_data.contact.geom[:mj_data.ncon]:
        if (g1 in left and g2 in right) or (g2 in left and g1 in right):
            a, b = (g1, g2) if g1 in left else (g2, g1)
            pairs.append((mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, a),
                          mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, b)))
    return pairs


def test_half_sitting_stands_the_soles_apart(models):
    """HRP-2's geometry (jrl-walkgen's HRP2Specificities.xml): hips 0.06 m and knees a further
    0.035 m off the waist centre, so in half-sitting the soles' centres are 0.19 m apart and
    their 0.14 m wide boxes 5 cm apart, in MuJoCo as in Pinocchio."""
    mj_model, mj_data, pin_model, pin_data = models
    q = robot.half_sitting_configuration()
    pin.framesForwardKinematics(pin_model, pin_data, q)
    left, right = (pin_data.oMf[pin_model.getFrameId(f)].translation for f in robot.SOLE_FRAMES)
    assert left[1] - right[1] == pytest.approx(2 * (0.06 + 0.035), abs=1e-9)
    assert left[0] == pytest.approx(right[0], abs=1e-12)
    mj_data.qpos[:], _ = robot.pin_to_mj(q, np.zeros(robot.NV))
    mujoco.mj_forward(mj_model, mj_data)
    soles = _geom_ids(mj_model, robot.SOLE_GEOMS)
    half_width = mj_model.geom_size[soles, 1]
    np.testing.assert_allclose(half_width, robot.SOLE_HALF_SIZE[1])
    np.testing.assert_allclose(mj_model.geom_size[soles, 0], robot.SOLE_HALF_SIZE[0])
    inner_gap = (mj_data.geom_xpos[soles[0], 1] - half_width[0]) - (mj_data.geom_xpos[soles[1], 1] + half_width[1])
    assert inner_gap == pytest.approx(0.19 - 0.14, abs=1e-9)
    # the distance MuJoCo's collision code sees between the two soles, and nothing touches
    assert mujoco.mj_geomDistance(mj_model, mj_data, soles[0], soles[1], 1.0, None) == pytest.approx(0.05, abs=1e-6)
    assert mj_data.ncon == 0


def _in_the_air(mj_model, joints: dict[str, float]) -> np.ndarray:
    """qpos of the robot 1 m above the floor, upright, with the given joint angles (others 0)."""
    qpos = np.zeros(mj_model.nq)
    qpos[2], qpos[3] = 1.0 + 0.72, 1.0
    for name, value in joints.items():
        qpos[7 + robot.JOINT_NAMES.index(name)] = value
    return qpos


def test_a_foot_driven_into_the_other_touches_it(models):
    """The right hip rolled inward by 0.2 rad swings the right foot ~14 cm to the left, into
    the left foot (5 cm away in plan view at 0): MuJoCo reports contacts between the two legs'
    geoms, their normal forces push the feet apart, and simulating from there (no gravity, no
    torque) the contacts push the feet out of each other."""
    mj_model, mj_data, _, _ = models
    mj_data.qpos[:] = _in_the_air(mj_model, {"RLEG_JOINT1": 0.0})
    mj_data.qvel[:] = 0
    mujoco.mj_forward(mj_model, mj_data)
    assert mj_data.ncon == 0
    mj_data.qpos[:] = _in_the_air(mj_model, {"RLEG_JOINT1": 0.2})
    mujoco.mj_forward(mj_model, mj_data)
    pairs = _leg_contacts(mj_model, mj_data)
    assert ("LLEG_sole", "RLEG_sole") in pairs and ("LLEG_ankle", "RLEG_ankle") in pairs, pairs
    assert len(pairs) == mj_data.ncon  # in the air: the legs' contacts are all there are
    depth = -mj_data.contact.dist[:mj_data.ncon].min()
    assert depth > 0.01
    force = np.zeros(6)
    normal = []
    for i in range(mj_data.ncon):
        mujoco.mj_contactForce(mj_model, mj_data, i, force)
        normal.append(force[0])  # contact frame: x is the normal
    assert min(normal) >= 0.0 and max(normal) > 0.0
    gravity = mj_model.opt.gravity.copy()
    mj_model.opt.gravity[:] = 0.0
    try:
        mj_data.ctrl[:] = 0.0
        for _ in range(200):
            mujoco.mj_step(mj_model, mj_data)
    finally:
        mj_model.opt.gravity[:] = gravity
    assert -mj_data.contact.dist[:mj_data.ncon].min(initial=0.0) < depth / 3
    rolls = {j: mj_data.qpos[7 + robot.JOINT_NAMES.index(j)] for j in ("RLEG_JOINT1", "LLEG_JOINT1")}
    assert rolls["RLEG_JOINT1"] < 0.2 and rolls["LLEG_JOINT1"] > 0.0  # pushed apart


def test_the_legs_own_geoms_and_the_waist_never_collide(models):
    """Knees fully bent (thigh and shank capsules overlap), hips flexed up into the waist box and
    the feet apart: no contact at all; the legs' geoms collide with each other and with the floor
    only through the contype/conaffinity bits the file gives them."""
    mj_model, mj_data, _, _ = models
    joints = {"RLEG_JOINT3": 2.6, "LLEG_JOINT3": 2.6, "RLEG_JOINT2": -2.1, "LLEG_JOINT2": -2.1}
    mj_data.qpos[:] = _in_the_air(mj_model, joints)
    mujoco.mj_forward(mj_model, mj_data)
    assert mj_data.ncon == 0
    thigh, shank = _geom_ids(mj_model, ("RLEG_thigh", "RLEG_shank"))
    assert mujoco.mj_geomDistance(mj_model, mj_data, thigh, shank, 1.0, None) < 0  # they do overlap
    floor = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, robot.FLOOR_GEOM)
    left, right = (_geom_ids(mj_model, leg) for leg in robot.LEG_GEOMS)

    def collide(a, b):  # MuJoCo's filter: contype of one against conaffinity of the other
        return bool(mj_model.geom_contype[a] & mj_model.geom_conaffinity[b]
                    or mj_model.geom_contype[b] & mj_model.geom_conaffinity[a])
    every = [g for g in range(mj_model.ngeom) if g != floor]
    assert all(collide(g, floor) for g in every)
    for a in every:
        for b in every:
            across = (a in left and b in right) or (a in right and b in left)
            assert collide(a, b) == across, (a, b)
