"""How ``HRP2Walk-v0`` draws: offscreen frames (``render_mode="rgb_array"``) and MuJoCo's viewer
paced to real time (``render_mode="human"``), both from a camera that follows the base and with
the reference's footsteps drawn on the floor; and the errors that say what to change when a
machine cannot draw.

MuJoCo picks its OpenGL backend from the ``MUJOCO_GL`` environment variable when ``mujoco`` is
first imported: ``egl`` (a GPU, no display needed), ``osmesa`` (software rendering, no display
needed; ``apt-get install libosmesa6``), or ``glfw`` / unset (a window system: needs a display).
Offscreen frames work with any backend that loads; the viewer needs a display.

The viewer is never opened blindly: when GLFW cannot open a window, MuJoCo's viewer ends the
whole process (exit status 1, "could not initialize GLFW") instead of raising, so the display is
checked first (:func:`display_problem`) and its absence raised as :class:`ViewerUnavailableError`.
"""

from __future__ import annotations

import atexit
import functools
import math
import os
import sys
import time
import weakref

import mujoco
import numpy as np

from envs.robots import HRP2_LEGS, Robot, get_robot

__all__ = ["ViewerUnavailableError", "RenderBackendError", "CAMERA_DISTANCE", "CAMERA_AZIMUTH",
           "CAMERA_ELEVATION", "CAMERA_LOOKAT_DROP", "FOOTSTEP_RGBA", "display_problem",
           "camera_scale", "make_renderer", "tracking_camera", "draw_footsteps", "RealTimePacer",
           "HumanViewer"]

CAMERA_DISTANCE = 2.2
"""[m] rendering camera's distance from the base (a tracking camera), for HRP-2; another robot's
is this times :func:`camera_scale`."""
CAMERA_AZIMUTH = -135.0
"""[°] camera azimuth (MuJoCo's: the heading of the viewing direction; 0 looks along +x):
looking along (−1, −1), i.e. a three-quarter view from the robot's front left."""
CAMERA_LOOKAT_DROP = 0.25
"""[m] the camera looks at this far below the base, near HRP-2's mid-height (another robot's:
times :func:`camera_scale`)."""
CAMERA_ELEVATION = -20.0
"""[°] camera elevation (looking down)."""
FOOTSTEP_RGBA = (np.array([0.2, 0.4, 1.0, 0.45], dtype=np.float32),
                 np.array([1.0, 0.3, 0.2, 0.45], dtype=np.float32))
"""Colours of the drawn footsteps: [left, right]."""
_FOOTSTEP_HALF_THICKNESS = 0.0008
"""[m] half-thickness of a drawn footstep box."""
_FOOTSTEP_HEIGHT = 0.001
"""[m] height of a drawn footstep's centre above the floor (just above it: no z-fighting)."""
_HEADLESS_BACKENDS = ("osmesa", "egl")
_GL_BACKEND_ERRORS = (mujoco.FatalError, ImportError, OSError, AttributeError, RuntimeError)
"""What ``mujoco.Renderer`` raises when its OpenGL backend is missing or broken: ``FatalError``
(no GL context: e.g. ``glfw`` without a display), ``ImportError`` (PyOpenGL or the backend's
library missing), ``OSError``/``AttributeError`` (a library found but unusable: PyOpenGL's
OSMesa or EGL entry points are ``None``), ``RuntimeError`` (an invalid ``MUJOCO_GL``)."""


class ViewerUnavailableError(RuntimeError):
    """``render_mode="human"`` cannot open MuJoCo's viewer on this machine (no display, or a
    headless ``MUJOCO_GL``). Raised by the first ``render()`` (which ``reset()`` calls in that
    mode), never at construction: an env in human mode can be built, checked and pickled
    anywhere."""


class RenderBackendError(RuntimeError):
    """MuJoCo's offscreen renderer (``render_mode="rgb_array"``) could not be created because
    the OpenGL backend that ``MUJOCO_GL`` selects is missing or broken."""


def _gl_setting() -> str:
    value = os.environ.get("MUJOCO_GL")
    return "MUJOCO_GL is unset" if value is None else f"MUJOCO_GL={value!r}"


def display_problem() -> str | None:
    """Why MuJoCo's viewer cannot open a window here, or None where it can as far as can be told
    without trying (trying ends the process where it cannot: see the module docstring)."""
    backend = os.environ.get("MUJOCO_GL", "").lower().strip()
    if backend in _HEADLESS_BACKENDS:
        return f"MUJOCO_GL={backend} selects a headless OpenGL backend (the viewer needs glfw)"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                 or os.environ.get("WAYLAND_DISPLAY")):
        return "neither DISPLAY nor WAYLAND_DISPLAY is set (no display)"
    return None


_OPEN: weakref.WeakSet = weakref.WeakSet()
"""Renderers and viewers not yet closed, closed before the interpreter tears its modules down."""


@atexit.register
def _close_open() -> None:
    """Close what the envs left open. A ``mujoco.Renderer`` still open when the interpreter
    exits is otherwise closed by its ``__del__`` after its GL backend's module is torn down,
    which prints "Exception ignored in: <function Renderer.__del__ ...>" and a traceback. Every
    ``close`` here is idempotent, so an env closed later (or never) is unaffected."""
    for item in list(_OPEN):
        try:
            item.close()
        except Exception:  # noqa: BLE001  (exiting: nothing left to report to)
            pass


def camera_scale(robot: str | Robot) -> float:
    """The factor on :data:`CAMERA_DISTANCE` and :data:`CAMERA_LOOKAT_DROP` that frames
    ``robot`` as HRP-2 is framed: its leg length over HRP-2's (exactly 1 for HRP-2)."""
    robot = get_robot(robot)
    return _leg_length(robot) / _leg_length(HRP2_LEGS)


@functools.lru_cache(maxsize=8)
def _leg_length(robot: Robot) -> float:
    return robot.leg_length()


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """MuJoCo's offscreen renderer of ``width`` × ``height`` pixels, closed at interpreter exit
    if its owner does not close it; :class:`RenderBackendError` (one line: the backend in use,
    MuJoCo's reason, what to set) if the OpenGL backend cannot give it a context."""
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except _GL_BACKEND_ERRORS as exc:
        reason = " ".join(f"{type(exc).__name__}: {exc}".split())
        raise RenderBackendError(
            f"render_mode='rgb_array' could not create MuJoCo's offscreen renderer "
            f"({_gl_setting()}): {reason}. Set MUJOCO_GL before Python starts (MuJoCo reads it "
            f"at import): MUJOCO_GL=egl on a machine with a GPU, MUJOCO_GL=osmesa without one "
            f"(software rendering: apt-get install libosmesa6)") from exc
    _OPEN.add(renderer)
    return renderer


def tracking_camera(camera: mujoco.MjvCamera | None, data: mujoco.MjData,
                    body_id: int, scale: float = 1.0) -> mujoco.MjvCamera:
    """``camera`` (a new free camera if None) aimed at body ``body_id`` as it is in ``data``:
    a three-quarter view from the front left at ``scale`` × ``CAMERA_DISTANCE``, looking at a
    point ``scale`` × ``CAMERA_LOOKAT_DROP`` below the body (``scale``: :func:`camera_scale` of
    the robot, 1 for HRP-2). HRP-2 (~1.1 m tall) fills about 60 % of the frame height there with
    MuJoCo's default 45° vertical field of view."""
    if camera is None:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.distance = scale * CAMERA_DISTANCE
        camera.elevation = CAMERA_ELEVATION
        camera.azimuth = CAMERA_AZIMUTH
    camera.lookat[:] = data.xpos[body_id]
    camera.lookat[2] -= scale * CAMERA_LOOKAT_DROP
    return camera


def draw_footsteps(scene: mujoco.MjvScene, footsteps, yaws,
                   sole_half_size: tuple[float, float] = HRP2_LEGS.sole_half_size) -> int:
    """Add the footsteps (``footsteps`` (S+1, 2, 3) [m, world], ``yaws`` (S+1, 2) [rad], a
    ``WalkingReference``'s) to ``scene`` as translucent sole boxes on the floor (blue left, red
    right; ``sole_half_size`` [m] the robot's, by default the default robot's), each distinct
    (position, side) once, as user geoms (drawn only, never simulated); returns how many were
    added (fewer if ``scene`` is full)."""
    half = np.array([sole_half_size[0], sole_half_size[1], _FOOTSTEP_HALF_THICKNESS])
    yaws = np.asarray(yaws, dtype=float)
    mat = np.zeros(9)
    seen = set()
    added = 0
    for j, stance in enumerate(np.asarray(footsteps, dtype=float)):
        for side in range(2):
            key = tuple(np.round(stance[side, :2], 4)) + (side,)
            if key in seen or scene.ngeom >= scene.maxgeom:
                continue
            seen.add(key)
            c, s = math.cos(yaws[j, side]), math.sin(yaws[j, side])
            mat[:] = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
            pos = np.array([stance[side, 0], stance[side, 1], _FOOTSTEP_HEIGHT])
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, half, pos,
                                mat, FOOTSTEP_RGBA[side])
            scene.ngeom += 1
            added += 1
    return added


class RealTimePacer:
    """Sleeps so that wall time keeps up with simulated time, ``dt`` [s] of it per frame.

    Each :meth:`wait` holds the frame just shown until ``dt`` after the previous frame's
    deadline, so N frames take at least N ``dt`` of wall time when the simulation is faster than
    real time. When it is slower (a frame's deadline has already passed) it does not sleep, and
    the deadlines restart from now: lost time is not caught up by later frames flashing past
    (nor is a pause between two frames)."""

    def __init__(self, dt: float):
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        self.dt = float(dt)
        self._deadline: float | None = None

    def wait(self) -> float:
        """Sleep until this frame's deadline; returns the seconds slept (0 when behind)."""
        now = time.perf_counter()
        self._deadline = (now if self._deadline is None else self._deadline) + self.dt
        pause = self._deadline - now
        if pause <= 0.0:
            self._deadline = now
            return 0.0
        time.sleep(pause)
        return pause


class HumanViewer:
    """MuJoCo's passive viewer on ``model``/``data``: its camera tracks body ``body_id`` from the
    offscreen camera's angles and distance (``scale``: :func:`camera_scale`), :meth:`show` draws
    the footsteps (soles of ``sole_half_size`` [m]) in its user scene, syncs it and paces to
    real time (``dt`` [s] of simulated time per call).

    Construction opens the window, or raises :class:`ViewerUnavailableError` naming why it
    cannot and what to use instead. Closing the window stops the drawing and the pacing (the
    simulation then runs at full speed); :meth:`close` is idempotent."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, body_id: int, dt: float,
                 scale: float = 1.0,
                 sole_half_size: tuple[float, float] = HRP2_LEGS.sole_half_size):
        problem = display_problem()
        if problem is not None:
            raise ViewerUnavailableError(
                f"render_mode='human' opens MuJoCo's viewer, which needs a display, but "
                f"{problem}; without a display use render_mode='rgb_array' (frames as arrays) "
                f"with MUJOCO_GL=egl (GPU) or MUJOCO_GL=osmesa (software)")
        from mujoco import viewer as mj_viewer
        try:
            handle = mj_viewer.launch_passive(model, data)
        except RuntimeError as exc:  # macOS outside mjpython
            raise ViewerUnavailableError(f"render_mode='human' could not open MuJoCo's viewer: "
                                         f"{exc}; use render_mode='rgb_array' instead") from exc
        cam = handle.cam
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = body_id
        cam.distance = scale * CAMERA_DISTANCE
        cam.azimuth = CAMERA_AZIMUTH
        cam.elevation = CAMERA_ELEVATION
        self._handle = handle
        self._sole_half_size = sole_half_size
        self._pacer = RealTimePacer(dt)
        _OPEN.add(self)

    def show(self, footsteps, yaws) -> None:
        """Draw the footsteps (see :func:`draw_footsteps`) as the viewer's only user geoms, show
        the current state and sleep to keep real time; nothing once the window is closed."""
        handle = self._handle
        if handle is None or not handle.is_running():
            return
        with handle.lock():
            scene = handle.user_scn
            scene.ngeom = 0
            draw_footsteps(scene, footsteps, yaws, self._sole_half_size)
        handle.sync()
        self._pacer.wait()

    def close(self) -> None:
        handle, self._handle = self._handle, None
        if handle is not None:
            handle.close()
