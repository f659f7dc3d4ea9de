"""Behaviour cloning into Stable-Baselines3's ``ActorCriticPolicy`` (the policy PPO trains).

The policy's Gaussian mean is fitted by mean-squared error to the expert's clean labels
(DART: the executed actions were noisy, the labels are not). The observation normalisation is
part of the policy: :class:`NormalizedFeatures`, a features extractor holding the dataset's
mean and standard deviation as registered buffers (and as constructor keywords in
``policy_kwargs``), so ``PPO.load`` restores it and PPO fine-tuning keeps it. The training
configuration is saved in the zip as the model attribute ``training_config`` (a JSON dict).

Nothing is lost on Ctrl-C: given a ``checkpoint`` file, :func:`fit_policy` writes the whole
training state there after every epoch (the weights, Adam's moments, the shuffling generator,
the curves) and resumes from it, so an interrupted run continued by the same call ends with
the weights and curves of an uninterrupted one; given ``best_model``, :func:`train_bc` keeps
that SB3 zip the best validation epoch so far. Both are written atomically (a temporary file,
then ``os.replace``), together, with Ctrl-C held back while they are written.

Glossary: N observations ``X`` (N, obs_dim), labels ``Y`` (N, 12) in normalised torque;
μ, σ the per-entry mean and standard deviation of ``X`` over the training split.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Iterator, NamedTuple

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

    RESUMABLE_CHANGES = ("max_epochs", "patience")
    """Settings a resumed run may change: they only decide when to stop (a larger
    ``max_epochs`` extends a finished run)."""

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
    resumed_from_epoch: int = 0
    """Epochs read back from the checkpoint rather than trained in this call (0: a fresh run)."""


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


_CHECKPOINT_FORMAT = "policies.bc/1"
"""The ``format`` entry of a checkpoint file (bumped if its contents change)."""


class CheckpointMismatchError(ValueError):
    """A checkpoint written by a run with other settings or other data than this one's:
    ``key`` is the :class:`BCConfig` field that differs (None: the data), ``saved`` and
    ``wanted`` its values in the checkpoint and in this run."""

    def __init__(self, message: str, key: str | None = None, saved=None, wanted=None):
        super().__init__(message)
        self.key, self.saved, self.wanted = key, saved, wanted


class BCCheckpoint(NamedTuple):
    """What a BC checkpoint file says about the run that wrote it (:func:`read_checkpoint`)."""

    epochs: int
    """Epochs completed."""
    train_loss: list[float]
    val_loss: list[float]
    best_epoch: int
    """0-based; −1: no epoch beat the initial weights."""
    best_val_loss: float
    initial_val_loss: float
    config: dict
    """The run's :class:`BCConfig` as a JSON dict."""
    fingerprint: str
    """:func:`data_fingerprint` of the run's data."""


def data_fingerprint(observations: np.ndarray, labels: np.ndarray, episode_ids: np.ndarray) -> str:
    """SHA-256 of the arrays as training sees them (float32 observations and labels, int64
    episode ids, with their shapes): a checkpoint resumes only on the same data."""
    digest = hashlib.sha256()
    for array, dtype in ((observations, np.float32), (labels, np.float32), (episode_ids, np.int64)):
        a = np.ascontiguousarray(np.asarray(array, dtype=dtype))
        digest.update(repr(a.shape).encode())
        digest.update(a)
    return digest.hexdigest()


def read_checkpoint(path: str | Path) -> BCCheckpoint:
    """The summary of the BC checkpoint at ``path`` (raises ``FileNotFoundError``, or
    ``ValueError`` for a file that is not one)."""
    state = _load_state(path)
    return BCCheckpoint(int(state["epochs"]), list(state["train_loss"]), list(state["val_loss"]),
                        int(state["best_epoch"]), float(state["best"]), float(state["initial"]),
                        dict(state["config"]), str(state["fingerprint"]))


def check_checkpoint(path: str | Path, config: BCConfig, fingerprint: str) -> BCCheckpoint | None:
    """The checkpoint at ``path`` if a run with ``config`` on the data of ``fingerprint`` may
    resume from it, None if there is none; raises :class:`CheckpointMismatchError` naming the
    first differing setting (or the data) otherwise."""
    path = Path(path)
    if not path.exists():
        return None
    saved = read_checkpoint(path)
    want = _jsonable(asdict(config))
    for key in sorted(set(want) | set(saved.config)):
        if key in BCConfig.RESUMABLE_CHANGES:
            continue
        if saved.config.get(key) != want.get(key):
            raise CheckpointMismatchError(
                f"{path} was written by a BC run with {key}={saved.config.get(key)!r}, this run "
                f"has {want.get(key)!r}: use another --out, or the same settings to resume",
                key, saved.config.get(key), want.get(key))
    if saved.fingerprint != fingerprint:
        raise CheckpointMismatchError(
            f"{path} was written by a BC run on other demonstrations (SHA-256 of its arrays "
            f"{saved.fingerprint[:12]}…, this run's {fingerprint[:12]}…): use another --out, or "
            "the same data to resume")
    return saved


def _load_state(path: str | Path) -> dict:
    try:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise
    except Exception as exc:  # torch raises many types for a damaged file
        raise ValueError(f"{path} is not a readable BC checkpoint: {type(exc).__name__}: "
                         f"{exc}") from exc
    if not isinstance(state, dict) or state.get("format") != _CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a BC checkpoint (format {_CHECKPOINT_FORMAT})")
    return state


def _replace_atomically(path: Path, write: Callable[[str], None], suffix: str) -> None:
    """``write(tmp)`` into a temporary file beside ``path``, then rename it onto ``path`` (the
    temporary name is this process's, so the file gets the usual permissions, not
    ``mkstemp``'s owner-only ones)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = str(path.with_name(f".{path.name}.{os.getpid()}.tmp{suffix}"))
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_model(model, path: str | Path) -> Path:
    """``model.save`` to ``path`` atomically: a reader (or a Ctrl-C) never sees half a zip."""
    path = Path(path)
    _replace_atomically(path, lambda tmp: model.save(tmp), suffix=".zip")
    return path


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold Ctrl-C back while the block runs (then deliver it): the checkpoint and the best
    model are written as a pair. Outside the main thread signals cannot be caught, and the
    block runs as it is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pending and callable(previous):
            previous(signal.SIGINT, pending[0])


def fit_policy(policy, observations: np.ndarray, labels: np.ndarray, episode_ids: np.ndarray,
               config: BCConfig, logger: Callable[[str, float, int], None] | None = None,
               progress: bool = False, checkpoint: str | Path | None = None,
               on_best: Callable[[int, float], None] | None = None,
               on_resume: Callable[[int], None] | None = None
               ) -> tuple[list[float], list[float], int, float]:
    """Fit ``policy``'s Gaussian mean to ``labels`` in place (Adam, MSE, early stopping on the
    episode-held-out validation split); returns (train losses, val losses, best epoch,
    initial val loss), the policy holding the best epoch's weights. The normalisation buffers
    are not trained.

    Args:
        logger: called as ``logger(tag, value, epoch)`` after each epoch.
        progress: a tqdm bar of the epochs showing the last training and validation MSE.
        checkpoint: a file the training state is written to after each epoch; if it exists,
            training resumes from it (the same data and settings, but for
            :attr:`BCConfig.RESUMABLE_CHANGES`; else :class:`CheckpointMismatchError`).
        on_best: called as ``on_best(epoch, val_loss)`` whenever the policy holds the best
            weights so far (epoch −1: the initial weights, at the start of a fresh run), before
            the checkpoint of that epoch is written.
        on_resume: called as ``on_resume(epochs)`` when training resumes from ``checkpoint``
            after that many finished epochs.
    """
    x = torch.as_tensor(np.asarray(observations, dtype=np.float32))
    y = torch.as_tensor(np.asarray(labels, dtype=np.float32))
    train, val = split_episodes(episode_ids, config.validation_fraction, config.seed)
    xt, yt, xv, yv = x[train], y[train], x[val], y[val]
    params = [p for name, p in policy.named_parameters()
              if name.startswith(("mlp_extractor.policy_net", "action_net"))]
    opt = torch.optim.Adam(params, lr=config.learning_rate, weight_decay=config.weight_decay)
    gen = torch.Generator().manual_seed(config.seed)
    policy.set_training_mode(True)
    train_losses: list[float] = []
    val_losses: list[float] = []
    best_state = None
    fingerprint = None
    if checkpoint is not None:
        checkpoint = Path(checkpoint)
        fingerprint = data_fingerprint(observations, labels, episode_ids)
    if checkpoint is not None and check_checkpoint(checkpoint, config, fingerprint) is not None:
        state = _load_state(checkpoint)
        policy.load_state_dict(state["policy"])
        opt.load_state_dict(state["optimizer"])
        gen.set_state(state["generator"])
        best_state = state["best_policy"]
        train_losses, val_losses = list(state["train_loss"]), list(state["val_loss"])
        best, best_epoch = float(state["best"]), int(state["best_epoch"])
        initial = float(state["initial"])
        if on_resume is not None:
            on_resume(len(train_losses))
    else:
        best, best_epoch = _mse(policy, xv, yv), -1
        initial = best

    def save_checkpoint() -> None:
        state = {"format": _CHECKPOINT_FORMAT, "config": _jsonable(asdict(config)),
                 "fingerprint": fingerprint, "epochs": len(train_losses),
                 "policy": policy.state_dict(), "best_policy": best_state,
                 "optimizer": opt.state_dict(), "generator": gen.get_state(),
                 "train_loss": train_losses, "val_loss": val_losses, "best": best,
                 "best_epoch": best_epoch, "initial": initial}
        _replace_atomically(checkpoint, lambda tmp: torch.save(state, tmp), suffix=".pt")

    done = len(train_losses)
    if done == 0:
        with _sigint_held():
            if on_best is not None:
                on_best(-1, initial)
            if checkpoint is not None:
                save_checkpoint()
    # a run that stopped early stays stopped (the check of the loop below, at its last epoch)
    stopped = done > 0 and best_epoch != done - 1 and done - 1 - best_epoch >= config.patience
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=config.max_epochs, initial=min(done, config.max_epochs), desc="BC epochs")
        if val_losses:
            bar.set_postfix(train_mse=f"{train_losses[-1]:.4g}", val_mse=f"{val_losses[-1]:.4g}")
    try:
        for epoch in range(done, config.max_epochs if not stopped else done):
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
            if bar is not None:
                bar.update(1)
                bar.set_postfix(train_mse=f"{train_losses[-1]:.4g}",
                                val_mse=f"{val_losses[-1]:.4g}")
            improved = val_losses[-1] < best
            with _sigint_held():
                if improved:
                    best, best_epoch = val_losses[-1], epoch
                    best_state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
                    if on_best is not None:
                        on_best(epoch, best)
                if checkpoint is not None:
                    save_checkpoint()
            if not improved and epoch - best_epoch >= config.patience:
                break
    finally:
        if bar is not None:
            bar.close()
    if best_state is not None:
        policy.load_state_dict(best_state)
    policy.set_training_mode(False)
    return train_losses, val_losses, best_epoch, initial


def train_bc(observations: np.ndarray, labels: np.ndarray, episode_ids: np.ndarray | None = None,
             config: BCConfig = BCConfig(), env=None, tensorboard_log: str | Path | None = None,
             progress: bool = False, extra_config: dict | None = None,
             checkpoint: str | Path | None = None, best_model: str | Path | None = None
             ) -> BCResult:
    """Clone ``labels`` (N, 12) at ``observations`` (N, obs_dim) into a new SB3 PPO policy.

    Args:
        observations, labels: aligned arrays (e.g. from :func:`policies.data.load_minari`).
        episode_ids: (N,) the episode of each sample, for the validation split (None: one).
        config: :class:`BCConfig`.
        env: the env the PPO model is built on (None: ``HRP2WalkEnv()`` on the default walk;
            only its spaces matter for BC).
        tensorboard_log: folder for a TensorBoard event file (None: none).
        extra_config: saved with the config in ``training_config`` (e.g. the dataset's name).
        checkpoint: the training state's file, written after each epoch and resumed from
            (:func:`fit_policy`); None: none.
        best_model: an SB3 zip rewritten (atomically) whenever the validation loss is the
            lowest so far: the best epoch's model, at any time during training; None: none.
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

    def log(tag: str, value: float, step: int) -> None:
        nonlocal writer
        if writer is None:  # created at the first value: a run stopped before it leaves no file
            from torch.utils.tensorboard import SummaryWriter
            writer = SummaryWriter(str(tensorboard_log))
        writer.add_scalar(tag, value, step)

    def training_config(best_epoch: int, best_val: float, epochs: int) -> dict:
        return {"algo": "bc", "bc": _jsonable(asdict(config)),
                "n_samples": int(len(observations)),
                "n_episodes": int(len(np.unique(episode_ids))),
                "best_epoch": best_epoch, "best_val_mse": best_val, "epochs": epochs,
                **(extra_config or {})}

    def save_best(epoch: int, val_loss: float) -> None:
        model.training_config = training_config(epoch, val_loss, epoch + 1)
        save_model(model, best_model)

    resumed = [0]
    start = time.perf_counter()
    try:
        tr, va, best_epoch, initial = fit_policy(
            model.policy, observations, labels, episode_ids, config,
            logger=log if tensorboard_log is not None else None, progress=progress,
            checkpoint=checkpoint, on_best=save_best if best_model is not None else None,
            on_resume=lambda epochs: resumed.__setitem__(0, epochs))
    finally:
        if writer is not None:
            writer.close()
    wall = time.perf_counter() - start
    model.training_config = training_config(best_epoch, min([initial] + va), len(tr))
    return BCResult(model, tr, va, best_epoch, initial, wall, resumed[0])


def _jsonable(obj):
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple) else str(o)))


__all__ = ["BCCheckpoint", "BCConfig", "BCResult", "CheckpointMismatchError", "NormalizedFeatures",
           "actor_mean", "check_checkpoint", "data_fingerprint", "fit_policy", "make_model",
           "read_checkpoint", "save_model", "split_episodes", "train_bc"]
