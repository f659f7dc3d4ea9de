"""Gymnasium environments of the HRP-2 legs; importing the package registers ``HRP2Walk-v0``.

``gym.make("HRP2Walk-v0")`` after ``import envs``, or ``gym.make("envs:HRP2Walk-v0")``.
The registration's ``max_episode_steps`` is the default walk's length at the default control
step (pass ``max_episode_steps=`` to ``gym.make`` for another reference or ``frame_skip``).
"""

from gymnasium.envs.registration import register, registry


def default_max_episode_steps() -> int:
    """Env steps of the shipped default walk at the default control step (read from its ``t``)."""
    import numpy as np

    from envs.default_reference import default_reference_path
    from envs.hrp2_walk import DEFAULT_FRAME_SKIP, DEFAULT_TIMESTEP
    with np.load(default_reference_path(), allow_pickle=False) as data:
        duration = float(data["t"][-1])
    return int(round(duration / (DEFAULT_TIMESTEP * DEFAULT_FRAME_SKIP)))


if "HRP2Walk-v0" not in registry:
    register(id="HRP2Walk-v0", entry_point="envs.hrp2_walk:HRP2WalkEnv",
             max_episode_steps=default_max_episode_steps())
