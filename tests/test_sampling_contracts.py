"""Contracts of the project's samplers and selectors, checked independently of their code.

Each test recomputes what the contract promises from public results (the env's ``info``, a
learning curve and the returned weights, the policy's torch modules, the gait's knots, the
walk distribution's draws), so that a single wrong line in the code under test fails it:

- domain randomisation moves each body's CoM to both sides on every axis, centred on zero;
- random pushes come from the whole circle of horizontal directions;
- behaviour cloning returns the weights of its best validation epoch, not of its last;
- PPO's value warm-up leaves every actor parameter (log σ included) bitwise unchanged;
- each swing knot's sole lies on the swing profile at that knot's phase, and on its footsteps
  at lift-off and touch-down;
- every value of an integer range of the walk distribution is drawn, both ends included.

Sample-mean tolerances are 4 standard errors, ``4 σ / √n`` with σ the standard deviation of
the sampled distribution (known from its range) and n the number of draws: a correct sampler
fails one with probability ~6e-5 (and the draws are seeded, so a passing test keeps passing).
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest
import torch

from demos.distribution import INTEGER_FIELDS, WalkDistribution
from envs.default_reference import standing_reference
from envs.hrp2_walk import HRP2WalkEnv
from envs.robot import NJ
from envs.robustness import DomainRandomization, PushSettings
from planner.gait import LEFT, RIGHT, GaitParameters, build_gait, swing_profile

STANDARD_ERRORS = 4.0
"""Sample means must lie within this many standard errors of the distribution's mean."""


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a shared 2-core machine: 2 threads are slower here
    yield
    torch.set_num_threads(threads)


# ---------------------------------------------------------------- domain randomisation, pushes
def test_com_offsets_are_drawn_on_both_sides_of_every_axis_centred_on_zero():
    a = 0.004  # [m], not the default, so that the bound read here is the one passed
    env = HRP2WalkEnv(domain_randomization=DomainRandomization(com_offset=a))
    offsets = []
    env.reset(seed=0)
    for _ in range(200):
        _, info = env.reset()
        offsets.append(info["com_offset_m"][1:])  # body 0 is the world: never moved
        np.testing.assert_array_equal(info["com_offset_m"][0], 0.0)
    env.close()
    d = np.concatenate(offsets)  # (resets × bodies, 3)
    assert np.abs(d).max() <= a
    n = len(d)
    # U(-a, a): mean 0, σ = a / √3
    tolerance = STANDARD_ERRORS * (a / math.sqrt(3.0)) / math.sqrt(n)
    for axis in range(3):
        assert d[:, axis].min() < 0.0 < d[:, axis].max(), f"axis {axis}: one-sided offsets"
        mean = d[:, axis].mean()
        assert abs(mean) < tolerance, f"axis {axis}: mean {mean:.3g} m, tolerance {tolerance:.3g} m"
    # the draws span the range: the extremes come within 5 % of ±a
    assert d.min() < -0.95 * a and d.max() > 0.95 * a


def test_push_directions_cover_the_whole_circle():
    # a push every control step from the second one on, weak enough (1 N) not to disturb the
    # standing robot, so that each step reports a fresh draw of the direction
    env = HRP2WalkEnv(reference=standing_reference(2.0), action_mode="pd",
                      push=PushSettings(force=(1.0, 1.0), duration=0.02, interval=(0.02, 0.02)))
    assert env.dt == pytest.approx(0.02)
    forces = []
    env.reset(seed=0)
    for _ in range(100):
        env.reset()
        for _ in range(6):
            _, _, terminated, truncated, info = env.step(np.zeros(NJ))
            assert not (terminated or truncated)
            forces.append(info["push_force"].copy())
    env.close()
    f = np.array(forces)
    f = f[np.linalg.norm(f, axis=1) > 0]  # the first step of each episode has no push yet
    assert len(f) >= 400
    np.testing.assert_array_equal(f[:, 2], 0.0)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-12)
    u = f[:, :2]  # unit directions (cos θ, sin θ)
    n = len(u)
    # θ ~ U[0, 2π): cos θ and sin θ have mean 0 and σ = 1/√2
    tolerance = STANDARD_ERRORS * (1.0 / math.sqrt(2.0)) / math.sqrt(n)
    for axis, name in enumerate("xy"):
        assert u[:, axis].min() < 0.0 < u[:, axis].max(), f"{name}: pushes on one side only"
        mean = u[:, axis].mean()
        assert abs(mean) < tolerance, f"{name}: mean {mean:.3g}, tolerance {tolerance:.3g}"
    # P(a quadrant missed) <= 4 (3/4)^n, below 1e-60 here
    quadrants = {(bool(x > 0), bool(y > 0)) for x, y in u}
    assert quadrants == {(True, True), (True, False), (False, True), (False, False)}


# ---------------------------------------------------------------- behaviour cloning keeps its best
def _toy_demonstrations(env, n_episodes: int = 10, per_episode: int = 20, noise: float = 0.6):
    """Observations of the env's size, by episode, and labels in [−1, 1]: a smooth function of
    them plus noise that a large net learns by heart, so that its validation loss falls, then
    rises (overfitting)."""
    rng = np.random.default_rng(0)
    dim, act = env.observation_space.shape[0], env.action_space.shape[0]
    n = n_episodes * per_episode
    x = rng.normal(size=(n, dim))
    w = rng.normal(size=(dim, act)) / math.sqrt(dim)
    y = np.clip(np.tanh(x @ w) + noise * rng.normal(size=(n, act)), -1.0, 1.0)
    ids = np.repeat(np.arange(n_episodes), per_episode)
    return x, y, ids


def test_bc_returns_the_weights_of_its_lowest_validation_loss():
    from policies.bc import BCConfig, split_episodes, train_bc
    env = HRP2WalkEnv()
    x, y, ids = _toy_demonstrations(env)
    # 140 training samples of noisy labels for a 64 × 64 net: it overfits after a few epochs,
    # so that the best epoch is not the last; the patience lets every epoch run
    config = BCConfig(net_arch=(64, 64), learning_rate=3e-3, batch_size=16, max_epochs=15,
                      patience=100, validation_fraction=0.3, seed=0)
    result = train_bc(x, y, ids, config, env=env)
    curve = np.array(result.val_loss)
    assert len(curve) == config.max_epochs
    best = curve.min()
    assert best < result.initial_val_loss  # training improved on the initial weights
    assert curve[-1] > 1.05 * best, f"the run must end above its best to test anything: {curve}"

    # the returned policy's validation loss, from its own weights: the mean of SB3's Gaussian
    _, val = split_episodes(ids, config.validation_fraction, config.seed)
    policy = result.model.policy
    with torch.no_grad():
        obs = torch.as_tensor(x[val], dtype=torch.float32)
        mean = policy.get_distribution(obs).distribution.mean.numpy()
    loss = float(np.mean((mean - y[val].astype(np.float32)) ** 2))
    assert loss == pytest.approx(best, rel=1e-5), (loss, curve)
    assert loss != pytest.approx(curve[-1], rel=1e-3)
    env.close()


# ---------------------------------------------------------------- PPO value warm-up
def _value_parameter_ids(policy) -> set[int]:
    """The critic's parameters, from the module structure of SB3's ``ActorCriticPolicy``: its
    value MLP (``mlp_extractor.value_net``) and its value head (``value_net``)."""
    return {id(p) for module in (policy.mlp_extractor.value_net, policy.value_net)
            for p in module.parameters()}


def _ppo_after_updates(warmup_updates: int, n_updates: int = 2):
    """(parameters before, parameters after, value-parameter names) of a tiny PPO from a fresh
    policy after ``n_updates`` updates with :class:`policies.finetune.ValueWarmup`."""
    from policies.bc import BCConfig, make_model
    from policies.finetune import ValueWarmup
    env = HRP2WalkEnv(max_episode_steps=20)
    dim = env.observation_space.shape[0]
    n_steps = 32
    model = make_model(env, np.zeros(dim), np.ones(dim), BCConfig(net_arch=(16, 16), seed=0),
                       n_steps=n_steps, batch_size=32, n_epochs=2, learning_rate=1e-3)
    policy = model.policy
    value_ids = _value_parameter_ids(policy)
    value_names = {n for n, p in policy.named_parameters() if id(p) in value_ids}
    before = {n: p.detach().clone() for n, p in policy.named_parameters()}
    model.learn(total_timesteps=n_updates * n_steps,
                callback=ValueWarmup(warmup_updates, critic_lr=1e-3, critic_epochs=2, batch_size=32))
    after = {n: p.detach().clone() for n, p in policy.named_parameters()}
    model.get_env().close()
    return before, after, value_names


def test_value_warmup_freezes_every_actor_parameter_and_trains_the_critic():
    before, after, value_names = _ppo_after_updates(warmup_updates=2)
    actor = sorted(set(before) - value_names)  # every policy parameter not in the critic
    assert "log_std" in actor
    assert any(n.startswith("action_net") for n in actor)
    assert any(n.startswith("mlp_extractor.policy_net") for n in actor)
    moved = [n for n in actor if not torch.equal(before[n], after[n])]
    assert not moved, f"actor parameters moved during the warm-up: {moved}"
    assert all(not torch.equal(before[n], after[n]) for n in value_names), "critic did not train"


def test_without_warmup_the_same_run_moves_the_actor_and_log_std():
    """The premise of the test above: in this run, PPO's updates do move log σ and the actor,
    so their being unchanged there is the warm-up's doing."""
    before, after, value_names = _ppo_after_updates(warmup_updates=0)
    actor = set(before) - value_names
    assert not torch.equal(before["log_std"], after["log_std"])
    assert all(not torch.equal(before[n], after[n]) for n in actor)


# ---------------------------------------------------------------- swing knots
def _swings(gait, side: int) -> list[tuple[int, int]]:
    """(lift-off knot, touch-down knot) of each swing of ``side``, from the contact flags: the
    sole leaves at the first knot out of contact and lands at the next knot in contact."""
    c = gait.contacts[:, side]
    swings = []
    k = 0
    while k < len(c):
        if not c[k]:
            lift = k
            while not c[k]:
                k += 1
            swings.append((lift, k))
        k += 1
    return swings


@pytest.mark.parametrize("params", [
    GaitParameters(),
    GaitParameters(n_steps=4, step_length=0.30, single_support=0.6, double_support=0.1),
    GaitParameters(n_steps=4, turn=10.0),
    GaitParameters(n_steps=3, lateral=0.05, step_height=0.07),
], ids=["paper", "fast", "turn", "lateral"])
def test_swing_knots_follow_the_swing_profile_at_their_phase(params):
    gait = build_gait(params)
    t, p, yaws = gait.t, gait.sole_positions, gait.sole_yaws
    swings = sorted((lift, touch, side) for side in (LEFT, RIGHT) for lift, touch in _swings(gait, side))
    assert len(swings) == params.n_steps
    for j, (lift, touch, side) in enumerate(swings):  # step j goes from footsteps j to j + 1
        p0, p1 = gait.footsteps[j, side], gait.footsteps[j + 1, side]
        y0, y1 = gait.footstep_yaws[j, side], gait.footstep_yaws[j + 1, side]
        # the sole is on its footstep at lift-off and at touch-down
        np.testing.assert_allclose(p[lift, side], p0, atol=1e-12)
        np.testing.assert_allclose(p[touch, side], p1, atol=1e-12)
        assert yaws[lift, side] == pytest.approx(y0, abs=1e-12)
        assert yaws[touch, side] == pytest.approx(y1, abs=1e-12)
        t_lift, t_touch = t[lift], t[touch]
        for k in range(lift, touch + 1):
            s = (t[k] - t_lift) / (t_touch - t_lift)  # the phase of knot k in this swing
            sigma, _, zeta, _ = swing_profile(s)
            expected = p0 + sigma * (p1 - p0) + np.array([0.0, 0.0, params.step_height * zeta])
            np.testing.assert_allclose(p[k, side], expected, atol=1e-12,
                                       err_msg=f"step {j}, knot {k}, phase {s:.3f}")
            assert yaws[k, side] == pytest.approx(y0 + sigma * (y1 - y0), abs=1e-12)
            # the other sole stands on its footstep
            np.testing.assert_array_equal(p[k, 1 - side], gait.footsteps[j, 1 - side])


# ---------------------------------------------------------------- walk distribution
def _integer_gait_fields() -> list[str]:
    """The integer fields of ``GaitParameters``, from its annotations."""
    return [f.name for f in fields(GaitParameters) if f.type in (int, "int")]


def _draws_to_see_every_value(m: int, miss: float = 1e-9) -> int:
    """The number n of uniform draws among m values after which the chance that one value was
    never drawn, at most m (1 − 1/m)^n (a union bound), is below ``miss``."""
    if m == 1:
        return 1
    return math.ceil(math.log(m / miss) / -math.log1p(-1.0 / m))


@pytest.mark.parametrize("bounds", [None, (1, 6), (3, 3)], ids=["default", "wide", "fixed"])
def test_every_value_of_an_integer_range_is_drawn(bounds):
    names = _integer_gait_fields()
    assert names and set(names) == set(INTEGER_FIELDS)
    dist = WalkDistribution(**({} if bounds is None else {name: bounds for name in names}))
    for name in names:
        low, high = (int(v) for v in getattr(dist, name))
        values = set(range(low, high + 1))
        n = _draws_to_see_every_value(len(values))
        drawn = [getattr(dist.sample(seed=0, index=i), name) for i in range(n)]
        assert all(isinstance(v, int) for v in drawn), name
        assert set(drawn) == values, (name, sorted(set(drawn)), sorted(values), n)
