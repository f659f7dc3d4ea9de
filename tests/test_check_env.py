"""Gymnasium's ``check_env`` with its default arguments, render checks included, headless.

With a spec (``gym.make``), ``check_env`` also builds the env in every mode of
``metadata["render_modes"]``, resets it and renders once. ``"rgb_array"`` renders for real here
(MUJOCO_GL=osmesa, set by conftest). ``"human"`` needs a display, so where it is checked the
viewer is substituted (``fake_viewer`` of ``tests/test_rendering.py``); without a substitute
the check fails with the env's own error, which names the way out."""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import envs  # noqa: F401  (registers HRP2Walk-v0)
from envs.hrp2_walk import HRP2WalkEnv
from envs.rendering import ViewerUnavailableError
from tests.test_rendering import fake_viewer  # noqa: F401  (a fixture)

UNAVOIDABLE = ("observation space minimum value is -infinity",
               "observation space maximum value is infinity")
"""check_env's warnings that hold for this env by design (an unbounded observation space)."""
NO_SPEC = "Not able to test alternative render modes due to the environment not having a spec"
WRAPPED = "is different from the unwrapped version"


def _checked(env, allowed: tuple[str, ...]) -> list[str]:
    """Run check_env(env) with default arguments; returns its warnings, after asserting that
    each is one of ``UNAVOIDABLE`` or ``allowed``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    messages = [str(w.message) for w in caught]
    unexpected = [m for m in messages if not any(a in m for a in UNAVOIDABLE + allowed)]
    assert unexpected == []
    return messages


@pytest.mark.parametrize("render_mode", [None, "rgb_array", "human"])
def test_check_env_passes_on_the_class(render_mode, request):
    if render_mode == "human":
        request.getfixturevalue("fake_viewer")
    env = HRP2WalkEnv(render_mode=render_mode)
    messages = _checked(env, allowed=(NO_SPEC,))
    assert any(NO_SPEC in m for m in messages)  # (so the other modes are checked below)
    env.close()


@pytest.mark.parametrize("unwrapped", [False, True], ids=["gym.make", "gym.make(...).unwrapped"])
def test_check_env_passes_on_gym_make_in_every_render_mode(fake_viewer, unwrapped):
    """With a spec, every render mode is built, reset and rendered: "rgb_array" for real,
    "human" through the substituted viewer, which is opened once and closed by check_env."""
    viewers, clock = fake_viewer
    env = gym.make("HRP2Walk-v0")
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    _checked(env.unwrapped if unwrapped else env, allowed=() if unwrapped else (WRAPPED,))
    env.close()
    assert len(viewers) == 1 and viewers[0].closed and viewers[0].syncs == 2  # reset, render
    assert len(clock.slept) == 2


def test_check_env_without_a_display_fails_with_the_viewers_error(monkeypatch):
    """Headless, nothing substituted: the human-mode check stops at the env's error, which
    says to use render_mode='rgb_array' (not at a bare error, nor at construction)."""
    monkeypatch.setenv("MUJOCO_GL", "osmesa")  # (read by the display check, not by MuJoCo)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = gym.make("HRP2Walk-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ViewerUnavailableError, match="render_mode='rgb_array'"):
            check_env(env.unwrapped)
    env.close()
