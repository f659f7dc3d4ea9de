"""Evaluate a policy, the ID expert or a no-learning baseline on fixed walks.

**Success tells walking from standing.** An episode succeeds when the robot did not fall,
walked to the reference's end, and ended with its base within ``position_tolerance_m``
(5 cm) of the reference's *final* base position and its heading within
``heading_tolerance_deg`` (10°) of the reference's final heading. A controller that holds the
start posture survives but does not succeed (it ends a walk's length away). Survival (no
fall, end reached) is reported apart, with the tracking errors.

Each walk (a reference ``.npz``) is walked ``episodes`` times from its start (reference time
0, the env's reset noise), episode ``e`` of walk ``w`` reset with seed ``seed + 1000 w + e``.
Per walk, per walk family and over all walks:

================================  ==========================================================
``success_rate``                  fraction of successful episodes, with ``success_count``,
                                  ``episodes`` and ``success_ci95`` (Wilson score interval)
``completion_rate``               fraction that survived: no fall and the reference's end
                                  reached (``survival`` in the tables)
``falls``                         episodes terminated (base too low, tilted, non-sole contact)
``final_position_error_m``        ‖base − reference's final base‖ at the last step [m]
``final_heading_error_deg``       |heading − reference's final heading| at the last step [°]
``com_rms_m``                     RMS over the episode of ‖CoM − reference CoM‖ [m]
``mean_return``                   undiscounted return (reward per step in [0, 1])
``joint_error_rad``               mean over steps of the RMS joint-angle error [rad]
``sole_error_m``                  mean over steps of the mean sole position error [m]
``base_orientation_error_rad``    mean over steps of the base orientation error [rad]
``duration_s``                    mean reference time walked [s]
================================  ==========================================================

**Controllers** (:func:`load_policy`): an SB3 PPO zip (torque mode), or the no-learning
baselines of :data:`BASELINES`:

- ``expert``: the inverse-dynamics QP (:meth:`envs.hrp2_walk.HRP2WalkEnv.expert_action`);
- ``mpc_expert``: the same QP tracking the walk re-planned every 0.1 s by the consensus MPC
  (``HRP2WalkEnv(expert="mpc")``, :mod:`envs.mpc_expert`). Not among :data:`BASELINES`
  (what ``--baselines`` runs): it costs ~10 s per walk to build and ~15× an ``expert``
  episode, so it is named on its own (:data:`CONTROLLERS`);
- ``open_loop_pd``: ``action_mode="pd"`` with a zero action, i.e. the reference's joint
  targets and feed-forward torques under the env's joint PD, no feedback on the base;
- ``stand_still``: a torque-mode joint PD (the env's ``K_p``, ``K_d``) holding the joint
  angles of the episode's first state: it never steps.

**Conditions** (:data:`CONDITIONS`): ``nominal``; ``randomized`` (the env's domain
randomisation at its default ranges); ``randomized_push`` (the same and random pushes at
their defaults: 50-150 N for 0.1 s every 1-2 s); ``randomized_hard_push`` (pushes of 150-250 N,
what ``scripts/evaluate.py --push-force 150 250`` runs: the expert itself survives ~160-340 N
depending on the phase and direction, ``scripts/bench_push.py``).

**Resumable** (``evaluate(..., episode_dir=...)``, :class:`EpisodeStore`): each finished
episode is written atomically to its own JSON file as it ends, beside the settings it was run
with (:func:`evaluation_settings`). A later call with the same settings reads the finished
episodes back and runs only the others; since an episode's seed depends on its walk and index
alone, the results equal an uninterrupted run's. A folder of other settings is refused
(:class:`SettingsMismatch`), and Ctrl-C raises :class:`EvaluationInterrupted` carrying the
results of the finished episodes, marked ``"partial": true``.

**Walk families**: ``straight``, ``turning`` (the gait turns), ``sideways`` (it steps
sideways and does not turn), from the reference's ``meta["gait"]``; a caller may name the
family instead (e.g. ``out_of_distribution``).

**Robots**: a policy file is evaluated on the robot it was trained for (its
``training_config["robot"]``, :func:`policies.policy_file.policy_robot`; HRP-2 for a zip that
records none); a baseline, which works on any robot, on the ``robot`` given (HRP-2 by
default). The walks must have been planned for that robot (``ReferenceFileError`` naming the
file otherwise), and the results name it (``"robot"``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from policies.policy_file import (DEFAULT_ROBOT, PolicyFileError, check_policy_file, load_ppo,
                                  policy_robot)

METRICS = ("success_rate", "completion_rate", "falls", "final_position_error_m",
           "final_heading_error_deg", "com_rms_m", "mean_return", "joint_error_rad",
           "sole_error_m", "base_orientation_error_rad", "duration_s")
BASELINES = ("expert", "open_loop_pd", "stand_still")
"""The cheap controllers that use no learning, by name (see the module docstring)."""
CONTROLLERS = ("expert", "mpc_expert", "open_loop_pd", "stand_still")
"""Every controller that uses no learning, by name, in the order the tables list them."""
CONDITIONS: dict[str, dict] = {
    "nominal": {},
    "randomized": {"domain_randomization": True},
    "randomized_push": {"domain_randomization": True, "push": True},
    "randomized_hard_push": {"domain_randomization": True, "push": {"force": (150.0, 250.0)}},
}
"""Evaluation conditions: extra ``HRP2WalkEnv`` keywords (defaults of
:class:`envs.robustness.DomainRandomization` and :class:`envs.robustness.PushSettings`, but
the hard pushes' force range)."""


def condition_name(domain_randomization: bool, push: bool,
                   push_force: tuple[float, float] | None = None) -> str | None:
    """The :data:`CONDITIONS` key whose env keywords the flags ``--domain-randomization``,
    ``--push`` and ``--push-force LOW HIGH`` [N] give, or None where no condition has them
    (pushes without randomisation, a push range no condition names)."""
    kwargs: dict = {}
    if domain_randomization:
        kwargs["domain_randomization"] = True
    if push:
        kwargs["push"] = True if push_force is None else {"force": tuple(map(float, push_force))}
    return next((name for name, value in CONDITIONS.items() if value == kwargs), None)


FAMILIES = ("straight", "turning", "sideways", "out_of_distribution")


@dataclass(frozen=True)
class SuccessCriteria:
    """When an episode counts as a walk: no fall, end reached, and the final base close to the
    reference's final base."""

    position_tolerance_m: float = 0.05
    """Largest ‖base − reference's final base‖ at the last step [m]."""
    heading_tolerance_deg: float = 10.0
    """Largest |heading − reference's final heading| at the last step [°]."""

    def __post_init__(self) -> None:
        for name in ("position_tolerance_m", "heading_tolerance_deg"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % for z = 1.96).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n
    successes (Wilson 1927; Brown, Cai & DasGupta 2001 recommend it for small n).
    """
    if trials <= 0:
        raise ValueError(f"trials must be >= 1, got {trials!r}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, {trials}], got {successes!r}")
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def walk_family(reference) -> str:
    """``"turning"``, ``"sideways"`` or ``"straight"`` from a reference's ``meta["gait"]``."""
    gait = (reference.meta or {}).get("gait") or {}
    if abs(float(gait.get("turn", 0.0))) > 1e-9:
        return "turning"
    if abs(float(gait.get("lateral", 0.0))) > 1e-9:
        return "sideways"
    return "straight"


def _heading_wxyz(quaternion: np.ndarray) -> float:
    """Yaw [rad] of a (w, x, y, z) quaternion: the heading of the frame's x axis."""
    w, x, y, z = quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _angle_difference(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


# ------------------------------------------------------------------ controllers
@dataclass(frozen=True)
class Controller:
    """A named controller: the env's action mode it acts in and, per episode, its policy.

    ``start(env, obs)`` is called after each reset and returns ``act(obs) -> action``.
    ``sha256`` is the policy file's hash for a controller loaded from a file (None otherwise):
    it identifies the policy among resumed evaluations (:class:`EpisodeStore`). ``robot``: the
    robot a policy file was trained for (None: any robot, as the baselines). ``env_kwargs``:
    ``HRP2WalkEnv`` keywords the controller needs, as (name, value) pairs (the MPC expert's
    ``expert="mpc"``).
    """

    name: str
    action_mode: str
    start: Callable
    sha256: str | None = None
    robot: str | None = None
    env_kwargs: tuple = ()


def _expert_start(env, obs):
    unwrapped = env.unwrapped
    return lambda _obs: unwrapped.expert_action()


def _open_loop_start(env, obs):
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda _obs: zero


def _stand_still_start(env, obs):
    unwrapped = env.unwrapped
    data = unwrapped.data
    q_hold = data.qpos[7:].copy()
    kp, kd, tau_max = unwrapped.kp, unwrapped.kd, unwrapped.tau_max

    def act(_obs):
        tau = kp * (q_hold - data.qpos[7:]) - kd * data.qvel[6:]
        return np.clip(tau / tau_max, -1.0, 1.0).astype(np.float32)
    return act


def _model_controller(name: str, model, sha256: str | None = None,
                      robot: str | None = None) -> Controller:
    def start(env, obs):
        return lambda o: model.predict(o, deterministic=True)[0]
    return Controller(name, "torque", start, sha256, robot)


_BASELINE_CONTROLLERS = {
    "expert": Controller("expert", "torque", _expert_start),
    "mpc_expert": Controller("mpc_expert", "torque", _expert_start, env_kwargs=(("expert", "mpc"),)),
    "open_loop_pd": Controller("open_loop_pd", "pd", _open_loop_start),
    "stand_still": Controller("stand_still", "torque", _stand_still_start),
}


class PolicyNotFoundError(PolicyFileError, FileNotFoundError):
    """A policy that is neither a baseline's name nor an existing file."""


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@functools.lru_cache(maxsize=4)
def env_spaces(robot: str = DEFAULT_ROBOT) -> tuple:
    """``(observation_space, action_space)`` of ``HRP2WalkEnv`` of ``robot`` (a name of
    ``envs.robots.ROBOTS``) in torque mode, the spaces a policy file of that robot must have
    been trained for (they do not depend on the walk: another robot's env is built on its
    standing reference, which needs no planning)."""
    from envs.hrp2_walk import HRP2WalkEnv
    if robot == DEFAULT_ROBOT:
        env = HRP2WalkEnv()
    else:
        from envs.default_reference import standing_reference
        env = HRP2WalkEnv(robot=robot, reference=standing_reference(0.1, robot=robot))
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def load_policy(spec, observation_space=None, action_space=None) -> Controller:
    """A :class:`Controller` for a baseline name (:data:`CONTROLLERS`), a path to an SB3 PPO zip,
    an already loaded SB3 model, or a :class:`Controller`.

    A zip is checked before it is used (:func:`policies.policy_file.load_ppo`): that it is an
    SB3 model and that its spaces are ``observation_space`` and ``action_space`` (default: the
    env's of the robot it was trained for, :func:`env_spaces` of
    :func:`~policies.policy_file.policy_robot`, which the controller's ``robot`` names). Raises
    :class:`PolicyFileError` naming the file and what is wrong (:class:`PolicyNotFoundError`,
    also a ``FileNotFoundError``, for a missing one).
    """
    if isinstance(spec, Controller):
        return spec
    if isinstance(spec, str) and spec in _BASELINE_CONTROLLERS:
        return _BASELINE_CONTROLLERS[spec]
    if isinstance(spec, (str, Path)):
        path = Path(spec)
        if not path.exists():
            raise PolicyNotFoundError(f"policy {path} does not exist (give a PPO .zip or one of "
                                      f"{', '.join(CONTROLLERS)})")
        check_policy_file(path)  # the format first: a wrong file fails before any env is built
        robot = policy_robot(path)
        if observation_space is None and action_space is None:
            observation_space, action_space = env_spaces(robot)
        model = load_ppo(path, observation_space, action_space)  # stored shapes before SB3 loads
        name = path.parent.name if path.stem == "model" else path.stem  # runs/NAME/model.zip
        return _model_controller(name, model, file_sha256(path), robot)
    if hasattr(spec, "predict"):
        return _model_controller(type(spec).__name__, spec)
    raise ValueError(f"policy must be one of {CONTROLLERS}, a PPO .zip path, an SB3 model or a "
                     f"Controller, got {spec!r}")


# ------------------------------------------------------------------ episodes
def run_episode(env, controller: Controller, seed: int, criteria: SuccessCriteria = SuccessCriteria(),
                record_frames: bool = False) -> tuple[dict, list]:
    """One episode of ``controller`` in ``env`` (whose action mode must be the controller's)."""
    u = env.unwrapped
    if u.action_mode != controller.action_mode:
        raise ValueError(f"controller {controller.name!r} acts in {controller.action_mode!r} mode, "
                         f"the env in {u.action_mode!r}")
    obs, info = env.reset(seed=seed)
    act = controller.start(env, obs)
    frames = [env.render()] if record_frames else []
    com_sq, joint, sole, orient, ret, steps = [], [], [], [], 0.0, 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(act(obs))
        ret += float(reward)
        steps += 1
        com_sq.append(info["com_error_m"] ** 2)
        joint.append(info["joint_error_rad"])
        sole.append(info["sole_error_m"])
        orient.append(info["base_orientation_error_rad"])
        if record_frames:
            frames.append(env.render())
    reference = u.reference
    q_end = np.asarray(reference.q[-1], dtype=float)
    final_position_error = float(np.linalg.norm(u.data.qpos[:3] - q_end[:3]))
    heading_ref = _heading_wxyz(q_end[[6, 3, 4, 5]])  # Pinocchio (x, y, z, w) -> (w, x, y, z)
    final_heading_error = math.degrees(_angle_difference(_heading_wxyz(u.data.qpos[3:7]),
                                                         heading_ref))
    # the end is reached when less than one control step of the reference is left
    reached_end = bool(truncated and not terminated
                       and info["time"] > reference.duration - u.dt - 1e-9)
    completed = reached_end
    success = (completed and final_position_error <= criteria.position_tolerance_m
               and final_heading_error <= criteria.heading_tolerance_deg)
    return {"seed": int(seed), "success": bool(success), "completed": bool(completed),
            "fell": bool(terminated), "steps": steps,
            "duration_s": float(info["time"] - info["start_time"]),
            "final_position_error_m": final_position_error,
            "final_heading_error_deg": float(final_heading_error),
            "com_rms_m": float(math.sqrt(np.mean(com_sq))),
            "return": ret, "joint_error_rad": float(np.mean(joint)),
            "sole_error_m": float(np.mean(sole)),
            "base_orientation_error_rad": float(np.mean(orient))}, frames


def summarise(episodes: Sequence[dict]) -> dict:
    """Rates with the success count and its Wilson 95 % interval, and mean errors."""
    if not episodes:
        raise ValueError("no episodes to summarise")
    n = len(episodes)
    k = int(sum(e["success"] for e in episodes))
    low, high = wilson_interval(k, n)

    def mean(key):
        return float(np.mean([e[key] for e in episodes]))
    return {"episodes": n, "success_count": k, "success_rate": k / n,
            "success_ci95": [low, high],
            "completion_rate": mean("completed"),
            "falls": int(sum(e["fell"] for e in episodes)),
            "final_position_error_m": mean("final_position_error_m"),
            "final_heading_error_deg": mean("final_heading_error_deg"),
            "com_rms_m": mean("com_rms_m"), "mean_return": mean("return"),
            "joint_error_rad": mean("joint_error_rad"), "sole_error_m": mean("sole_error_m"),
            "base_orientation_error_rad": mean("base_orientation_error_rad"),
            "duration_s": mean("duration_s")}


def load_references(references: Sequence[str | Path], robot: str = DEFAULT_ROBOT) -> list:
    """The :class:`planner.reference.WalkingReference` of each path, checked as the env of
    ``robot`` (a name of ``envs.robots.ROBOTS``) checks them: planned for that robot as it is
    installed (``Robot.identity()``), arrays of its shapes. Raises ``ReferenceFileError``
    naming the first bad file (a walk of another robot among them)."""
    from envs.reference_checks import check_reference
    from envs.robots import get_robot
    from planner.reference import ReferenceFileError, WalkingReference
    identity, loaded = get_robot(robot).identity(), []
    for path in references:
        try:
            reference = WalkingReference.load(path, **identity)
        except ReferenceFileError:
            raise
        except Exception as exc:  # noqa: BLE001  (a malformed array the loader chokes on)
            raise ReferenceFileError(f"walking reference {path} is malformed: {exc}") from exc
        check_reference(reference, str(path), robot=robot)
        loaded.append(reference)
    return loaded


def evaluation_robot(controller: Controller, robot: str | None = None) -> str:
    """The robot ``controller`` is evaluated on: its own (a policy file's) or ``robot``,
    HRP-2's where neither names one. ``ValueError`` when both do and differ, or ``robot`` is
    not a name of ``envs.robots.ROBOTS``."""
    from envs.robots import ROBOTS
    if robot is not None and robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; the robots are {', '.join(ROBOTS)}")
    if controller.robot is not None and robot is not None and controller.robot != robot:
        raise ValueError(f"policy {controller.name!r} was trained for {controller.robot}, not "
                         f"{robot}")
    return controller.robot or robot or DEFAULT_ROBOT


def walk_names(references: Sequence[str | Path]) -> list[str]:
    """One name per walk for its episode files: the file's stem, prefixed by the walk's index
    where two walks share a stem."""
    stems = [Path(r).stem for r in references]
    if len(set(stems)) == len(stems):
        return stems
    return [f"{w:03d}_{stem}" for w, stem in enumerate(stems)]


def episode_seed(seed: int, walk: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of walk ``walk`` (its index in the references):
    fixed by the pair, whatever order the episodes are run or resumed in."""
    return seed + 1000 * walk + episode


def _resolve_families(loaded: Sequence, references: Sequence[str | Path],
                      families: Mapping[str, str] | str | None) -> list[str]:
    out = []
    for ref, reference in zip(references, loaded):
        if isinstance(families, str):
            out.append(families)
        elif families is not None and str(ref) in families:
            out.append(families[str(ref)])
        else:
            out.append(walk_family(reference))
    return out


def _jsonable(value):
    """``value`` as it reads back from JSON (dataclasses as dicts, tuples as lists)."""
    def default(obj):
        if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
            return dataclasses.asdict(obj)
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        return repr(obj)
    return json.loads(json.dumps(value, default=default, sort_keys=True))


def _env_keywords(controller: Controller, condition: str, env_kwargs: dict | None) -> dict:
    """The env's keywords but ``robot`` (passed apart: see :func:`_settings`)."""
    return {"expert_solver": {"time_limit": 1e6}, **CONDITIONS[condition], **dict(controller.env_kwargs),
            **(env_kwargs or {}), "action_mode": controller.action_mode}


def _check_arguments(episodes, references, condition) -> None:
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not references:
        raise ValueError("no references to evaluate on")
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}; expected one of {tuple(CONDITIONS)}")


def evaluation_settings(policy, references: Sequence[str | Path], episodes: int = 1, seed: int = 0,
                        condition: str = "nominal", env_kwargs: dict | None = None,
                        families: Mapping[str, str] | str | None = None,
                        criteria: SuccessCriteria = SuccessCriteria(), video: bool = False,
                        robot: str | None = None) -> dict:
    """What an evaluation's results depend on, as JSON: the policy (name, and its file's
    SHA-256), the env's keywords, the episode count and seed, each walk (name and the file's
    SHA-256) and family, the success criteria, whether the first episodes are filmed, and the
    robot (:func:`evaluation_robot`; recorded for a robot other than HRP-2 only, so that an
    evaluation of HRP-2 begun before robots were data resumes).

    :func:`evaluate` records it beside its episode files and resumes only an evaluation whose
    settings are these (:class:`EpisodeStore`). A policy given as an SB3 model or a
    :class:`Controller` is known by its name alone.
    """
    _check_arguments(episodes, references, condition)
    controller = load_policy(policy)
    robot = evaluation_robot(controller, robot)
    loaded = load_references(references, robot)
    return _settings(controller, references, loaded, episodes, seed, condition, env_kwargs,
                     _resolve_families(loaded, references, families), criteria, video, robot)


def _settings(controller, references, loaded, episodes, seed, condition, env_kwargs, families,
              criteria, video, robot: str = DEFAULT_ROBOT) -> dict:
    return _jsonable({
        "policy": controller.name, "policy_sha256": controller.sha256, "condition": condition,
        "env_kwargs": _env_keywords(controller, condition, env_kwargs), "episodes": episodes,
        "seed": seed, "walks": [[name, file_sha256(ref)] for name, ref in
                                zip(walk_names(references), references)],
        "families": families, "criteria": dataclasses.asdict(criteria), "video": bool(video),
        **({} if robot == DEFAULT_ROBOT else {"robot": robot})})


class SettingsMismatch(ValueError):
    """A folder of episodes that were run with other settings than the evaluation asked for.

    ``differences`` maps each differing key of :func:`evaluation_settings` to ``(recorded,
    asked)``."""

    def __init__(self, folder: Path, differences: dict):
        self.folder, self.differences = folder, differences
        shown = {k: v for k, v in differences.items()  # the condition names its env keywords
                 if not (k == "env_kwargs" and "condition" in differences)}
        parts = "; ".join(f"{key}: {_brief(key, a)} there, {_brief(key, b)} here"
                          for key, (a, b) in shown.items())
        super().__init__(f"{folder} holds episodes run with other settings ({parts})")


def _brief(key: str, value) -> str:
    if key == "walks" and isinstance(value, list):
        return f"{len(value)} walks ({', '.join(str(w[0]) for w in value[:4])}" + (
            ", ...)" if len(value) > 4 else ")")
    if key == "policy_sha256" and isinstance(value, str):
        return f"file SHA-256 {value[:12]}..."
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 80 else text[:77] + "..."


def write_json(path: str | Path, value) -> Path:
    """Write ``value`` as indented JSON to ``path`` atomically: a temporary file beside it,
    flushed to disk, then renamed over it, so an interrupted write leaves the old file or the
    new one, never half of one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w") as f:
            f.write(json.dumps(value, indent=2) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


class EpisodeStore:
    """The finished episodes of one evaluation in a folder: ``<walk>__<seed>.json`` each,
    written atomically as each episode ends, and ``settings.json``, the
    :func:`evaluation_settings` they were run with.

    Nothing is created until the first episode is saved. Opening a folder whose recorded
    settings differ from ``settings`` raises :class:`SettingsMismatch`, so that episodes of
    another policy, condition, episode count or set of walks are never mixed into one result.
    """

    SETTINGS = "settings.json"

    def __init__(self, folder: str | Path, settings: dict):
        self.folder = Path(folder)
        self.settings = _jsonable(settings)
        recorded = self.recorded_settings()
        if recorded is not None and recorded != self.settings:
            keys = sorted(set(recorded) | set(self.settings))
            raise SettingsMismatch(self.folder, {k: (recorded.get(k), self.settings.get(k))
                                                 for k in keys
                                                 if recorded.get(k) != self.settings.get(k)})

    def recorded_settings(self) -> dict | None:
        """The settings recorded in the folder (None where it holds none)."""
        path = self.folder / self.SETTINGS
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path} is unreadable ({exc}); delete {self.folder} to evaluate "
                             "anew") from None

    def path(self, name: str) -> Path:
        return self.folder / f"{name}.json"

    def load(self, name: str) -> dict | None:
        """The episode saved as ``name`` (None where there is none)."""
        path = self.path(name)
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ValueError(f"episode file {path} is unreadable ({exc}); delete it to run "
                             "that episode again") from None

    def save(self, name: str, result: dict) -> Path:
        """Write one finished episode (and, with the first, the settings)."""
        if not (self.folder / self.SETTINGS).is_file():
            write_json(self.folder / self.SETTINGS, self.settings)
        return write_json(self.path(name), result)


class EvaluationInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`evaluate`; ``partial`` holds the results of the episodes that
    finished (``"partial": True``, ``episodes_done``, ``episodes_planned``)."""

    def __init__(self, partial: dict):
        super().__init__(f"evaluation interrupted after {partial['episodes_done']} of "
                         f"{partial['episodes_planned']} episodes")
        self.partial = partial


def evaluate(policy, references: Sequence[str | Path], episodes: int = 1, seed: int = 0,
             condition: str = "nominal", env_kwargs: dict | None = None,
             families: Mapping[str, str] | str | None = None,
             criteria: SuccessCriteria = SuccessCriteria(),
             video_dir: str | Path | None = None, progress: bool = False,
             episode_dir: str | Path | None = None, run_missing: bool = True,
             robot: str | None = None) -> dict:
    """Results ``{"policy", "robot", "condition", "summary", "families", "walks": [...]}``.

    Args:
        policy: a baseline name (:data:`CONTROLLERS`), a PPO zip path, an SB3 model or a
            :class:`Controller`.
        references: the walks (``.npz``), each evaluated ``episodes`` times; episode ``e`` of
            walk ``w`` is reset with :func:`episode_seed` ``(seed, w, e)``.
        condition: a key of :data:`CONDITIONS` (nominal, randomized, randomized_push).
        env_kwargs: more ``HRP2WalkEnv`` keywords. By default the expert's QP has no
            wall-clock limit (``expert_solver={"time_limit": 1e6}``, only its iteration caps,
            as the datasets use), so results do not depend on the machine's load.
        families: one family name for every walk, or ``{reference path: family}``; walks not
            named get :func:`walk_family`.
        video_dir: write the first episode of each walk as ``<walk>.mp4`` there (None: none).
        episode_dir: a folder (:class:`EpisodeStore`) where each finished episode is written
            as it ends and from which the episodes already there are read back, not run
            again: an interrupted evaluation resumes, and its results equal an uninterrupted
            one's. Raises :class:`SettingsMismatch` if the folder holds another evaluation's.
        run_missing: False reads back what ``episode_dir`` holds and runs nothing (results
            marked partial where episodes are missing).
        robot: the robot of a baseline (a name of ``envs.robots.ROBOTS``; None: HRP-2's); a
            policy file's is its own (:func:`evaluation_robot`: another one raises
            ``ValueError``). The references must be walks of that robot.

    Ctrl-C raises :class:`EvaluationInterrupted` with the results of the finished episodes.
    Results of an evaluation missing episodes carry ``"partial": True``, ``episodes_done``
    and ``episodes_planned``, and summarise the finished ones.
    """
    from envs.hrp2_walk import HRP2WalkEnv
    from envs.rollout import write_video
    _check_arguments(episodes, references, condition)
    controller = load_policy(policy)
    robot = evaluation_robot(controller, robot)
    loaded = load_references(references, robot)
    walk_families = _resolve_families(loaded, references, families)
    names = walk_names(references)
    store = None
    if episode_dir is not None:
        store = EpisodeStore(episode_dir, _settings(
            controller, references, loaded, episodes, seed, condition, env_kwargs, walk_families,
            criteria, video_dir is not None, robot))
    kwargs = {**_env_keywords(controller, condition, env_kwargs), "robot": robot}
    keys = {(w, e): f"{names[w]}__{episode_seed(seed, w, e)}"
            for w in range(len(references)) for e in range(episodes)}
    done: dict[tuple[int, int], dict] = {}
    if store is not None:
        done = {key: result for key, name in keys.items()
                if (result := store.load(name)) is not None}

    def results() -> dict:
        return _assemble(controller.name, condition, seed, episodes, criteria, references,
                         walk_families, done, robot)

    if not run_missing:
        return results()
    bar = None
    if progress:
        from tqdm import tqdm
        if done:
            print(f"resuming: {len(done)} of {len(keys)} episodes of {controller.name} read back "
                  f"from {episode_dir}", file=sys.stderr, flush=True)
        bar = tqdm(total=len(keys), initial=len(done),
                   desc=f"evaluate {controller.name} ({condition})")
    try:
        for w, ref in enumerate(references):
            missing = [e for e in range(episodes) if (w, e) not in done]
            if not missing:
                continue
            env = HRP2WalkEnv(reference=loaded[w], render_mode="rgb_array" if video_dir is not None
                              else None, **kwargs)
            try:
                for e in missing:
                    film = video_dir is not None and e == 0
                    result, frames = run_episode(env, controller, episode_seed(seed, w, e),
                                                 criteria, record_frames=film)
                    if frames:
                        result["video"] = str(_write_video_atomic(
                            write_video, frames, Path(video_dir) / f"{Path(ref).stem}.mp4",
                            env.metadata["render_fps"]))
                    if store is not None:
                        store.save(keys[(w, e)], result)
                    done[(w, e)] = result
                    if bar is not None:
                        bar.update(1)
            finally:
                env.close()
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise EvaluationInterrupted(results()) from None
    if bar is not None:
        bar.close()
    return results()


def _write_video_atomic(write_video, frames, path: Path, fps: float) -> Path:
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")  # the suffix picks the format
    try:
        write_video(frames, tmp, fps=fps)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _assemble(name, condition, seed, episodes, criteria, references, walk_families,
              done: Mapping[tuple[int, int], dict], robot: str = DEFAULT_ROBOT) -> dict:
    """The results of the finished episodes ``done`` (``{(walk, episode): result}``), walks
    and episodes in their planned order; marked partial where some are missing."""
    walks, all_eps, by_family = [], [], {}
    for w, (ref, family) in enumerate(zip(references, walk_families)):
        eps = [done[(w, e)] for e in range(episodes) if (w, e) in done]
        if not eps:
            continue
        walks.append({"reference": str(ref), "family": family, "summary": summarise(eps),
                      "episodes": eps})
        by_family.setdefault(family, []).extend(eps)
        all_eps += eps
    out = {"policy": name, "robot": robot, "condition": condition, "seed": seed,
           "episodes_per_walk": episodes,
           "criteria": {"position_tolerance_m": criteria.position_tolerance_m,
                        "heading_tolerance_deg": criteria.heading_tolerance_deg},
           "summary": summarise(all_eps) if all_eps else None,
           "families": {f: summarise(eps) for f, eps in by_family.items()},
           "walks": walks}
    planned = len(references) * episodes
    if len(all_eps) < planned:
        out.update(partial=True, episodes_done=len(all_eps), episodes_planned=planned)
    return out


def _percent(summary: dict) -> str:
    low, high = summary["success_ci95"]
    return (f"{100 * summary['success_rate']:.0f} % ({summary['success_count']}/"
            f"{summary['episodes']}; {100 * low:.0f}-{100 * high:.0f} %)")


def summary_line(results: dict) -> str:
    """One line of an evaluation's results: policy, condition, success with its count and
    Wilson 95 % interval, survival, falls and the mean final base error."""
    s = results["summary"]
    return (f"{results['policy']} ({results.get('condition', 'nominal')}): success "
            f"{_percent(s)}, survival {100 * s['completion_rate']:.0f} %, falls {s['falls']}, "
            f"final base error {100 * s['final_position_error_m']:.1f} cm")


def markdown_table(results: Sequence[dict]) -> str:
    """One row per (policy, condition, family), the baselines first; success with its count and
    Wilson 95 % interval, survival apart."""
    order = {name: i for i, name in enumerate(CONTROLLERS)}
    results = sorted(results, key=lambda r: order.get(r["policy"], len(order)))
    head = ("| policy | condition | family | success (95 % CI) | survival | falls | final base "
            "err. [cm] | final heading err. [°] | CoM RMS [cm] |")
    lines = [head, "|" + "---|" * 9]
    for r in results:
        rows = sorted(r["families"].items(), key=lambda kv: FAMILIES.index(kv[0])
                      if kv[0] in FAMILIES else len(FAMILIES))
        if len(rows) > 1:
            rows.append(("all", r["summary"]))
        for family, s in rows:
            lines.append(f"| {r['policy']} | {r.get('condition', 'nominal')} | {family} | "
                         f"{_percent(s)} | {100 * s['completion_rate']:.0f} % | {s['falls']} | "
                         f"{100 * s['final_position_error_m']:.1f} | "
                         f"{s['final_heading_error_deg']:.1f} | {100 * s['com_rms_m']:.2f} |")
    return "\n".join(lines) + "\n"


def per_walk_figure(results: Sequence[dict]):
    """The matplotlib figure of :func:`plot_results`: success rate and final base error per
    walk, one bar group per policy.

    One tick per walk, labelled with the walk's name (its file's stem; rotated where names are
    long or many); results over different walks share the ticks of the walks they have.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names: list[str] = []
    for r in results:
        names += [n for n in (Path(w["reference"]).stem for w in r["walks"]) if n not in names]
    index = {name: i for i, name in enumerate(names)}
    fig, axes = plt.subplots(1, 2, figsize=(max(12.0, 0.5 * len(names) + 4.0), 4.5))
    n = max(len(results), 1)
    for i, r in enumerate(results):
        x = np.array([index[Path(w["reference"]).stem] for w in r["walks"]], dtype=float)
        x += (i - (n - 1) / 2) * 0.8 / n
        label = f"{r['policy']} ({r.get('condition', 'nominal')})"
        axes[0].bar(x, [w["summary"]["success_rate"] for w in r["walks"]], 0.8 / n, label=label)
        axes[1].bar(x, [100 * w["summary"]["final_position_error_m"] for w in r["walks"]],
                    0.8 / n, label=label)
    axes[0].set_ylabel("success rate")
    axes[1].set_ylabel("final base error [cm]")
    axes[1].axhline(100 * SuccessCriteria().position_tolerance_m, color="k", ls=":", lw=1,
                    label="success tolerance")
    rotate = len(names) > 6 or max((len(s) for s in names), default=0) > 10
    for ax in axes:
        ax.set_xticks(np.arange(len(names)), names, rotation=45 if rotate else 0,
                      ha="right" if rotate else "center", fontsize=8)
        ax.set_xlabel("walk")
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_results(results: Sequence[dict], path: str | Path) -> Path:
    """Write :func:`per_walk_figure` to ``path`` (PNG, atomically: a temporary file renamed)."""
    from planner.plots import save_figure
    return save_figure(per_walk_figure(results), path, dpi=100)


__all__ = ["BASELINES", "CONDITIONS", "CONTROLLERS", "Controller", "EpisodeStore", "EvaluationInterrupted",
           "FAMILIES", "METRICS", "PolicyFileError", "PolicyNotFoundError", "SettingsMismatch",
           "SuccessCriteria", "condition_name", "env_spaces", "episode_seed", "evaluate",
           "evaluation_robot", "evaluation_settings", "file_sha256", "load_policy", "load_references",
           "markdown_table", "per_walk_figure", "plot_results", "run_episode", "summarise",
           "summary_line", "walk_family", "walk_names", "wilson_interval", "write_json"]
