"""Behaviour cloning into Stable-Baselines3's ``ActorCriticPolicy`` (the policy PPO trains).

The policy's Gaussian mean is fitted by mean-squared error to the expert's clean labels
(DART: the executed actions were noisy, the labels are not). The observation normalisation is
part of the policy: :class:`NormalizedFeatures`, a features extractor holding the dataset's
mean and standard deviation as registered buffers (and as constructor keywords in
``policy_kwargs``), so ``PPO.load`` restores it and PPO fine-tuning keeps it. The training
configuration is saved in the zip as the model attribute ``training_config`` (a JSON dict).

Glossary: N observations ``X`` (N, obs_dim), labels ``Y`` (N, 12) in normalised torque;
μ, σ the per-entry mean and standard deviation of ``X`` over the training split.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, NamedTuple

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

STD_FLOOR = 1e-3
"""σ below this is replaced by 1 (constant entries, e.g. padded preview knots, stay unscaled)."""


class NormalizedFeatures(BaseFeaturesExtractor):
    """``(obs − μ) / σ``, clipped to ±``clip``: observation normalisation inside the policy.

    Args:
        observation_space: the env's ``Box`` observation space.
        obs_mean: μ, one entry per observation entry.
        obs_std: σ (entries below :data:`STD_FLOOR` are used as 1).
        clip: bound on the normalised entries (as ``VecNormalize``'s ``clip_obs``).
    """

    def __init__(self, observation_space: gym.spaces.Box, obs_mean: list[float],
                 obs_std: list[float], clip: float = 10.0):
        dim = int(np.prod(observation_space.shape))
        super().__init__(observation_space, features_dim=dim)
        mean = np.asarray(obs_mean, dtype=np.float32).reshape(-1)
        std = np.asarray(obs_std, dtype=np.float32).reshape(-1)
        if mean.shape != (dim,) or std.shape != (dim,):
            raise ValueError(f"obs_mean and obs_std must have {dim} entries (the observation "
                             f"space), got {mean.shape} and {std.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(std))):
            raise ValueError("obs_mean and obs_std must be finite")
        std = np.where(std < STD_FLOOR, 1.0, std).astype(np.float32)
        self.register_buffer("obs_mean", torch.as_tensor(mean))
        self.register_buffer("obs_std", torch.as_tensor(std))
        self.clip = float(clip)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        x = torch.flatten(observations, start_dim=1)
        return torch.clamp((x - self.obs_mean) / self.obs_std, -self.clip, self.clip)


@dataclass(frozen=True)
class BCConfig:
    """Behaviour-cloning settings (every one is saved in the zip's ``training_config``)."""

    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the actor and of the critic (SB3 ``net_arch=dict(pi=..., vf=...)``)."""
    activation: str = "tanh"
    """``"tanh"`` (SB3's default for PPO) or ``"relu"``."""
    log_std_init: float = -3.0
    """Initial log σ of the Gaussian (σ ≈ 0.05, the DART noise): PPO fine-tuning explores with
    it. BC fits only the mean."""
    learning_rate: float = 1e-3
    batch_size: int = 256
    max_epochs: int = 200
    patience: int = 20
    """Early stopping: stop after this many epochs without a lower validation loss; the best
    epoch's weights are kept."""
    validation_fraction: float = 0.2
    """Fraction of the *episodes* held out for validation (whole episodes, so that validation
    states are not neighbours of training states)."""
    weight_decay: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.activation not in ("tanh", "relu"):
            raise ValueError(f"activation must be 'tanh' or 'relu', got {self.activation!r}")
        if not 0.0 < self.validation_fraction < 1.0:
            raise ValueError(f"validation_fraction must be in (0, 1), got {self.validation_fraction!r}")
        for name in ("batch_size", "max_epochs", "patience"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate!r}")


class BCResult(NamedTuple):
    """What :func:`train_bc` returns."""

    model: "object"
    """The SB3 ``PPO`` whose policy holds the clone (save it with ``model.save``)."""
    train_loss: list[float]
    """Mean-squared error of the Gaussian mean per epoch, training split."""
    val_loss: list[float]
    """The same on the validation split (the model keeps the best epoch)."""
    best_epoch: int
    initial_val_loss: float
    """Validation loss before any update."""
    wall_s: float


def split_episodes(episode_ids: np.ndarray, validation_fraction: float, seed: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks (train, validation) over samples, holding out whole episodes (at least one
    each side when there are two or more episodes; with one, a contiguous tail of samples)."""
    episode_ids = np.asarray(episode_ids)
    unique = np.unique(episode_ids)
    rng = np.random.default_rng([seed, 0xBC])
    if len(unique) >= 2:
        n_val = min(max(1, int(round(validation_fraction * len(unique)))), len(unique) - 1)
        val_eps = rng.permutation(unique)[:n_val]
        val = np.isin(episode_ids, val_eps)
    else:
        n = len(episode_ids)
        val = np.zeros(n, dtype=bool)
        val[int(round((1 - validation_fraction) * n)):] = True
    return ~val, val


def make_model(env, obs_mean: np.ndarray, obs_std: np.ndarray, config: BCConfig,
               device: str = "cpu", **ppo_kwargs):
    """A fresh SB3 ``PPO`` on ``env`` whose policy normalises with (μ, σ) inside it."""
    from stable_baselines3 import PPO
    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[config.activation]
    policy_kwargs = dict(
        features_extractor_class=NormalizedFeatures,
        features_extractor_kwargs=dict(obs_mean=[float(x) for x in obs_mean],
                                       obs_std=[float(x) for x in obs_std]),
        net_arch=dict(pi=list(config.net_arch), vf=list(config.net_arch)),
        activation_fn=activation, log_std_init=float(config.log_std_init))
    return PPO("MlpPolicy", env, policy_kwargs=policy_kwargs, seed=config.seed, device=device,
               verbose=0, **ppo_kwargs)


def actor_mean(policy, obs: torch.Tensor) -> torch.Tensor:
    """The Gaussian mean of SB3's ``ActorCriticPolicy`` at ``obs`` (before clipping)."""
    features = policy.extract_features(obs, policy.pi_features_extractor)
    latent_pi = policy.mlp_extractor.forward_actor(features)
    return policy.action_net(latent_pi)


def _mse(policy, x: torch.Tensor, y: torch.Tensor, batch: int = 4096) -> float:
    with torch.no_grad():
        total = 0.0
        for i in range(0, len(x), batch):
            total += float(torch.sum((actor_mean(policy, x[i:i + batch]) - y[i:i + batch]) ** 2))
    return total / max(1, y.numel())


def fit_policy(policy, observations: np.ndarray, labels: np.ndarray, episode_ids: np.ndarray,
               config: BCConfig, logger: Callable[[str, float, int], None] | None = None,
               progress: bool = False) -> tuple[list[float], list[float], int, float]:
    """Fit ``policy``'s Gaussian mean to ``labels`` in place (Adam, MSE, early stopping on the
    episode-held-out validation split); returns (train losses, val losses, best epoch,
    initial val loss). The normalisation buffers are not trained."""
    x = torch.as_tensor(np.asarray(observations, dtype=np.float32))
    y = torch.as_tensor(np.asarray(labels, dtype=np.float32))
    train, val = split_episodes(episode_ids, config.validation_fraction, config.seed)
    xt, yt, xv, yv = x[train], y[train], x[val], y[val]
    params = [p for name, p in policy.named_parameters()
              if name.startswith(("mlp_extractor.policy_net", "action_net"))]
    opt = torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay)
    gen = torch.Generator().manual_seed(config.seed)
    policy.set_training_mode(True)
    best, best_epoch, best_state = _mse(policy, xv, yv), -1, None
    initial = best
    train_losses, val_losses = [], []
    epochs = range(config.max_epochs)
    if progress:
        from tqdm import tqdm
        epochs = tqdm(epochs, desc="BC epochs")
    for epoch in epochs:
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), config.batch_size):
            idx = perm[i:i + config.batch_size]
            loss = torch.mean((actor_mean(policy, xt[idx]) - yt[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        train_losses.append(total / len(xt))
        val_losses.append(_mse(policy, xv, yv))
        if logger is not None:
            logger("bc/train_mse", train_losses[-1], epoch)
            logger("bc/val_mse", val_losses[-1], epoch)
        if val_losses[-1] < best:
            best, best_epoch = val_losses[-1], epoch
            best_state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
        elif epoch - best_epoch >= config.patience:
            break
    if best_state is not None:
        policy.load_state_dict(best_state)
    policy.set_training_mode(False)
    return train_losses, val_losses, best_epoch, initial


def train_bc(observations: np.ndarray, labels: np.ndarray, episode_ids: np.ndarray | None = None,
             config: BCConfig = BCConfig(), env=None, tensorboard_log: str | Path | None = None,
             progress: bool = False, extra_config: dict | None = None) -> BCResult:
    """Clone ``labels`` (N, 12) at ``observations`` (N, obs_dim) into a new SB3 PPO policy.

    Args:
        observations, labels: aligned arrays (e.g. from :func:`policies.data.load_minari`).
        episode_ids: (N,) the episode of each sample, for the validation split (None: one).
        config: :class:`BCConfig`.
        env: the env the PPO model is built on (None: ``HRP2WalkEnv()`` on the default walk;
            only its spaces matter for BC).
        tensorboard_log: folder for a TensorBoard event file (None: none).
        extra_config: saved with the config in ``training_config`` (e.g. the dataset's name).
    """
    observations = np.asarray(observations, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.float64)
    if observations.ndim != 2 or labels.ndim != 2 or len(observations) != len(labels):
        raise ValueError(f"observations (N, obs_dim) and labels (N, act_dim) must be aligned, got "
                         f"{observations.shape} and {labels.shape}")
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(labels))):
        raise ValueError("observations and labels must be finite")
    if episode_ids is None:
        episode_ids = np.zeros(len(observations), dtype=int)
    if len(episode_ids) != len(observations):
        raise ValueError(f"episode_ids has {len(episode_ids)} entries for {len(observations)} samples")
    torch.manual_seed(config.seed)
    if env is None:
        from envs.hrp2_walk import HRP2WalkEnv
        env = HRP2WalkEnv()
    if observations.shape[1] != env.observation_space.shape[0]:
        raise ValueError(f"observations have {observations.shape[1]} entries, the env's "
                         f"observation space {env.observation_space.shape[0]}")
    if labels.shape[1] != env.action_space.shape[0]:
        raise ValueError(f"labels have {labels.shape[1]} entries, the env's action space "
                         f"{env.action_space.shape[0]}")
    train, _ = split_episodes(episode_ids, config.validation_fraction, config.seed)
    mean, std = observations[train].mean(axis=0), observations[train].std(axis=0)
    model = make_model(env, mean, std, config)
    writer = None
    if tensorboard_log is not None:
        from torch.utils.tensorboard import SummaryWriter
        writer = SummaryWriter(str(tensorboard_log))
    log = (lambda tag, value, step: writer.add_scalar(tag, value, step)) if writer else None
    start = time.perf_counter()
    tr, va, best_epoch, initial = fit_policy(model.policy, observations, labels, episode_ids,
                                             config, logger=log, progress=progress)
    wall = time.perf_counter() - start
    if writer is not None:
        writer.close()
    model.training_config = {"algo": "bc", "bc": _jsonable(asdict(config)),
                             "n_samples": int(len(observations)),
                             "n_episodes": int(len(np.unique(episode_ids))),
                             "best_epoch": best_epoch, "best_val_mse": min([initial] + va),
                             **(extra_config or {})}
    return BCResult(model, tr, va, best_epoch, initial, wall)


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))


__all__ = ["BCConfig", "BCResult", "NormalizedFeatures", "actor_mean", "fit_policy", "make_model",
           "split_episodes", "train_bc"]
