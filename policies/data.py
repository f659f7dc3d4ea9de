"""Demonstrations as aligned arrays: observations, the expert's clean labels, episode ids.

Behaviour cloning and DAgger consume :class:`Demonstrations`. They come from

- a Minari dataset of the datasets issue (``demos/``): each episode has ``observations``
  (T+1, obs_dim) and ``infos["expert_action"]`` (T+1, 12), the expert's clean label per observation
  (:func:`load_minari`);
- or a direct rollout of the expert with DART noise (:func:`collect_demonstrations`), which the
  tests use so that they do not depend on the datasets branch;
- or an ``.npz`` written by :meth:`Demonstrations.save`.

A file that cannot be read (truncated, corrupt, not an ``.npz`` or not a Minari dataset, arrays
of the wrong shape) raises :class:`DatasetFileError` naming it, when it is loaded: before any
training starts.

Demonstrations are of one robot: a Minari dataset names it in its metadata (HRP-2's legs where
it names none, :func:`dataset_robot`); an ``.npz`` of ``scripts/train.py`` in its settings
(``"robot"``, written for a robot other than HRP-2), one without settings names none.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Iterable, NamedTuple

import numpy as np

_ARRAYS = ("observations", "labels", "episode_ids")
_SETTINGS_KEY = "settings_json"
"""The optional member of a :meth:`Demonstrations.save` file holding how it was made (JSON)."""
_UNREADABLE = (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error)
"""What numpy, zipfile, h5py and Minari raise for a truncated, corrupt or foreign file."""


class DatasetFileError(ValueError):
    """A demonstrations ``.npz`` or a Minari dataset that cannot be read (truncated, corrupt, not
    that format), whose arrays do not fit together, or whose stored settings are another run's.
    The message names the file."""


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

    def save(self, path: str | Path, settings: dict | None = None) -> Path:
        """Write an ``.npz`` atomically (a temporary file in the same folder, then renamed).

        ``settings`` (JSON-able), if given, is stored beside the arrays: how the demonstrations
        were made, so that a resumed run can tell whether a file on disk is the one it would
        make (:meth:`read_settings`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        extra = ({} if settings is None
                 else {_SETTINGS_KEY: np.array(json.dumps(settings, sort_keys=True))})
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # (umask's permissions)
        try:
            with open(tmp, "wb") as f:
                np.savez(f, observations=self.observations, labels=self.labels,
                         episode_ids=self.episode_ids, **extra)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Demonstrations":
        """The demonstrations of an ``.npz`` written by :meth:`save` (never unpickles), checked:
        raises :class:`DatasetFileError` naming ``path`` when it is truncated, corrupt, not an
        ``.npz``, lacks an array, or holds arrays that do not fit together."""
        try:
            with np.load(path, allow_pickle=False) as data:
                missing = set(_ARRAYS) - set(data.files)
                if missing:
                    raise DatasetFileError(f"{path} is not a Demonstrations file: it lacks "
                                           f"{sorted(missing)}")
                arrays = [data[k] for k in _ARRAYS]  # reads (and CRC-checks) every member
        except DatasetFileError:
            raise
        except _UNREADABLE as exc:
            raise DatasetFileError(f"demonstrations file {path} could not be read as an .npz "
                                   f"(truncated or corrupt?): {type(exc).__name__}: {exc}") from exc
        return cls(*_checked(path, *arrays))

    @staticmethod
    def read_settings(path: str | Path) -> dict | None:
        """The ``settings`` a file was saved with (None: none, or the file is unreadable)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                if _SETTINGS_KEY not in data.files:
                    return None
                return json.loads(str(data[_SETTINGS_KEY]))
        except _UNREADABLE:
            return None

    @classmethod
    def empty(cls, obs_dim: int, act_dim: int = 12) -> "Demonstrations":
        return cls(np.zeros((0, obs_dim)), np.zeros((0, act_dim), np.float32), np.zeros(0, int))


def _checked(path, observations, labels, episode_ids) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three arrays, or :class:`DatasetFileError` naming ``path`` if they do not fit."""
    if observations.ndim != 2 or labels.ndim != 2 or episode_ids.ndim != 1:
        raise DatasetFileError(f"{path}: observations, labels and episode_ids must be 2-D, 2-D "
                               f"and 1-D, got shapes {observations.shape}, {labels.shape} and "
                               f"{episode_ids.shape}")
    if not len(observations) == len(labels) == len(episode_ids):
        raise DatasetFileError(f"{path}: {len(observations)} observations, {len(labels)} labels "
                               f"and {len(episode_ids)} episode ids (one of each per sample)")
    for name, array, kinds in (("observations", observations, "fiu"), ("labels", labels, "fiu"),
                               ("episode_ids", episode_ids, "iu")):
        if array.dtype.kind not in kinds:
            raise DatasetFileError(f"{path}: {name} has dtype {array.dtype}, expected "
                                   f"{'integers' if kinds == 'iu' else 'numbers'}")
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(labels))):
        raise DatasetFileError(f"{path}: observations or labels hold NaN or infinite entries")
    return observations, labels, episode_ids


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


def dataset_robot(folder: str | Path) -> dict:
    """The robot record of the Minari dataset in ``folder`` (the one holding ``data/``):
    ``demos.export.dataset_robot_record`` of its ``data/metadata.json`` (``{"name": ...}``
    and, for a robot other than HRP-2, the model file's SHA-256 and fingerprint it was made
    with; ``{"name": "hrp2_legs"}`` for a dataset that names none). Raises
    :class:`DatasetFileError` naming the file when it cannot be read or its record is bad."""
    from demos.export import dataset_robot_record
    path = Path(folder) / "data" / "metadata.json"
    try:
        metadata = json.loads(path.read_text())
        if not isinstance(metadata, dict):
            raise ValueError(f"holds a {type(metadata).__name__}, not an object")
        return dataset_robot_record(metadata)
    except (OSError, ValueError) as exc:
        raise DatasetFileError(f"Minari metadata {path} could not be read: {exc}") from exc


def demonstrations_robot(path: str | Path) -> str | None:
    """The robot an ``.npz`` of :meth:`Demonstrations.save` names: its settings' ``"robot"``,
    HRP-2's for settings without one (``scripts/train.py`` records only another robot), None
    for a file without settings (it names no robot)."""
    settings = Demonstrations.read_settings(path)
    if settings is None:
        return None
    robot = settings.get("robot", "hrp2_legs")
    return robot if isinstance(robot, str) else None


def load_minari(source: str | Path, root: str | Path | None = None) -> Demonstrations:
    """All episodes of a Minari dataset (a folder or an id under ``root``, see
    :func:`minari_dataset_folder`) as :class:`Demonstrations`.

    Raises ``FileNotFoundError`` when there is no such dataset and :class:`DatasetFileError`
    naming the dataset's files when they cannot be read (a truncated HDF5 file, a damaged
    ``metadata.json``) or lack the expert's labels."""
    folder = minari_dataset_folder(source, root)
    files = ", ".join(str(f) for f in sorted((folder / "data").iterdir()) if f.is_file()) or "none"
    try:
        from minari.dataset.minari_dataset import MinariDataset
        dataset = MinariDataset(folder / "data")
        demos = from_episodes(dataset.iterate_episodes())
    except _UNREADABLE as exc:
        raise DatasetFileError(f"Minari dataset {folder} could not be read (its files: {files}; "
                               f"truncated or corrupt?): {type(exc).__name__}: {exc}") from exc
    return Demonstrations(*_checked(folder, *demos))


def load_demonstrations(source: str | Path, root: str | Path | None = None) -> Demonstrations:
    """An ``.npz`` path (:meth:`Demonstrations.save`), or a Minari dataset: a folder or an id
    under ``root`` (:func:`minari_dataset_folder`). Raises ``FileNotFoundError`` for a missing
    one and :class:`DatasetFileError` for one that cannot be read."""
    if str(source).endswith(".npz"):
        if not Path(source).exists():
            raise FileNotFoundError(f"demonstrations file {source} does not exist")
        return Demonstrations.load(source)
    path = Path(source)
    if path.is_file():
        hint = (f": here {path.parent.parent}" if path.parent.name == "data"
                and (path.parent.parent / "data").is_dir() else "")
        raise DatasetFileError(f"{path} is a file but not an .npz: give a demonstrations .npz, "
                               f"a Minari dataset folder (the one holding data/{hint}) or a "
                               "dataset id")
    return load_minari(source, root)


def settings_difference(saved: dict | None, wanted: dict) -> str:
    """The entries where two settings dicts differ, as ``key=saved (this run: wanted)``."""
    saved = saved or {}
    return ", ".join(f"{k}={saved.get(k)!r} (this run: {wanted.get(k)!r})"
                     for k in sorted(set(wanted) | set(saved)) if saved.get(k) != wanted.get(k))


def _episode_file(folder: Path, e: int) -> Path:
    return folder / f"episode_{e:05d}.npz"


def stored_episodes(folder: str | Path, settings: dict | None) -> dict[int, Path]:
    """The episode files :func:`collect_demonstrations` left in ``folder`` (episode index ->
    path), after checking that each was collected with ``settings``; raises
    :class:`DatasetFileError` naming the first that was not (another run's episodes)."""
    folder = Path(folder)
    found: dict[int, Path] = {}
    for f in sorted(folder.glob("episode_[0-9][0-9][0-9][0-9][0-9].npz")):
        e = int(f.stem.removeprefix("episode_"))
        have = Demonstrations.read_settings(f)
        want = {**(settings or {}), "episode": e}
        if have != want:
            raise DatasetFileError(f"{f} was collected with other settings: "
                                   f"{settings_difference(have, want)}; use another --out, or "
                                   "the same settings to resume")
        found[e] = f
    return found


def collect_demonstrations(env, n_episodes: int, noise_std: float = 0.05, seed: int = 0,
                           progress: bool = False, episodes_dir: str | Path | None = None,
                           settings: dict | None = None) -> Demonstrations:
    """Roll the env's expert out ``n_episodes`` times with DART noise ``noise_std``
    (:class:`envs.wrappers.ExpertNoiseInjection`), labelling each observation (the terminal
    one included) with ``expert_action()``; episode ``e`` is reset with seed ``seed + e``.

    The episodes are :func:`demos.walk.rollout`'s, the one rollout of the datasets: a
    demonstration collected here equals the same episode of a generated dataset.

    With ``episodes_dir``, each episode is saved there as it finishes (atomically, with
    ``settings`` and its index), and the episodes already there are read back instead of
    rolled out again: an interrupted collection resumes where it stopped, and, each episode
    being a function of its own seed, gives the same demonstrations as an uninterrupted one.
    ``settings`` describes what else makes an episode (the env's walks, random starts; the
    caller's to choose); a file saved with other settings raises :class:`DatasetFileError`."""
    from demos.walk import rollout
    from envs.wrappers import ExpertNoiseInjection
    wrapped = ExpertNoiseInjection(env, noise_std)
    folder = None if episodes_dir is None else Path(episodes_dir)
    done = {} if folder is None else stored_episodes(folder, settings)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_episodes, desc="demonstrations",
                   initial=sum(e in done for e in range(n_episodes)))
    parts = []
    try:
        for e in range(n_episodes):
            if e in done:
                parts.append(Demonstrations.load(done[e]))
                continue
            one = from_episodes([rollout(wrapped, seed + e)])
            one = Demonstrations(one.observations, one.labels, np.full(len(one), e, dtype=int))
            if folder is not None:
                one.save(_episode_file(folder, e), settings={**(settings or {}), "episode": e})
            parts.append(one)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    if not parts:
        raise ValueError("no episodes")
    return Demonstrations(np.concatenate([p.observations for p in parts]),
                          np.concatenate([p.labels for p in parts]),
                          np.concatenate([p.episode_ids for p in parts]))


__all__ = ["DatasetFileError", "Demonstrations", "collect_demonstrations", "dataset_robot",
           "dataset_sha256", "demonstrations_robot",
           "from_episodes", "load_demonstrations", "load_minari", "minari_dataset_folder",
           "settings_difference", "stored_episodes"]
