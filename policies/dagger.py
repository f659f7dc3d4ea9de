"""DAgger (Ross, Gordon & Bagnell 2011) with the env's inverse-dynamics expert.

Round i rolls out the mixture π_i = β_i π* + (1 − β_i) π̂_i (per step: with probability β_i the
expert's action is executed, else the learner's deterministic action), labels *every* visited
state with ``env.unwrapped.expert_action()``, aggregates the new states with all earlier ones
(Alg. 1 of the paper: D ← D ∪ D_i) and refits the policy on the aggregate. β_i = β_0 · decay^i.

Each round is written as it finishes, atomically (a folder ``round_XXX.tmp`` renamed to
``round_XXX``): the round's new states (``data.npz``, with the simulator states they were
labelled at), the policy after the round (``model.zip``) and ``round.json``. A killed run
resumes from the last complete round with the same arguments; rounds written with other
arguments are refused (:func:`check_run_folder`, :class:`RunMismatchError`) rather than mixed
with this run's.

**The best round, not the last.** The aggregate's validation MSE can keep falling while the
policy walks worse (a round's refit fits states the next rounds' policy never visits). Given
``validation_references`` (walks of the *training* distribution held out from collection,
never evaluation walks), each round's policy is evaluated on them
(:func:`policies.evaluation.evaluate`: success, then survival, then CoM RMS), and the run
returns the best round's policy.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from policies.bc import BCConfig, _jsonable, fit_policy
from policies.data import Demonstrations


@dataclass(frozen=True)
class DAggerConfig:
    """DAgger settings (saved in the zip's ``training_config``)."""

    rounds: int = 5
    episodes_per_round: int = 10
    beta0: float = 0.5
    """β of round 0 (the expert's share of executed actions)."""
    beta_decay: float = 0.5
    """β_i = beta0 · beta_decay^i."""
    exploration_std: float = 0.0
    """Gaussian noise added to executed actions (normalised torque), as DART; 0: none."""
    seed: int = 0

    def __post_init__(self) -> None:
        if int(self.rounds) < 1 or int(self.episodes_per_round) < 1:
            raise ValueError("rounds and episodes_per_round must be >= 1, got "
                             f"{self.rounds!r} and {self.episodes_per_round!r}")
        if not (0.0 <= self.beta0 <= 1.0 and 0.0 <= self.beta_decay <= 1.0):
            raise ValueError(f"beta0 and beta_decay must be in [0, 1], got {self.beta0!r}, "
                             f"{self.beta_decay!r}")
        if not self.exploration_std >= 0:
            raise ValueError(f"exploration_std must be >= 0, got {self.exploration_std!r}")

    def beta(self, i: int) -> float:
        return float(self.beta0 * self.beta_decay ** i)


class RoundData(NamedTuple):
    """The states one round visited, each labelled by the expert."""

    demos: Demonstrations
    qpos: np.ndarray
    """(N, nq) MuJoCo state at each observation."""
    qvel: np.ndarray
    time: np.ndarray
    """(N,) reference time at each observation [s]."""
    reference_index: np.ndarray
    """(N,) index of the tracked reference in the env's pool (sorted files of a folder)."""
    completed: int
    """Episodes that reached the reference's end."""


def _reference_index(u) -> int:
    """Index in the env's reference pool of the reference the episode tracks (0 for an env
    without a pool, i.e. no ``_tracks``)."""
    for k, track in getattr(u, "_tracks", {}).items():
        if track is u.track:
            return int(k)
    return 0


def collect_round(env, model, beta: float, n_episodes: int, seed: int,
                  exploration_std: float = 0.0, episode_offset: int = 0) -> RoundData:
    """Roll out the β-mixture of the expert and ``model`` (an SB3 model or None for the expert
    alone) on ``env`` (torque mode) and label every visited state with ``expert_action()``.

    Episode ``e`` is reset with seed ``seed + e``; the mixture's coin flips and the exploration
    noise come from ``default_rng([seed, 0xDA6])``."""
    u = env.unwrapped
    if getattr(u, "action_mode", None) != "torque":
        raise ValueError(f"DAgger needs action_mode='torque' (the expert's labels are torque "
                         f"actions), the env has {getattr(u, 'action_mode', None)!r}")
    rng = np.random.default_rng([seed, 0xDA6])
    rec = {k: [] for k in ("obs", "label", "ep", "qpos", "qvel", "time", "ref")}
    completed = 0
    for e in range(n_episodes):
        obs, _ = env.reset(seed=seed + e)
        done = False
        while True:
            label = u.expert_action()
            rec["obs"].append(np.asarray(obs, dtype=np.float64))
            rec["label"].append(label)
            rec["ep"].append(episode_offset + e)
            rec["qpos"].append(u.data.qpos.copy())
            rec["qvel"].append(u.data.qvel.copy())
            rec["time"].append(float(u.time))
            rec["ref"].append(_reference_index(u))
            if done:
                break
            if model is None or rng.random() < beta:
                action = label.astype(np.float64)
            else:
                action = model.predict(obs, deterministic=True)[0].astype(np.float64)
            if exploration_std > 0:
                action = action + exploration_std * rng.standard_normal(action.shape)
            obs, _, terminated, truncated, info = env.step(
                np.clip(action, -1.0, 1.0).astype(np.float32))
            done = terminated or truncated
            completed += int(truncated and not terminated)
    demos = Demonstrations(np.asarray(rec["obs"]), np.asarray(rec["label"], np.float32),
                           np.asarray(rec["ep"], int))
    return RoundData(demos, np.asarray(rec["qpos"]), np.asarray(rec["qvel"]),
                     np.asarray(rec["time"]), np.asarray(rec["ref"], int), completed)


class DAggerResult(NamedTuple):
    model: object
    """The best round's policy (the last round's without validation walks)."""
    rounds: list[dict]
    """Per round: β, states added, aggregate size, episodes completed during collection,
    validation MSE, wall time and, with validation walks, ``validation`` (success rate,
    completion rate, CoM RMS)."""
    dataset: Demonstrations
    best_round: int
    """The round whose policy :attr:`model` is."""


def _validation_score(entry: dict) -> tuple:
    v = entry.get("validation")
    if v is None:
        return (entry["round"],)  # no validation: the last round
    return (v["success_rate"], v["completion_rate"], -v["com_rms_m"], entry["round"])


def _validate(model, references, episodes: int, seed: int, condition: str,
              robot: str | None = None) -> dict:
    """The validation entries of a round: ``model`` evaluated on ``references`` (walks of
    ``robot``, a name of ``envs.robots.ROBOTS``; None: HRP-2's)."""
    from policies import evaluation
    kwargs = {} if robot is None else {"robot": robot}
    summary = evaluation.evaluate(model, references, episodes=episodes, seed=seed,
                                  condition=condition, **kwargs)["summary"]
    return {key: summary[key] for key in ("success_rate", "completion_rate", "com_rms_m",
                                          "episodes")}


def _same_but_rounds(a: dict, b: dict) -> bool:
    """Two DAgger configs that differ at most in ``rounds`` (a run may be extended)."""
    return {k: v for k, v in a.items() if k != "rounds"} == {k: v for k, v in b.items()
                                                              if k != "rounds"}


def _round_dir(out: Path, i: int) -> Path:
    return out / f"round_{i:03d}"


class RunMismatchError(ValueError):
    """A run folder holding rounds of a DAgger run with other settings than this one's."""


def _validation_walks(validation_references, validation_episodes: int,
                      validation_condition: str) -> dict | None:
    return (None if validation_references is None else
            {"walks": [Path(r).name for r in validation_references],
             "episodes": int(validation_episodes), "condition": validation_condition})


def check_run_folder(out: str | Path, init_model_path: str | Path, config: DAggerConfig,
                     initial_states: int = 0, validation_references=None,
                     validation_episodes: int = 1, validation_condition: str = "nominal"
                     ) -> list[int]:
    """The complete rounds in ``out`` that :func:`run_dagger` with these arguments would read
    back, after checking that each was written by a run with the same ones (the DAgger
    settings but for ``rounds``, the initial policy's path, the number of initial states, the
    validation walks); raises :class:`RunMismatchError` naming the first difference."""
    out = Path(out)
    run = {"dagger": _jsonable(asdict(config)), "initial_states": int(initial_states),
           "init": str(init_model_path),
           "validation_walks": _validation_walks(validation_references, validation_episodes,
                                                 validation_condition)}
    found = []
    for i in range(config.rounds):
        folder = _round_dir(out, i)
        if not (folder / "round.json").exists():
            continue
        saved = json.loads((folder / "round.json").read_text())
        # a round written without validation walks has no "validation_walks": None, so
        # that a run with them does not pick its best round among unscored ones
        saved.setdefault("validation_walks", None)
        for key, value in run.items():
            if key in saved and saved[key] != value and not (key == "dagger" and _same_but_rounds(
                    saved[key], value)):
                raise RunMismatchError(f"{folder} was written by a run with {key}={saved[key]!r}, "
                                       f"this run has {value!r}: use another --out or the same "
                                       "settings to resume")
        found.append(i)
    return found


def run_dagger(env, init_model_path: str | Path, out: str | Path, config: DAggerConfig,
               bc_config: BCConfig = BCConfig(), initial: Demonstrations | None = None,
               progress: bool = False, extra_config: dict | None = None,
               validation_references=None, validation_episodes: int = 1,
               validation_condition: str = "nominal") -> DAggerResult:
    """Run (or resume) DAgger from the SB3 PPO zip ``init_model_path`` (e.g. a BC clone).

    Args:
        env: a torque-mode ``HRP2WalkEnv`` of any robot (its references are the training
            walks; the validation walks are evaluated on its robot).
        out: the run folder; complete rounds found there are loaded, not re-run.
        config: round i collects with :func:`collect_round` (the previous round's policy, the
            initial one for round 0; seed ``config.seed + 10_000 (i + 1)``, so its episode e
            is reset with that seed + e).
        initial: demonstrations the aggregate starts from (e.g. the BC dataset; None: none).
        bc_config: the refit's settings (the normalisation stays the initial policy's).
        validation_references: held-out walks of the training distribution (``.npz`` paths);
            each round's policy is evaluated on them and the best round's is returned.
        validation_episodes, validation_condition: episodes per walk (reset seeds from
            ``config.seed + 900_000``) and condition (``policies.evaluation.CONDITIONS``).
    """
    from stable_baselines3 import PPO
    from policies.policy_file import DEFAULT_ROBOT, load_ppo
    out = Path(out)
    robot = getattr(getattr(env.unwrapped, "robot", None), "name", DEFAULT_ROBOT)
    robot_kwargs = {} if robot == DEFAULT_ROBOT else {"robot": robot}  # (the env's robot)
    dataset = initial if initial is not None else Demonstrations.empty(
        env.observation_space.shape[0], env.action_space.shape[0])
    n_initial = len(dataset)
    done = check_run_folder(out, init_model_path, config, n_initial, validation_references,
                            validation_episodes, validation_condition)
    model = load_ppo(init_model_path, env.observation_space, env.action_space)
    out.mkdir(parents=True, exist_ok=True)
    for stale in out.glob("round_*.tmp"):
        shutil.rmtree(stale)
    validation_walks = _validation_walks(validation_references, validation_episodes,
                                         validation_condition)
    history: list[dict] = []
    iterator = range(config.rounds)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc="DAgger rounds")
    for i in iterator:
        folder = _round_dir(out, i)
        if i in done:  # resume (checked against this run's settings above)
            data = Demonstrations.load(folder / "data.npz")
            dataset = dataset.concatenate(data) if len(dataset) else data
            model = PPO.load(str(folder / "model.zip"), device="cpu")
            history.append(json.loads((folder / "round.json").read_text()))
            continue
        start = time.perf_counter()
        beta = config.beta(i)
        rd = collect_round(env, model, beta, config.episodes_per_round,
                           seed=config.seed + 10_000 * (i + 1),
                           exploration_std=config.exploration_std)
        dataset = dataset.concatenate(rd.demos) if len(dataset) else rd.demos
        fit_cfg = BCConfig(**{**asdict(bc_config), "seed": bc_config.seed + i})
        _, val, best_epoch, initial_val = fit_policy(model.policy, dataset.observations,
                                                     dataset.labels, dataset.episode_ids, fit_cfg)
        entry = {"round": i, "beta": beta, "states_added": int(len(rd.demos)),
                 "aggregate_states": int(len(dataset)),
                 "episodes": config.episodes_per_round, "completed": rd.completed,
                 "val_mse": float(min([initial_val] + val)), "wall_s": time.perf_counter() - start,
                 "dagger": _jsonable(asdict(config)), "initial_states": n_initial,
                 "init": str(init_model_path), "validation_walks": validation_walks}
        if validation_references is not None:
            entry["validation"] = _validate(model, validation_references, validation_episodes,
                                            config.seed + 900_000, validation_condition,
                                            **robot_kwargs)
        history.append(entry)
        model.training_config = {**getattr(model, "training_config", {}), "algo": "dagger",
                                 "dagger": _jsonable(asdict(config)),
                                 "dagger_refit": _jsonable(asdict(bc_config)),
                                 "rounds_done": i + 1, **(extra_config or {})}
        tmp = out / f"round_{i:03d}.tmp"
        tmp.mkdir()
        np.savez(tmp / "data.npz", observations=rd.demos.observations, labels=rd.demos.labels,
                 episode_ids=rd.demos.episode_ids, qpos=rd.qpos, qvel=rd.qvel, time=rd.time,
                 reference_index=rd.reference_index)
        model.save(str(tmp / "model.zip"))
        (tmp / "round.json").write_text(json.dumps(entry, indent=2) + "\n")
        os.replace(tmp, folder)
    best = max(history, key=_validation_score)
    if best["round"] != history[-1]["round"]:
        model = PPO.load(str(_round_dir(out, best["round"]) / "model.zip"), device="cpu")
    return DAggerResult(model, history, dataset, int(best["round"]))


__all__ = ["DAggerConfig", "DAggerResult", "RoundData", "RunMismatchError", "check_run_folder",
           "collect_round", "run_dagger"]
