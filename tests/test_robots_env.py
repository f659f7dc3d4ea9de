"""Talos's and G1's legs in the env beside HRP-2's: every robot fact from ``envs.robots``.

- The env, the expert, rendering, the reference checks, domain randomisation and pushes take
  each fact from the env's ``robot`` (sizes from ``robot.nj``, checked on a 10-joint robot made
  here); every registered id passes ``check_env`` on its robot's default walk.
- HRP-2 is unchanged: the expert's actions on the default walk are, to the bit, those recorded
  with the code before robots became data (:data:`HRP2_RECORDED_ACTIONS`).
- Pushes scale with the robot's mass and CoM offsets with its leg length, each recomputed here
  from the MuJoCo model (not from ``Robot``'s methods); other robots' default walks are planned
  once into the cache.
- Slow: for Talos legs and G1 legs, the default walk, a 90° turn in 6 steps and a 0.2 m sideways
  walk are planned, audited from the saved q, v (``planner.audit``, the goals of
  ``tests/test_walk_physics.py``, with the consensus gaps of a converged plan), then walked by
  the expert 20/20 with the env's reset noise and 20/20 with domain randomisation and pushes.

Goals not met are strict xfails with the measured figure (:data:`KNOWN_MISSES`): such a test
fails as soon as the goal is met, so that the entry goes.
"""

from __future__ import annotations

import ast
import base64
import dataclasses
import hashlib
import math
import re
import zlib
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pinocchio as pin
import pytest

import envs
from envs.default_reference import (cached_reference_path, default_reference_path,
                                    load_default_reference, plan_default_walk, standing_reference)
from envs.expert import ExpertGains, InverseDynamicsController
from envs.hrp2_walk import HRP2WalkEnv, observation_layout, observation_slices
from envs.reference_checks import check_reference
from envs.robot import mj_to_pin
from envs.robots import FLOOR_GEOM, G1_LEGS, HRP2_LEGS, ROBOTS, TALOS_LEGS, get_robot
from envs.robustness import DomainRandomization, PushSettings
from planner.errors import PlanningError, ReferenceFileError
from planner.reference import ARRAY_KEYS, WalkingReference
from tests.test_rendering import fake_viewer  # noqa: F401  (a fixture)
from tests.test_walk_physics import sole_clearance

OTHER_ROBOTS = (TALOS_LEGS, G1_LEGS)
WALKS = {
    "default": {},
    "turn90": dict(n_steps=6, turn=15.0),  # 90 degrees in 6 steps
    "lateral0.2": dict(n_steps=4, lateral=0.05),  # 0.2 m to the left in 4 steps
}
"""The walks planned for each other robot: ``robot.gait(**WALKS[name])``."""
CONDITIONS = {
    "reset_noise": {},  # the env's default reset noise (0.01)
    "randomized_push": dict(domain_randomization=True, push=True),  # pushes scaled by mass
}
"""The expert's conditions: 20 episodes each (seeds 0-19), keywords of the env."""
MIN_SOLE_CLEARANCE = 0.01
"""[m] the soles' rectangles at least this far apart in plan view at every knot."""
KNOWN_MISSES: dict[tuple[str, str, str], str] = {
    ("g1_legs", "lateral0.2", "randomized_push"):
        "15/20: seeds 5, 8, 10, 16, 18 fall at 2.8-3.9 s under randomisation and pushes of "
        "29-86 N (20/20 with reset noise alone)",
    ("g1_legs", "default", "randomized_push"):
        "15/20: seeds 0, 6, 9, 12, 15 fall at 2.5-3.1 s under randomisation and pushes of "
        "29-86 N (20/20 with reset noise alone); G1's ankles hold 35 N m",
    ("g1_legs", "turn90", "randomized_push"):
        "10/20: 10 falls at 2.9-6.7 s under randomisation and pushes of 29-86 N (20/20 with reset "
        "noise alone)",
    ("talos_legs", "turn90", "randomized_push"):
        "18/20: seeds 3 and 14 fall (tilt > 0.6 rad at 4.2 s and 5.6 s, after pushes of 118 and "
        "122 N at the top of the 42-126 N range); 20/20 with either randomisation or pushes alone",
}
"""Goals not met, (robot, walk, goal) -> the measured figure. Each is a strict xfail."""
KNOWN_STANDING_MISSES: dict[str, str] = {}


def _goal(key: tuple, met: bool, figure: str = "") -> None:
    """Assert ``met``, or a strict xfail where ``key`` is a known miss."""
    if key in KNOWN_MISSES:
        if met:
            pytest.fail(f"goal {key} is now met ({figure}): remove it from KNOWN_MISSES")
        pytest.xfail(f"{KNOWN_MISSES[key]} (this run: {figure})" if figure else KNOWN_MISSES[key])
    assert met, figure


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    """A cache folder of this module's own (HRP2WALK_CACHE): the other robots' default walks are
    planned into it here, never read from the user's."""
    with pytest.MonkeyPatch.context() as patch:
        folder = tmp_path_factory.mktemp("cache")
        patch.setenv("HRP2WALK_CACHE", str(folder))
        yield folder


# ---------------------------------------------------------------------- a robot of 10 joints
@pytest.fixture(scope="module")
def ten_joints(tmp_path_factory):
    """HRP-2's legs without their ankle-roll joints (welded at 0): a robot of 10 joints, so that
    nothing sized for 12 goes unnoticed (nq 17, nv 16, an observation of 5·10 + 48 = 98)."""
    spec = mujoco.MjSpec.from_file(str(HRP2_LEGS.mjcf_path()))
    dropped = [name for name in HRP2_LEGS.joint_names if name.endswith("JOINT5")]
    for name in dropped:
        spec.delete(spec.joint(name))
    columns = {7 + HRP2_LEGS.joint_names.index(name) for name in dropped}
    key = spec.keys[0]
    key.qpos = [x for i, x in enumerate(key.qpos) if i not in columns]
    path = tmp_path_factory.mktemp("ten_joints") / "hrp2_legs_no_ankle_roll.xml"
    path.write_text(spec.to_xml())
    return dataclasses.replace(
        HRP2_LEGS, name="hrp2_legs_no_ankle_roll", title="HRP-2 legs without ankle roll",
        env_id="HRP2NoAnkleRollWalk-v0", mjcf=str(path),  # (an absolute path: not in envs/assets)
        joint_names=tuple(n for n in HRP2_LEGS.joint_names if n not in dropped))


@pytest.fixture(params=["hrp2_legs", "talos_legs", "g1_legs", "ten_joints"])
def any_robot(request):
    if request.param == "ten_joints":
        return request.getfixturevalue("ten_joints")
    return ROBOTS[request.param]


# ---------------------------------------------------------------------- registration, check_env
def test_every_robot_has_its_registered_id():
    for robot in ROBOTS.values():
        spec = gym.spec(robot.env_id)
        assert spec.entry_point == envs.ENTRY_POINT == "envs.hrp2_walk:HRP2WalkEnv"
        assert spec.max_episode_steps is None
        assert spec.kwargs == ({} if robot == HRP2_LEGS else {"robot": robot.name})
        env = gym.make(robot.env_id, reference=standing_reference(0.2, robot=robot))
        assert env.unwrapped.robot == robot
        env.close()
    assert {"HRP2Walk-v0", "TalosWalk-v0", "G1Walk-v0"} <= set(gym.registry)


@pytest.mark.parametrize("env_id", [robot.env_id for robot in ROBOTS.values()])
def test_check_env_passes_on_every_registered_id(env_id, fake_viewer):
    """``check_env`` on ``gym.make(id).unwrapped`` with the robot's default walk (Talos's and
    G1's planned into the cache here, 5-10 s) in every render mode ("human" through the
    substituted viewer of tests/test_rendering.py)."""
    from tests.test_check_env import _checked
    env = gym.make(env_id)
    robot = env.unwrapped.robot
    assert robot.env_id == env_id
    assert env.unwrapped.reference.equals(load_default_reference(robot))
    _checked(env.unwrapped, allowed=())
    env.close()


# ---------------------------------------------------------------------- every size from the robot
def test_env_takes_every_fact_from_its_robot(any_robot):
    """Spaces sized by ``robot.nj``, its torque limits, fall height, base body, sole sites and the
    expert's model; each observation part, over a few steps, equals the state recomputed with
    Pinocchio and the reference's own arrays."""
    robot = any_robot
    walk = standing_reference(1.0, robot=robot)
    env = HRP2WalkEnv(robot=robot, reference=walk, random_start=False)
    nj = robot.nj
    assert env.action_space.shape == (nj,) and env.observation_space.shape == (5 * nj + 48,)
    assert sum(size for _, size, _, _ in env.obs_layout) == env.observation_space.shape[0]
    assert env.obs_layout == observation_layout(nj) and env.obs_slices == observation_slices(nj)
    np.testing.assert_array_equal(env.tau_max, robot.torque_limits())
    np.testing.assert_array_equal(env.expert.tau_max, robot.torque_limits())
    assert env.expert.model.nv == robot.nv and env.expert.robot == robot
    assert env.min_base_height == robot.min_base_height
    assert HRP2WalkEnv(robot=robot, reference=walk, min_base_height=0.1).min_base_height == 0.1
    names = [mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, env.model.njnt)]
    assert tuple(names) == robot.joint_names and env.model.nu == nj
    model = robot.pinocchio_model()
    data = model.createData()
    rng = np.random.default_rng(0)
    env.reset(seed=3)
    for _ in range(6):
        obs, _, terminated, _, info = env.step(np.clip(env.expert_action() + rng.normal(0, 0.02, nj), -1, 1))
        assert not terminated
        q, v = mj_to_pin(env.data.qpos, env.data.qvel)
        pin.framesForwardKinematics(model, data, q)
        R, p = data.oMi[1].rotation, data.oMi[1].translation  # the free joint: the base
        part = lambda name: obs[env.obs_slices[name]]  # noqa: E731
        assert part("base_height")[0] == pytest.approx(p[2], abs=1e-12)
        np.testing.assert_allclose(part("gravity"), R.T @ [0, 0, -1], atol=1e-9)
        np.testing.assert_allclose(part("base_linear_velocity"), v[:3], atol=1e-9)
        np.testing.assert_allclose(part("base_angular_velocity"), v[3:6], atol=1e-9)
        np.testing.assert_array_equal(part("joint_angles"), q[7:])
        np.testing.assert_array_equal(part("joint_velocities"), v[6:])
        t, T = env.time, walk.duration
        np.testing.assert_allclose(part("phase"), [math.sin(2 * math.pi * t / T), math.cos(2 * math.pi * t / T)])
        assert part("time_left")[0] == pytest.approx(T - t)
        np.testing.assert_array_equal(part("contacts"), walk.at(t).contacts.astype(float))
        k = min(int(round(t / walk.dt)), walk.n_knots)
        preview = part("preview").reshape(3, nj + 9)
        for j in range(3):
            kk = min(k + 1 + j, walk.n_knots)
            np.testing.assert_allclose(preview[j, :nj], walk.q[kk, 7:] - q[7:], atol=1e-12)
            np.testing.assert_allclose(preview[j, nj:nj + 3], R.T @ (walk.com[kk] - p), atol=1e-9)
            for i in range(2):
                np.testing.assert_allclose(preview[j, nj + 3 + 3 * i:nj + 6 + 3 * i],
                                           R.T @ (walk.sole_positions[kk, i] - p), atol=1e-9)
        # the sole sites and the base body are the robot's, by name
        for i, frame in enumerate(robot.sole_frames):
            site = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_SITE, frame)
            np.testing.assert_array_equal(info["soles"][i], env.data.site_xpos[site])
        np.testing.assert_array_equal(info["base_position"], env.data.xpos[
            mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)])
    env.close()


def _expert_falls(env: HRP2WalkEnv, episodes: int) -> list[tuple[int, float]]:
    """(seed, time [s]) of each fall of the env's expert over reset seeds 0 .. ``episodes`` - 1."""
    fell = []
    for seed in range(episodes):
        env.reset(seed=seed)
        while True:
            _, _, terminated, truncated, info = env.step(env.expert_action())
            if terminated or truncated:
                break
        if terminated:
            fell.append((seed, round(info["time"], 2)))
    env.close()
    return fell


def test_the_expert_holds_each_robot_standing(any_robot):
    """1 s of half-sitting (a standing reference) with the env's reset noise, seeds 0-4."""
    robot = any_robot
    fell = _expert_falls(HRP2WalkEnv(robot=robot, reference=standing_reference(1.0, robot=robot)), 5)
    if robot.name in KNOWN_STANDING_MISSES:
        if not fell:
            pytest.fail(f"{robot.name} now stands: remove it from KNOWN_STANDING_MISSES")
        pytest.xfail(KNOWN_STANDING_MISSES[robot.name])
    assert fell == []


def test_a_fall_is_a_non_sole_geom_of_the_robot_on_the_floor(any_robot):
    """The robot standing (one step of the expert): no fall, the floor touched by its soles and
    nothing else. Lowered until its base is 2 cm above the fall height (its legs through the
    floor), it has fallen."""
    robot = any_robot
    env = HRP2WalkEnv(robot=robot, reference=standing_reference(0.5, robot=robot), reset_noise_scale=0.0)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(env.expert_action())
    assert info["fell"] is False and not terminated
    geoms = {mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_GEOM, int(g))
             for pair in env.data.contact.geom[:env.data.ncon] for g in pair}
    assert geoms - {FLOOR_GEOM} <= set(robot.sole_geoms) and geoms
    env.data.qpos[2] = 0.02 + robot.min_base_height  # above the fall height, legs in the floor
    mujoco.mj_forward(env.model, env.data)
    _, _, info = env._observe()
    assert info["fell"] is True


def test_reference_for_another_robot_is_refused(ten_joints):
    """A walk records its robot: another robot's env refuses it (in memory or as a file), and
    the column counts are checked against the robot's sizes."""
    hrp2_walk = standing_reference(0.2)
    with pytest.raises(ReferenceFileError, match="another robot|SHA-256"):
        HRP2WalkEnv(robot="talos_legs", reference=hrp2_walk)
    with pytest.raises(ReferenceFileError, match="another robot|SHA-256"):
        HRP2WalkEnv(robot="hrp2_legs", reference=standing_reference(0.2, robot="g1_legs"))
    with pytest.raises(ReferenceFileError, match=r"nq = 17, nv = 16, 10 actuated joints"):
        check_reference(hrp2_walk, robot=ten_joints)
    check_reference(standing_reference(0.2, robot=ten_joints), robot=ten_joints)


# ---------------------------------------------------------------------- robustness scaled
def _mass(model: mujoco.MjModel) -> float:
    return float(model.body_mass.sum())


def _leg_length(model: mujoco.MjModel, robot) -> float:
    """Hip-to-sole distance [m] of the straight right leg, by MuJoCo at qpos0 (every joint at 0):
    the right sole's first joint's anchor to the sole site."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, robot.sole_frames[1])
    body, first = model.site_bodyid[site], None
    while body > 0:  # up the tree to the base: the last joint met is the hip's
        if model.body_jntnum[body] and model.jnt_type[model.body_jntadr[body]] != mujoco.mjtJoint.mjJNT_FREE:
            first = model.body_jntadr[body]
        body = model.body_parentid[body]
    return float(np.linalg.norm(data.xanchor[first] - data.site_xpos[site]))


@pytest.fixture(scope="module")
def hrp2_model():
    return HRP2WalkEnv(reference=standing_reference(0.2)).model


@pytest.mark.parametrize("robot", list(ROBOTS.values()), ids=list(ROBOTS))
def test_push_forces_scale_with_the_robots_mass(robot, hrp2_model):
    """The default push range is HRP-2's 50-150 N times the robot's mass over HRP-2's (masses
    summed over the MuJoCo models' bodies); the pushes drawn lie in it; explicit forces are
    kept."""
    walk = standing_reference(2.0, robot=robot)
    env = HRP2WalkEnv(robot=robot, reference=walk, push=dict(interval=(0.1, 0.2)))
    ratio = _mass(env.model) / _mass(hrp2_model)
    np.testing.assert_allclose(env.push_settings.force, (50.0 * ratio, 150.0 * ratio), rtol=1e-12)
    if robot == HRP2_LEGS:
        assert env.push_settings.force == (50.0, 150.0)  # exactly: HRP-2's behaviour unchanged
    env.reset(seed=0)
    magnitudes = set()
    for _ in range(100):
        _, _, terminated, truncated, info = env.step(env.expert_action())
        magnitudes.add(round(float(np.linalg.norm(info["push_force"])), 9))
        if terminated or truncated:
            env.reset()
    drawn = sorted(magnitudes - {0.0})
    assert len(drawn) >= 5
    lo, hi = env.push_settings.force
    assert lo <= drawn[0] and drawn[-1] <= hi
    explicit = HRP2WalkEnv(robot=robot, reference=walk, push=PushSettings(force=(10.0, 20.0)))
    assert explicit.push_settings.force == (10.0, 20.0)
    assert PushSettings().for_robot(robot).force == env.push_settings.force


@pytest.mark.parametrize("robot", list(ROBOTS.values()), ids=list(ROBOTS))
def test_com_offsets_scale_with_the_robots_leg_length(robot, hrp2_model):
    """Domain randomisation's default CoM offset bound is HRP-2's 5 mm times the robot's leg
    length over HRP-2's (measured in MuJoCo); the offsets drawn respect it; an explicit bound
    and the relative ranges are kept."""
    walk = standing_reference(0.2, robot=robot)
    env = HRP2WalkEnv(robot=robot, reference=walk, domain_randomization=True)
    ratio = _leg_length(env.model, robot) / _leg_length(hrp2_model, HRP2_LEGS)
    assert env.domain_randomization.com_offset == pytest.approx(0.005 * ratio, rel=1e-9)
    if robot == HRP2_LEGS:
        assert env.domain_randomization.com_offset == 0.005
    defaults = DomainRandomization()
    for name in ("floor_friction", "mass_scale", "actuator_strength"):
        assert getattr(env.domain_randomization, name) == getattr(defaults, name)
    _, info = env.reset(seed=0)
    assert 0.5 * env.domain_randomization.com_offset < np.abs(info["com_offset_m"]).max() <= (
        env.domain_randomization.com_offset)
    explicit = HRP2WalkEnv(robot=robot, reference=walk, domain_randomization=dict(com_offset=0.002))
    assert explicit.domain_randomization.com_offset == 0.002


def test_expert_gains_in_force_units_follow_the_robot(hrp2_model):
    """The wrench weight scales with (m_HRP-2 / m)², the torque weight with (m_HRP-2 l_HRP-2 /
    (m l))² (masses and leg lengths from the MuJoCo models); the rest, and HRP-2's, unchanged."""
    base = ExpertGains()
    assert ExpertGains().for_robot(HRP2_LEGS) == base
    for robot in OTHER_ROBOTS:
        env = HRP2WalkEnv(robot=robot, reference=standing_reference(0.2, robot=robot))
        mass = _mass(hrp2_model) / _mass(env.model)
        size = mass * _leg_length(hrp2_model, HRP2_LEGS) / _leg_length(env.model, robot)
        gains = env.expert.gains
        assert gains.w_wrench == pytest.approx(base.w_wrench * mass ** 2, rel=1e-9)
        assert gains.w_torque == pytest.approx(base.w_torque * size ** 2, rel=1e-9)
        assert dataclasses.replace(gains, w_wrench=base.w_wrench, w_torque=base.w_torque) == base
        given = ExpertGains(w_torque=1e-3)
        assert InverseDynamicsController(env.reference, gains=given, robot=robot).gains is given


# ---------------------------------------------------------------------- meshes and frames
def test_visual_meshes_change_nothing_but_the_picture():
    """G1 with its visual meshes (render_mode set) and without: the same bodies and masses, and
    the same motion to the bit under the same actions."""
    walk = standing_reference(0.4, robot="g1_legs")
    drawn = HRP2WalkEnv(robot="g1_legs", reference=walk, render_mode="rgb_array")
    plain = HRP2WalkEnv(robot="g1_legs", reference=walk)
    assert drawn.model.nmesh > 0 and plain.model.nmesh == 0
    np.testing.assert_array_equal(drawn.model.body_mass, plain.model.body_mass)
    np.testing.assert_array_equal(drawn.model.body_inertia, plain.model.body_inertia)
    drawn.reset(seed=1)
    plain.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(10):
        action = np.clip(plain.expert_action() + rng.normal(0, 0.05, 12), -1, 1)
        obs_d = drawn.step(action)[0]
        obs_p = plain.step(action)[0]
        np.testing.assert_array_equal(obs_d, obs_p)
    drawn.close()


@pytest.mark.parametrize("robot", list(ROBOTS.values()), ids=list(ROBOTS))
def test_each_robot_renders_framed_with_its_meshes(robot, hrp2_model):
    """One rgb_array frame per robot: not blank (the robot's geoms and the floor in view), the
    camera at 2.2 m times the robot's leg length over HRP-2's (exactly 2.2 m for HRP-2), the
    robot filling at least 40 % of the frame height without being cut."""
    from tests.test_rendering import _robot_rows
    env = HRP2WalkEnv(robot=robot, reference=standing_reference(0.2, robot=robot),
                      render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.std() > 10.0
    if robot.mesh_dir is not None:
        assert env.model.nmesh > 0
    ratio = _leg_length(env.model, robot) / _leg_length(hrp2_model, HRP2_LEGS)
    assert env._camera.distance == pytest.approx(2.2 * ratio, rel=1e-9)
    if robot == HRP2_LEGS:
        assert env._camera.distance == 2.2
    top, bottom = _robot_rows(env)
    assert (bottom - top + 1) / 240 >= 0.4 and top > 0 and bottom < 239
    floor = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    assert env.model.geom_group[floor] == 0  # drawn by default
    env.close()


# ---------------------------------------------------------------------- the default walks
def test_each_robots_default_walk_is_planned_once_into_the_cache(tmp_path, monkeypatch):
    """HRP-2's default walk is the shipped file (never planned); another robot's is planned into
    the cache at first use, then read from it; planned again when the cached file is for another
    version of the model or is damaged. (The planner stubbed here by a standing walk of the
    robot; tests below re-plan for real.)"""
    import envs.default_reference as default_reference
    monkeypatch.setenv("HRP2WALK_CACHE", str(tmp_path))
    planned = []

    def plan(robot):
        planned.append(get_robot(robot).name)
        reference = standing_reference(0.2, robot=robot)
        reference.meta.update(default_reference.expected_plan_meta(robot))  # as a real plan's
        return reference

    monkeypatch.setattr(default_reference, "plan_default_walk", plan)
    assert default_reference_path() == default_reference.DEFAULT_REFERENCE
    assert default_reference_path("hrp2_legs") == default_reference.DEFAULT_REFERENCE
    path = tmp_path / "references" / "talos_legs_default_walk.npz"
    assert cached_reference_path(TALOS_LEGS) == path and not path.exists()
    assert default_reference_path("talos_legs") == path and planned == ["talos_legs"]
    assert HRP2WalkEnv(robot="talos_legs").reference.meta["source"] == "standing_reference"
    assert planned == ["talos_legs"]  # the env read the cached file
    stale = WalkingReference.load(path)
    stale.meta["robot"]["sha256"] = "0" * 64
    stale.save(path)
    load_default_reference("talos_legs")
    assert planned == ["talos_legs"] * 2
    WalkingReference.load(path, **TALOS_LEGS.identity())  # re-planned for the model as it is
    path.write_bytes(path.read_bytes()[:100])
    load_default_reference("talos_legs")
    assert planned == ["talos_legs"] * 3 and sorted(p.name for p in path.parent.iterdir()) == [path.name]
    other_settings = WalkingReference.load(path)  # planned with other settings: planned again
    other_settings.meta["settings"]["admm"]["max_iterations"] += 1
    other_settings.save(path)
    load_default_reference("talos_legs")
    assert planned == ["talos_legs"] * 4
    assert planned.count("hrp2_legs") == 0


@pytest.mark.slow
@pytest.mark.parametrize("robot", OTHER_ROBOTS, ids=[r.name for r in OTHER_ROBOTS])
def test_the_cached_default_walk_is_the_robots_plan(robot):
    """The default walk in the cache (planned at its first use) equals a new plan of the robot's
    default gait: planning is deterministic (on one machine, to the bit)."""
    cached = load_default_reference(robot)
    fresh = plan_default_walk(robot)
    for key in ARRAY_KEYS:
        np.testing.assert_array_equal(getattr(fresh, key), getattr(cached, key), err_msg=key)
    assert cached.meta["robot"]["name"] == robot.name
    assert cached.meta["gait"] == robot.gait().to_dict()
    assert cached.meta["robot"]["model_fingerprint"] == robot.identity()["model_fingerprint"]


# ---------------------------------------------------------------------- HRP-2 unchanged
HRP2_RECORDED_ACTIONS = (
    "eNoNk3k8lVkDgOnmI2RJQqhBSkJkve85562LGDJRzZ2+RJulZSYzRjTVyC7USDQuoVKWiogk97znvLRZYoZqylYRV1lG"
    "jKL6Ynz9//yeP57f7xlfvZrrc03lHrQGwbVWr6hF0nVGSzgL0RgDXIW+ZHXYduK58T6VJdzlFgV4o1Dv7xhamIOVzhMY"
    "ufAOTdkTAwWvpmDAw5PMGut8Ti+6iKxIy6IR1VfgpSgbNDss4s6IpIB6GsLs/DG6ctyRHEy2RhW7YsHo99OcLFBMdvzW"
    "RGf4aDJ27DhaO6PNaS46A45OK0HNC6OUkZdxiR4N8LjhYfBXmgK5UudMtvg2U/8DIgJyViMzp0Fs8i4HbNJRg459g3R7"
    "SjxnWHQD/lx0CNjkv+GmD7kSNdMm+q5KmTS8NkZtZ+pw2HgxCBvRhA9lMup4T5vrnsiC/oY/gvKwVq6k34XMq2qg6wub"
    "uE1Bi9D+jgL8PqEG/PaVFnSJeEXl767Camnx0GxLAPjdg3JufSzRH66n6FMM571BFYXESjCT0AKS5DShWsxLWlYZxKxP"
    "PABLj4pBbsFVLqLHnpyR1tMsfTnu29tzUTaQ4NTHMqB9VQUO9HTTVd2KINb/v/DvcHfw6JcMrjDAnJzRbqClKeXSbd5y"
    "yLoqD8evk4NJvnOh2KWTKhe6gfzjXtC41gn043CuptqQGN5poOhaMlMj+Ax3+BZjt0fqcMT3A/gl8hmNKjsGgNp6WKe7"
    "EiABy4WLNMiNvEZqFaELFiR/gLONldg3wAhaGPcD3SNPqNrJsyDyughu8NEFNtumseagPPEraaLTXvtAr2wSkh21OGiX"
    "PdRimoFwZRvtvVkMXsU5wz/k/wMKjTfj+w9l3Njnh3SjQg6w1Z2C1ektuGGrF6TiMlAY30Kf/HgbbOhxh6bK/YzxjID5"
    "tesuF1vRQtXJHWDm9BEGlHXiCzp7oXtOCvA/0UjHB+8Bf63NMPj+TeYKUgD7/fK42LmtVCdtCKzbPg1XlQ/g2v1xMEkD"
    "gG/t7tMfxH986bgbaqocZgaMfwWn5+zl9ng9pvamytDeSx7d9BjDGsWZkONOM3+m19K4zidgV3gEXCzrElrlPgDSSUVO"
    "oNhO1ZYbw+g4BeSvOokNjpZB9a0SXJGP6Qe2HdyuT4L73h6RDp9Sgw1PH0jzOl/QLjcWLn2hjFLbJnFkYAu8vD2Om3G8"
    "RU9EPQOlzdlwzP4Urp5whddP9TDfxL6hqq67oLefJvreaxwfGv8Htvt84EIay+gB/Vag/rkMXrFR4fR74uH3N9OAb/l7"
    "KpNLgH6Duoi53I+XaGuge5tF5Oq/hTRgHwFeyU2wdNsejvergNcWKkC2Yw5/4c55mLDMCP0M72Ill1VoYmMy2S/MokVn"
    "M8FpnxGom1nArZMbhQXMNjgoP5/fFsbDe/+aIXP9GIycPJDkYg1R+RRNqzuMQPdWVSSx6+Vcco2Qj34B7P9bh29iB6Bi"
    "tRUK/MqD6bgWjNrC35O9NbbU8PdOfG7KEqW1ziFaV4LR1rxXsNHEmI+pV0KhQ6vRyS0HwDcGtsgiaTmt6NpB/Bc6ENvB"
    "5zBs+xoSEtmJjrAK6PQ6cz5I2RDZfTiHrPMPAsnrNcA9sIWTzF6CDk93MnqsiJjsjYcj5g2o650dVLkI+eA53qg4MQtZ"
    "v/QAOy8Iya0pe5KuKoa9W+eDh2f1OF29y1xurAK7vrAVjhS78oEai1HswQpkHzIIFtgkkU3wHKmS94BvTIKA++cs3Lcx"
    "m1x+q82+n1JBqYlf82+AOlprFoLCgtRhxrOLZIXmM1IbaglzT3uB6ieZ0q4TJUR3yITNWGeF/Erc+AlPgA5beKH0FG1Y"
    "hG8S6K1I4ybmwTmmA0zBHjlmWdJFsnPYkk1v9Eb/KxXx/Z5HkLvECuU1/QNeK3SSm8X6dFrvJdjOKzot0nJiknZFEaVb"
    "TqzPuWBULUT8RLME1fs4oNBbdWBfyDBROrWEWvp0gpMapnj5xBLm4cxuYhmM2Of5u9HfuiyfQLLR3kpHJAg9D+QFo+Sw"
    "uT7VN+8FLQWbcTY/KkzsFZM9pYjt9diCSu+v5YMqzyK9dlvkkBYN7JYOkaAibaonfg18PH2wVVGm0C1zAzHOBayqiTOS"
    "Ta3jD5xLRQbZlijmozPQvNRHPBzVKTgyBAKDEV7WoSB8jCExEzuxVcrWyDJDxNs4JKMCf1N0d8E0oyHuJjHrlWjo2yGQ"
    "a70cC46n3T5XtIJUxduxnrmGKL5exEfIJ6CAd/pI76Mbc0j9L/KTijz1SRkECebq+PHXOlIFq/lELsuaXWapgjY3fPHP"
    "xKBhgwWoNnkOVnb4g0wfekd8F70GV0XvpAWX4qUS9JIbemLBPlOfgPF1Iv6QIBrpxCqh0oVvsd9kPdk7KyNrYD/wVmqW"
    "bvqmSnqj6zwXsnslWz78J/yuRcRnPolEs/6z8Okqb+5H/ztkQKGdtKX0gozQAulSi27pzIG13H3xcnY4/Dq8MCniP+tG"
    "Iifzcdi5NYOT/4kQlT+byOJfX4I1g8ekU88/Scv7UvFPNSbshG0qDADOvDA/EqXqyKDPZcqFmdUQ80xKfol4AXIdLaQP"
    "opXwvOfajDjJiFVDAXD0rDOfuj7qyyvdUOW7AU4YXUV2ZFcS1PwCjArKa9KyNXDUTgEYr13Kst7WMHLSmW+bjEY9i9vh"
    "o2tzSU1oBUnVukpqK3tAescPDomR2vho/0aQ+t8lbNPPc+EObxe+ry4W4epncMJzIen5VEYWuOaTSvd+cFDW7BQYrINH"
    "jsSCk16GLNdWB2wyXfjimXjkf6ILxmoakVrd6+RwSA7RjBsEtq0bhd1Ri7BhwBkgzTJgVa4mA0mdC3+8+ASSnOiD/0jM"
    "ybFHJWSkQ0KChWPg6dHzwh8GFuDE9+lgFhqwkoavgWmTC7+CS0Howls4mGFNSleWELnGTPJW7wNAS9uFAZdUsYBNBHZf"
    "+H0fjcHnMheed0hFdwr/hcJXa8gysxIy/3AWWXpjFvi+V2TkbglwWaIYBOcYsIHxRuBjuAv/SC8dxdnMQ36nbEj/4xJS"
    "qppH/rKdC1f+bsIYWI1Li/zlQeYuQ9bY1RlML3fhdwdlotcNC9H/AT9EdRE="
)
"""The expert's actions (float32, 50 steps × 12 joints, zlib then base64) on HRP-2's default walk,
``HRP2WalkEnv()`` reset with seed 0, each step taking the expert's action: recorded with the code
before the env, the expert and their kernels took their robot facts from ``envs.robots``. The
expert's arithmetic on HRP-2 must not have changed by a bit (recorded with this repository's
pinned numpy, SciPy, MuJoCo, Pinocchio and proxsuite on x86-64; another BLAS build may round
differently)."""
HRP2_RECORDED_OBSERVATIONS_SHA256 = "771d27ba85552129826e2ea8b1c47498a092abfe3c8c72778353a94c17aa54f9"
"""SHA-256 of the 51 observations (reset's, then each step's; float64, little-endian) of the same
recorded rollout."""
HRP2_RECORDED_REWARDS_SHA256 = "274d3a1a2cb83fd86ec1d8c39492ca777431ca874d9618120d01ebe048bbac88"
"""SHA-256 of its 50 rewards (float64, little-endian)."""


def test_hrp2_expert_actions_are_the_recorded_ones_to_the_bit():
    recorded = np.frombuffer(zlib.decompress(base64.b64decode("".join(HRP2_RECORDED_ACTIONS))),
                             dtype="<f4").reshape(50, 12)
    env = HRP2WalkEnv()
    observations, actions, rewards = [env.reset(seed=0)[0]], [], []
    for _ in range(50):
        actions.append(env.expert_action())
        obs, reward, *_ = env.step(actions[-1])
        observations.append(obs)
        rewards.append(reward)
    actions = np.array(actions)
    assert actions.dtype == np.float32
    worst = float(np.abs(actions - recorded).max())
    assert np.array_equal(actions, recorded), f"differs by up to {worst:.3g}"
    digest = lambda values: hashlib.sha256(np.asarray(values, dtype="<f8").tobytes()).hexdigest()  # noqa: E731
    assert digest(observations) == HRP2_RECORDED_OBSERVATIONS_SHA256
    assert digest(rewards) == HRP2_RECORDED_REWARDS_SHA256


# ---------------------------------------------------------------------- no robot facts in code
ROBOT_AGNOSTIC_MODULES = ("hrp2_walk", "expert", "_expert_kernels", "_observation_kernel",
                          "rendering", "reference_checks", "robustness", "rollout", "wrappers",
                          "default_reference")
CONVERSIONS = {"mj_to_pin", "pin_to_mj"}
"""What these modules may take from ``envs.robot`` (the state conversions, valid for any robot)."""


@pytest.mark.parametrize("module", ROBOT_AGNOSTIC_MODULES)
def test_modules_take_no_robot_fact_from_the_default_robots_names(module):
    """Only the conversions come from ``envs.robot`` (whose other names are HRP-2's facts), and no
    HRP-2 joint or geom name is written in the code; robot facts come from a ``Robot``."""
    path = Path(envs.__file__).parent / f"{module}.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module == "envs.robot":
            assert {alias.name for alias in node.names} <= CONVERSIONS, (module, ast.dump(node))
        if isinstance(node, ast.Import):
            assert "envs.robot" not in {alias.name for alias in node.names}, module
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            assert not re.search(r"[LR]LEG_|hrp2_legs\.xml", node.value), (module, node.value)


def test_env_docstring_robot_table_matches_the_robots():
    """The env docstring's table of robots (mass, fall height, default pushes) is the robots'."""
    rows = re.findall(r"\| ``(\w+-v0)``\s*\| ``\"(\w+)\"``\s*\| (\d+)\s*\| ([\d.]+) kg\s*\| "
                      r"([\d.]+) m\s*\| (\d+)-(\d+) N", HRP2WalkEnv.__doc__)
    assert [row[0] for row in rows] == [robot.env_id for robot in ROBOTS.values()]
    for env_id, name, nj, mass, fall, lo, hi in rows:
        robot = get_robot(name)
        assert robot.env_id == env_id and int(nj) == robot.nj
        assert float(mass) == round(robot.mass(), 1) and float(fall) == robot.min_base_height
        force = PushSettings().for_robot(robot).force
        assert (int(lo), int(hi)) == (round(force[0]), round(force[1]))


# ---------------------------------------------------------------------- slow: plans, audits, walks
_REFERENCES: dict[tuple[str, str], WalkingReference | str] = {}
"""This session's plans, (robot, walk) -> the reference or the planner's error message."""


def _plan(key: tuple[str, str]) -> WalkingReference | str:
    """The ADMM plan of walk ``key[1]`` for robot ``key[0]`` with the robot's settings (the
    default walk: the env's own, planned into the cache at its first use), or the message of the
    planner's ``PlanningError``. A top-level function: spawned workers run it."""
    from planner.admm import plan_walk
    name, walk = key
    robot = get_robot(name)
    try:
        if walk == "default":
            return load_default_reference(robot)
        return plan_walk(**robot.planner_arguments(), gait=robot.gait(**WALKS[walk]), method="admm",
                         settings=robot.planner_settings()).reference
    except PlanningError as exc:
        return str(exc)


def _planned(keys, workers: int = 2) -> list[WalkingReference | str]:
    """The plans of ``keys`` (cached for the session), those missing planned ``workers`` at a
    time in spawned processes (which inherit this module's cache folder)."""
    missing = [key for key in dict.fromkeys(keys) if key not in _REFERENCES]
    if len(missing) > 1 and workers > 1:
        from demos.generate import worker_pool
        with worker_pool(min(workers, len(missing))) as pool:
            _REFERENCES.update(zip(missing, pool.map(_plan, missing)))
    else:
        _REFERENCES.update((key, _plan(key)) for key in missing)
    return [_REFERENCES[key] for key in keys]


PLANNED = [(robot.name, walk) for robot in OTHER_ROBOTS for walk in WALKS]


@pytest.fixture(scope="module", params=PLANNED, ids=[f"{r}-{w}" for r, w in PLANNED])
def planned(request):
    """(robot, walk name, reference, audit) of one planned walk; a walk the planner fails on is
    a strict xfail where it is a known miss (the tests of that walk then xfail with it)."""
    from planner.audit import audit
    _planned(PLANNED)  # all of them, two at a time, on the first walk's setup
    name, walk = request.param
    robot = get_robot(name)
    reference = _REFERENCES[request.param]
    failed = isinstance(reference, str)
    _goal((name, walk, "plan"), not failed, "planned" if not failed else reference)
    report = audit(robot.pinocchio_model(), reference, robot.sole_frames, robot.knee_joints,
                   sole_half_size=robot.sole_half_size)
    return robot, walk, reference, report


PHYSICS_GOALS = {
    # name: (the measured figure from (robot, reference, audit), the bound it must keep, unit)
    "knees_bent": (lambda r, ref, a: a.min_knee_flexion, ">=", 0.3, "rad"),
    "com_height_steady": (lambda r, ref, a: a.com_height_peak_to_peak, "<", 0.03, "m"),
    "stance_soles_still": (lambda r, ref, a: a.stance_sole_drift, "<", 5e-4, "m"),
    "soft_touchdowns": (lambda r, ref, a: a.touchdown_speed, "<", 0.15, "m/s"),
    "ends_at_rest": (lambda r, ref, a: a.final_rest, "<", 1e-2, ""),
    "soles_apart": (lambda r, ref, a: sole_clearance(r, ref), ">=", MIN_SOLE_CLEARANCE, "m"),
    "joint_ranges": (lambda r, ref, a: a.joint_range_margin, ">", 0.0, "rad"),
    "torque_limits": (lambda r, ref, a: a.torque_limit_margin, ">", 0.0, "N m"),
    # the consensus of a converged plan, recomputed from the saved trajectory (the audit) and,
    # for the wrenches, from the two models' saved wrenches
    "com_gap": (lambda r, ref, a: a.com_gap, "<", 1e-4, "m"),
    "angular_momentum_gap": (lambda r, ref, a: a.angular_momentum_gap, "<", 0.005, "of its peak"),
    "wrench_gap": (lambda r, ref, a: float(np.abs(np.asarray(ref.centroidal_wrenches)
                                                  - np.asarray(ref.wrenches)).max()), "<", 0.1, "N"),
}
"""The goals of tests/test_walk_physics.py (knees, CoM height, stance drift, touch-downs, rest,
1 cm between the soles, the robot's joint and torque limits) and a converged plan's consensus
gaps (CoM 0.1 mm, angular momentum 0.5 % of its peak, wrenches 0.1 N)."""


@pytest.mark.slow
@pytest.mark.parametrize("goal", list(PHYSICS_GOALS))
def test_planned_walk_meets_the_physics_goals(planned, goal):
    robot, walk, reference, report = planned
    measure, relation, bound, unit = PHYSICS_GOALS[goal]
    value = float(measure(robot, reference, report))
    met = {">=": value >= bound, ">": value > bound, "<": value < bound}[relation]
    _goal((robot.name, walk, goal), met, f"{robot.name} {walk} {goal}: {value:.4g} {unit}, "
                                         f"needs {relation} {bound:g}")


@pytest.mark.slow
def test_planned_walk_stops_with_a_reason(planned):
    """Converged or at the iteration cap, the primal residual down by 100 at least."""
    robot, walk, reference, _ = planned
    assert reference.meta["stop_reason"].startswith(("converged", "iteration limit"))
    primal = [record["primal"] for record in reference.meta["iterations"]]
    assert primal[-1] < 1e-2 * primal[0]


@pytest.mark.slow
@pytest.mark.parametrize("condition", list(CONDITIONS))
def test_expert_walks_twenty_episodes(planned, condition):
    """Seeds 0-19 with the env's reset noise, or with domain randomisation and pushes (both at
    their defaults, scaled to the robot): every episode reaches the walk's end."""
    robot, walk, reference, _ = planned
    fell = _expert_falls(HRP2WalkEnv(robot=robot, reference=reference, **CONDITIONS[condition]), 20)
    _goal((robot.name, walk, condition), fell == [],
          f"{robot.name} {walk} {condition}: {20 - len(fell)}/20, falls (seed, time [s]) {fell}")
