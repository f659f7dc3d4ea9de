"""The README's learning pipeline end to end at toy scale (issue 16): a dataset made by
``scripts/generate_dataset.py`` → ``scripts/train.py`` BC → DAgger (best round on validation
walks) → PPO → ``scripts/evaluate.py``, each step reading the previous one's output as a user
would, by the paths the scripts print."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"n_steps": [1, 1], "single_support": [0.4, 0.6], "double_support": [0.1, 0.2],
         "initial_double_support": [0.3, 0.3], "final_double_support": [0.3, 0.3]}
"""One-step walks of about 1 s (the rest of the ranges are the defaults)."""


def _script(name: str):
    sys.path.insert(0, str(ROOT / "scripts"))
    return __import__(name)


@pytest.mark.slow
def test_generate_train_evaluate(tmp_path):
    out = tmp_path / "datasets"
    dist = tmp_path / "dist.json"
    dist.write_text(json.dumps(SHORT))
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "generate_dataset.py"), "--walks", "3", "--seed",
         "5", "--episodes", "2", "--out", str(out), "--distribution", str(dist), "--no-progress",
         "--max-admm-iterations", "5"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    folder = out / "hrp2walk" / "admm-expert-v0"
    references = sorted((folder / "references").glob("*.npz"))
    assert len(references) == 3

    train = _script("train")
    from stable_baselines3 import PPO
    from policies.data import dataset_sha256, load_demonstrations
    # BC from the dataset by its folder: the training walks default to its references/
    bc = train.main(["--algo", "bc", "--dataset", str(folder), "--net-arch", "32", "--max-epochs",
                     "5", "--out", str(tmp_path / "runs" / "bc"), "--seed", "0"])
    demos = load_demonstrations(folder)
    assert bc["samples"] == len(demos) and bc["episodes"] == demos.n_episodes == 6
    config = PPO.load(str(tmp_path / "runs" / "bc" / "model.zip"), device="cpu").training_config
    assert config["dataset"]["folder"] == str(folder.resolve())
    assert config["dataset"]["sha256"] == dataset_sha256(folder)
    assert Path(config["references"]) == folder / "references"
    # the same dataset by its id under its root
    bc_id = train.main(["--algo", "bc", "--dataset", "hrp2walk/admm-expert-v0", "--dataset-root",
                        str(out), "--net-arch", "32", "--max-epochs", "5", "--out",
                        str(tmp_path / "runs" / "bc_id"), "--seed", "0"])
    assert bc_id["samples"] == bc["samples"]

    # DAgger on the dataset's walks, the best round kept on a validation walk of the same
    # distribution (walk 2's reference here), under domain randomisation
    val = tmp_path / "val"
    val.mkdir()
    (val / references[2].name).write_bytes(references[2].read_bytes())
    dagger = train.main(["--algo", "dagger", "--init", str(tmp_path / "runs" / "bc" / "model.zip"),
                         "--dataset", str(folder), "--validation-references", str(val),
                         "--rounds", "2", "--episodes-per-round", "1", "--refit-epochs", "3",
                         "--net-arch", "32", "--domain-randomization",
                         "--out", str(tmp_path / "runs" / "dagger"), "--seed", "0"])
    assert dagger["best_round"] in (0, 1)
    assert all("validation" in r for r in dagger["rounds"])
    # validated under the rollouts' own condition (domain randomisation, no pushes)
    assert dagger["validation_condition"] == "randomized"
    assert all(r["validation_walks"]["condition"] == "randomized" for r in
               (json.loads(p.read_text()) for p in
                sorted((tmp_path / "runs" / "dagger" / "rounds").glob("round_*/round.json"))))
    assert dagger["aggregate_states"] > len(demos)

    ppo = train.main(["--algo", "ppo", "--init", str(tmp_path / "runs" / "dagger" / "model.zip"),
                      "--references", str(folder / "references"), "--timesteps", "256",
                      "--n-envs", "1", "--n-steps", "128", "--warmup-updates", "1",
                      "--push", "--domain-randomization", "--out", str(tmp_path / "runs" / "ppo"),
                      "--seed", "0"])
    assert ppo["episodes"] >= 1

    evaluate = _script("evaluate")
    results = evaluate.main(["--policy", str(tmp_path / "runs" / "ppo" / "model.zip"),
                             "--references", str(val), "--episodes", "1", "--baselines",
                             "--out", str(tmp_path / "eval")])
    assert results["summary"]["episodes"] == 1 and results["families"].keys() == {"straight"}
    table = (tmp_path / "eval" / "results.md").read_text()
    assert all(name in table for name in ("expert", "open_loop_pd", "stand_still", "ppo"))

    # the seed to ship is chosen on the validation walks, and copied where it is shipped
    select = _script("select_policy")
    chosen = select.main(["--candidates", str(tmp_path / "runs" / "dagger" / "model.zip"),
                          str(tmp_path / "runs" / "ppo" / "model.zip"), "--references", str(val),
                          "--episodes", "1", "--conditions", "nominal",
                          "--out", str(tmp_path / "selection.json"),
                          "--ship", str(tmp_path / "shipped.zip")])
    scores = [tuple(c["score"]) for c in chosen["candidates"]]
    assert chosen["best"] == chosen["candidates"][scores.index(max(scores))]["policy"]
    assert (tmp_path / "shipped.zip").read_bytes() == Path(chosen["best"]).read_bytes()
