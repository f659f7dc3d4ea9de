"""A biped as data: :class:`Robot` holds everything the planner, the env, the expert and the
datasets need to know of one robot, and loads its one MJCF file for MuJoCo and Pinocchio.

Conventions shared by every robot (checked per robot by ``tests/test_robot_models.py``):

- the MJCF has a free joint on ``base_body``, then the leg joints, and nothing else movable;
  ``joint_names`` lists those joints in the file's order, which is the order of the action
  and of every joint vector;
- the soles are sites ``sole_frames`` = (left, right): the centre of the sole's bottom face,
  z up (Pinocchio reads each site as a frame); ``sole_geoms`` are their boxes, of half size
  ``sole_half_size``;
- collision bits as ``envs/assets/hrp2_legs.xml``'s header gives them: every robot geom with
  the floor, one leg's geoms with the other leg's (``leg_geoms``), nothing else;
- a keyframe ``keyframe`` (half-sitting) that stands both soles flat on z = 0;
- joint torque limits as the joints' ``actuatorfrcrange``.

Units SI; frames x forward, y left, z up.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from planner.admm import PlannerSettings

ASSETS = Path(__file__).resolve().parents[1] / "assets"
FLOOR_GEOM = "floor"

__all__ = ["Robot", "ASSETS", "FLOOR_GEOM", "cache_dir"]


def cache_dir() -> Path:
    """Where models generated at run time are kept: ``$HRP2WALK_CACHE``, else
    ``$XDG_CACHE_HOME/hrp2-consensus-walk``, else ``~/.cache/hrp2-consensus-walk``."""
    if os.environ.get("HRP2WALK_CACHE"):
        return Path(os.environ["HRP2WALK_CACHE"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "hrp2-consensus-walk"


@dataclass(frozen=True)
class Robot:
    """One biped: its model file, names, sizes, gait defaults and controller gains.

    ``recipe`` names the :mod:`envs.robots.from_urdf` recipe of a robot whose MJCF is
    generated from example-robot-data at first use, into :func:`cache_dir` (its source's licence
    does not allow redistributing a derived file); otherwise ``mjcf`` is a file of
    ``envs/assets``. ``mesh_dir``: example-robot-data's folder of the visual meshes the MJCF
    names (set as MuJoCo's ``meshdir`` at load time; None: the file has no meshes).
    """

    name: str
    """identifier: the ``--robot`` of the scripts, recorded in references and datasets."""
    title: str
    """for people: figure titles, docs."""
    env_id: str
    """the Gymnasium id registered for this robot."""
    mjcf: str
    """file name of the MJCF in ``envs/assets`` (or in the cache, for a generated one)."""
    base_body: str
    joint_names: tuple[str, ...]
    knee_joints: tuple[str, str]
    """(left, right) knee joints: their angle is the knee's flexion (positive bent)."""
    sole_frames: tuple[str, str]
    sole_geoms: tuple[str, str]
    leg_geoms: tuple[tuple[str, ...], tuple[str, ...]]
    sole_half_size: tuple[float, float]
    """[m] half length and half width of the rectangular sole."""
    step_width: float
    """[m] the gait's default lateral distance between the soles' centres."""
    min_base_height: float
    """[m] the env's fall test: the base below this height."""
    keyframe: str = "half_sitting"
    recipe: str | None = None
    mesh_dir: str | None = None
    source: str = ""
    licence: str = ""
    gait_overrides: dict = field(default_factory=dict, hash=False, compare=False)
    """:class:`planner.gait.GaitParameters` fields that differ from the defaults for this robot."""
    planner_overrides: dict = field(default_factory=dict, hash=False, compare=False)
    """:class:`planner.admm.PlannerSettings` values this robot needs, by part: ``{"admm": {...},
    "centroidal": {...}, "wholebody": {...}}``, each a dict of that part's fields
    (:class:`~planner.admm.ADMMSettings`, :class:`~planner.centroidal.CentroidalSettings`,
    :class:`~planner.wholebody.WholeBodySettings`) that differ from the defaults, which are
    tuned for HRP-2; the instance says why each value is there. Applied by
    :meth:`planner_settings`."""

    # ------------------------------------------------------------------ files
    def mjcf_path(self) -> Path:
        """The MJCF file (generated into the cache first, for a robot with a ``recipe``)."""
        if self.recipe is None:
            return ASSETS / self.mjcf
        return _generated(self.recipe)

    def sha256(self) -> str:
        """SHA-256 of the MJCF file: references record it to detect a changed model."""
        return _sha256(str(self.mjcf_path()))

    def identity(self) -> dict[str, str]:
        """Keywords of ``WalkingReference.load`` / ``check_robot`` for this robot: the file's
        SHA-256 and the fingerprint of its Pinocchio model."""
        from planner.model_identity import model_fingerprint
        return {"robot_sha256": self.sha256(),
                "model_fingerprint": _fingerprint(str(self.mjcf_path()), model_fingerprint)}

    # ------------------------------------------------------------------ models
    def pinocchio_model(self) -> pin.Model:
        """The robot as a Pinocchio model with a free-flyer base (a fresh one each call)."""
        return pin.buildModelFromMJCF(str(self.mjcf_path()))

    def mujoco_spec(self, meshes: bool = True) -> mujoco.MjSpec:
        """The MJCF as an ``MjSpec``; ``meshes``: the visual meshes from the installed
        example-robot-data, else none (they carry no mass: the same dynamics, faster to build)."""
        spec = mujoco.MjSpec.from_file(str(self.mjcf_path()))
        if self.mesh_dir is not None:
            if meshes:
                spec.meshdir = str(_mesh_root(self.mesh_dir))
            else:
                for geom in [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH]:
                    spec.delete(geom)
                for mesh in list(spec.meshes):
                    spec.delete(mesh)
        return spec

    def raw_mujoco_model(self) -> mujoco.MjModel:
        """The file compiled alone (no floor, no actuators, no meshes), cached."""
        return _raw_model(self)

    def torque_limits(self) -> np.ndarray:
        """(nj,) joint torque limits [N m] in ``joint_names`` order (the file's actuatorfrcrange)."""
        model = self.raw_mujoco_model()
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        return model.jnt_actfrcrange[ids, 1].copy()

    def build_mujoco_model(self, timestep: float = 0.002, floor_friction: float = 1.0,
                           meshes: bool = True) -> mujoco.MjModel:
        """The robot on a floor with one torque actuator per joint, limited by its
        actuatorfrcrange; only the floor (with a light) and the actuators are added."""
        spec = self.mujoco_spec(meshes=meshes)
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.visual.global_.offwidth = 1280
        spec.visual.global_.offheight = 720
        texture = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                                   builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                                   rgb1=[0.25, 0.3, 0.35], rgb2=[0.35, 0.4, 0.45], width=300, height=300)
        material = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.1)
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = texture.name
        spec.worldbody.add_geom(name=FLOOR_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                contype=1, conaffinity=2, material="grid",
                                friction=[floor_friction, 0.02, 0.001])
        spec.worldbody.add_light(name="sun", pos=[0, 0, 3], dir=[0, 0, -1],
                                 type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.7, 0.7, 0.7])
        for name, limit in zip(self.joint_names, self.torque_limits()):
            spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              ctrlrange=[-limit, limit], ctrllimited=True, gear=[1, 0, 0, 0, 0, 0])
        return spec.compile()

    # ------------------------------------------------------------------ facts
    @property
    def nj(self) -> int:
        """number of actuated (leg) joints."""
        return len(self.joint_names)

    @property
    def nq(self) -> int:
        """configuration size: base position and quaternion, then the joints."""
        return 7 + self.nj

    @property
    def nv(self) -> int:
        """velocity size: base twist, then the joints."""
        return 6 + self.nj

    def half_sitting_configuration(self) -> np.ndarray:
        """(nq,) the keyframe as a Pinocchio configuration."""
        from envs.robot import mj_to_pin
        model = self.raw_mujoco_model()
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, self.keyframe)
        if key < 0:
            raise ValueError(f"{self.mjcf_path()} has no keyframe {self.keyframe!r}")
        q, _ = mj_to_pin(model.key_qpos[key].copy(), np.zeros(model.nv))
        return q

    def mass(self) -> float:
        """total mass [kg]."""
        return float(self.raw_mujoco_model().body_subtreemass[0])

    def leg_length(self) -> float:
        """[m] hip-to-sole distance of the straight right leg (neutral configuration)."""
        model = self.pinocchio_model()
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        hip = data.oMi[model.getJointId(self.right_leg_joints[0])].translation
        sole = data.oMf[model.getFrameId(self.sole_frames[1])].translation
        return float(np.linalg.norm(hip - sole))

    @property
    def right_leg_joints(self) -> tuple[str, ...]:
        """The right leg's joints, hip to ankle (those on the path to the right sole)."""
        model = _raw_pinocchio(self)
        frame = model.frames[model.getFrameId(self.sole_frames[1])]
        path, joint = [], frame.parentJoint
        while joint > 1:  # joint 1 is the free flyer
            path.append(model.names[joint])
            joint = model.parents[joint]
        return tuple(reversed(path))

    def planner_arguments(self) -> dict:
        """Keyword arguments of ``planner.admm.ConsensusPlanner`` / ``plan_walk`` for this
        robot standing in its keyframe (add ``gait``, ``settings`` and, for ``plan_walk``,
        ``method``): the one place where the planner is given the robot. Its settings come
        separately, from :meth:`planner_settings`: ``plan_walk(**robot.planner_arguments(),
        gait=robot.gait(), settings=robot.planner_settings())``."""
        return dict(model=self.pinocchio_model(), left_sole=self.sole_frames[0],
                    right_sole=self.sole_frames[1], q0=self.half_sitting_configuration(),
                    sole_half_size=self.sole_half_size,
                    robot_meta={"name": self.name, "file": self.mjcf, "sha256": self.sha256()})

    def gait(self, **overrides):
        """This robot's default :class:`planner.gait.GaitParameters`, with ``overrides``."""
        from planner.gait import GaitParameters
        return GaitParameters(**{"step_width": self.step_width, **self.gait_overrides, **overrides})

    def scaled_planner_settings(self) -> PlannerSettings:
        """:class:`planner.admm.PlannerSettings` with the weights that scale with the robot
        scaled from the paper's robot (HRP-2, whose values are the defaults) to this one: the
        centroidal force regularisation w_f ‖f‖² (paper V-A) keeps w_f (m g)², its size in units
        of the robot's weight: w_f = 1e-4 (m_HRP-2 / m)² (HRP-2's settings are the defaults
        exactly). With HRP-2's 1e-4 on a lighter robot, this term's pull on the lateral CoM of a
        double support (through the split of m g between the soles) is weaker, and ADMM closes on
        that CoM more slowly: on G1 (33.3 kg, w_f 3.03e-4) the dual CoM gap was 5.5e-5 m at the
        30-iteration cap on the default walk and the 90° turn (tolerance 5e-5 m), on Talos legs
        (48.7 kg, w_f 1.42e-4) the same walks took 22 and 23 iterations. The other weights
        either act on mass-free quantities (CoM velocity, heights, angular momentum) or were
        not found to need it; the barrier margins scale with the leg length in the planner."""
        from envs.robots import HRP2_LEGS  # the paper's robot, whose values are the defaults
        from planner.admm import PlannerSettings
        defaults = PlannerSettings()
        factor = (HRP2_LEGS.mass() / self.mass()) ** 2  # exactly 1.0 for HRP-2
        centroidal = replace(defaults.centroidal, force_weight=defaults.centroidal.force_weight * factor)
        return replace(defaults, centroidal=centroidal)

    def planner_settings(self, **overrides: dict) -> PlannerSettings:
        """This robot's :class:`planner.admm.PlannerSettings`: the defaults with the robot's
        ``planner_overrides``, then ``overrides`` merged over them field by field, per part
        (``admm``, ``centroidal``, ``wholebody``: each a dict of that part's fields), e.g.
        ``robot.planner_settings(admm={"max_iterations": 45})`` keeps the robot's own values
        of every other field, over the robot-scaled defaults (:meth:`scaled_planner_settings`).
        Callers pass it with the robot's arguments:
        ``plan_walk(**robot.planner_arguments(), gait=..., settings=robot.planner_settings())``;
        HRP-2 gets settings equal to ``PlannerSettings()``.

        Raises ``ValueError`` naming an unknown part or field (of the robot's overrides or of
        ``overrides``), ``TypeError`` when a part's overrides are not a dict.
        """
        defaults = self.scaled_planner_settings()
        parts = {f.name for f in fields(type(defaults))}
        merged: dict[str, dict] = {}
        for source, given in ((f"{self.name}'s planner_overrides", self.planner_overrides),
                              ("planner_settings()", overrides)):
            for part, values in given.items():
                if part not in parts:
                    raise ValueError(f"{source}: unknown part {part!r} of PlannerSettings; the parts "
                                     f"are {', '.join(sorted(parts))}")
                if not isinstance(values, dict):
                    raise TypeError(f"{source}: {part} must be a dict of "
                                    f"{type(getattr(defaults, part)).__name__} fields, "
                                    f"got {type(values).__name__}")
                names = {f.name for f in fields(getattr(defaults, part))}
                unknown = sorted(set(values) - names)
                if unknown:
                    raise ValueError(f"{source}: {type(getattr(defaults, part)).__name__} has no "
                                     f"field {', '.join(map(repr, unknown))}")
                merged.setdefault(part, {}).update(values)
        if not merged:
            return defaults
        return replace(defaults, **{part: replace(getattr(defaults, part), **values)
                                    for part, values in merged.items()})


# ---------------------------------------------------------------------- caches
@functools.lru_cache(maxsize=16)
def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@functools.lru_cache(maxsize=16)
def _fingerprint(path: str, fingerprint) -> str:
    return fingerprint(pin.buildModelFromMJCF(path))


@functools.lru_cache(maxsize=16)
def _raw_model(robot: Robot) -> mujoco.MjModel:
    return robot.mujoco_spec(meshes=False).compile()


@functools.lru_cache(maxsize=16)
def _raw_pinocchio(robot: Robot) -> pin.Model:
    return robot.pinocchio_model()


def _mesh_root(mesh_dir: str) -> Path:
    """The installed example-robot-data folder ``mesh_dir`` (e.g. ``g1_description/meshes``)."""
    from example_robot_data.robots_loader import getModelPath
    return Path(getModelPath(mesh_dir)) / mesh_dir


@functools.lru_cache(maxsize=8)
def _generated(recipe: str) -> Path:
    """The MJCF of ``recipe`` generated from the installed example-robot-data into the cache
    (once: rewritten only when the installed package's output differs from the cached file)."""
    from envs.robots.from_urdf import generate, write_atomic
    generated = generate(recipe)
    folder = cache_dir() / "robots"
    xml, facts = folder / f"{recipe}.xml", folder / f"{recipe}.json"
    for path, text in ((xml, generated.xml), (facts, generated.json)):
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            write_atomic(path, text)
    return xml


def facts(robot: Robot) -> dict:
    """The JSON facts written beside a generated or converted MJCF (source, limits, sizes)."""
    return json.loads(robot.mjcf_path().with_suffix(".json").read_text())
