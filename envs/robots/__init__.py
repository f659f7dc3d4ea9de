"""The robots: each a :class:`Robot` description, by name in :data:`ROBOTS`.

- ``hrp2_legs``: the HRP-2 lower limbs of the paper, ``envs/assets/hrp2_legs.xml`` (written
  by hand from HRP-2's published figures; its header gives each value's source).
- ``talos_legs``: PAL Robotics' Talos legs, example-robot-data's ``talos_legs`` model (its
  torso and arms removed). The MJCF is generated from the installed example-robot-data at
  first use (``envs.robots.from_urdf``) and kept in the cache, not shipped: the URDF's own
  header licenses it CC BY-NC-ND 3.0, which allows no redistributed derivative.
- ``g1_legs``: Unitree's G1 with its waist, arms and wrists locked at 0 (the whole robot's
  mass on 12 leg joints), ``envs/assets/g1_legs.xml`` generated from example-robot-data's
  ``g1`` (BSD 3-Clause) by ``scripts/make_robot_mjcf.py``.

Gait defaults and the fall height scale with the robot: ``step_width`` is the robot's
half-sitting sole spacing rounded up to the centimetre (Talos's 0.17 m stance walks at HRP-2's
0.20 m, which the 90-degree turn needs for its soles to clear); ``min_base_height`` is the same
fraction of the half-sitting base height as HRP-2's 0.45 m of its 0.649 m (0.694).
"""

from __future__ import annotations

from envs.robots.description import ASSETS, FLOOR_GEOM, Robot, cache_dir

__all__ = ["Robot", "ROBOTS", "HRP2_LEGS", "TALOS_LEGS", "G1_LEGS", "get_robot", "ASSETS",
           "FLOOR_GEOM", "cache_dir"]

_HRP2_JOINTS = ("JOINT0", "JOINT1", "JOINT2", "JOINT3", "JOINT4", "JOINT5")
"""hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll."""
FALL_HEIGHT_FRACTION = 0.45 / 0.6487
"""The env's fall height as a fraction of the half-sitting base height (HRP-2's 0.45 m)."""

HRP2_LEGS = Robot(
    name="hrp2_legs", title="HRP-2 legs", env_id="HRP2Walk-v0", mjcf="hrp2_legs.xml",
    base_body="BODY",
    joint_names=tuple(f"RLEG_{j}" for j in _HRP2_JOINTS) + tuple(f"LLEG_{j}" for j in _HRP2_JOINTS),
    knee_joints=("LLEG_JOINT3", "RLEG_JOINT3"),
    sole_frames=("LLEG_SOLE", "RLEG_SOLE"), sole_geoms=("LLEG_sole", "RLEG_sole"),
    leg_geoms=(("LLEG_thigh", "LLEG_shank", "LLEG_ankle", "LLEG_sole"),
               ("RLEG_thigh", "RLEG_shank", "RLEG_ankle", "RLEG_sole")),
    sole_half_size=(0.115, 0.07), step_width=0.20, min_base_height=0.45,
    source="HRP-2 (Kaneko et al., ICRA 2004) lower limbs, from the JRL walking pattern generator's "
           "HRP2Specificities.xml; written for this project",
    licence="BSD-3-Clause (this project)")

TALOS_LEGS = Robot(
    name="talos_legs", title="Talos legs", env_id="TalosWalk-v0", mjcf="talos_legs.xml",
    recipe="talos_legs", mesh_dir="talos_data/meshes", base_body="base_link",
    joint_names=tuple(f"leg_{side}_{i}_joint" for side in ("left", "right") for i in range(1, 7)),
    knee_joints=("leg_left_4_joint", "leg_right_4_joint"),
    sole_frames=("LLEG_SOLE", "RLEG_SOLE"), sole_geoms=("LLEG_sole", "RLEG_sole"),
    leg_geoms=(("LLEG_thigh", "LLEG_shank", "LLEG_sole"), ("RLEG_thigh", "RLEG_shank", "RLEG_sole")),
    sole_half_size=(0.11045, 0.0672), step_width=0.20,
    min_base_height=round(FALL_HEIGHT_FRACTION * 1.019272, 3),
    source="example-robot-data talos_data/robots/talos_reduced.urdf (PAL Robotics, "
           "github.com/stack-of-tasks/talos-data), as example_robot_data.load('talos_legs')",
    licence="URDF: CC BY-NC-ND 3.0 (its header); talos-data's package: LGPL-3.0. Generated locally, "
            "never redistributed")

G1_LEGS = Robot(
    name="g1_legs", title="Unitree G1 legs", env_id="G1Walk-v0", mjcf="g1_legs.xml",
    mesh_dir="g1_description/meshes", base_body="pelvis",
    joint_names=tuple(f"{side}_{j}_joint" for side in ("left", "right")
                      for j in ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")),
    knee_joints=("left_knee_joint", "right_knee_joint"),
    sole_frames=("LLEG_SOLE", "RLEG_SOLE"), sole_geoms=("LLEG_sole", "RLEG_sole"),
    leg_geoms=(("LLEG_hip", "LLEG_thigh", "LLEG_shank", "LLEG_sole"),
               ("RLEG_hip", "RLEG_thigh", "RLEG_shank", "RLEG_sole")),
    sole_half_size=(0.09, 0.035), step_width=0.24,
    min_base_height=round(FALL_HEIGHT_FRACTION * 0.7634314, 3),
    # the first whole-body solve runs to convergence, and on G1 it needs more FDDP iterations
    # than on the other two (41-87 on its default walk, 90-degree turn and 0.2 m sideways walk,
    # against 10-25): 3 of the 78 walks of the whole distribution (6 steps of 0.38-0.43 m at
    # 0.6-0.8 s) need 117-161 and fail at the default limit of 100
    planner_overrides={"wholebody": {"max_iterations": 200}},
    source="example-robot-data g1_description/urdf/g1_29dof_rev_1_0.urdf (Unitree, "
           "github.com/unitreerobotics/unitree_ros), waist, arms and wrists locked at 0",
    licence="BSD-3-Clause (Unitree's URDF)")

ROBOTS: dict[str, Robot] = {r.name: r for r in (HRP2_LEGS, TALOS_LEGS, G1_LEGS)}


def get_robot(robot: str | Robot) -> Robot:
    """The :class:`Robot` named ``robot`` (or ``robot`` itself); ``ValueError`` naming the known ones."""
    if isinstance(robot, Robot):
        return robot
    try:
        return ROBOTS[robot]
    except KeyError:
        raise ValueError(f"unknown robot {robot!r}; the robots are {', '.join(ROBOTS)}") from None
