"""Gymnasium environments of the HRP-2 legs; importing the package registers ``HRP2Walk-v0``.

``gym.make("HRP2Walk-v0")`` after ``import envs``, or ``gym.make("envs:HRP2Walk-v0")``.
The registration has no ``max_episode_steps``: every episode ends at its own reference's end
(the env truncates there itself), whatever the reference, with ``gym.make`` as with the class.
Pass ``max_episode_steps=`` to ``gym.make`` to cut episodes shorter.
"""

from gymnasium.envs.registration import register, registry

if "HRP2Walk-v0" not in registry:
    register(id="HRP2Walk-v0", entry_point="envs.hrp2_walk:HRP2WalkEnv")
