"""Gymnasium environments of bipeds' legs; importing the package registers one id per robot of
``envs.robots.ROBOTS``, all with the entry point ``envs.hrp2_walk:HRP2WalkEnv``:

- ``HRP2Walk-v0``: HRP-2's legs (the default robot, the paper's);
- ``TalosWalk-v0``: Talos's legs, ``kwargs={"robot": "talos_legs"}``;
- ``G1Walk-v0``: Unitree G1's legs, ``kwargs={"robot": "g1_legs"}``.

``gym.make("HRP2Walk-v0")`` after ``import envs``, or ``gym.make("envs:HRP2Walk-v0")``; every
keyword of ``HRP2WalkEnv`` works with each id. The registrations have no ``max_episode_steps``:
every episode ends at its own reference's end (the env truncates there itself), whatever the
reference, with ``gym.make`` as with the class. Pass ``max_episode_steps=`` to ``gym.make`` to
cut episodes shorter. Without a ``reference``, ``TalosWalk-v0`` and ``G1Walk-v0`` plan the
robot's default walk at their first use and keep it in the cache (``envs.default_reference``).
"""

from gymnasium.envs.registration import register, registry

from envs.robots import HRP2_LEGS, ROBOTS

ENTRY_POINT = "envs.hrp2_walk:HRP2WalkEnv"

for _robot in ROBOTS.values():
    if _robot.env_id not in registry:
        # (HRP-2's id keeps its keyword-free registration: the env's default robot)
        register(id=_robot.env_id, entry_point=ENTRY_POINT,
                 kwargs={} if _robot == HRP2_LEGS else {"robot": _robot.name})
del _robot
