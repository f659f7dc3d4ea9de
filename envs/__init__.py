"""Gymnasium environments of the HRP-2 legs; importing the package registers ``HRP2Walk-v0``.

``gym.make("HRP2Walk-v0")`` after ``import envs``, or ``gym.make("envs:HRP2Walk-v0")``.
"""

from gymnasium.envs.registration import register, registry

if "HRP2Walk-v0" not in registry:
    register(id="HRP2Walk-v0", entry_point="envs.hrp2_walk:HRP2WalkEnv")
