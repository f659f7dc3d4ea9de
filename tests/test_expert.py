"""The inverse-dynamics expert walks the default reference."""

from __future__ import annotations

import numpy as np
import pytest

from envs.default_reference import standing_reference
from envs.expert import wrench_cone
from envs.hrp2_walk import HRP2WalkEnv


def run_episode(env, seed):
    env.reset(seed=seed)
    com_errors = []
    while True:
        _, _, terminated, truncated, info = env.step(env.expert_action())
        com_errors.append(info["com_error_m"])
        if terminated or truncated:
            return terminated, float(np.sqrt(np.mean(np.square(com_errors)))), info


def test_wrench_cone_matches_crocoddyl():
    crocoddyl = pytest.importorskip("crocoddyl")
    cone = crocoddyl.WrenchCone(np.eye(3), 0.7, np.array([0.23, 0.14]), 4, True)
    a, lb, ub = wrench_cone(0.7)
    np.testing.assert_allclose(a, cone.A, atol=1e-12)
    assert np.array_equal(np.isinf(cone.ub), ub > 1e19)


def test_expert_stands():
    env = HRP2WalkEnv(reference=standing_reference(1.0))
    terminated, com_rms, info = run_episode(env, 0)
    assert not terminated and com_rms < 0.01
    assert np.all(np.abs(env.expert_action()) <= 1.0)


def test_expert_walks_one_episode():
    env = HRP2WalkEnv()
    terminated, com_rms, info = run_episode(env, 0)
    assert not terminated
    assert com_rms < 0.02
    assert info["base_position_error_m"] < 0.05


@pytest.mark.slow
def test_expert_walks_twenty_noisy_episodes():
    env = HRP2WalkEnv(reset_noise_scale=0.01)
    results = [run_episode(env, seed) for seed in range(20)]
    assert sum(not r[0] for r in results) == 20
    assert max(r[1] for r in results) < 0.02, "CoM tracking error RMS"
    assert max(r[2]["base_position_error_m"] for r in results) < 0.05, "final base position"
