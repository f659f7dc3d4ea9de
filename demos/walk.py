"""One walk of a dataset: sample its gait, plan it with ADMM, roll the expert out on it, store it.

:func:`run_walk` is the unit of work every backend runs (in this process, in a process pool or
as a Ray task): a pure function of the :class:`GenerationConfig` and the walk's index, so the
dataset does not depend on the number of workers, the backend or the order walks finish in.
:func:`write_walk` stores its :class:`WalkRecord` atomically (a folder written under a temporary
name, then renamed), :func:`read_walk` reads it back.

Glossary of an episode (T env steps of ``frame_skip × timestep`` = 20 ms; arrays aligned as
Minari aligns them: ``observations[k]`` is the state before action ``k``):

==================  ============  ==============================================================
field               shape         meaning
==================  ============  ==============================================================
``observations``    (T+1, D)      env observations, D = the env's observation size
                                  (``envs.hrp2_walk.observation_layout(nj)``), reset first
``actions``         (T, nj)       the action executed at ``observations[k]``: the expert's clean
                                  label plus N(0, ``noise_std``²) noise, clipped to [−1, 1]
                                  (normalised torques, the robot's ``joint_names`` order; nj = 12
                                  for the three robots of ``envs.robots``)
``rewards``         (T,)          env reward of step k, in [0, 1]
``terminations``    (T,)          True at the step where the robot fell (last step only)
``truncations``     (T,)          True at the step where the reference ended (last step only)
``infos[...]``      (T+1, ...)    per observation, see :data:`INFO_FIELDS`
==================  ============  ==============================================================

**Robots.** ``GenerationConfig.robot`` names the robot (``envs.robots.ROBOTS``): it is planned
with ``robot.planner_arguments()`` and ``robot.planner_settings()``, its gaits checked against
its legs' reach and soles, and rolled out in ``HRP2WalkEnv(robot=...)``. HRP-2's legs are the default, and a config of HRP-2
writes what it wrote before robots were data, to the byte where runs are deterministic
(``config.json``, each walk's ``episodes.npz``, the Minari ``data/``): the robot is left out of
the files where it is HRP-2 (:meth:`GenerationConfig.to_dict`, :meth:`GenerationConfig.env_kwargs`),
and read back as HRP-2 where absent.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from demos.distribution import WalkDistribution
from planner.errors import PlanningError
from planner.gait import GaitParameters
from planner.reference import ARRAY_KEYS, WalkingReference

STATUS_CODES = {"none": 0, "optimal": 1, "relaxed": 2, "failed": 3}
"""``infos["expert_status"]`` codes of the expert's QP outcome (``envs.expert``)."""
INFO_FIELDS: dict[str, str] = {
    "time": "(T+1,) reference time of the observation [s]",
    "expert_action": "(T+1, 12) float32, the expert's clean label at the observation "
                     "(normalised torque; the DART label to clone)",
    "expert_status": "(T+1,) int8, outcome of the expert QP giving that label: "
                     + ", ".join(f"{v} {k}" for k, v in STATUS_CODES.items() if v),
    "expert_slack": "(T+1,) ‖slack‖∞ of the expert's stance rows [m/s², rad/s²] (0 if none)",
    "reference_contacts": "(T+1, 2) bool, the reference's contact flags [left, right]",
    "sole_contacts": "(T+1, 2) bool, whether each sole [left, right] touches the floor in the "
                     "simulation",
    "com_error_m": "(T+1,) ‖CoM − reference CoM‖ [m]",
    "sole_error_m": "(T+1,) mean over both soles of ‖sole − reference sole‖ [m]",
    "joint_error_rad": "(T+1,) RMS joint-angle error [rad]",
    "base_orientation_error_rad": "(T+1,) angle between base and reference base [rad]",
    "base_position_error_m": "(T+1,) ‖base − reference base‖ [m]",
    "fell": "(T+1,) bool, the env's fall test at the observation",
}
"""The per-observation ``infos`` of every episode, with shape, unit and meaning."""
_ENV_INFO_KEYS = ("time", "com_error_m", "sole_error_m", "joint_error_rad",
                  "base_orientation_error_rad", "base_position_error_m", "fell")
_EPISODE_STREAM = 0x7E95
WALK_OK, WALK_PLANNING_FAILED, WALK_INVALID_GAIT = "ok", "planning_failed", "invalid_gait"
DEFAULT_ROBOT = "hrp2_legs"
"""The robot of a config that names none (``envs.robots.HRP2_LEGS``, the env's default)."""


@dataclass(frozen=True)
class GenerationConfig:
    """Everything that defines a dataset's contents (what ``--seed`` and the rest pick).

    Two runs with equal configs write the same dataset, whatever their workers or backend.
    """

    n_walks: int
    """Number of walks sampled (walk indices 0..n_walks−1)."""
    seed: int = 0
    """Seeds every walk's gait (:meth:`WalkDistribution.sample`) and episode."""
    episodes_per_walk: int = 4
    """K, expert episodes rolled out on each planned walk."""
    distribution: WalkDistribution = WalkDistribution()
    noise_std: float = 0.05
    """DART noise on the executed action, N(0, σ²) per joint in normalised torque (README:
    the behaviour-clone experiments of issue 9 used 0.05)."""
    reset_noise_scale: float = 0.01
    """Env ``reset_noise_scale``: uniform ±scale on joint angles [rad] and velocities at reset."""
    random_start: float = 0.5
    """Env ``random_start``: probability that an episode starts at a random reference time."""
    frame_skip: int = 10
    """Env ``frame_skip`` (10: a 20 ms control step)."""
    domain_randomization: bool = False
    """Env ``domain_randomization`` at its default ranges (floor friction, link masses and CoMs,
    actuator strength, drawn at each reset from the episode's seed)."""
    push: bool = False
    """Env ``push`` at its defaults (random horizontal pushes on the base)."""
    max_admm_iterations: int | None = None
    """Cap on ADMM iterations (None: ``ADMMSettings.max_iterations``, with its stopping test)."""
    expert_time_limit: float = 1e6
    """[s] the expert's ``SolverSettings.time_limit``. The env's default (10 ms) stops a solve
    by wall-clock time, which would make labels depend on the machine's load; a dataset keeps
    only the iteration caps, so it is reproducible (each call is still bounded by them)."""
    robot: str = DEFAULT_ROBOT
    """Name of the robot walked (a key of ``envs.robots.ROBOTS``). The distribution's default
    step-width range follows it (``WalkDistribution.for_robot``: the robot's step width ± 2 cm,
    resolved at construction, so ``distribution`` is the one sampled); other ranges are kept."""

    def __post_init__(self) -> None:
        for name in ("n_walks", "episodes_per_walk", "frame_skip"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        if isinstance(self.random_start, bool) or not isinstance(self.random_start, (int, float)) \
                or not 0.0 <= self.random_start <= 1.0:
            raise ValueError(f"random_start must be in [0, 1], got {self.random_start!r}")
        for name in ("noise_std", "reset_noise_scale"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not isinstance(self.distribution, WalkDistribution):
            raise ValueError(f"distribution must be a WalkDistribution, got {self.distribution!r}")
        cap = self.max_admm_iterations
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or cap < 1):
            raise ValueError(f"max_admm_iterations must be None or an integer >= 1, got {cap!r}")
        limit = self.expert_time_limit
        if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not limit > 0:
            raise ValueError(f"expert_time_limit must be a number > 0 [s], got {limit!r}")
        for name in ("domain_randomization", "push"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        from envs.robots import ROBOTS
        if not isinstance(self.robot, str) or self.robot not in ROBOTS:
            raise ValueError(f"robot must be one of {', '.join(ROBOTS)}, got {self.robot!r}")
        # (frozen: the resolved distribution is set once, here)
        object.__setattr__(self, "distribution", self.distribution.for_robot(self.robot))

    def env_kwargs(self) -> dict:
        """Keywords of ``HRP2WalkEnv`` (besides ``reference``) every episode is rolled out with;
        ``robot`` for a robot other than HRP-2 (the env's default, left out so that HRP-2's
        dataset metadata, which stores these keywords, stays what it was)."""
        robot = {} if self.robot == DEFAULT_ROBOT else {"robot": self.robot}
        return {"reset_noise_scale": self.reset_noise_scale, "random_start": self.random_start,
                "frame_skip": self.frame_skip,
                "domain_randomization": self.domain_randomization, "push": self.push,
                "expert_solver": {"time_limit": self.expert_time_limit}, **robot}

    def episode_seed(self, index: int, episode: int) -> int:
        """Seed of ``reset`` for episode ``episode`` of walk ``index`` (from the indices only)."""
        state = np.random.SeedSequence([_EPISODE_STREAM, self.seed, int(index), int(episode)])
        return int(state.generate_state(1, np.uint32)[0])

    def to_dict(self) -> dict:
        """The config as JSON-able data (``config.json``, ``generation.json``); ``robot`` only
        for a robot other than HRP-2, so that HRP-2's files are those written before robots were
        data and a run of then resumes (:meth:`from_dict` reads an absent robot as HRP-2)."""
        out = asdict(self)
        out["distribution"] = self.distribution.to_dict()
        if self.robot == DEFAULT_ROBOT:
            del out["robot"]
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "GenerationConfig":
        data = dict(data)
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"generation config has unknown keys {sorted(unknown)}")
        data["distribution"] = WalkDistribution.from_dict(data.get("distribution", {}))
        return cls(**data)


@dataclass
class EpisodeRecord:
    """One expert episode on a walk (see the module glossary for the arrays)."""

    seed: int
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    infos: dict[str, np.ndarray]

    @property
    def n_steps(self) -> int:
        return len(self.rewards)

    @property
    def fell(self) -> bool:
        return bool(self.terminations[-1])

    @property
    def start_time(self) -> float:
        return float(self.infos["time"][0])

    def summary(self) -> dict:
        return {"seed": self.seed, "steps": self.n_steps, "start_time": self.start_time,
                "fell": self.fell, "return": float(self.rewards.sum())}


@dataclass
class WalkRecord:
    """A finished walk: its gait, what happened, its reference and episodes, and timings."""

    index: int
    gait: GaitParameters
    status: str
    """``"ok"``, ``"planning_failed"`` (the ADMM planner raised ``PlanningError``) or
    ``"invalid_gait"`` (the gait validator rejected it before any solver ran,
    :class:`InvalidGait`)."""
    reason: str = ""
    """Why the walk failed (the exception's message), empty when ok."""
    reference: WalkingReference | None = None
    episodes: list[EpisodeRecord] = field(default_factory=list)
    plan_seconds: float = 0.0
    rollout_seconds: float = 0.0

    @property
    def reference_sha256(self) -> str | None:
        return None if self.reference is None else reference_sha256(self.reference)

    def summary(self) -> dict:
        """The walk's outcome as JSON-able data (``walk.json``)."""
        return {"index": self.index, "gait": self.gait.to_dict(), "status": self.status,
                "reason": self.reason, "reference_sha256": self.reference_sha256,
                "episodes": [e.summary() for e in self.episodes],
                "plan_seconds": self.plan_seconds, "rollout_seconds": self.rollout_seconds}


def reference_sha256(reference: WalkingReference) -> str:
    """SHA-256 of a reference's arrays (``planner.reference.ARRAY_KEYS``: name, dtype, shape,
    bytes). ``meta`` is left out: it holds solve timings, which differ between runs of the same
    plan; every array is the plan itself."""
    digest = hashlib.sha256()
    for key in ARRAY_KEYS:
        arr = np.ascontiguousarray(getattr(reference, key))
        digest.update(f"{key}:{arr.dtype.str}:{arr.shape};".encode())
        digest.update(arr.tobytes())
    return digest.hexdigest()


# ---------------------------------------------------------------------- running one walk
@functools.lru_cache(maxsize=4)
def _planner_arguments(robot: str = DEFAULT_ROBOT) -> dict:
    """``plan_walk``'s robot arguments (``Robot.planner_arguments()``) for the robot named
    ``robot``, built once per process and robot."""
    from envs.robots import get_robot
    return get_robot(robot).planner_arguments()


class InvalidGait(ValueError):
    """The gait validator (:func:`planner.gait.build_gait`) rejected a sampled gait: the walk is
    recorded as ``invalid_gait``. Any other ``ValueError`` is a bad setting and stops the run."""


def _leg_length(model, right_sole: str) -> float:
    """Hip-to-sole distance [m] of the straight right leg (its sole frame ``right_sole``) at the
    neutral configuration: the bound ``planner.gait.validate`` takes (the planner measures it
    the same way, from the sole frame to the first joint of its leg)."""
    import pinocchio as pin
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    frame = model.getFrameId(right_sole)
    joint = model.frames[frame].parentJoint
    while model.parents[joint] > 1:
        joint = model.parents[joint]
    return float(np.linalg.norm(data.oMf[frame].translation - data.oMi[joint].translation))


@functools.lru_cache(maxsize=4)
def _gait_bounds(robot: str = DEFAULT_ROBOT) -> dict:
    args = _planner_arguments(robot)
    return {"leg_length": _leg_length(args["model"], args["right_sole"]),
            "sole_half_size": args["sole_half_size"]}


def check_gait(gait: GaitParameters, robot: str = DEFAULT_ROBOT) -> None:
    """Raise :class:`InvalidGait` when ``planner.gait.build_gait`` rejects ``gait`` for the
    legs of ``robot`` (a name of ``envs.robots.ROBOTS``; HRP-2's by default): parameter ranges,
    step length against the legs' reach, sole clearance of turns and sideways steps; its
    message is the validator's. Runs before any solver."""
    from planner.gait import build_gait
    try:
        build_gait(gait, **_gait_bounds(robot))
    except ValueError as exc:
        raise InvalidGait(str(exc)) from exc


def planning_cost(gait: GaitParameters, robot: str = DEFAULT_ROBOT) -> float:
    """A walk's expected planning time in arbitrary units, for scheduling only: its duration
    in time steps (the knots of both problems; a walk's planning time grows with them), 0 for
    a gait :func:`check_gait` refuses for ``robot`` (refused in milliseconds)."""
    try:
        check_gait(gait, robot)
    except InvalidGait:
        return 0.0
    duration = (gait.initial_double_support + gait.n_steps * gait.single_support
                + (gait.n_steps - 1) * gait.double_support + gait.final_double_support)
    return duration / gait.dt


def planning_order(config: GenerationConfig, indices) -> list[int]:
    """``indices`` longest expected walk first (:func:`planning_cost`; ties by index), the
    order a pool of workers is fed in so that no long walk starts last while the other workers
    idle (the longest-processing-time rule). The walks themselves do not depend on it."""
    cost = {int(i): planning_cost(config.distribution.sample(config.seed, int(i)), config.robot)
            for i in indices}
    return sorted(cost, key=lambda i: (-cost[i], i))


def plan(gait: GaitParameters, config: GenerationConfig) -> WalkingReference:
    """Plan ``gait`` for ``config.robot`` with ADMM and the robot's planner settings
    (``Robot.planner_settings()``: the defaults for HRP-2; ``config.max_admm_iterations`` caps
    the ADMM loop); raises ``PlanningError`` when a subproblem fails."""
    from envs.robots import get_robot
    from planner.admm import plan_walk
    cap = config.max_admm_iterations
    settings = get_robot(config.robot).planner_settings(
        **({} if cap is None else {"admm": {"max_iterations": cap}}))
    return plan_walk(**_planner_arguments(config.robot), gait=gait, settings=settings).reference


def _sole_contacts(env) -> np.ndarray:
    """(2,) bool: whether each sole geom [left, right] of the env's robot touches the floor now
    (a sole touching the other leg is not a floor contact)."""
    import mujoco

    from envs.robots import FLOOR_GEOM
    ids = [mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in env.robot.sole_geoms]
    floor = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
    pairs = env.data.contact.geom[:env.data.ncon]
    on_floor = pairs[(pairs == floor).any(axis=1)]
    return np.array([bool(np.any(on_floor == g)) for g in ids])


def rollout(env, seed: int) -> EpisodeRecord:
    """One episode of ``env`` (an ``ExpertNoiseInjection`` around ``HRP2WalkEnv``) from
    ``reset(seed=seed)`` to termination or truncation."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    observations, infos = [obs], [info]
    actions, rewards, terminations, truncations = [], [], [], []
    labels, statuses, slacks, soles = [], [], [], [_sole_contacts(base)]
    while True:
        obs, reward, terminated, truncated, info = env.step(None)
        # the step's label and status are the expert's at the observation it started from
        labels.append(info["expert_action"])
        statuses.append(STATUS_CODES[info["expert_status"]])
        slacks.append(info["expert_slack"])
        actions.append(info["executed_action"])
        observations.append(obs)
        infos.append(info)
        soles.append(_sole_contacts(base))
        rewards.append(reward)
        terminations.append(terminated)
        truncations.append(truncated)
        if terminated or truncated:
            break
    labels.append(base.expert_action())  # the label at the last observation
    status = base.expert.last_status
    statuses.append(STATUS_CODES[status.status])
    slacks.append(status.slack)
    observations = np.array(observations)
    out = {key: np.array([i[key] for i in infos]) for key in _ENV_INFO_KEYS}
    out["fell"] = out["fell"].astype(bool)
    out.update(expert_action=np.array(labels, dtype=np.float32),
               expert_status=np.array(statuses, dtype=np.int8),
               expert_slack=np.array(slacks, dtype=float),
               reference_contacts=observations[:, base.obs_slices["contacts"]] > 0.5,
               sole_contacts=np.array(soles, dtype=bool))
    return EpisodeRecord(seed=int(seed), observations=observations,
                         actions=np.array(actions, dtype=np.float32),
                         rewards=np.array(rewards, dtype=float),
                         terminations=np.array(terminations, dtype=bool),
                         truncations=np.array(truncations, dtype=bool),
                         infos={key: out[key] for key in INFO_FIELDS})


def make_env(reference: WalkingReference, config: GenerationConfig, noise: bool = True):
    """The env episodes of ``config`` are rolled out in (``HRP2WalkEnv`` of ``config.robot``;
    ``noise``: inside ``ExpertNoiseInjection``; without it, the bare env, for replaying executed
    actions)."""
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.wrappers import ExpertNoiseInjection
    env = HRP2WalkEnv(reference=reference, **config.env_kwargs())
    return ExpertNoiseInjection(env, config.noise_std) if noise else env


def run_walk(config: GenerationConfig, index: int) -> WalkRecord:
    """Walk ``index`` of ``config``: sample, check the gait (for ``config.robot``), plan, roll
    out K episodes.

    A walk that cannot be planned does not raise: the record says why (``status``,
    ``reason``): ``invalid_gait`` when :func:`check_gait` rejects the sampled gait,
    ``planning_failed`` when the planner raises ``PlanningError``. Any other exception (a bad
    setting, a bug) propagates and stops the run."""
    gait = config.distribution.sample(config.seed, index)
    start = time.perf_counter()
    try:
        check_gait(gait, config.robot)
    except InvalidGait as exc:
        return WalkRecord(index, gait, WALK_INVALID_GAIT, f"ValueError: {exc}",
                          plan_seconds=time.perf_counter() - start)
    try:
        reference = plan(gait, config)
    except PlanningError as exc:
        return WalkRecord(index, gait, WALK_PLANNING_FAILED, f"PlanningError: {exc}",
                          plan_seconds=time.perf_counter() - start)
    plan_seconds = time.perf_counter() - start
    start = time.perf_counter()
    env = make_env(reference, config)
    episodes = [rollout(env, config.episode_seed(index, j)) for j in range(config.episodes_per_walk)]
    env.close()
    return WalkRecord(index, gait, WALK_OK, "", reference, episodes, plan_seconds,
                      time.perf_counter() - start)


# ---------------------------------------------------------------------- storage
def walk_dir_name(index: int) -> str:
    return f"walk_{index:06d}"


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_synced(path: Path, write) -> None:
    with open(path, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def write_walk(walks_dir: Path, record: WalkRecord) -> Path:
    """Write ``record`` to ``walks_dir/walk_<index>/`` atomically: ``walk.json`` (outcome,
    gait, reason, timings, and ``files``: the SHA-256 of each other file), and for a planned
    walk ``reference.npz`` and ``episodes.npz`` (``ep<j>_<field>`` and ``ep<j>_info_<key>``
    arrays). The folder is filled under a temporary name and renamed: a reader (or a resumed
    run) sees the whole walk or nothing; an interruption (an exception, SIGTERM turned into
    one) removes the temporary folder. A walk that is already there is left as it is (never
    written twice)."""
    walks_dir = Path(walks_dir)
    walks_dir.mkdir(parents=True, exist_ok=True)
    final = walks_dir / walk_dir_name(record.index)
    if final.exists():
        return final
    tmp = Path(tempfile.mkdtemp(dir=walks_dir, prefix=f".tmp-{final.name}-"))
    try:
        files = {}
        if record.reference is not None:
            record.reference.save(tmp / "reference.npz")
            arrays = {}
            for j, ep in enumerate(record.episodes):
                for name in ("observations", "actions", "rewards", "terminations", "truncations"):
                    arrays[f"ep{j}_{name}"] = getattr(ep, name)
                for key, value in ep.infos.items():
                    arrays[f"ep{j}_info_{key}"] = value
                arrays[f"ep{j}_seed"] = np.array(ep.seed)
            _write_synced(tmp / "episodes.npz", lambda f: np.savez(f, **arrays))
            files = {name: file_sha256(tmp / name) for name in ("reference.npz", "episodes.npz")}
        summary = {**record.summary(), "files": files}
        _write_synced(tmp / "walk.json",
                      lambda f: f.write(json.dumps(summary, indent=1, sort_keys=True).encode()))
        os.rename(tmp, final)  # atomic on POSIX; fails if another writer got there first
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
        if not final.exists():
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def walk_damage(path: Path) -> str | None:
    """Why the walk folder ``path`` cannot be used, or None when it is whole: ``walk.json``
    unreadable or without checksums, a file missing, or a file whose SHA-256 differs from the
    one recorded when it was written (e.g. truncated)."""
    path = Path(path)
    try:
        summary = json.loads((path / "walk.json").read_text())
    except (OSError, ValueError) as exc:
        return f"walk.json unreadable ({exc})"
    files = summary.get("files")
    if not isinstance(files, dict):
        return "walk.json has no file checksums"
    expected = {"reference.npz", "episodes.npz"} if summary.get("status") == WALK_OK else set()
    if set(files) != expected:
        return f"walk.json lists files {sorted(files)}, expected {sorted(expected)}"
    for name, sha in files.items():
        if not (path / name).is_file():
            return f"{name} is missing"
        if file_sha256(path / name) != sha:
            return f"{name} does not match its SHA-256 in walk.json (damaged or truncated)"
    return None


def read_walk(path: Path) -> WalkRecord:
    """Read a walk written by :func:`write_walk`."""
    path = Path(path)
    summary = json.loads((path / "walk.json").read_text())
    record = WalkRecord(summary["index"], GaitParameters(**summary["gait"]), summary["status"],
                        summary["reason"], plan_seconds=summary["plan_seconds"],
                        rollout_seconds=summary["rollout_seconds"])
    if summary["status"] == WALK_OK:
        record.reference = WalkingReference.load(path / "reference.npz")
        with np.load(path / "episodes.npz", allow_pickle=False) as data:
            for j in range(len(summary["episodes"])):
                record.episodes.append(EpisodeRecord(
                    seed=int(data[f"ep{j}_seed"]),
                    **{name: data[f"ep{j}_{name}"] for name in
                       ("observations", "actions", "rewards", "terminations", "truncations")},
                    infos={key: data[f"ep{j}_info_{key}"] for key in INFO_FIELDS}))
    return record


def finished_walks(walks_dir: Path) -> dict[int, Path]:
    """Index → folder of every finished walk under ``walks_dir`` (a ``walk.json`` there; see
    :func:`walk_damage` for checking their contents)."""
    walks_dir = Path(walks_dir)
    if not walks_dir.is_dir():
        return {}
    out = {}
    for p in walks_dir.glob("walk_*"):
        if p.is_dir() and (p / "walk.json").is_file():
            out[int(p.name.split("_")[1])] = p
    return out


def remove_damaged_walks(walks_dir: Path, log=None) -> dict[int, str]:
    """Check every finished walk under ``walks_dir`` (:func:`walk_damage`) and delete the
    damaged ones, so that a resumed run plans them again; returns index → reason. ``log``
    (``logging.Logger``) gets one warning per damaged walk naming its folder and the cause."""
    damaged = {}
    for index, path in sorted(finished_walks(walks_dir).items()):
        reason = walk_damage(path)
        if reason is None:
            continue
        damaged[index] = reason
        if log is not None:
            log.warning("walk %d (%s) is damaged: %s; it is run again", index, path, reason)
        trash = path.with_name(f".tmp-{path.name}-damaged")
        shutil.rmtree(trash, ignore_errors=True)
        os.rename(path, trash)
        shutil.rmtree(trash, ignore_errors=True)
    return damaged


def remove_partial_walks(walks_dir: Path) -> int:
    """Delete the temporary folders a killed run left; returns how many."""
    walks_dir = Path(walks_dir)
    stale = list(walks_dir.glob(".tmp-walk_*")) if walks_dir.is_dir() else []
    for p in stale:
        shutil.rmtree(p, ignore_errors=True)
    return len(stale)


__all__ = ["GenerationConfig", "WalkRecord", "EpisodeRecord", "run_walk", "write_walk",
           "read_walk", "finished_walks", "remove_damaged_walks", "walk_damage", "file_sha256",
           "reference_sha256", "make_env", "check_gait", "InvalidGait", "INFO_FIELDS",
           "STATUS_CODES", "DEFAULT_ROBOT"]
