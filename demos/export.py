"""Assemble the finished walks of a run into a Minari dataset, with its references, summary,
dataset card (README.md) and figure.

Minari 0.5.4's ``DataCollector`` imports ``jax`` for a tree map; the dataset is created with
``minari.create_dataset_from_buffers`` (no episodes) instead, and the episodes are appended walk
by walk (``MinariStorage.update_episodes``: the HDF5 file is opened in append mode), so the
assembly holds one walk in memory at a time. The dataset's ``env_spec`` and ``eval_env_spec``
are :func:`dataset_env_spec`: ``recover_environment()`` gives the robot's env (``HRP2Walk-v0``,
``TalosWalk-v0``, ...) on the dataset's own references, wherever the folder is moved. Episodes
are numbered in walk order (walk 0's K episodes, then walk 1's, ...); each episode's metadata
(``dataset.storage.get_episode_metadata([i])``) ties it to its walk and reference:

=====================  ========================================================================
key                    meaning
=====================  ========================================================================
``seed``               the ``reset(seed=...)`` of the episode (replay: same env, same seed,
                       executed actions → same observations)
``walk_index``         index of the walk in the run
``episode_in_walk``    0..K−1
``reference_sha256``   :func:`demos.walk.reference_sha256` of the walk's reference
``reference_file``     its file, relative to the dataset folder: ``references/<sha256>.npz``
``start_time``         reference time the episode started at [s]
``fell``               whether the episode ended by a fall (it is kept: see below)
=====================  ========================================================================

Fallen episodes are **kept, flagged** (``terminations[-1]`` and ``fell``): an offline-RL learner
needs the terminal transitions, and an imitation learner can drop them with one test; dropping
them here would bias the dataset toward easy walks silently. Walks that could not be planned
have no episodes; they are listed in ``walks.jsonl`` and counted in ``summary.json``.

The dataset folder is built under a temporary root and renamed into place, so a dataset that
``minari.load_dataset`` opens is always complete.

**The robot.** ``summary.json`` holds ``robot``: :func:`robot_record` (name, model file and its
SHA-256, Pinocchio fingerprint). The Minari metadata (``data/metadata.json``, what the
dataset's hash covers) holds it under the key :data:`ROBOT_METADATA_KEY` for every robot but
HRP-2, whose datasets keep the metadata (and hash) they had before robots were data; a dataset
without the key is HRP-2's (:func:`dataset_robot_record`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from demos.distribution import DURATION_FIELDS
from demos.walk import (INFO_FIELDS, STATUS_CODES, WALK_INVALID_GAIT, WALK_OK,
                        WALK_PLANNING_FAILED, GenerationConfig, WalkRecord, finished_walks,
                        read_walk)

ALGORITHM_NAME = "ADMM consensus plan (Budhiraja et al. 2019) + inverse-dynamics expert, DART noise"
ROBOT_METADATA_KEY = "robot"
"""Key of :func:`robot_record` in a dataset's Minari metadata (absent: the HRP-2 legs)."""


def robot_record(robot) -> dict:
    """How a dataset names its robot (a name of ``envs.robots.ROBOTS`` or a ``Robot``): its
    ``name``, model ``file``, the file's ``sha256`` and the Pinocchio ``model_fingerprint``
    (``Robot.identity()``, what the references are checked against)."""
    from envs.robots import get_robot
    robot = get_robot(robot)
    identity = robot.identity()
    return {"name": robot.name, "file": robot.mjcf, "sha256": identity["robot_sha256"],
            "model_fingerprint": identity["model_fingerprint"]}


def dataset_robot_record(metadata: dict) -> dict:
    """The robot record of a dataset from its Minari metadata (``data/metadata.json``):
    :data:`ROBOT_METADATA_KEY`'s value, or ``{"name": "hrp2_legs"}`` when it has none (HRP-2's
    datasets, before and since robots were data). ``ValueError`` for a record without a name."""
    from demos.walk import DEFAULT_ROBOT
    record = metadata.get(ROBOT_METADATA_KEY)
    if record is None:
        return {"name": DEFAULT_ROBOT}
    if not isinstance(record, dict) or not isinstance(record.get("name"), str):
        raise ValueError(f"the dataset's metadata names its robot as {record!r}, not a record "
                         f"with a name")
    return record


@contextmanager
def _datasets_path(root: Path):
    """Point Minari at ``root`` (``MINARI_DATASETS_PATH``) for the duration of the block."""
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _walk_buffers(record: WalkRecord, first_id: int):
    """One walk's episodes as Minari ``EpisodeBuffer`` (ids from ``first_id``) and metadata."""
    from minari.data_collector import EpisodeBuffer
    buffers, metadata = [], []
    sha = record.reference_sha256
    for j, ep in enumerate(record.episodes):
        buffers.append(EpisodeBuffer(
            id=first_id + j, seed=ep.seed, observations=ep.observations,
            actions=ep.actions, rewards=ep.rewards, terminations=ep.terminations,
            truncations=ep.truncations, infos=dict(ep.infos)))
        metadata.append({"walk_index": record.index, "episode_in_walk": j,
                         "reference_sha256": sha, "reference_file": f"references/{sha}.npz",
                         "start_time": ep.start_time, "fell": ep.fell})
    return buffers, metadata


def summarise(walks: list[dict], config: GenerationConfig,
              status_counts: dict[int, int] | None = None) -> dict:
    """Counts and rates of the dataset (no timings: equal for equal datasets). ``walks``: each
    walk's outcome (``WalkRecord.summary()``, what ``walk.json`` holds); ``status_counts``:
    expert-status code → number of observations with it, over all episodes."""
    ok = [w for w in walks if w["status"] == WALK_OK]
    episodes = [e for w in ok for e in w["episodes"]]
    lengths = np.array([e["steps"] for e in episodes]) if episodes else np.zeros(0)
    fallen = sum(bool(e["fell"]) for e in episodes)
    counts = status_counts or {}
    n_status = sum(counts.values())
    return {
        "walks": len(walks), "walks_planned": len(ok),
        "walks_planning_failed": sum(w["status"] == WALK_PLANNING_FAILED for w in walks),
        "walks_invalid_gait": sum(w["status"] == WALK_INVALID_GAIT for w in walks),
        "planning_success_rate": len(ok) / len(walks) if walks else 0.0,
        "episodes": len(episodes), "episodes_fallen": int(fallen),
        "episode_success_rate": 1.0 - fallen / len(episodes) if episodes else 0.0,
        "walks_all_episodes_walked": sum(all(not e["fell"] for e in w["episodes"]) for w in ok),
        "steps": int(lengths.sum()),
        "episode_steps": ({"min": int(lengths.min()), "mean": float(lengths.mean()),
                           "max": int(lengths.max())} if len(lengths) else None),
        "control_step_s": 0.002 * config.frame_skip,
        "expert_status_fractions": {k: counts.get(v, 0) / n_status if n_status else 0.0
                                    for k, v in STATUS_CODES.items() if v},
    }


def _versions(robot="hrp2_legs") -> dict:
    """The installed versions a dataset was made with, its robot's env id and model file's
    SHA-256 (``robot``: a name of ``envs.robots.ROBOTS`` or a ``Robot``)."""
    from importlib import metadata

    import planner
    from envs.robots import get_robot
    robot = get_robot(robot)
    out = {"planner": planner.__version__}
    for dist in ("hrp2-consensus-walk", "minari", "mujoco", "crocoddyl", "gymnasium"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    out["env"] = robot.env_id
    out["robot_sha256"] = robot.sha256()
    return out


DATASET_ENV_ENTRY_POINT = "demos.export:dataset_env"


def dataset_env(dataset_id: str | None = None, dataset_dir: str | os.PathLike | None = None,
                **kwargs):
    """The robot's env on a dataset's own references: ``HRP2WalkEnv(reference=<dataset
    folder>/references, **kwargs)``, which draws one of them at each reset (``np_random``).

    The entry point of the datasets' ``env_spec`` and ``eval_env_spec``, so that
    ``dataset.recover_environment()`` gives this env. The spec names the dataset by its id,
    not by a path: the folder is found at ``make`` time where Minari finds the dataset
    (``MINARI_DATASETS_PATH``, else ``~/.minari/datasets``), so the folder may be moved with
    the variable pointed at its new parent. ``dataset_dir`` [path] overrides the look-up
    (``recover_environment(dataset_dir=...)``). ``kwargs``: ``HRP2WalkEnv`` keywords (the
    spec holds the run's ``GenerationConfig.env_kwargs()``, ``robot`` included for a robot other
    than HRP-2).
    """
    from envs.hrp2_walk import HRP2WalkEnv
    if dataset_dir is None:
        if dataset_id is None:
            raise ValueError("dataset_env needs dataset_id or dataset_dir")
        from minari.storage import get_dataset_path
        dataset_dir = get_dataset_path(dataset_id)
    references = Path(dataset_dir) / "references"
    if not references.is_dir():
        raise FileNotFoundError(
            f"no references/ folder in {dataset_dir} (dataset {dataset_id!r}): set "
            f"MINARI_DATASETS_PATH to the folder above the dataset's namespace, or pass "
            f"dataset_dir=")
    return HRP2WalkEnv(reference=str(references), **kwargs)


def dataset_env_spec(dataset_id: str, config: GenerationConfig):
    """The ``EnvSpec`` stored as the dataset's ``env_spec`` and ``eval_env_spec``: the robot's
    id (``HRP2Walk-v0``, ``TalosWalk-v0``, ...) made by :func:`dataset_env` with the run's env
    keywords and no ``TimeLimit`` (each reference truncates its own episodes)."""
    from gymnasium.envs.registration import EnvSpec

    from envs.robots import get_robot
    return EnvSpec(id=get_robot(config.robot).env_id, entry_point=DATASET_ENV_ENTRY_POINT,
                   max_episode_steps=None, disable_env_checker=True,
                   kwargs={"dataset_id": dataset_id, **config.env_kwargs()})


def _read_outcomes(done: dict[int, Path], n_walks: int, dataset_id: str) -> list[dict]:
    """Each walk's ``walk.json``, in index order, after checking its files' checksums."""
    from demos.walk import walk_damage
    walks = []
    for i in range(n_walks):
        reason = walk_damage(done[i])
        if reason is not None:
            raise RuntimeError(f"cannot assemble {dataset_id}: walk {i} ({done[i]}) is damaged: "
                               f"{reason}; run generate again, it re-runs the walk")
        walks.append(json.loads((done[i] / "walk.json").read_text()))
    return walks


def assemble_dataset(out: str | os.PathLike, dataset_id: str, config: GenerationConfig,
                     run: dict | None = None) -> dict:
    """Build ``out/<dataset_id>`` from the finished walks of the run; returns the summary.

    Streaming: the walks' outcomes (``walk.json``) are read first; then one walk at a time is
    read, its episodes appended to the Minari HDF5 file (``MinariStorage.update_episodes``,
    which appends) and its reference copied, so memory does not grow with the number of walks.
    """
    import minari
    from gymnasium import spaces

    from demos.generate import check_dataset_id, work_dir
    from demos.walk import DEFAULT_ROBOT
    from envs.hrp2_walk import observation_layout
    from envs.robots import get_robot

    robot = get_robot(config.robot)
    obs_dim = sum(size for _, size, _, _ in observation_layout(robot.nj))

    out = Path(out).resolve()  # Minari joins paths under MINARI_DATASETS_PATH: keep it absolute
    check_dataset_id(out, dataset_id)
    done = finished_walks(work_dir(out, dataset_id) / "walks")
    missing = [i for i in range(config.n_walks) if i not in done]
    if missing:
        raise RuntimeError(f"cannot assemble {dataset_id}: walks {missing[:10]} "
                           f"{'...' if len(missing) > 10 else ''}are not finished; run again")
    walks = _read_outcomes(done, config.n_walks, dataset_id)
    if not any(w["status"] == WALK_OK and w["episodes"] for w in walks):
        raise RuntimeError(f"cannot assemble {dataset_id}: none of the {len(walks)} walks "
                           f"was planned (see {work_dir(out, dataset_id) / 'walks'})")
    out.mkdir(parents=True, exist_ok=True)
    for stale in list(out.glob(".assembly-*")) + list(out.glob(".old-*")):  # a killed assembly's
        shutil.rmtree(stale, ignore_errors=True)
    tmp_root = Path(tempfile.mkdtemp(dir=out, prefix=".assembly-"))
    try:
        tmp_dataset = tmp_root / dataset_id
        status_counts: dict[int, int] = {}
        with _datasets_path(tmp_root), warnings.catch_warnings():
            # (Minari's advice to set a code permalink and an author email)
            warnings.filterwarnings("ignore", category=UserWarning, module="minari.utils")
            dataset = minari.create_dataset_from_buffers(
                dataset_id, [], env=None,
                observation_space=spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64),
                action_space=spaces.Box(-1.0, 1.0, (robot.nj,), np.float32),
                algorithm_name=ALGORITHM_NAME, data_format="hdf5",
                description=(f"{robot.title} walking ADMM-planned walks in {robot.env_id}; "
                             "actions: executed (expert + DART noise), infos['expert_action']: "
                             "clean labels; each episode's reference in references/ (see "
                             "README.md)"),
                author="hrp2-consensus-walk", requirements=["hrp2-consensus-walk"])
            storage = dataset.storage
            spec = dataset_env_spec(dataset_id, config).to_json()
            storage.update_metadata({"env_spec": spec, "eval_env_spec": spec})
            if robot.name != DEFAULT_ROBOT:  # (HRP-2's metadata: as before robots, see above)
                storage.update_metadata({ROBOT_METADATA_KEY: robot_record(robot)})
            refs = tmp_dataset / "references"
            refs.mkdir(parents=True, exist_ok=True)
            n_episodes = 0
            for i, walk in enumerate(walks):
                if walk["status"] != WALK_OK:
                    continue
                record = read_walk(done[i])
                buffers, metadata = _walk_buffers(record, n_episodes)
                storage.update_episodes(buffers)
                storage.update_episode_metadata(metadata, range(n_episodes, n_episodes + len(buffers)))
                n_episodes += len(buffers)
                for ep in record.episodes:
                    codes, counts = np.unique(ep.infos["expert_status"], return_counts=True)
                    for code, count in zip(codes.tolist(), counts.tolist()):
                        status_counts[code] = status_counts.get(code, 0) + count
                path = refs / f"{walk['reference_sha256']}.npz"
                if not path.exists():
                    shutil.copyfile(done[i] / "reference.npz", path)
                del record, buffers
        summary = {"dataset_id": dataset_id, **summarise(walks, config, status_counts),
                   "robot": robot_record(robot), "versions": _versions(robot), "run": run or {}}
        _write_beside(tmp_dataset, walks, config, summary)
        final = out / dataset_id
        final.parent.mkdir(parents=True, exist_ok=True)
        # namespace metadata files Minari wrote (one per namespace level), if missing at out
        for meta in tmp_root.rglob("namespace_metadata.json"):
            target = out / meta.relative_to(tmp_root)
            if not target.exists():
                shutil.copy2(meta, target)
        old = None
        if final.exists():
            old = Path(tempfile.mkdtemp(dir=out, prefix=".old-"))
            os.rename(final, old / "dataset")
        os.rename(tmp_dataset, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
    return summary


def _write_beside(folder: Path, walks: list[dict], config: GenerationConfig,
                  summary: dict) -> None:
    with open(folder / "walks.jsonl", "w") as f:
        for walk in walks:
            s = {k: v for k, v in walk.items()
                 if k not in ("plan_seconds", "rollout_seconds", "files")}
            f.write(json.dumps(s, sort_keys=True) + "\n")
    generation = {"config": config.to_dict(), "env_kwargs": config.env_kwargs(),
                  "info_fields": INFO_FIELDS, "expert_status_codes": STATUS_CODES}
    (folder / "generation.json").write_text(json.dumps(generation, indent=1, sort_keys=True))
    (folder / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True))
    (folder / "README.md").write_text(dataset_card(summary, config))
    plot_walks(walks, config, folder / "walks.png")


def dataset_card(summary: dict, config: GenerationConfig) -> str:
    """The dataset folder's README.md: distribution, counts, rates, lengths, versions, fields."""
    from envs.hrp2_walk import observation_layout
    from envs.robots import get_robot
    robot = get_robot(config.robot)
    obs_dim = sum(size for _, size, _, _ in observation_layout(robot.nj))
    dist = config.distribution
    lines = [f"# {summary['dataset_id']}", "",
             f"Walks of the {robot.title} sampled from a distribution of gaits, each planned with "
             "the ADMM consensus planner (centroidal + whole-body, Budhiraja et al. ICRA 2019) and "
             f"rolled out {config.episodes_per_walk} times in `{robot.env_id}` by its "
             "inverse-dynamics expert with DART noise injection: the executed action is the "
             f"expert's label plus N(0, {config.noise_std}²) per joint; the clean label is "
             "`infos['expert_action']`.", "",
             "## Walk distribution (uniform; durations on the dt grid)", "",
             "| parameter | low | high |", "|---|---|---|"]
    for name, (low, high) in dist.ranges().items():
        lines.append(f"| `{name}` | {low} | {high} |")
    lines += [f"| `dt` | {dist.dt} | {dist.dt} |", "",
              f"Seed {config.seed}; reset noise ±{config.reset_noise_scale}; random start "
              f"probability {config.random_start}; control step {summary['control_step_s']} s; "
              f"ADMM iteration cap {config.max_admm_iterations or 'planner default'}; domain "
              f"randomisation {'on' if config.domain_randomization else 'off'}; pushes "
              f"{'on' if config.push else 'off'}.", "",
              "## Counts", "", "| what | value |", "|---|---|"]
    lengths = summary["episode_steps"] or {}
    for label, value in [
            ("walks sampled", summary["walks"]), ("walks planned", summary["walks_planned"]),
            ("planning failed (PlanningError)", summary["walks_planning_failed"]),
            ("invalid gait (ValueError)", summary["walks_invalid_gait"]),
            ("planning success rate", f"{summary['planning_success_rate']:.3f}"),
            ("episodes", summary["episodes"]), ("episodes fallen (kept, flagged)",
                                                summary["episodes_fallen"]),
            ("episode success rate (walked to the end)", f"{summary['episode_success_rate']:.3f}"),
            ("steps", summary["steps"]),
            ("episode length min / mean / max [steps]",
             f"{lengths.get('min')} / {lengths.get('mean', 0):.1f} / {lengths.get('max')}"),
            ("expert QP optimal / relaxed / failed",
             " / ".join(f"{v:.3f}" for v in summary["expert_status_fractions"].values()))]:
        lines.append(f"| {label} | {value} |")
    lines += ["", "## Versions", "", "| package | version |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in summary["versions"].items()]
    lines += ["", "## Files", "",
              "- `data/`, `metadata.json`: the Minari dataset (`minari.load_dataset(ID)` with "
              "`MINARI_DATASETS_PATH` set to the folder above the namespace).",
              "- `references/<sha256>.npz`: each walk's `WalkingReference` (`planner/reference.py`).",
              "- `walks.jsonl`: one line per sampled walk: gait, status, reason, reference hash, "
              "episodes.", "- `generation.json`: the generation config (distribution included) and "
              "the env keywords.", "- `summary.json`, `walks.png`: counts and the figure.", "",
              "## The environment", "",
              "`dataset.recover_environment()` (and `recover_environment(eval_env=True)`) gives "
              f"`{robot.env_id}` with this run's env keywords (`generation.json`), drawing one of "
              "this folder's `references/` at each reset. The env spec names the dataset by its "
              "id, not by a path: the folder is found where Minari finds the dataset, so after "
              "moving it set `MINARI_DATASETS_PATH` to the folder above its namespace (or pass "
              "`recover_environment(dataset_dir=...)`). Needs this project installed "
              "(`demos.export:dataset_env`). The exact env of one episode (its own reference) "
              "is `demos.export.episode_env(folder, metadata)`: `reset(seed=metadata['seed'])` "
              "then stepping the episode's `actions` reproduces its observations.", "",
              "## Fields", "", f"- `observations` (T+1, {obs_dim}): `envs.hrp2_walk.OBS_LAYOUT`.",
              f"- `actions` (T, {robot.nj}): executed normalised torques (label + noise, clipped).",
              "- `rewards`, `terminations` (fell), `truncations` (reference ended): (T,).",
              "- episode metadata: `seed`, `walk_index`, `episode_in_walk`, `reference_sha256`, "
              "`reference_file`, `start_time`, `fell`.", "- `infos` (per observation):"]
    lines += [f"  - `{k}`: {v}" for k, v in INFO_FIELDS.items()]
    lines += ["", "![walks](walks.png)", ""]
    return "\n".join(lines)


def plot_walks(walks: list[dict], config: GenerationConfig, path: Path) -> Path:
    """PNG: each sampled parameter against the walk index, coloured by outcome (all episodes
    walked / some fell / planning failed / gait refused by the validator), and each walk's
    fraction of fallen episodes."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from planner.plots import save_figure

    names = [n for n, (low, high) in config.distribution.ranges().items()]
    n_panels = len(names) + 1
    cols = 3
    rows = -(-n_panels // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    index = np.array([w["index"] for w in walks])

    def outcome(w: dict) -> str:
        if w["status"] == WALK_INVALID_GAIT:
            return "gait refused"
        if w["status"] != WALK_OK:
            return "planning failed"
        return ("some episodes fell" if any(e["fell"] for e in w["episodes"])
                else "all episodes walked")

    colours = {"all episodes walked": "tab:green", "some episodes fell": "tab:orange",
               "planning failed": "tab:red", "gait refused": "tab:gray"}
    kinds = np.array([outcome(w) for w in walks])
    for ax, name in zip(axes.flat, names):
        values = np.array([w["gait"][name] for w in walks], dtype=float)
        for kind, colour in colours.items():
            sel = kinds == kind
            if sel.any():
                ax.scatter(index[sel], values[sel], s=12, c=colour, label=kind)
        unit = ("" if name == "n_steps" else " [s]" if name in DURATION_FIELDS
                else " [deg]" if name == "turn" else " [m]")
        ax.set_title(name + unit, fontsize=9)
        ax.set_xlabel("walk index", fontsize=8)
    ax = axes.flat[len(names)]
    fallen = [np.mean([e["fell"] for e in w["episodes"]]) if w["episodes"] else np.nan
              for w in walks]
    ax.bar(index, fallen, color="tab:orange")
    ax.set_ylim(0, 1)
    ax.set_title("fraction of episodes fallen", fontsize=9)
    ax.set_xlabel("walk index", fontsize=8)
    for ax in list(axes.flat)[n_panels:]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    return save_figure(fig, path, dpi=90)


def episode_env(dataset_dir: str | os.PathLike, episode_metadata: dict):
    """The bare ``HRP2WalkEnv`` an episode was recorded in (its robot and reference, the run's
    env keywords): ``reset(seed=metadata['seed'])`` then stepping the episode's ``actions``
    reproduces its observations."""
    from demos.walk import GenerationConfig, make_env
    from planner.reference import WalkingReference
    folder = Path(dataset_dir)
    generation = json.loads((folder / "generation.json").read_text())
    config = GenerationConfig.from_dict(generation["config"])
    reference = WalkingReference.load(folder / episode_metadata["reference_file"])
    return make_env(reference, config, noise=False)


__all__ = ["assemble_dataset", "summarise", "dataset_card", "plot_walks", "episode_env",
           "dataset_env", "dataset_env_spec", "robot_record", "dataset_robot_record",
           "ROBOT_METADATA_KEY"]
