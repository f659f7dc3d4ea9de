"""PPO fine-tuning of a cloned policy (BC or DAgger) on the env's tracking reward.

The PPO model is a new SB3 ``PPO`` with the clone's ``policy_kwargs`` (so the same
:class:`policies.bc.NormalizedFeatures` normalisation, frozen) and the clone's weights, on
``SubprocVecEnv`` workers of ``envs:HRP2Walk-v0`` in torque mode with random starts and,
optionally, domain randomisation and pushes.

Value-function warm-up: the clone's critic is untrained, so the first advantages are noise;
with the actor free, PPO's first updates then move the cloned actor along that noise
(:class:`ValueWarmup` freezes the actor — its MLP, its action head and log σ — for the first
``warmup_updates`` updates, so only the critic learns from the clone's own returns).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import torch
from stable_baselines3.common.callbacks import BaseCallback

from policies.bc import _jsonable

ACTOR_PREFIXES = ("mlp_extractor.policy_net", "action_net", "log_std")
"""Names of the actor's parameters in SB3's ``ActorCriticPolicy`` (the rest is the critic)."""


@dataclass(frozen=True)
class PPOConfig:
    """PPO fine-tuning settings (saved in the zip's ``training_config``)."""

    total_timesteps: int = 200_000
    n_envs: int = 2
    n_steps: int = 1024
    """Steps per env per rollout (a rollout is ``n_envs × n_steps`` steps)."""
    batch_size: int = 256
    n_epochs: int = 5
    learning_rate: float = 1e-5
    """30x smaller than SB3's 3e-4: the actor starts from a good clone. At 1e-4 the fine-tuned
    DAgger policy completed 55-73 % of the held-out walks (98 % before), at 1e-5 100 %."""
    clip_range: float = 0.1
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.0
    target_kl: float | None = 0.02
    warmup_updates: int = 10
    """PPO updates with the actor frozen (value-function warm-up); 0: none."""
    warmup_critic_lr: float = 1e-3
    """Learning rate of the extra critic regression during the warm-up (0: none)."""
    warmup_critic_epochs: int = 10
    random_start: float = 0.5
    domain_randomization: bool = False
    push: bool = False
    push_force: tuple[float, float] | None = None
    """[N] push magnitudes with ``push`` (None: ``envs.robustness.PushSettings``' default range)."""
    seed: int = 0
    vec_env: str = "subproc"
    """``"subproc"`` (``SubprocVecEnv``) or ``"dummy"`` (in-process, for tests)."""

    def __post_init__(self) -> None:
        if self.vec_env not in ("subproc", "dummy"):
            raise ValueError(f"vec_env must be 'subproc' or 'dummy', got {self.vec_env!r}")
        for name in ("total_timesteps", "n_envs", "n_steps", "batch_size", "n_epochs"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if int(self.warmup_updates) < 0:
            raise ValueError(f"warmup_updates must be >= 0, got {self.warmup_updates!r}")
        if self.push_force is not None:
            if not self.push:
                raise ValueError("push_force is set but push is off")
            from envs.robustness import PushSettings
            PushSettings(force=tuple(self.push_force))  # raises on a bad range

    def push_settings(self):
        """The env's ``push`` argument: None, True (the defaults) or the settings with
        :attr:`push_force`."""
        if not self.push:
            return None
        if self.push_force is None:
            return True
        from envs.robustness import PushSettings
        return PushSettings(force=tuple(float(f) for f in self.push_force))


def actor_parameters(policy) -> list[tuple[str, torch.nn.Parameter]]:
    return [(n, p) for n, p in policy.named_parameters() if n.startswith(ACTOR_PREFIXES)]


class ValueWarmup(BaseCallback):
    """Freeze the actor for the first ``warmup_updates`` PPO updates (only the critic trains),
    and during them also regress the critic on each rollout's returns with its own optimiser.

    ``_on_rollout_end`` runs after the rollout's returns are computed and just before each
    ``train()``; parameters without a gradient are skipped by Adam, so a frozen actor stays
    exactly as it was. With PPO's learning rate alone (1e-4) the critic's loss barely fell in
    20 updates (issue 11 run: 140 -> ~100), so each warm-up rollout adds ``critic_epochs``
    epochs of MSE regression of V(s) on the TD(λ) returns at ``critic_lr`` (0: none).
    """

    def __init__(self, warmup_updates: int, critic_lr: float = 1e-3, critic_epochs: int = 10,
                 batch_size: int = 256):
        super().__init__()
        self.warmup_updates = int(warmup_updates)
        self.critic_lr = float(critic_lr)
        self.critic_epochs = int(critic_epochs)
        self.batch_size = int(batch_size)
        self.updates = 0
        self.critic_losses: list[float] = []
        self._opt: torch.optim.Optimizer | None = None

    def _set_actor(self, trainable: bool) -> None:
        for _, p in actor_parameters(self.model.policy):
            p.requires_grad_(trainable)

    def _on_training_start(self) -> None:
        self._set_actor(self.warmup_updates == 0)

    def _regress_critic(self) -> None:
        policy = self.model.policy
        buf = self.model.rollout_buffer
        obs = torch.as_tensor(buf.observations.reshape(-1, *buf.obs_shape), dtype=torch.float32)
        returns = torch.as_tensor(buf.returns.reshape(-1), dtype=torch.float32)
        critic = [p for n, p in policy.named_parameters()
                  if n.startswith(("mlp_extractor.value_net", "value_net"))]
        if self._opt is None:
            self._opt = torch.optim.Adam(critic, lr=self.critic_lr)
        gen = torch.Generator().manual_seed(int(self.model.seed or 0) + self.updates)
        for _ in range(self.critic_epochs):
            perm = torch.randperm(len(obs), generator=gen)
            for i in range(0, len(obs), self.batch_size):
                idx = perm[i:i + self.batch_size]
                loss = torch.mean((policy.predict_values(obs[idx]).flatten() - returns[idx]) ** 2)
                self._opt.zero_grad()
                loss.backward()
                self._opt.step()
        self.critic_losses.append(float(loss.detach()))
        self.logger.record("train/warmup_critic_loss", self.critic_losses[-1])

    def _on_rollout_end(self) -> None:
        warming = self.updates < self.warmup_updates
        if warming and self.critic_lr > 0 and self.critic_epochs > 0:
            self._regress_critic()
        self._set_actor(not warming)
        self.updates += 1

    def _on_training_end(self) -> None:
        self._set_actor(True)

    def _on_step(self) -> bool:
        return True


class EpisodeLog(BaseCallback):
    """Episodes finished during training: (timestep, return, length, completed)."""

    def __init__(self):
        super().__init__()
        self.episodes: list[tuple[int, float, int, bool]] = []

    def _on_step(self) -> bool:
        for info, done in zip(self.locals["infos"], self.locals["dones"]):
            if done and "episode" in info:
                fell = bool(info.get("fell", False))
                self.episodes.append((int(self.num_timesteps), float(info["episode"]["r"]),
                                      int(info["episode"]["l"]), not fell))
                self.logger.record_mean("rollout/completed", float(not fell))
        return True


def make_vec_env(reference, config: PPOConfig, n_envs: int | None = None,
                 robot: str = "hrp2_legs"):
    """``n_envs`` workers of ``envs:HRP2Walk-v0`` for ``robot`` (a name of
    ``envs.robots.ROBOTS``; torque mode, random starts and the robustness options of
    ``config``), seeded ``config.seed + i``."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    env_kwargs = dict(reference=None if reference is None else str(reference),
                      action_mode="torque", random_start=config.random_start,
                      domain_randomization=config.domain_randomization or None,
                      push=config.push_settings(), max_episode_steps=-1, robot=robot)
    cls = SubprocVecEnv if config.vec_env == "subproc" else DummyVecEnv
    kwargs = {"start_method": "forkserver"} if cls is SubprocVecEnv else None
    return sb3_make_vec_env("envs:HRP2Walk-v0", n_envs=n_envs or config.n_envs, seed=config.seed,
                            env_kwargs=env_kwargs, vec_env_cls=cls, vec_env_kwargs=kwargs)


def build_finetune_model(init_model_path: str | Path, vec_env, config: PPOConfig,
                         tensorboard_log: str | Path | None = None):
    """A new PPO (the settings of ``config``) holding the clone's policy: same
    ``policy_kwargs`` (normalisation included) and the same weights. The clone's file is
    checked first (:func:`policies.policy_file.load_ppo`: an SB3 zip made for ``vec_env``'s
    spaces, else :class:`~policies.policy_file.PolicyFileError` naming it)."""
    from stable_baselines3 import PPO
    from policies.policy_file import load_ppo
    init = load_ppo(init_model_path, vec_env.observation_space, vec_env.action_space)
    model = PPO("MlpPolicy", vec_env, policy_kwargs=init.policy_kwargs,
                learning_rate=config.learning_rate, n_steps=config.n_steps,
                batch_size=config.batch_size, n_epochs=config.n_epochs, gamma=config.gamma,
                gae_lambda=config.gae_lambda, clip_range=config.clip_range,
                ent_coef=config.ent_coef, target_kl=config.target_kl, seed=config.seed,
                device="cpu", verbose=0,
                tensorboard_log=None if tensorboard_log is None else str(tensorboard_log))
    missing = model.policy.load_state_dict(init.policy.state_dict(), strict=True)
    del missing
    model.training_config = {**getattr(init, "training_config", {}), "algo": "ppo",
                             "ppo": _jsonable(asdict(config)), "init": str(init_model_path)}
    return model


class FinetuneResult(NamedTuple):
    model: object
    episodes: list[tuple[int, float, int, bool]]
    wall_s: float


def finetune(init_model_path: str | Path, reference, config: PPOConfig,
             tensorboard_log: str | Path | None = None, progress: bool = False,
             extra_config: dict | None = None, robot: str = "hrp2_legs") -> FinetuneResult:
    """Fine-tune the clone at ``init_model_path`` with PPO on ``reference`` (a path or a folder
    of training walks of ``robot``, a name of ``envs.robots.ROBOTS``)."""
    vec_env = make_vec_env(reference, config, robot=robot)
    try:
        model = build_finetune_model(init_model_path, vec_env, config, tensorboard_log)
        model.training_config.update(extra_config or {})
        log = EpisodeLog()
        start = time.perf_counter()
        model.learn(total_timesteps=config.total_timesteps,
                    callback=[ValueWarmup(config.warmup_updates, config.warmup_critic_lr,
                                        config.warmup_critic_epochs, config.batch_size), log], progress_bar=progress,
                    tb_log_name="ppo")
        wall = time.perf_counter() - start
    except BaseException:
        # the workers may be gone already (Ctrl-C in a terminal reaches them too): the error
        # that stopped the run is the one to see, not the closing's broken pipe
        with contextlib.suppress(EOFError, OSError):
            vec_env.close()
        raise
    vec_env.close()
    return FinetuneResult(model, log.episodes, wall)


__all__ = ["ACTOR_PREFIXES", "EpisodeLog", "FinetuneResult", "PPOConfig", "ValueWarmup",
           "actor_parameters", "build_finetune_model", "finetune", "make_vec_env"]
