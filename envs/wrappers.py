"""Wrappers of ``HRP2Walk-v0`` (and the other robots' ids) for collecting demonstrations.

:class:`ExpertNoiseInjection` executes a perturbed action while recording the expert's clean
label, as DART (Laskey et al. 2017, "DART: Noise Injection for Robust Imitation Learning") and
MoCapAct (Wagener et al. 2022) do: the demonstrations then visit the states just off the expert's
path that a cloned policy will drift into, each labelled with what the expert would do there.
On 5 clean expert episodes a behaviour clone fell just after the first lift-off (validation R²
0.98); with noise-injected demonstrations it walked 2-3 s of 3.8 (issue 9).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np


class ExpertNoiseInjection(gym.Wrapper):
    """Execute ``clip(a + ε, −1, 1)``, ε ~ N(0, ``noise_std``² I), and label with the expert.

    Args:
        env: an ``HRP2Walk-v0`` env (possibly wrapped) in ``action_mode="torque"``.
        noise_std: standard deviation of ε per joint, in normalised torque (fraction of τ_max), >= 0.
        execute: ``"expert"`` (DART: ``a`` is the expert's clean action and :meth:`step`'s
            argument is ignored, ``None`` is fine) or ``"action"`` (``a`` is the action passed to
            :meth:`step`, e.g. a learner's, DAgger-style).

    ``info`` of each step gains ``expert_action`` (nj,) float32: the expert's clean label at the
    state the step started from (i.e. for the observation returned by the previous
    ``reset``/``step``), and ``executed_action`` (nj,): what the env executed. ε is drawn from the
    wrapper's own generator, seeded by ``reset(seed=...)`` (or, if never seeded, from the env's
    ``np_random``), so the env's own random stream is the same with and without the wrapper.
    """

    EXECUTE = ("expert", "action")

    def __init__(self, env: gym.Env, noise_std: float, execute: str = "expert"):
        super().__init__(env)
        if not (isinstance(noise_std, (int, float)) and math.isfinite(noise_std) and noise_std >= 0):
            raise ValueError(f"noise_std must be a finite number >= 0, got {noise_std!r}")
        if execute not in self.EXECUTE:
            raise ValueError(f"execute must be one of {self.EXECUTE}, got {execute!r}")
        mode = getattr(env.unwrapped, "action_mode", None)
        if mode != "torque":
            raise ValueError(f"ExpertNoiseInjection needs action_mode='torque' (the expert's "
                             f"action is a torque action), the env has {mode!r}")
        self.noise_std = float(noise_std)
        self.execute = execute
        self._rng: np.random.Generator | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([seed, 0x5EED])
        elif self._rng is None:
            self._rng = np.random.default_rng(int(self.env.unwrapped.np_random.integers(2 ** 63)))
        return obs, info

    def step(self, action=None):
        if self._rng is None:
            raise RuntimeError("step() before reset(); call reset() first")
        label = self.env.unwrapped.expert_action()
        base = label if self.execute == "expert" else np.asarray(action, dtype=np.float64)
        executed = np.clip(base + self.noise_std * self._rng.standard_normal(label.shape), -1.0, 1.0)
        obs, reward, terminated, truncated, info = self.env.step(executed.astype(np.float32))
        info["expert_action"] = label
        info["executed_action"] = executed.astype(np.float32)
        return obs, reward, terminated, truncated, info


__all__ = ["ExpertNoiseInjection"]
