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
