"""Datasets, training and evaluation for any robot of ``envs.robots``.

- HRP-2 unchanged: a config that names no robot, or ``robot="hrp2_legs"``, writes what the code
  before robots were data wrote: the config file, the walk's reference arrays and episode file,
  and the Minari dataset's hash (:data:`HRP2_RECORDED`, recorded with that code on a 1-walk,
  1-episode dataset of the default config), and a re-run writes the same.
- Each robot's datasets are its own: a dataset id of its own by default, the robot named in the
  Minari metadata (name, model file SHA-256, Pinocchio fingerprint) and in the env spec, its
  references walkable in its env only; the default step-width range follows the robot.
- Policies know their robot: ``train.py`` reads it from the dataset (refusing a ``--robot`` or
  ``--init`` of another) and records it in ``training_config``; ``evaluate.py`` reads it back,
  builds that robot's envs and refuses walks of another robot with exit status 2.

The Talos tests share one 1-walk dataset (K = 1 episode, a 2-step gait: ~8 s) and one BC run
on it (3 epochs, ~3 s). The HRP-2 comparison plans the default config's walk three times
(~30 s) and is marked slow.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from demos.distribution import WalkDistribution
from demos.generate import DEFAULT_DATASET_ID, default_dataset_id, generate
from demos.walk import GenerationConfig, InvalidGait, check_gait, run_walk, write_walk
from envs.robots import ROBOTS
from planner.errors import ReferenceFileError

REPO = Path(__file__).resolve().parents[1]
PRETRAINED = REPO / "policies" / "pretrained" / "hrp2walk.zip"
HRP2_RECORDED = {
    "config": {
        "distribution": {"double_support": [0.1, 0.3], "dt": 0.02,
                         "final_double_support": [0.5, 0.5],
                         "initial_double_support": [0.5, 0.5], "lateral": [0.0, 0.0],
                         "n_steps": [2, 4], "resolution": 0.001, "single_support": [0.6, 0.8],
                         "step_height": [0.03, 0.07], "step_length": [0.2, 0.5],
                         "step_width": [0.18, 0.22], "turn": [0.0, 0.0]},
        "domain_randomization": False, "episodes_per_walk": 1, "expert_time_limit": 1e6,
        "frame_skip": 10, "max_admm_iterations": None, "n_walks": 1, "noise_std": 0.05,
        "push": False, "random_start": 0.5, "reset_noise_scale": 0.01, "seed": 0},
    "reference_sha256": "217ded15e2b9b1394af4f489e578317712cae3bde6fc57b2f93d0c592d7dcff8",
    "episodes_npz_sha256": "3e312544405b16f68dc7eedcf8f9cdd77a620814210e30cdf637a57a2403e155",
    "dataset_sha256": "27b566046c0c19d1c065ed032e0748395d225f8b4bfada0e61c832e8437c5609",
}
"""``generate_dataset.py --walks 1 --episodes 1`` with the code before robots were data: its
``config.json``, walk 0's ``reference_sha256`` (the plan's arrays) and ``episodes.npz``
SHA-256, and the Minari dataset's ``policies.data.dataset_sha256``."""
SHORT_WALK = {"n_steps": (2, 2), "single_support": (0.6, 0.6), "double_support": (0.1, 0.1),
              "step_length": (0.2, 0.25)}
"""The Talos dataset's distribution: 2-step walks (planned in ~4 s)."""
TALOS_ID = "talos_legs/admm-expert-v0"


def _script(name: str):
    if str(REPO / "scripts") not in sys.path:
        sys.path.insert(0, str(REPO / "scripts"))
    return __import__(name)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _error(capsys, script: str | None = None) -> str:
    """The one line a refused command wrote on stderr (``script``: the program it names; the
    scripts that leave argparse's default name it after ``sys.argv[0]``)."""
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(lines) == 1 and ": error: " in lines[0], lines
    assert script is None or lines[0].startswith(f"{script}: error: "), lines
    return lines[0]


# ---------------------------------------------------------------------- fast
def test_each_robot_has_its_own_default_dataset_id_and_generate_dataset_uses_it(monkeypatch,
                                                                                 tmp_path):
    ids = {name: default_dataset_id(name) for name in ROBOTS}
    assert ids["hrp2_legs"] == DEFAULT_DATASET_ID == "hrp2walk/admm-expert-v0"
    assert ids["talos_legs"] == TALOS_ID
    assert len(set(ids.values())) == len(ROBOTS)
    script = _script("generate_dataset")
    asked = []

    def fake_generate(config, out, dataset_id, **kwargs):
        asked.append((config.robot, dataset_id))
        return {"run": {}}

    monkeypatch.setattr(script, "generate", fake_generate)
    for robot in ROBOTS:
        assert script.main(["--walks", "1", "--robot", robot, "--out", str(tmp_path),
                            "--no-progress"]) == 0
    assert script.main(["--walks", "1", "--robot", "g1_legs", "--dataset-id", "mine/set-v2",
                        "--out", str(tmp_path), "--no-progress"]) == 0
    assert asked == [(robot, ids[robot]) for robot in ROBOTS] + [("g1_legs", "mine/set-v2")]


def test_a_config_names_a_known_robot_and_the_scripts_refuse_others(capsys):
    with pytest.raises(ValueError, match=r"robot must be one of hrp2_legs, talos_legs, g1_legs, "
                                         r"got 'atlas'"):
        GenerationConfig(n_walks=1, robot="atlas")
    with pytest.raises(ValueError, match="robot must be one of"):
        GenerationConfig.from_dict({"n_walks": 1, "robot": 3})
    for name in ("generate_dataset", "make_walks"):
        argv = ["--robot", "atlas", "--out", "/nonexistent"] + (
            ["--walks", "1"] if name == "generate_dataset" else [])
        with pytest.raises(SystemExit) as exit_:
            _script(name).main(argv)
        assert exit_.value.code == 2
        assert "error: argument --robot: invalid choice: 'atlas'" in _error(capsys)


def test_hrp2_configs_write_the_files_of_before_robots():
    """A config without a robot and one with ``hrp2_legs`` are equal and write the recorded
    ``config.json`` (no ``robot`` key); the env keywords name no robot (the dataset's metadata
    stores them)."""
    default = GenerationConfig(n_walks=1, episodes_per_walk=1)
    named = GenerationConfig(n_walks=1, episodes_per_walk=1, robot="hrp2_legs")
    assert default == named
    assert json.loads(json.dumps(default.to_dict())) == HRP2_RECORDED["config"]
    assert "robot" not in default.env_kwargs()
    assert GenerationConfig.from_dict(HRP2_RECORDED["config"]) == default
    talos = GenerationConfig(n_walks=1, episodes_per_walk=1, robot="talos_legs")
    assert talos.to_dict() == {**HRP2_RECORDED["config"], "robot": "talos_legs"}
    assert talos.env_kwargs() == {**default.env_kwargs(), "robot": "talos_legs"}


def test_the_default_step_width_range_follows_the_robot_and_its_walks_pass_its_validator():
    """HRP-2's default range 0.20 m +- 2 cm becomes the robot's step width +- 2 cm (G1's 0.24 m:
    (0.22, 0.26); Talos's 0.20 m: unchanged); a range given explicitly is kept; every walk of
    each robot's default distribution is accepted by that robot's gait validator."""
    default = WalkDistribution()
    for name, robot in ROBOTS.items():
        config = GenerationConfig(n_walks=1, robot=name)
        low, high = config.distribution.step_width
        assert (low, high) == pytest.approx((robot.step_width - 0.02, robot.step_width + 0.02),
                                            abs=1e-12)
        assert {k: v for k, v in config.distribution.to_dict().items() if k != "step_width"} == {
            k: v for k, v in default.to_dict().items() if k != "step_width"}
        assert config.distribution.for_robot(name) == config.distribution  # idempotent
        for i in range(100):
            check_gait(config.distribution.sample(0, i), name)  # raises InvalidGait if refused
    assert GenerationConfig(n_walks=1, robot="g1_legs").distribution.step_width == (0.22, 0.26)
    assert GenerationConfig(n_walks=1, robot="talos_legs").distribution == default
    explicit = WalkDistribution(step_width=(0.20, 0.22))
    assert GenerationConfig(n_walks=1, robot="g1_legs",
                            distribution=explicit).distribution == explicit


def test_a_dataset_plans_with_the_robots_arguments_and_settings(monkeypatch):
    """demos.walk.plan gives plan_walk the config's robot (its model, soles, half-sitting,
    name) and its planner settings, the ADMM cap on top (G1's: 400 whole-body iterations)."""
    import planner.admm
    from demos.walk import plan
    from envs.robots import G1_LEGS
    from planner.gait import GaitParameters
    calls = []

    class Result:
        reference = "the reference"

    monkeypatch.setattr(planner.admm, "plan_walk", lambda **kwargs: calls.append(kwargs) or Result())
    gait = GaitParameters(n_steps=1)
    assert plan(gait, GenerationConfig(n_walks=1, robot="g1_legs", max_admm_iterations=5)) \
        == "the reference"
    assert plan(gait, GenerationConfig(n_walks=1, robot="g1_legs")) == "the reference"
    capped, default = calls
    assert default["settings"] == G1_LEGS.planner_settings()
    assert capped["settings"] == G1_LEGS.planner_settings(admm={"max_iterations": 5})
    assert capped["settings"].admm.max_iterations == 5
    expected = G1_LEGS.planner_arguments()
    for call in calls:
        assert call["robot_meta"] == expected["robot_meta"] and call["gait"] == gait
        assert (call["left_sole"], call["right_sole"]) == G1_LEGS.sole_frames
        assert call["sole_half_size"] == G1_LEGS.sole_half_size
        np.testing.assert_array_equal(call["q0"], expected["q0"])
        assert call["model"].nq == G1_LEGS.nq and call["model"].name == expected["model"].name


def test_the_gait_validator_takes_the_robots_legs():
    """check_gait bounds the step by the named robot's legs (the soles at most 0.9 leg length
    apart, so a step of at most 1.8 leg lengths; ``Robot.leg_length``: hip to sole): a step
    just inside each robot's reach passes, one just beyond is refused, and HRP-2's longest
    step is too long for G1 (0.692 m legs against HRP-2's 0.706 m)."""
    from planner.gait import GaitParameters
    for name, robot in ROBOTS.items():
        reach = 1.8 * robot.leg_length()
        check_gait(GaitParameters(n_steps=3, step_length=round(reach - 0.005, 3)), name)
        with pytest.raises(InvalidGait, match="step_length.*more than the legs reach"):
            check_gait(GaitParameters(n_steps=3, step_length=round(reach + 0.005, 3)), name)
    hrp2_reach = 1.8 * ROBOTS["hrp2_legs"].leg_length()
    longest_hrp2 = GaitParameters(n_steps=3, step_length=round(hrp2_reach - 0.005, 3))
    with pytest.raises(InvalidGait, match="step_length"):
        check_gait(longest_hrp2, "g1_legs")


def test_make_walks_plans_the_robots_walks_at_its_step_width(monkeypatch, tmp_path):
    """make_walks.py --robot g1_legs: the distribution's default widths follow G1 (0.22-0.26 m),
    the out-of-distribution walks are 4 cm wider than HRP-2's, every walk is planned for G1
    and gaits.json names it (planning replaced by a recorder)."""
    script = _script("make_walks")
    planned = []
    monkeypatch.setattr(script, "plan_walks", lambda walks, folder, progress, workers, robot:
                        planned.append((folder.name, dict(walks), robot)))
    gaits = script.main(["--robot", "g1_legs", "--train", "3", "--val", "2", "--eval", "2",
                         "--out", str(tmp_path)])
    assert gaits["robot"] == "g1_legs" and gaits["distribution"]["step_width"] == [0.22, 0.26]
    assert json.loads((tmp_path / "gaits.json").read_text())["robot"] == "g1_legs"
    assert [(part, robot) for part, _, robot in planned] == [
        ("train", "g1_legs"), ("val", "g1_legs"), ("eval", "g1_legs"), ("ood", "g1_legs")]
    for part, walks, _ in planned[:3]:
        assert walks and all(0.22 <= g.step_width <= 0.26 for g in walks.values()), part
    from policies.walks import OUT_OF_DISTRIBUTION
    assert {name: g.step_width for name, g in planned[3][1].items()} == {
        name: pytest.approx(g.step_width + 0.04) for name, g in OUT_OF_DISTRIBUTION.items()}


def _zip_of(tmp_path: Path, robot) -> Path:
    """The shipped policy's zip with ``training_config["robot"] = robot`` (None: the key
    removed), its weights untouched."""
    path = tmp_path / f"policy_{robot}.zip"
    with zipfile.ZipFile(PRETRAINED) as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.infolist():
            payload = src.read(item.filename)
            if item.filename == "data":
                data = json.loads(payload)
                data["training_config"].pop("robot", None)
                if robot is not None:
                    data["training_config"]["robot"] = robot
                payload = json.dumps(data).encode()
            dst.writestr(item, payload)
    return path


def test_a_policy_names_its_robot_in_its_training_config_hrp2_by_default(tmp_path):
    from policies.evaluation import evaluation_robot, load_policy
    from policies.policy_file import PolicyFileError, policy_robot
    assert policy_robot(PRETRAINED) == "hrp2_legs"  # trained before robots: names none
    assert policy_robot(_zip_of(tmp_path, None)) == "hrp2_legs"
    talos = _zip_of(tmp_path, "talos_legs")
    assert policy_robot(talos) == "talos_legs"
    with pytest.raises(PolicyFileError, match=r"policy_atlas.zip was trained for robot 'atlas'"):
        policy_robot(_zip_of(tmp_path, "atlas"))
    controller = load_policy(talos)  # (Talos's spaces are HRP-2's: 12 joints)
    assert controller.robot == "talos_legs"
    assert evaluation_robot(controller) == "talos_legs"
    assert evaluation_robot(controller, "talos_legs") == "talos_legs"
    with pytest.raises(ValueError, match="trained for talos_legs, not hrp2_legs"):
        evaluation_robot(controller, "hrp2_legs")
    expert = load_policy("expert")  # a baseline walks any robot: the one named, else HRP-2
    assert expert.robot is None
    assert evaluation_robot(expert) == "hrp2_legs"
    assert evaluation_robot(expert, "g1_legs") == "g1_legs"


def test_train_refuses_a_robot_other_than_the_init_policys(tmp_path, capsys):
    train = _script("train")
    talos = _zip_of(tmp_path, "talos_legs")
    with pytest.raises(SystemExit) as exit_:
        train.main(["--algo", "ppo", "--init", str(talos), "--robot", "hrp2_legs",
                    "--out", str(tmp_path / "run")])
    assert exit_.value.code == 2
    line = _error(capsys, "train.py")
    assert "argument --robot: hrp2_legs, but --init" in line and "policy of talos_legs" in line
    assert not (tmp_path / "run").exists()


def test_evaluate_refuses_a_robot_other_than_the_policys_and_another_robots_walks(tmp_path,
                                                                                  capsys):
    from envs.default_reference import default_reference_path
    evaluate = _script("evaluate")
    talos = _zip_of(tmp_path, "talos_legs")
    for argv, flag in (
            (["--policy", str(talos), "--robot", "hrp2_legs"], "--robot"),
            (["--policy", str(talos)], "--references"),  # HRP-2's walk for a Talos policy
            (["--policy", "expert", "--robot", "talos_legs"], "--references")):
        with pytest.raises(SystemExit) as exit_:
            evaluate.main(argv + ["--references", str(default_reference_path()),
                                  "--out", str(tmp_path / "eval")])
        assert exit_.value.code == 2
        line = _error(capsys, "evaluate.py")
        assert line.startswith(f"evaluate.py: error: argument {flag}: "), line
    assert not (tmp_path / "eval").exists()


# ---------------------------------------------------------------------- HRP-2 unchanged (slow)
def _walk_arrays(walk_dir: Path) -> dict[str, np.ndarray]:
    from planner.reference import ARRAY_KEYS, WalkingReference
    reference = WalkingReference.load(walk_dir / "reference.npz")
    with np.load(walk_dir / "episodes.npz") as data:
        arrays = {f"episodes/{k}": data[k] for k in data.files}
    return {**arrays, **{f"reference/{k}": np.asarray(getattr(reference, k)) for k in ARRAY_KEYS}}


@pytest.mark.slow
def test_hrp2_dataset_is_the_one_of_before_robots(tmp_path):
    """1 walk x 1 episode of the default config, of ``robot="hrp2_legs"`` and a re-run of the
    walk: the same arrays to the bit, the recorded reference, episode file and dataset hash."""
    from demos.generate import work_dir
    from policies.data import dataset_sha256
    walks = {}
    for name, config in (("default", GenerationConfig(n_walks=1, episodes_per_walk=1)),
                         ("hrp2_legs", GenerationConfig(n_walks=1, episodes_per_walk=1,
                                                        robot="hrp2_legs"))):
        out = tmp_path / name
        summary = generate(config, out, workers=1, progress=False)
        assert summary["dataset_id"] == DEFAULT_DATASET_ID and summary["walks_planned"] == 1
        assert summary["robot"]["name"] == "hrp2_legs"
        folder = out / DEFAULT_DATASET_ID
        metadata = json.loads((folder / "data" / "metadata.json").read_text())
        assert "robot" not in metadata  # (HRP-2's metadata: as before robots)
        assert dataset_sha256(folder) == HRP2_RECORDED["dataset_sha256"], name
        walk = work_dir(out, DEFAULT_DATASET_ID) / "walks" / "walk_000000"
        assert json.loads((work_dir(out, DEFAULT_DATASET_ID) / "config.json").read_text()) \
            == HRP2_RECORDED["config"]
        assert _sha256(walk / "episodes.npz") == HRP2_RECORDED["episodes_npz_sha256"], name
        assert json.loads((walk / "walk.json").read_text())["reference_sha256"] \
            == HRP2_RECORDED["reference_sha256"], name
        walks[name] = _walk_arrays(walk)
    rerun = run_walk(GenerationConfig(n_walks=1, episodes_per_walk=1), 0)
    walks["re-run"] = _walk_arrays(write_walk(tmp_path / "rerun", rerun))
    for name in ("hrp2_legs", "re-run"):
        assert walks[name].keys() == walks["default"].keys()
        for key, value in walks["default"].items():
            assert walks[name][key].dtype == value.dtype, (name, key)
            np.testing.assert_array_equal(walks[name][key], value, err_msg=f"{name}: {key}")


# ---------------------------------------------------------------------- Talos
@pytest.fixture(scope="module")
def talos_dataset(tmp_path_factory) -> Path:
    """A 1-walk Talos dataset, K = 1 (its default id under a temporary root)."""
    root = tmp_path_factory.mktemp("talos_datasets")
    config = GenerationConfig(n_walks=1, episodes_per_walk=1, robot="talos_legs",
                              distribution=WalkDistribution(**SHORT_WALK))
    summary = generate(config, root, workers=1, progress=False)
    assert summary["walks_planned"] == 1 and summary["dataset_id"] == TALOS_ID
    return root / TALOS_ID


@pytest.fixture(scope="module")
def talos_policy(talos_dataset, tmp_path_factory) -> Path:
    """BC on the Talos dataset, 3 epochs (train.py, in this process)."""
    import torch
    threads = torch.get_num_threads()
    out = tmp_path_factory.mktemp("talos_bc") / "bc"
    try:
        _script("train").main(["--algo", "bc", "--dataset", str(talos_dataset), "--out",
                               str(out), "--max-epochs", "3", "--quiet"])
    finally:
        torch.set_num_threads(threads)
    return out / "model.zip"


def test_a_talos_dataset_names_its_robot_and_its_walks_are_talos_only(talos_dataset):
    import gymnasium as gym
    from minari.dataset.minari_dataset import MinariDataset

    import envs  # noqa: F401  (registers the ids)
    from demos.export import robot_record
    from envs.robots import TALOS_LEGS
    metadata = json.loads((talos_dataset / "data" / "metadata.json").read_text())
    assert metadata["robot"] == robot_record("talos_legs") == {
        "name": "talos_legs", "file": "talos_legs.xml", "sha256": TALOS_LEGS.sha256(),
        "model_fingerprint": TALOS_LEGS.identity()["model_fingerprint"]}
    spec = json.loads(metadata["env_spec"])
    assert spec["id"] == "TalosWalk-v0" and spec["kwargs"]["robot"] == "talos_legs"
    assert metadata["description"].startswith("Talos legs walking ADMM-planned walks in "
                                              "TalosWalk-v0")
    summary = json.loads((talos_dataset / "summary.json").read_text())
    assert summary["robot"] == metadata["robot"]
    assert summary["versions"]["env"] == "TalosWalk-v0"
    assert summary["versions"]["robot_sha256"] == TALOS_LEGS.sha256()
    generation = json.loads((talos_dataset / "generation.json").read_text())
    assert generation["config"]["robot"] == "talos_legs"
    assert "`TalosWalk-v0`" in (talos_dataset / "README.md").read_text()
    dataset = MinariDataset(talos_dataset / "data")
    recovered = dataset.recover_environment(dataset_dir=talos_dataset)
    assert recovered.unwrapped.robot.name == "talos_legs"
    recovered.close()
    references = sorted((talos_dataset / "references").glob("*.npz"))
    assert len(references) == 1
    env = gym.make("TalosWalk-v0", reference=str(references[0]))
    assert env.unwrapped.robot.name == "talos_legs"
    env.reset(seed=0)
    env.close()
    with pytest.raises(ReferenceFileError, match="planned for another robot model"):
        gym.make("HRP2Walk-v0", reference=str(references[0]))


def test_train_refuses_a_robot_other_than_the_datasets(talos_dataset, tmp_path, capsys):
    train = _script("train")
    for argv in (["--robot", "hrp2_legs"], ["--robot", "g1_legs"]):
        with pytest.raises(SystemExit) as exit_:
            train.main(["--algo", "bc", "--dataset", str(talos_dataset), *argv,
                        "--out", str(tmp_path / "run")])
        assert exit_.value.code == 2
        line = _error(capsys, "train.py")
        assert f"argument --robot: {argv[1]}, but --dataset {talos_dataset} holds " \
               "demonstrations of talos_legs" in line
    # demonstrations collected on Talos's walks need --robot: HRP-2's env refuses them
    with pytest.raises(SystemExit) as exit_:
        train.main(["--algo", "bc", "--demo-episodes", "1", "--references",
                    str(talos_dataset / "references"), "--out", str(tmp_path / "run")])
    assert exit_.value.code == 2
    line = _error(capsys, "train.py")
    assert line.startswith("train.py: error: argument --references: walking reference ")
    assert "(these walks name robot talos_legs, this run trains hrp2_legs)" in line
    assert not (tmp_path / "run").exists()


def test_bc_on_a_talos_dataset_records_talos(talos_policy, talos_dataset):
    from stable_baselines3 import PPO

    from policies.policy_file import policy_robot
    model = PPO.load(str(talos_policy), device="cpu")
    config = model.training_config
    assert config["robot"] == "talos_legs" and policy_robot(talos_policy) == "talos_legs"
    assert config["algo"] == "bc" and config["epochs"] == 3
    assert config["dataset"]["robot"] == "talos_legs"
    assert config["references"] == str(talos_dataset / "references")
    metrics = json.loads((talos_policy.parent / "metrics.json").read_text())
    assert metrics["robot"] == "talos_legs"


def test_evaluate_walks_a_talos_policy_in_talos_envs(talos_policy, talos_dataset, tmp_path,
                                                     monkeypatch, capsys):
    """evaluate.py on the Talos policy, with the baselines: every env it builds is Talos's,
    the results name the robot; HRP-2's walk is refused with exit status 2."""
    import envs.hrp2_walk
    from envs.default_reference import default_reference_path
    original, robots = envs.hrp2_walk.HRP2WalkEnv, []

    class Recording(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            robots.append(self.robot.name)

    monkeypatch.setattr(envs.hrp2_walk, "HRP2WalkEnv", Recording)
    evaluate = _script("evaluate")
    out = tmp_path / "eval"
    results = evaluate.main(["--policy", str(talos_policy), "--references",
                             str(talos_dataset / "references"), "--baselines", "--out", str(out),
                             "--quiet"])
    assert robots and set(robots) == {"talos_legs"}
    assert results["robot"] == "talos_legs" and results["summary"]["episodes"] == 1
    for name in ("expert", "open_loop_pd", "stand_still"):
        assert json.loads((out / "baselines" / f"{name}.json").read_text())["robot"] == "talos_legs"
    capsys.readouterr()
    shutil.rmtree(out)
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["--policy", str(talos_policy), "--references",
                       str(default_reference_path()), "--out", str(out)])
    assert exit_.value.code == 2
    line = _error(capsys, "evaluate.py")
    assert line.startswith("evaluate.py: error: argument --references: walking reference ")
    assert "planned for another robot model" in line
    with pytest.raises(SystemExit) as exit_:  # a baseline walks HRP-2 unless --robot names another
        evaluate.main(["--policy", "expert", "--references", str(talos_dataset / "references"),
                       "--out", str(out)])
    assert exit_.value.code == 2
    line = _error(capsys, "evaluate.py")
    assert line.startswith("evaluate.py: error: argument --references: walking reference ")
    assert "(walks of talos_legs; this evaluation walks hrp2_legs: a baseline's robot is " \
           "--robot's)" in line
    assert not out.exists()


# ---------------------------------------------------------------------- shipped policies
SHIPPED = {"hrp2_legs": ("hrp2walk.zip", "whole.json"), "talos_legs": ("taloswalk.zip", "whole.json"),
           "g1_legs": ("g1walk.zip", "whole_g1_legs.json")}
"""Each robot's shipped policy in ``policies/pretrained/`` and the walk distribution of
``policies/distributions/`` it was trained on (``docs/learning.md``)."""


@pytest.mark.slow
@pytest.mark.parametrize("robot", list(SHIPPED))
def test_a_robots_shipped_policy_walks_its_evaluation_walks(robot, tmp_path):
    """The robot's shipped policy names the robot and walks evaluation walks 0-3 of its
    training distribution (seed 1, never trained on or selected on),
    2 reset seeds each: at least 90 % succeed (no fall, final base within 5 cm and heading
    within 10° of the reference's)."""
    from policies.evaluation import evaluate
    from policies.policy_file import policy_robot
    from policies.walks import plan_walks, sample_gaits
    policy_name, distribution_name = SHIPPED[robot]
    policy = REPO / "policies" / "pretrained" / policy_name
    assert policy_robot(policy) == robot
    distribution = WalkDistribution.from_file(REPO / "policies" / "distributions" / distribution_name)
    gaits = {}
    for i, gait in enumerate(sample_gaits(8, seed=1, distribution=distribution)):
        try:
            check_gait(gait, robot=robot)
        except InvalidGait:
            continue
        gaits[f"walk_{i:03d}"] = gait
    walks = plan_walks(dict(list(gaits.items())[:4]), tmp_path / "eval", workers=2, robot=robot)
    results = evaluate(policy, walks, episodes=2, seed=100)
    assert results["robot"] == robot
    assert results["summary"]["success_rate"] >= 0.9, results["summary"]
    assert results["summary"]["com_rms_m"] < 0.03
