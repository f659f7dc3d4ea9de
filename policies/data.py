"""Demonstrations as aligned arrays: observations, the expert's clean labels, episode ids.

Behaviour cloning and DAgger consume :class:`Demonstrations`. They come from

- a Minari dataset of the datasets issue (``demos/``): each episode has ``observations``
  (T+1, obs_dim) and ``infos["expert_action"]`` (T+1, 12), the expert's clean label per observation
  (:func:`load_minari`);
- or a direct rollout of the expert with DART noise (:func:`collect_demonstrations`), which the
  tests use so that they do not depend on the datasets branch;
- or an ``.npz`` written by :meth:`Demonstrations.save`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np


class Demonstrations(NamedTuple):
    """N labelled states."""

    observations: np.ndarray
    """(N, obs_dim) env observations (108 for HRP2Walk-v0)."""
    labels: np.ndarray
    """(N, 12) the expert's clean action (normalised torque) at each observation."""
    episode_ids: np.ndarray
    """(N,) int, the episode each observation comes from."""

    def __len__(self) -> int:  # type: ignore[override]
        return len(self.observations)

    @property
    def n_episodes(self) -> int:
        return int(len(np.unique(self.episode_ids)))

    def concatenate(self, other: "Demonstrations") -> "Demonstrations":
        """Both sets, ``other``'s episode ids shifted past this one's."""
        shift = int(self.episode_ids.max()) + 1 if len(self) else 0
        return Demonstrations(np.concatenate([self.observations, other.observations]),
                              np.concatenate([self.labels, other.labels]),
                              np.concatenate([self.episode_ids, other.episode_ids + shift]))

    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` atomically (a temporary file in the same folder, then renamed)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
        os.close(fd)
        with open(tmp, "wb") as f:
            np.savez(f, observations=self.observations, labels=self.labels,
                     episode_ids=self.episode_ids)
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Demonstrations":
        with np.load(path, allow_pickle=False) as data:
            missing = {"observations", "labels", "episode_ids"} - set(data.files)
            if missing:
                raise ValueError(f"{path} is not a Demonstrations file: it lacks {sorted(missing)}")
            return cls(data["observations"], data["labels"], data["episode_ids"])

    @classmethod
    def empty(cls, obs_dim: int, act_dim: int = 12) -> "Demonstrations":
        return cls(np.zeros((0, obs_dim)), np.zeros((0, act_dim), np.float32), np.zeros(0, int))


def from_episodes(episodes: Iterable) -> Demonstrations:
    """:class:`Demonstrations` from Minari-style episodes (objects with ``observations`` and
    ``infos["expert_action"]``, both with one row per observation)."""
    obs, labels, ids = [], [], []
    for i, ep in enumerate(episodes):
        infos = ep.infos
        if "expert_action" not in infos:
            raise ValueError(f"episode {i} has no infos['expert_action'] (the expert's clean "
                             f"label per observation); its infos keys are {sorted(infos)}")
        o = np.asarray(ep.observations, dtype=np.float64)
        a = np.asarray(infos["expert_action"], dtype=np.float32)
        if len(o) != len(a):
            raise ValueError(f"episode {i}: {len(o)} observations but {len(a)} expert_action rows "
                             "(expected one label per observation, T+1 each)")
        obs.append(o)
        labels.append(a)
        ids.append(np.full(len(o), i, dtype=int))
    if not obs:
        raise ValueError("no episodes")
    return Demonstrations(np.concatenate(obs), np.concatenate(labels), np.concatenate(ids))


def minari_dataset_folder(source: str | Path, root: str | Path | None = None) -> Path:
    """The folder of a Minari dataset (the one that holds ``data/``), from

    - a path to that folder, or
    - a dataset id (``namespace/name-vN``) under ``root`` (default: ``MINARI_DATASETS_PATH``,
      else Minari's own default root), as ``scripts/generate_dataset.py --out ROOT`` writes it.

    Raises ``FileNotFoundError`` naming what was looked for.
    """
    path = Path(source)
    if (path / "data").is_dir():
        return path.resolve()
    if root is None:
        from minari.storage.datasets_root_dir import get_dataset_path
        folder = Path(get_dataset_path(str(source)))
    else:
        folder = Path(root) / str(source)
    if not (folder / "data").is_dir():
        raise FileNotFoundError(
            f"no Minari dataset {source!r}: neither a folder holding data/ nor an id under "
            f"{root if root is not None else 'MINARI_DATASETS_PATH'} ({folder})")
    return folder.resolve()


def dataset_sha256(folder: str | Path) -> str:
    """SHA-256 of a Minari dataset's ``data/`` files (names and contents, in name order): what
    ``training_config`` records so that a policy names the exact data it was trained on."""
    import hashlib
    digest = hashlib.sha256()
    for f in sorted((Path(folder) / "data").rglob("*")):
        if f.is_file():
            digest.update(f.relative_to(folder).as_posix().encode() + b"\0")
            with open(f, "rb") as fh:
                for chunk in iter(lambda: fh.read(1 << 20), b""):
                    digest.update(chunk)
    return digest.hexdigest()


def load_minari(source: str | Path, root: str | Path | None = None) -> Demonstrations:
    """All episodes of a Minari dataset (a folder or an id under ``root``, see
    :func:`minari_dataset_folder`) as :class:`Demonstrations`."""
    from minari.dataset.minari_dataset import MinariDataset
    dataset = MinariDataset(minari_dataset_folder(source, root) / "data")
    return from_episodes(dataset.iterate_episodes())


def load_demonstrations(source: str | Path, root: str | Path | None = None) -> Demonstrations:
    """An ``.npz`` path (:meth:`Demonstrations.save`), or a Minari dataset: a folder or an id
    under ``root`` (:func:`minari_dataset_folder`)."""
    if str(source).endswith(".npz"):
        if not Path(source).exists():
            raise FileNotFoundError(f"demonstrations file {source} does not exist")
        return Demonstrations.load(source)
    return load_minari(source, root)


def collect_demonstrations(env, n_episodes: int, noise_std: float = 0.05, seed: int = 0,
                           progress: bool = False) -> Demonstrations:
    """Roll the env's expert out ``n_episodes`` times with DART noise ``noise_std``
    (:class:`envs.wrappers.ExpertNoiseInjection`), labelling each observation (the terminal
    one included) with ``expert_action()``; episode ``e`` is reset with seed ``seed + e``.

    The episodes are :func:`demos.walk.rollout`'s, the one rollout of the datasets: a
    demonstration collected here equals the same episode of a generated dataset."""
    from demos.walk import rollout
    from envs.wrappers import ExpertNoiseInjection
    wrapped = ExpertNoiseInjection(env, noise_std)
    episodes = range(n_episodes)
    if progress:
        from tqdm import tqdm
        episodes = tqdm(episodes, desc="demonstrations")
    return from_episodes(rollout(wrapped, seed + e) for e in episodes)


__all__ = ["Demonstrations", "collect_demonstrations", "dataset_sha256", "from_episodes",
           "load_demonstrations", "load_minari", "minari_dataset_folder"]
