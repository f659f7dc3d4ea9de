"""Videos a person can judge (issue 16): the robot fills the frame, the camera follows it, the
footsteps are on the floor, and expert and policy can be shown side by side."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from envs.hrp2_walk import HRP2WalkEnv
from envs.robot import FLOOR_GEOM


def _robot_rows(env) -> tuple[int, int]:
    """First and last image rows showing a robot geom (segmentation render of the env's camera:
    every model geom but the floor; the drawn footsteps are user geoms, not counted)."""
    renderer = mujoco.Renderer(env.model, height=env.height, width=env.width)
    try:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(env.data, camera=env._tracking_camera())
        seg = renderer.render()
    finally:
        renderer.close()
    floor = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    ids, types = seg[..., 0], seg[..., 1]
    robot = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0) & (ids != floor)
    rows = np.flatnonzero(robot.any(axis=1))
    return int(rows[0]), int(rows[-1])


@pytest.mark.parametrize("steps", [0, 120])
def test_robot_fills_at_least_40_percent_of_the_frame_height_and_stays_in_view(steps):
    env = HRP2WalkEnv(render_mode="rgb_array", width=640, height=480)
    env.reset(seed=0)
    for _ in range(steps):  # the camera follows: late in the walk the robot is still framed
        env.step(env.expert_action())
    top, bottom = _robot_rows(env)
    env.close()
    assert (bottom - top + 1) / 480 >= 0.4
    assert top > 0 and bottom < 479  # not cut by the frame


def test_footsteps_are_drawn_on_the_floor():
    env = HRP2WalkEnv(render_mode="rgb_array", width=320, height=240)
    env.reset(seed=0)
    frame = env.render()
    scene = env._renderer.scene
    model_geoms = scene.ngeom
    env._renderer.update_scene(env.data, camera=env._tracking_camera())
    without = scene.ngeom
    env.close()
    ref = env.reference
    distinct = {tuple(np.round(p[:2], 4)) + (side,) for stance in ref.footsteps
                for side, p in enumerate(stance)}
    assert model_geoms - without == len(distinct)
    assert frame.shape == (240, 320, 3)


def test_side_by_side_holds_the_shorter_rollouts_last_frame():
    from envs.rollout import side_by_side
    a = [np.full((4, 6, 3), i, np.uint8) for i in range(5)]
    b = [np.full((4, 6, 3), 100 + i, np.uint8) for i in range(3)]
    frames = side_by_side(a, b)
    assert len(frames) == 5 and frames[0].shape == (4, 12, 3)
    assert (frames[4][:, :6] == 4).all() and (frames[4][:, 6:] == 102).all()
    with pytest.raises(ValueError, match="shapes"):
        side_by_side(a, [np.zeros((5, 6, 3), np.uint8)])
