"""Rendering: videos a person can judge (the robot fills the frame, the camera follows it, the
footsteps are on the floor, expert and policy side by side), MuJoCo's viewer paced to real time
with the same footsteps, errors that name what to set where a machine cannot draw, and nothing
printed at exit when ``close()`` is forgotten.

The viewer cannot open on a headless machine (and MuJoCo's viewer ends the process when it
tries), so the human-mode tests substitute :class:`FakeViewer` for ``mujoco.viewer``'s handle and
:class:`FakeClock` for the pacing's clock: what they check is what the env asks of the viewer."""

from __future__ import annotations

import contextlib
import gc
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import mujoco
import mujoco.viewer
import numpy as np
import pytest

import envs  # noqa: F401  (registers HRP2Walk-v0)
import envs.rendering
from envs.hrp2_walk import HRP2WalkEnv
from envs.rendering import RealTimePacer, RenderBackendError, ViewerUnavailableError
from envs.robot import FLOOR_GEOM

ROOT = Path(__file__).resolve().parents[1]


class FakeViewer:
    """Stands in for ``mujoco.viewer.Handle``: a real camera and user scene, a lock, and a
    count of ``sync`` calls."""

    def __init__(self, model, data):
        self.model, self.data = model, data
        self.cam = mujoco.MjvCamera()
        self.user_scn = mujoco.MjvScene(model, maxgeom=1000)
        self.syncs = 0
        self.closed = False

    def is_running(self):
        return not self.closed

    @contextlib.contextmanager
    def lock(self):
        yield

    def sync(self):
        self.syncs += 1

    def close(self):
        self.closed = True


class FakeClock:
    """``time`` for :mod:`envs.rendering`: ``perf_counter`` advances only by ``sleep`` (and by
    what a test adds to ``now``), so sleeps are measured exactly and cost no wall time."""

    def __init__(self):
        self.now = 0.0
        self.slept: list[float] = []

    def perf_counter(self):
        return self.now

    def sleep(self, seconds):
        assert seconds > 0
        self.slept.append(seconds)
        self.now += seconds


@pytest.fixture
def fake_viewer(monkeypatch):
    """A display (as far as the env can tell), ``mujoco.viewer.launch_passive`` opening
    :class:`FakeViewer` s (listed in ``viewers``), and the :class:`FakeClock`: (viewers, clock)."""
    clock = FakeClock()
    viewers: list[FakeViewer] = []

    def launch_passive(model, data, **kwargs):
        viewers.append(FakeViewer(model, data))
        return viewers[-1]

    monkeypatch.setattr(envs.rendering, "display_problem", lambda: None)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch_passive)
    monkeypatch.setattr(envs.rendering, "time", clock)
    return viewers, clock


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


def _scene_geoms(scene, start=0):
    """(type, size, pos, mat, rgba) of a scene's geoms from ``start``, as comparable tuples."""
    return [(int(g.type), tuple(g.size), tuple(g.pos), tuple(g.mat.ravel()), tuple(g.rgba))
            for g in (scene.geoms[i] for i in range(start, scene.ngeom))]


# ---------------------------------------------------------------- human mode
@pytest.mark.parametrize("cause", ["headless MUJOCO_GL", "no display"])
def test_human_mode_builds_headless_and_its_first_render_says_what_to_use(monkeypatch, cause):
    """Construction never needs a display (check_env builds the env in every render mode); the
    first render (here reset's) raises ViewerUnavailableError naming the cause and the way out,
    without trying the viewer (which would end the process)."""
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if cause == "no display":
        monkeypatch.delenv("MUJOCO_GL", raising=False)
    else:
        monkeypatch.setenv("MUJOCO_GL", "osmesa")
    launches = []
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda *a, **k: launches.append(a))
    for env in (HRP2WalkEnv(render_mode="human"), gym.make("HRP2Walk-v0", render_mode="human")):
        with pytest.raises(ViewerUnavailableError) as raised:
            env.reset(seed=0)
        env.close()
        message = str(raised.value)
        assert isinstance(raised.value, RuntimeError) and "\n" not in message
        assert ("MUJOCO_GL=osmesa" if cause != "no display" else "DISPLAY") in message
        assert "render_mode='rgb_array'" in message and "MUJOCO_GL=egl" in message
    assert launches == []


def test_human_render_paces_to_real_time(fake_viewer):
    """Each human-mode render shows the state (one sync) and sleeps so that N renders take
    N dt of wall time, dt the env's control step (here 10 ms: frame_skip 5), which
    ``metadata["render_fps"]`` states as frames per second."""
    viewers, clock = fake_viewer
    env = HRP2WalkEnv(render_mode="human", frame_skip=5)
    assert env.dt == pytest.approx(0.01) and env.metadata["render_fps"] == pytest.approx(1 / env.dt)
    env.reset(seed=0)
    steps = 20
    for _ in range(steps):
        env.step(env.expert_action())
    env.close()
    renders = steps + 1  # reset renders too
    assert len(viewers) == 1 and viewers[0].syncs == renders and viewers[0].closed
    assert len(clock.slept) == renders
    assert sum(clock.slept) == pytest.approx(renders * env.dt, rel=1e-12)


def test_pacing_does_not_sleep_behind_real_time_nor_burst_after_a_pause(monkeypatch):
    """A simulation slower than real time is not slowed further; after a pause (or a slow
    frame) the next frames are paced again from then, not shown at once to catch up."""
    clock = FakeClock()
    monkeypatch.setattr(envs.rendering, "time", clock)
    pacer = RealTimePacer(0.02)
    assert pacer.wait() == 0.02  # the first frame is held one step
    for _ in range(3):
        clock.now += 0.05  # each frame costs 50 ms > 20 ms
        assert pacer.wait() == 0.0
    clock.now += 10.0  # a pause
    slept = [pacer.wait() for _ in range(5)]
    assert slept[0] == 0.0 and slept[1:] == pytest.approx([0.02] * 4, rel=1e-9)
    assert sum(clock.slept) == pytest.approx(0.1, rel=1e-9)


def test_human_viewer_draws_the_footsteps_the_frames_show_and_tracks_the_base(fake_viewer):
    viewers, _ = fake_viewer
    human = HRP2WalkEnv(render_mode="human")
    human.reset(seed=0)
    viewer = viewers[0]
    assert viewer.cam.type == mujoco.mjtCamera.mjCAMERA_TRACKING
    assert viewer.cam.trackbodyid == human._base_id
    drawn = _scene_geoms(viewer.user_scn)
    for _ in range(3):  # redrawn at each render, not piled up
        human.step(human.expert_action())
    assert _scene_geoms(viewer.user_scn) == drawn
    human.close()

    frames = HRP2WalkEnv(render_mode="rgb_array", width=160, height=120)
    frames.reset(seed=0)
    frames.render()
    rendered = _scene_geoms(frames._renderer.scene)  # the model's geoms, then the footsteps
    frames._renderer.update_scene(frames.data, camera=frames._tracking_camera())
    model_geoms = frames._renderer.scene.ngeom
    frames.close()
    assert len(drawn) > 0 and drawn == rendered[model_geoms:]


def test_dropping_a_human_env_closes_its_viewer(fake_viewer):
    viewers, _ = fake_viewer
    env = HRP2WalkEnv(render_mode="human")
    env.reset(seed=0)
    del env
    gc.collect()
    assert viewers[0].closed


# ---------------------------------------------------------------- offscreen backend errors
@pytest.mark.parametrize("error", [
    mujoco.FatalError("an OpenGL platform library has not been loaded into this process"),
    ImportError("Failed to import OpenGL backend (MUJOCO_GL='osmesa'): libOSMesa.so not found"),
])
def test_missing_gl_backend_raises_naming_MUJOCO_GL(monkeypatch, error):
    def broken_renderer(*args, **kwargs):
        raise error
    monkeypatch.setattr(mujoco, "Renderer", broken_renderer)
    env = HRP2WalkEnv(render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    with pytest.raises(RenderBackendError) as raised:
        env.render()
    env.close()
    message = str(raised.value)
    assert isinstance(raised.value, RuntimeError) and raised.value.__cause__ is error
    assert "\n" not in message and str(error) in message
    for what in ("MUJOCO_GL=egl", "MUJOCO_GL=osmesa", "GPU", "apt-get install libosmesa6"):
        assert what in message


_NO_DISPLAY_RENDER = """
import sys
from envs.hrp2_walk import HRP2WalkEnv
from envs.rendering import RenderBackendError
env = HRP2WalkEnv(render_mode="rgb_array", width=64, height=48)
env.reset(seed=0)
try:
    env.render()
except RenderBackendError as exc:
    print(exc)
    sys.exit(3)
"""


def _python(code: str, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="GLFW needs no display elsewhere")
def test_rgb_array_with_MUJOCO_GL_unset_and_no_display_raises_the_clear_error():
    """The real case: MuJoCo's default backend (GLFW) without a display."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")}
    done = _python(_NO_DISPLAY_RENDER, env)
    assert done.returncode == 3, done.stderr
    assert "MUJOCO_GL is unset" in done.stdout and "MUJOCO_GL=osmesa" in done.stdout


# ---------------------------------------------------------------- close
def test_close_is_idempotent_and_a_later_render_reopens():
    env = HRP2WalkEnv(render_mode="rgb_array", width=64, height=48)
    env.close()  # nothing open yet
    env.reset(seed=0)
    first = env.render()
    env.close()
    env.close()
    assert env._renderer is None
    assert np.array_equal(env.render(), first)
    env.close()


_FORGET_CLOSE = """
from envs.hrp2_walk import HRP2WalkEnv
kept = HRP2WalkEnv(render_mode="rgb_array", width=64, height=48)
kept.reset(seed=0)
kept.render()
dropped = HRP2WalkEnv(render_mode="rgb_array", width=64, height=48)
dropped.reset(seed=0)
dropped.render()
del dropped
print("rendered")
"""


def test_forgetting_close_prints_nothing_at_exit():
    """An env left open at interpreter exit (and one dropped unclosed) exits silently: no
    "Exception ignored in: Renderer.__del__" traceback from a GL module already torn down."""
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    env.pop("PYOPENGL_PLATFORM", None)
    done = _python(_FORGET_CLOSE, env)
    assert done.returncode == 0 and done.stdout.strip() == "rendered", done.stderr
    assert "Traceback" not in done.stderr and "Exception ignored" not in done.stderr, done.stderr


# ---------------------------------------------------------------- RecordVideo
def test_record_video_writes_every_frame_at_render_fps(tmp_path):
    """gymnasium.wrappers.RecordVideo records the episode (the reset frame and one per step)
    and writes it as an mp4 at ``metadata["render_fps"]``; it needs moviepy."""
    pytest.importorskip("moviepy", reason="moviepy is not installed: RecordVideo writes videos "
                                          "with it (pip install 'moviepy>=2.1,<3')")
    import imageio_ffmpeg
    from gymnasium.wrappers import RecordVideo
    steps = 10
    env = RecordVideo(gym.make("HRP2Walk-v0", render_mode="rgb_array", width=160, height=120,
                               max_episode_steps=steps),
                      str(tmp_path / "videos"), episode_trigger=lambda episode: True,
                      name_prefix="walk")
    env.reset(seed=0)
    for _ in range(steps):
        *_, terminated, truncated, _ = env.step(env.unwrapped.expert_action())
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert len(env.recorded_frames) == steps + 1  # the env's frames, handed to moviepy
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert [v.name for v in videos] == ["walk-episode-0.mp4"]
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(videos[0]))
    # moviepy 2.2's ImageSequenceClip drops the last frame when its duration, a sum of n
    # floating-point 1/fps, rounds below n/fps (11 frames at 50 fps: 0.21999999999999997 s)
    assert frames in (steps, steps + 1)
    reader = imageio_ffmpeg.read_frames(str(videos[0]))
    meta = next(reader)
    reader.close()
    assert meta["fps"] == pytest.approx(env.unwrapped.metadata["render_fps"])
    assert tuple(meta["size"]) == (160, 120)
