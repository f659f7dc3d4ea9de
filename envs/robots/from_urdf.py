"""MJCF models of a robot's legs, and a JSON file of its facts, generated from the URDF of
example-robot-data (the package Pinocchio's examples load their robots from).

Recipes (``RECIPES``):

- ``talos_legs``: PAL Robotics' Talos, exactly example-robot-data's ``talos_legs`` model
  (``example_robot_data.load("talos_legs")``: ``talos_reduced.urdf`` with only the free-flyer
  base and the 12 leg joints; the torso, arms and head are removed, not lumped).
- ``g1_legs``: Unitree's G1 (``example_robot_data.load("g1")``: ``g1_29dof_rev_1_0.urdf``) with
  the waist, arms and wrists locked at 0: the whole robot's mass on 12 leg joints.

What a generated file holds, and how each number is derived, is written in its header
comment. The output is the same bytes on every run (numbers are printed as the shortest
decimal that reads back to the same double). The MJCF references the package's visual meshes
by file name relative to a mesh folder that the loader sets at run time (``MjSpec.meshdir``;
see the JSON's ``mesh_dir``); the meshes are not copied. Pinocchio's ``buildModelFromMJCF``
reads the file without them. ``scripts/make_robot_mjcf.py`` is the command-line front.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import textwrap
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

ASSETS = Path(__file__).resolve().parents[1] / "assets"
PACKAGE = "example-robot-data"
SOLE_HALF_THICKNESS = 0.005
"""Half thickness of each sole box [m] (as in hrp2_legs.xml): its bottom face is the sole."""
MESH_BOUND_STEP = 1e-4
"""Collision boxes from mesh bounding boxes are rounded outward to this step [m] (the meshes'
vertices are float32: 7 digits)."""
RADIUS_STEP = 1e-3
"""Capsule radii are rounded down to this step [m]."""
LEG_PREFIX = {"left": "LLEG", "right": "RLEG"}
"""Geom and site names of each leg start with hrp2_legs.xml's prefixes."""


# ---------------------------------------------------------------- the robots
@dataclass(frozen=True)
class Segment:
    """A capsule on ``link``: from the link's origin to the origin of its child joint ``to_joint``,
    with the radius of half the smaller horizontal extent (x or y, link frame) of the link's
    collision geometry."""

    name: str
    link: str
    to_joint: str


@dataclass(frozen=True)
class Leg:
    side: str
    """"left" or "right"."""
    joints: tuple[str, ...]
    """URDF joint names, hip to ankle."""
    segments: tuple[Segment, ...]
    foot: str
    """The link whose collision geometry's bounding box gives the sole box."""
    sole_link: str = ""
    """A fixed child link of ``foot`` that the package places on the sole plane; if given, the
    sole's bottom face is at its height, else at the lowest point of the foot's collision
    geometry."""


@dataclass(frozen=True)
class Recipe:
    """How one robot's MJCF is made from its example-robot-data URDF."""

    name: str
    loader: str
    """The ``example_robot_data.load`` name this model corresponds to."""
    title: str
    base_link: str
    free_joint: str
    legs: tuple[Leg, Leg]
    trunk_boxes: tuple[tuple[str, str], ...]
    """(geom name, link): a box bounding the link's collision geometry (floor contacts only)."""
    removed: tuple[str, ...] = ()
    """Joints whose child subtrees are left out, masses included."""
    locked: dict[str, float] = field(default_factory=dict)
    """Joints welded at these angles [rad]: their child links stay, as bodies without a joint."""
    half_sitting: dict[str, float] | None = None
    """Leg joint angles [rad] of the keyframe; None: the SRDF's "half_sitting" group state."""
    armature_from_srdf: bool = False
    joint_armature: float = 0.0
    """[kg m^2] the armature of every joint when the package gives none (no SRDF rotor data)."""
    """Take each joint's armature from the SRDF's rotor parameters, as the loader does
    (rotor inertia x gear ratio^2); otherwise 0."""
    upstream: str = ""
    notes: tuple[str, ...] = ()


def _leg(side: str, joints: tuple[str, ...], segments, foot: str, sole_link: str = "") -> Leg:
    return Leg(side, joints, tuple(Segment(*s) for s in segments), foot, sole_link)


def _talos_leg(side: str) -> Leg:
    j = [f"leg_{side}_{i}_joint" for i in range(1, 7)]
    return _leg(side, tuple(j), (("thigh", f"leg_{side}_3_link", j[3]),
                                 ("shank", f"leg_{side}_4_link", j[4])), f"leg_{side}_6_link",
                f"{side}_sole_link")


def _g1_leg(side: str) -> Leg:
    names = ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")
    j = [f"{side}_{n}_joint" for n in names]
    return _leg(side, tuple(j), (("hip", f"{side}_hip_roll_link", j[2]),
                                 ("thigh", f"{side}_hip_yaw_link", j[3]),
                                 ("shank", f"{side}_knee_link", j[4])), f"{side}_ankle_roll_link")


G1_LOCKED = ("waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint") + tuple(
    f"{side}_{j}_joint" for side in ("left", "right")
    for j in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll",
              "wrist_pitch", "wrist_yaw"))

G1_HALF_SITTING = {f"{side}_{j}_joint": value for side in ("left", "right")
                   for j, value in (("hip_pitch", -0.3), ("knee", 0.6), ("ankle_pitch", -0.3))}
"""G1 has no SRDF in example-robot-data (its loader's q0 is all zeros, straight knees): knees
bent by 0.6 rad, hip and ankle pitch -0.3 rad so that the soles stay flat."""

RECIPES = {
    "talos_legs": Recipe(
        name="talos_legs", loader="talos_legs",
        title="PAL Robotics Talos, legs only (example-robot-data's talos_legs model)",
        base_link="base_link", free_joint="root_joint",
        legs=(_talos_leg("left"), _talos_leg("right")),
        trunk_boxes=(("waist", "base_link"),),
        removed=("torso_1_joint",),
        armature_from_srdf=True,
        upstream="https://github.com/stack-of-tasks/talos-data",
        notes=("example_robot_data.load(\"talos_legs\") (5.0.0, Pinocchio 3 and later) counts the"
               " 0.01 kg sole links twice (Model.addFrame appends the frame inertia again); this"
               " file has them once, as the URDF does.",)),
    "g1_legs": Recipe(
        name="g1_legs", loader="g1",
        title="Unitree G1 (29 dof, rev 1.0), waist and arms locked: 12 leg joints",
        base_link="pelvis", free_joint="root_joint",
        legs=(_g1_leg("left"), _g1_leg("right")),
        trunk_boxes=(("waist", "pelvis_contour_link"), ("torso", "torso_link")),
        locked={name: 0.0 for name in G1_LOCKED},
        half_sitting=G1_HALF_SITTING,
        # the URDF gives no rotor inertias; G1's geared motors reflect about 0.01 kg m^2 at the
        # joint (the value of mujoco_menagerie's G1 model). Without it the 0.074 kg ankle links
        # are too light for a torque held over a 20 ms control step: the expert falls standing
        joint_armature=0.01,
        upstream="https://github.com/unitreerobotics/unitree_ros/tree/master/robots/g1_description",
        notes=("The waist (yaw, roll, pitch), the arms and the wrists are locked at 0 (the"
               " URDF's zero posture, arms hanging): their links are bodies without a joint, so"
               " the total mass, CoM and inertia are the whole robot's at that posture"
               " (Pinocchio's buildReducedModel of the URDF model with those joints locked at 0).",)),
}


# ---------------------------------------------------------------- URDF
@dataclass(frozen=True)
class Pose:
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Inertial:
    pose: Pose
    mass: float
    inertia: tuple[float, float, float, float, float, float]
    """ixx, iyy, izz, ixy, ixz, iyz [kg m^2] at the CoM, in the inertial frame ``pose``."""


@dataclass(frozen=True)
class Geometry:
    pose: Pose
    kind: str
    """"mesh", "box", "sphere" or "cylinder"."""
    mesh: str = ""
    """The URDF file name (package://...)."""
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    size: tuple[float, ...] = ()
    """box: full sizes; sphere: (radius,); cylinder: (radius, length)."""
    material: str = ""


@dataclass(frozen=True)
class Link:
    name: str
    inertial: Inertial | None
    visuals: tuple[Geometry, ...]
    collisions: tuple[Geometry, ...]


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    pose: Pose
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float


@dataclass(frozen=True)
class Urdf:
    links: dict[str, Link]
    joints: dict[str, Joint]
    """In document order."""
    materials: dict[str, tuple[float, float, float, float]]
    """Named materials that have a colour."""

    def children(self, link: str) -> list[Joint]:
        return [j for j in self.joints.values() if j.parent == link]


def _floats(text: str | None, default: tuple[float, ...]) -> tuple[float, ...]:
    return default if text is None else tuple(float(v) for v in text.split())


def _pose(element: ET.Element | None) -> Pose:
    if element is None:
        return Pose()
    return Pose(_floats(element.get("xyz"), (0.0, 0.0, 0.0)),
                _floats(element.get("rpy"), (0.0, 0.0, 0.0)))


def _geometry(element: ET.Element) -> Geometry:
    pose = _pose(element.find("origin"))
    material = element.find("material")
    material_name = material.get("name", "") if material is not None else ""
    shape = list(element.find("geometry"))[0]
    if shape.tag == "mesh":
        return Geometry(pose, "mesh", mesh=shape.get("filename"),
                        scale=_floats(shape.get("scale"), (1.0, 1.0, 1.0)), material=material_name)
    if shape.tag == "box":
        return Geometry(pose, "box", size=_floats(shape.get("size"), ()), material=material_name)
    if shape.tag == "sphere":
        return Geometry(pose, "sphere", size=(float(shape.get("radius")),), material=material_name)
    if shape.tag == "cylinder":
        return Geometry(pose, "cylinder", size=(float(shape.get("radius")), float(shape.get("length"))),
                        material=material_name)
    raise ValueError(f"unsupported URDF geometry <{shape.tag}>")


INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
"""URDF's inertia attributes, in MJCF's fullinertia order."""


def parse_urdf(path: Path) -> Urdf:
    """The links, joints and coloured materials of a URDF file."""
    root = ET.parse(path).getroot()
    materials = {}
    for element in root.iter("material"):
        color = element.find("color")
        if element.get("name") and color is not None:
            materials[element.get("name")] = _floats(color.get("rgba"), ())
    links = {}
    for element in root.findall("link"):
        inertial = None
        node = element.find("inertial")
        if node is not None:
            tensor = node.find("inertia")
            inertial = Inertial(_pose(node.find("origin")), float(node.find("mass").get("value")),
                                tuple(float(tensor.get(k)) for k in INERTIA_KEYS))
        links[element.get("name")] = Link(
            element.get("name"), inertial,
            tuple(_geometry(v) for v in element.findall("visual")),
            tuple(_geometry(c) for c in element.findall("collision")))
    joints = {}
    for element in root.findall("joint"):
        limit = element.find("limit")
        limits = [float(limit.get(k, "nan")) if limit is not None else math.nan
                  for k in ("lower", "upper", "effort", "velocity")]
        axis = element.find("axis")
        joints[element.get("name")] = Joint(
            element.get("name"), element.get("type"), element.find("parent").get("link"),
            element.find("child").get("link"), _pose(element.find("origin")),
            _floats(axis.get("xyz") if axis is not None else None, (1.0, 0.0, 0.0)), *limits)
    return Urdf(links, joints, materials)


def parse_srdf(path: Path) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    """(group states: name -> joint values [rad], armature per joint [kg m^2]) of an SRDF file.

    The armature is the rotor inertia times the squared gear ratio (the SRDF's ``rotor_params``,
    as ``pinocchio.loadRotorParameters`` and example-robot-data's loaders read them)."""
    root = ET.parse(path).getroot()
    states = {state.get("name"): {j.get("name"): float(j.get("value")) for j in state.findall("joint")
                                  if len(j.get("value").split()) == 1}  # not the free-flyer's 7
              for state in root.findall("group_state")}
    armature = {}
    for params in root.findall("rotor_params"):
        for j in params.findall("joint"):
            armature[j.get("name")] = float(j.get("mass")) * float(j.get("gear_ratio")) ** 2
    return states, armature


# ---------------------------------------------------------------- geometry helpers
def _rpy_matrix(rpy) -> np.ndarray:
    """URDF's rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _quat_mul(a, b) -> tuple[float, float, float, float]:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def _axis_quat(axis, angle: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a rotation by ``angle`` about the unit vector ``axis``."""
    s = math.sin(angle / 2)
    return (math.cos(angle / 2), axis[0] * s, axis[1] * s, axis[2] * s)


def _rpy_quat(rpy) -> tuple[float, float, float, float]:
    """(w, x, y, z) of URDF's rpy (exact zeros where the angles are zero)."""
    r, p, y = rpy
    return _quat_mul(_axis_quat((0, 0, 1), y), _quat_mul(_axis_quat((0, 1, 0), p), _axis_quat((1, 0, 0), r)))


def _axis_matrix(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    cross = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * cross + (1 - math.cos(angle)) * cross @ cross


def _transform(pose: Pose) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = _rpy_matrix(pose.rpy)
    t[:3, 3] = pose.xyz
    return t


def read_stl(path: Path) -> np.ndarray:
    """(n, 3) vertices of a binary or ASCII STL file."""
    data = path.read_bytes()
    if len(data) >= 84:
        count = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * count:
            record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attribute", "<u2")])
            triangles = np.frombuffer(data, dtype=record, count=count, offset=84)
            return triangles["vertices"].reshape(-1, 3).astype(float)
    words = data.decode("ascii", errors="strict").split()
    return np.array([[float(v) for v in words[i + 1:i + 4]] for i, w in enumerate(words) if w == "vertex"])


def _round_out(lo: float, hi: float, step: float) -> tuple[float, float]:
    """[lo, hi] widened to multiples of ``step`` (a vertex within step/100 of a multiple counts
    as on it: the meshes' noise)."""
    digits = round(-math.log10(step)) + 2
    return (round(math.floor(lo / step + 1e-2) * step, digits),
            round(math.ceil(hi / step - 1e-2) * step, digits))


# ---------------------------------------------------------------- the model
@dataclass(frozen=True)
class Generated:
    """One robot's generated files (text) and the facts they record."""

    name: str
    xml: str
    json: str
    facts: dict


class _Builder:
    """Writes one recipe's MJCF (lines of text) while collecting its facts."""

    def __init__(self, recipe: Recipe, robots_dir: Path):
        self.recipe = recipe
        self.robots_dir = robots_dir
        loader = _loader(recipe.loader)
        self.package_dir = robots_dir / loader.path
        self.urdf_path = self.package_dir / loader.urdf_subpath / loader.urdf_filename
        self.srdf_path = (self.package_dir / loader.srdf_subpath / loader.srdf_filename
                          if loader.srdf_filename else None)
        self.urdf = parse_urdf(self.urdf_path)
        self.mesh_prefix = f"package://{PACKAGE}/robots/{loader.path}/meshes/"
        self.states, self.armature = (parse_srdf(self.srdf_path) if self.srdf_path else ({}, {}))
        self.leg_of = {}  # link -> "left" / "right"
        self.meshes: dict[tuple[str, tuple[float, ...]], str] = {}  # (file, scale) -> mesh name
        self.materials: list[str] = []
        self.lines: list[str] = []
        self._check_recipe()

    # -- checks
    def _check_recipe(self) -> None:
        recipe, urdf = self.recipe, self.urdf
        if recipe.base_link not in urdf.links:
            raise ValueError(f"{self.urdf_path.name} has no link {recipe.base_link!r}")
        leg_joints = [j for leg in recipe.legs for j in leg.joints]
        for name in leg_joints + list(recipe.removed) + list(recipe.locked):
            if name not in urdf.joints:
                raise ValueError(f"{self.urdf_path.name} has no joint {name!r}")
        for leg in recipe.legs:
            for name in leg.joints:
                self.leg_of[urdf.joints[name].child] = leg.side
        for leg in recipe.legs:
            for link in [s.link for s in leg.segments] + [leg.foot]:
                if link not in urdf.links or self.leg_of_link(link) != leg.side:
                    raise ValueError(f"{link!r} is not a link of the {leg.side} leg")
        for _, link in recipe.trunk_boxes:
            if link not in urdf.links or self.leg_of_link(link) is not None:
                raise ValueError(f"{link!r} is not a link of the trunk")
        for link in list(self.kept_links()):
            for joint in urdf.children(link):
                if joint.type not in ("fixed", "revolute") and joint.name not in recipe.removed:
                    raise ValueError(f"joint {joint.name!r} is {joint.type}: not supported")
                if (joint.type == "revolute" and joint.name not in leg_joints
                        and joint.name not in recipe.locked and joint.name not in recipe.removed):
                    raise ValueError(f"joint {joint.name!r} is neither a leg joint, locked nor removed")

    def all_links_below(self, link: str):
        """Every link below ``link`` in the URDF (itself included), removed ones too."""
        yield link
        for joint in self.urdf.children(link):
            yield from self.all_links_below(joint.child)

    def kept_links(self, link: str | None = None):
        """The links kept below ``link`` (default: the base; itself included), depth first."""
        link = link or self.recipe.base_link
        yield link
        for joint in self.urdf.children(link):
            if joint.name not in self.recipe.removed:
                yield from self.kept_links(joint.child)

    def joint_armature(self, name: str) -> float:
        """[kg m^2] see ``Recipe.armature_from_srdf``."""
        if self.recipe.armature_from_srdf:
            return self.armature.get(name, 0.0)
        return self.recipe.joint_armature

    # -- geometry
    def _mesh_path(self, filename: str) -> str:
        if not filename.startswith(self.mesh_prefix):
            raise ValueError(f"mesh {filename!r} is not under {self.mesh_prefix}")
        return filename[len(self.mesh_prefix):]

    def _is_site(self, joint: Joint) -> bool:
        """A fixed joint to a link with no mass, no geometry and no children: a frame only."""
        link = self.urdf.links[joint.child]
        return (joint.type == "fixed" and link.inertial is None and not link.visuals and not link.collisions
                and not self.urdf.children(link.name))

    def collision_points(self, link: str) -> np.ndarray:
        """(n, 3) points whose bounding box is the link's collision geometry's, link frame."""
        points = []
        for geom in self.urdf.links[link].collisions:
            t = _transform(geom.pose)
            if geom.kind == "mesh":
                local = read_stl(self.package_dir / "meshes" / self._mesh_path(geom.mesh)) * geom.scale
            elif geom.kind == "sphere":
                local = np.vstack([np.eye(3), -np.eye(3)]) * geom.size[0]
            else:  # a box, or a cylinder's bounding box: the 8 corners
                half = np.asarray(geom.size) / 2 if geom.kind == "box" else np.array(
                    [geom.size[0], geom.size[0], geom.size[1] / 2])
                local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
            if geom.kind == "sphere":
                points.append(local + t[:3, 3])  # a sphere's bounding box does not turn with it
            else:
                points.append(local @ t[:3, :3].T + t[:3, 3])
        if not points:
            raise ValueError(f"link {link!r} has no collision geometry")
        return np.vstack(points)

    # -- writing
    def _w(self, depth: int, text: str) -> None:
        self.lines.append("  " * depth + text)

    def _mesh_name(self, geom: Geometry) -> str:
        key = (self._mesh_path(geom.mesh), tuple(geom.scale))
        if key not in self.meshes:
            stem = Path(key[0]).stem
            name = stem if all(s > 0 for s in geom.scale) else f"{stem}_mirrored"
            if name in self.meshes.values():
                name = f"{name}_{len(self.meshes)}"
            self.meshes[key] = name
        return self.meshes[key]

    def _visual(self, depth: int, geom: Geometry) -> None:
        attrs = _pose_attrs(geom.pose)
        if geom.material in self.urdf.materials:
            if geom.material not in self.materials:
                self.materials.append(geom.material)
            attrs += f' material="{geom.material}"'
        if geom.kind == "mesh":
            self._w(depth, f'<geom class="visual" mesh="{self._mesh_name(geom)}"{attrs}/>')
        elif geom.kind == "box":
            self._w(depth, f'<geom class="visual" type="box" size="{_v(np.asarray(geom.size) / 2)}"{attrs}/>')
        elif geom.kind == "sphere":
            self._w(depth, f'<geom class="visual" type="sphere" size="{_f(geom.size[0])}"{attrs}/>')
        else:
            self._w(depth, f'<geom class="visual" type="cylinder" size="{_f(geom.size[0])} '
                           f'{_f(geom.size[1] / 2)}"{attrs}/>')

    def _inertial(self, depth: int, inertial: Inertial) -> None:
        ixx, iyy, izz, ixy, ixz, iyz = inertial.inertia
        if any(inertial.pose.rpy):  # MJCF's fullinertia is in the body frame: rotate the tensor
            tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            rotation = _rpy_matrix(inertial.pose.rpy)
            tensor = rotation @ tensor @ rotation.T
            ixx, iyy, izz, ixy, ixz, iyz = (tensor[0, 0], tensor[1, 1], tensor[2, 2],
                                            tensor[0, 1], tensor[0, 2], tensor[1, 2])
        self._w(depth, f'<inertial pos="{_v(inertial.pose.xyz)}" mass="{_f(inertial.mass)}" '
                       f'fullinertia="{_v((ixx, iyy, izz, ixy, ixz, iyz))}"/>')

    def bounds(self, link: str) -> tuple[tuple[float, float], ...]:
        """((x0, x1), (y0, y1), (z0, z1)) [m]: the link's collision-geometry bounding box, link
        frame, rounded outward to ``MESH_BOUND_STEP``."""
        points = self.collision_points(link)
        return tuple(_round_out(lo, hi, MESH_BOUND_STEP) for lo, hi in zip(points.min(0), points.max(0)))

    def capsule_radius(self, link: str) -> float:
        """Half the smaller horizontal extent of the link's collision geometry, rounded down."""
        points = self.collision_points(link)
        extent = min(np.ptp(points[:, 0]), np.ptp(points[:, 1]))
        return round(math.floor(extent / 2 / RADIUS_STEP) * RADIUS_STEP, 6)

    def _collision_geoms(self, depth: int, link: str) -> None:
        side = self.leg_of_link(link)
        for name, box_link in self.recipe.trunk_boxes:
            if box_link == link:
                bounds = self.bounds(link)
                centre = [round((lo + hi) / 2, 6) for lo, hi in bounds]
                half = [round((hi - lo) / 2, 6) for lo, hi in bounds]
                self._w(depth, f'<geom name="{name}" type="box" size="{_v(half)}" pos="{_v(centre)}"/>')
        for leg in self.recipe.legs:
            prefix = LEG_PREFIX[leg.side]
            for segment in leg.segments:
                if segment.link == link:
                    end = self.urdf.joints[segment.to_joint].pose.xyz
                    self._w(depth, f'<geom name="{prefix}_{segment.name}" class="{side}_leg" type="capsule" '
                                   f'fromto="0 0 0 {_v(end)}" size="{_f(self.capsule_radius(link))}"/>')
            if leg.foot == link:
                cx, cy, z, hx, hy = self.sole_box(leg)
                centre = (cx, cy, round(z + SOLE_HALF_THICKNESS, 6))
                self._w(depth, f'<geom name="{prefix}_sole" class="{side}_sole" '
                               f'size="{_v((hx, hy, SOLE_HALF_THICKNESS))}" pos="{_v(centre)}"/>')
                self._w(depth, f'<site name="{prefix}_SOLE" pos="{_v((cx, cy, z))}" size="0.01"/>')

    def leg_of_link(self, link: str) -> str | None:
        """The side of the leg a link belongs to (None for the trunk)."""
        while link != self.recipe.base_link:
            if link in self.leg_of:
                return self.leg_of[link]
            link = next(j.parent for j in self.urdf.joints.values() if j.child == link)
        return None

    def body(self, depth: int, link_name: str, joint: Joint | None, base_height: float) -> None:
        link = self.urdf.links[link_name]
        if joint is None:  # the base
            self._w(depth, f'<body name="{link_name}" pos="0 0 {_f(base_height)}">')
            self._w(depth + 1, f'<freejoint name="{self.recipe.free_joint}"/>')
        else:
            quat = _rpy_quat(joint.pose.rpy)
            if joint.name in self.recipe.locked:
                quat = _quat_mul(quat, _axis_quat(joint.axis, self.recipe.locked[joint.name]))
            attrs = f' pos="{_v(joint.pose.xyz)}"' if any(joint.pose.xyz) else ""
            if quat != (1.0, 0.0, 0.0, 0.0):
                attrs += f' quat="{_v(quat)}"'
            comment = ""
            if joint.type == "fixed":
                comment = f"  <!-- fixed joint {joint.name} -->"
            elif joint.name in self.recipe.locked:
                comment = f"  <!-- {joint.name} locked at {_f(self.recipe.locked[joint.name])} rad -->"
            self._w(depth, f'<body name="{link_name}"{attrs}>{comment}')
            if joint.type == "revolute" and joint.name not in self.recipe.locked:
                armature = self.joint_armature(joint.name)
                self._w(depth + 1, f'<joint name="{joint.name}" axis="{_v(joint.axis)}" '
                                   f'range="{_f(joint.lower)} {_f(joint.upper)}" '
                                   f'actuatorfrcrange="{_f(-joint.effort)} {_f(joint.effort)}" '
                                   f'armature="{_f(armature)}"/>')
        if link.inertial is None:
            raise ValueError(f"link {link_name!r} has no <inertial> but carries geometry or children")
        self._inertial(depth + 1, link.inertial)
        for geom in link.visuals:
            self._visual(depth + 1, geom)
        self._collision_geoms(depth + 1, link_name)
        children = [c for c in self.urdf.children(link_name) if c.name not in self.recipe.removed]
        for child in filter(self._is_site, children):
            self._w(depth + 1, f'<site name="{child.child}"{_pose_attrs(child.pose)} size="0.005"/>'
                               f'  <!-- massless link, fixed joint {child.name} -->')
        for child in children:
            if not self._is_site(child):
                self.body(depth + 1, child.child, child, base_height)
        self._w(depth, "</body>")

    # -- kinematics of the recipe (for the keyframe height and the leg length)
    def sole_position(self, leg: Leg, angles: dict[str, float]) -> np.ndarray:
        """Position [m] of a leg's sole site in the base frame at the given joint angles."""
        chain = []
        link = leg.foot
        while link != self.recipe.base_link:
            joint = next(j for j in self.urdf.joints.values() if j.child == link)
            chain.append(joint)
            link = joint.parent
        t = np.eye(4)
        for joint in reversed(chain):
            t = t @ _transform(joint.pose)
            angle = angles.get(joint.name, self.recipe.locked.get(joint.name, 0.0))
            t[:3, :3] = t[:3, :3] @ _axis_matrix(joint.axis, angle)
        cx, cy, z, _, _ = self.sole_box(leg)
        return t[:3, :3] @ np.array([cx, cy, z]) + t[:3, 3]

    def sole_box(self, leg: Leg) -> tuple[float, float, float, float, float]:
        """(cx, cy, z, hx, hy) [m], foot frame: the centre of the sole's bottom face and its half
        length and width (see ``Leg.sole_link``)."""
        (x0, x1), (y0, y1), (z0, _) = self.bounds(leg.foot)
        if leg.sole_link:
            joint = next(j for j in self.urdf.children(leg.foot) if j.child == leg.sole_link)
            if joint.type != "fixed" or any(joint.pose.rpy):
                raise ValueError(f"{leg.sole_link} is not a fixed, unrotated child of {leg.foot}")
            z0 = joint.pose.xyz[2]
        return tuple(round(v, 6) for v in ((x0 + x1) / 2, (y0 + y1) / 2, z0, (x1 - x0) / 2, (y1 - y0) / 2))


def _loader(name: str):
    from example_robot_data.robots_loader import ROBOTS
    return ROBOTS[name]


def robots_dir(recipe: Recipe) -> Path:
    """example-robot-data's installed ``robots`` folder (where its loaders find the URDFs)."""
    from example_robot_data.robots_loader import getModelPath
    loader = _loader(recipe.loader)
    return Path(getModelPath(os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename))).resolve()


def mesh_dir(name: str) -> Path:
    """The installed folder that a generated model's mesh file names are relative to."""
    recipe = RECIPES[name]
    return robots_dir(recipe) / _loader(recipe.loader).path / "meshes"


def _f(x: float) -> str:
    """The shortest decimal that reads back to the double ``x`` ("0" for zeros, no ".0")."""
    x = float(x)
    if x == 0.0:
        return "0"
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _v(values) -> str:
    return " ".join(_f(v) for v in values)


def _pose_attrs(pose: Pose) -> str:
    attrs = f' pos="{_v(pose.xyz)}"' if any(pose.xyz) else ""
    quat = _rpy_quat(pose.rpy)
    if quat != (1.0, 0.0, 0.0, 0.0):
        attrs += f' quat="{_v(quat)}"'
    return attrs


def _licence(package_dir: Path) -> str:
    """The licence line of the package folder's README (example-robot-data's own record)."""
    readme = package_dir / "README.md"
    for line in readme.read_text().splitlines():
        if line.lower().startswith("license:"):
            return line.split(":", 1)[1].strip()
    raise ValueError(f"{readme} names no licence")


def _urdf_licence_note(urdf_path: Path) -> str:
    """The licence statement of the URDF file's own header comment, if it has one."""
    text = urdf_path.read_text()
    head = text[:text.find("<robot")]
    for line in head.splitlines():
        if "licensed under" in line.lower():
            return line.strip()
    return ""


def _facts(recipe: Recipe, builder: _Builder) -> dict:
    """What the later robot description needs, in the JSON's order (units in its "units")."""
    urdf, root = builder.urdf, builder.robots_dir
    angles = dict(recipe.half_sitting if recipe.half_sitting is not None else builder.states["half_sitting"])
    joint_names = [j for leg in recipe.legs for j in leg.joints]
    q_legs = [angles.get(j, 0.0) for j in joint_names]
    heights = [-float(builder.sole_position(leg, angles)[2]) for leg in recipe.legs]
    if abs(heights[0] - heights[1]) > 1e-12:
        raise ValueError(f"the soles are at different heights in half_sitting: {heights}")
    right = recipe.legs[1]  # leg length as envs.robot.leg_length defines it, on the right leg
    hip = np.asarray(urdf.joints[right.joints[0]].pose.xyz)
    leg_length = float(np.linalg.norm(builder.sole_position(right, {}) - hip))
    soles = [builder.sole_box(leg) for leg in recipe.legs]
    if soles[0] != soles[1]:
        raise ValueError(f"the two soles differ in size or in their place in the feet: {soles}")
    joints = [urdf.joints[j] for j in joint_names]
    loader = _loader(recipe.loader)
    return {
        "name": recipe.name,
        "mjcf": f"{recipe.name}.xml",
        "source": {"package": PACKAGE, "version": metadata.version(PACKAGE), "loader": recipe.loader,
                   "urdf": builder.urdf_path.relative_to(root).as_posix(),
                   "srdf": builder.srdf_path.relative_to(root).as_posix() if builder.srdf_path else None,
                   "licence": _licence(builder.package_dir),
                   "urdf_licence_note": _urdf_licence_note(builder.urdf_path) or None,
                   "upstream": recipe.upstream},
        "mesh_dir": f"{loader.path}/meshes",
        "base_body": recipe.base_link,
        "free_joint": recipe.free_joint,
        "joint_names": joint_names,
        "sole_sites": [f"{LEG_PREFIX[leg.side]}_SOLE" for leg in recipe.legs],
        "sole_geoms": [f"{LEG_PREFIX[leg.side]}_sole" for leg in recipe.legs],
        "leg_geoms": [[f"{LEG_PREFIX[leg.side]}_{name}" for name in [s.name for s in leg.segments] + ["sole"]]
                      for leg in recipe.legs],
        "trunk_geoms": [n for n, _ in recipe.trunk_boxes],
        "sole_half_size": list(soles[0][3:]),
        "leg_length": leg_length,
        "total_mass": math.fsum(urdf.links[link].inertial.mass for link in builder.kept_links()
                                if urdf.links[link].inertial is not None),
        "half_sitting": [0.0, 0.0, heights[0], 0.0, 0.0, 0.0, 1.0] + q_legs,
        "torque_limits": [j.effort for j in joints],
        "velocity_limits": [j.velocity for j in joints],
        "armature": [builder.joint_armature(j) for j in joint_names],
        "locked_joints": dict(recipe.locked),
        "removed_joints": list(recipe.removed),
        "units": {"sole_half_size": "m (half length, half width)",
                  "leg_length": "m (right leg: first joint to sole site, leg joints at 0)",
                  "total_mass": "kg",
                  "half_sitting": "Pinocchio configuration (base xyz m, quaternion x y z w, joints rad)",
                  "torque_limits": "N m", "velocity_limits": "rad/s", "armature": "kg m^2",
                  "locked_joints": "rad"},
    }


def _header(recipe: Recipe, builder: _Builder, facts: dict) -> list[str]:
    """The file's header comment: where every number comes from."""
    urdf, source = builder.urdf, facts["source"]
    joint_names = facts["joint_names"]
    hx, hy = facts["sole_half_size"]
    if recipe.half_sitting is None:
        half_sitting = f"the SRDF's group state half_sitting ({builder.srdf_path.name})"
    else:
        half_sitting = ("chosen here, the package having no SRDF for this robot: "
                        + ", ".join(f"{j} {_f(v)}" for j, v in recipe.half_sitting.items())
                        + " rad, the other joints 0")
    removed = []
    whole = math.fsum(k.inertial.mass for k in urdf.links.values() if k.inertial)
    for joint in recipe.removed:
        subtree = list(builder.all_links_below(urdf.joints[joint].child))
        mass = math.fsum(urdf.links[k].inertial.mass for k in subtree if urdf.links[k].inertial)
        removed.append(f"Removed, masses included (nothing is lumped onto the base), as"
                       f" example_robot_data.load(\"{recipe.loader}\") does, which keeps only"
                       f" {recipe.free_joint} and the leg joints: {joint}'s subtree ({len(subtree)} links,"
                       f" {_f(round(mass, 9))} kg of the URDF's {_f(round(whole, 9))} kg).")
    armature = ("the SRDF's rotor parameters, rotor inertia x gear ratio^2 (as the loader sets"
                " model.armature; talos-data's README calls its rotor inertias dummy data added to"
                " help the dynamic regularisation)." if recipe.armature_from_srdf
                else f"{_f(recipe.joint_armature)} on every joint: neither the URDF nor the package"
                     " gives rotor inertias; this is the reflected rotor inertia of G1's geared motors"
                     " as mujoco_menagerie's G1 model sets it (without it the light ankle links do not"
                     " hold a torque over a 20 ms control step)." if recipe.joint_armature
                else "0 (neither the URDF nor the package gives one).")
    foot_geometry = "; ".join(f"{leg.foot}: " + ", ".join(sorted({g.kind for g in urdf.links[leg.foot].collisions}))
                              for leg in recipe.legs)
    sole_height = (" / ".join(leg.sole_link for leg in recipe.legs) + ", the package's sole frames"
                   if recipe.legs[0].sole_link else "that geometry's lowest point")
    capsules = ", ".join(s.name for s in recipe.legs[0].segments)
    sections = [
        (None, [
            f"{recipe.title}.",
            f"Generated by scripts/make_robot_mjcf.py {recipe.name}; do not edit (change the script"
            " and rerun it). This one file is read by MuJoCo (mujoco.MjSpec with meshdir set to the"
            " mesh folder below) and by Pinocchio (pin.buildModelFromMJCF: the free joint becomes a"
            " free-flyer, each site a frame; it does not read the meshes).",
            "Units: SI (m, kg, rad, N m). Frames: x forward, y left, z up, as in the URDF."]),
        ("Source", [
            f"{PACKAGE} {source['version']}: {source['urdf']}, the file"
            f" example_robot_data.load(\"{recipe.loader}\") reads"
            + (f"; SRDF {source['srdf']}." if source["srdf"] else "."),
            f"Licence of {builder.package_dir.name} (its README in {PACKAGE}): {source['licence']};"
            f" upstream {recipe.upstream}."
            + (f" The URDF file's own header says: \"{source['urdf_licence_note']}\""
               if source["urdf_licence_note"] else ""),
            f"Visual meshes: not copied. Their file names are relative to the installed folder"
            f" {PACKAGE}/robots/{facts['mesh_dir']} (the JSON's mesh_dir), which the loader sets as"
            " meshdir. Visual geoms (class visual, group 2) collide with nothing and carry no mass"
            " (inertiafromgeom false: every body has the URDF's <inertial>)."]),
        ("What is kept", [
            f"A free joint ({recipe.free_joint}) on {recipe.base_link}, then the leg joints, left leg"
            " then right leg, hip to ankle, with the URDF's names: " + ", ".join(joint_names) + ".",
            "Every link kept is a body with the URDF's <inertial> (mass, CoM, full inertia)"
            " unchanged; a fixed joint's child link is a body without a joint (welded to its"
            " parent); a massless link without geometry is a site. Total mass"
            f" {_f(round(facts['total_mass'], 9))} kg.",
            *removed,
            *recipe.notes,
            "Joint ranges: the URDF's limits. Torque limits: the URDF's effort, as actuatorfrcrange."
            " Damping 0, friction loss 0. Armature: " + armature,
            f"Keyframe half_sitting: {half_sitting}; the base height puts the soles' centres on z = 0"
            " (forward kinematics by the script)."]),
        ("Collision geometry (generated from the URDF's collision geometry)", [
            f"Capsules ({capsules}): from a link's origin to its child joint's origin; the radius is"
            " half the smaller horizontal extent (x or y) of the link's collision-geometry bounding"
            f" box, rounded down to {RADIUS_STEP * 1000:g} mm.",
            f"Soles: boxes {2 * SOLE_HALF_THICKNESS * 1000:g} mm thick, {2 * hx:g} m x {2 * hy:g} m:"
            f" the bounding box (x, y) of the foot link's collision geometry ({foot_geometry}),"
            f" rounded outward to {MESH_BOUND_STEP * 1000:g} mm; the bottom face at {sole_height}."
            " The sole sites " + " / ".join(facts["sole_sites"]) + " are at the centre of the bottom"
            " face, z up (as in hrp2_legs.xml): the planner's sole frames.",
            "Trunk boxes: " + "; ".join(f"{n}, the bounding box of {link}'s collision mesh"
                                        for n, link in recipe.trunk_boxes) + ".",
            "contype / conaffinity as in hrp2_legs.xml (the floor, added at load time, has 1 / 2):"
            " every collision geom collides with the floor (contype bit 2); the right leg's geoms"
            " have 2|4 / 1|8 and the left leg's 2|8 / 1|4, so the legs collide with each other and"
            " never with themselves; the trunk boxes collide with the floor only. Collision geoms"
            " are in group 3 (not drawn by default)."]),
    ]
    header = ["<!--"]
    for title, items in sections:
        if title is not None:
            header += ["", f"  {title}"]
        first, rest = ("  ", "  ") if title is None else ("  - ", "    ")
        header += [textwrap.fill(item, 98, initial_indent=first, subsequent_indent=rest,
                                 break_on_hyphens=False) for item in items]
    header.append("-->")
    if any("--" in line for line in header[1:-1]):
        raise ValueError("an XML comment cannot hold '--'")
    return header


DEFAULTS = [
    "  <default>",
    '    <joint limited="true" damping="0" frictionloss="0"/>',
    '    <geom contype="2" conaffinity="1" group="3" rgba="0.75 0.75 0.8 0.5" friction="1.0 0.02 0.001"/>',
    '    <default class="visual">',
    '      <geom type="mesh" contype="0" conaffinity="0" group="2" rgba="0.7 0.7 0.7 1"/>',
    "    </default>",
    *(line for side, contype, conaffinity in (("right", 6, 9), ("left", 10, 5)) for line in (
        f'    <default class="{side}_leg">',
        f'      <geom contype="{contype}" conaffinity="{conaffinity}"/>',
        f'      <default class="{side}_sole">',
        '        <geom type="box" rgba="0.2 0.2 0.25 0.5" condim="3"/>',
        "      </default>",
        "    </default>")),
    "  </default>",
]
"""The geom classes: collision bits as in hrp2_legs.xml (floor 1 / 2; every geom contype 2 and
conaffinity 1; right leg 2|4 / 1|8, left leg 2|8 / 1|4)."""


def generate(name: str) -> Generated:
    """The MJCF text, the JSON text and the facts of robot ``name`` (one of ``RECIPES``)."""
    recipe = RECIPES[name]
    builder = _Builder(recipe, robots_dir(recipe))
    facts = _facts(recipe, builder)
    base_height, q_legs = facts["half_sitting"][2], facts["half_sitting"][7:]
    builder.body(2, recipe.base_link, None, base_height)  # collects the meshes and materials used
    assets = [f'    <material name="{m}" rgba="{_v(builder.urdf.materials[m])}"/>' for m in builder.materials]
    for (file, scale), mesh in builder.meshes.items():
        scale_attr = f' scale="{_v(scale)}"' if tuple(scale) != (1.0, 1.0, 1.0) else ""
        assets.append(f'    <mesh name="{mesh}" file="{file}"{scale_attr}/>')
    lines = [
        *_header(recipe, builder, facts),
        f'<mujoco model="{name}">',
        '  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
        "", *DEFAULTS,
        "", "  <asset>", *assets, "  </asset>",
        "", "  <worldbody>", *builder.lines, "  </worldbody>",
        "", "  <keyframe>",
        "    <!-- qpos: base xyz, base quaternion (w x y z), " + ", ".join(facts["joint_names"]) + " -->",
        f'    <key name="half_sitting" qpos="0 0 {_f(base_height)} 1 0 0 0  {_v(q_legs)}"/>',
        "  </keyframe>",
        "</mujoco>", ""]
    text = "{\n" + ",\n".join(f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in facts.items()) + "\n}\n"
    return Generated(name, "\n".join(lines), text, facts)


def check_compiles(generated: Generated) -> None:
    """Raise ValueError if MuJoCo refuses the generated model (meshes resolved)."""
    import mujoco
    spec = mujoco.MjSpec.from_string(generated.xml)
    spec.meshdir = str(mesh_dir(generated.name))
    try:
        spec.compile()
    except ValueError as exc:
        raise ValueError(f"MuJoCo refuses the generated {generated.name}: {exc}") from None


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, path.stat().st_mode & 0o777 if path.exists() else 0o644)
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed over it."""
    _write_atomic(path, text)
