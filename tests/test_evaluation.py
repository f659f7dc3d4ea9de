"""policies/evaluation.py: a success test that tells walking from standing, the no-learning
baselines, Wilson intervals and walk families (issue 16)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from envs.default_reference import default_reference_path, load_default_reference
from policies.evaluation import (BASELINES, Controller, SuccessCriteria, evaluate, markdown_table,
                                 walk_family, wilson_interval)

REPO = Path(__file__).resolve().parents[1]


def test_wilson_interval_matches_hand_computation():
    # 8 of 10: p = 0.8, z = 1.96; centre (0.8 + 0.19208) / 1.38416, half-width
    # 1.96 sqrt(0.016 + 0.0096040) / 1.38416
    low, high = wilson_interval(8, 10)
    centre = (0.8 + 1.96 ** 2 / 20) / (1 + 1.96 ** 2 / 10)
    half = 1.96 * math.sqrt(0.8 * 0.2 / 10 + 1.96 ** 2 / 400) / (1 + 1.96 ** 2 / 10)
    assert (low, high) == pytest.approx((centre - half, centre + half), abs=1e-12)
    assert (low, high) == pytest.approx((0.4902, 0.9433), abs=1e-4)  # published tables
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(0, 5)[1] > 0.4
    assert wilson_interval(5, 5)[1] == 1.0 and wilson_interval(5, 5)[0] < 0.6
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(6, 5)
    with pytest.raises(ValueError, match="trials"):
        wilson_interval(0, 0)


def test_walk_family_reads_the_gait():
    ref = load_default_reference()
    assert walk_family(ref) == "straight"
    gait = dict(ref.meta["gait"])
    ref.meta["gait"] = {**gait, "turn": 10.0, "lateral": 0.02}
    assert walk_family(ref) == "turning"
    ref.meta["gait"] = {**gait, "lateral": -0.03}
    assert walk_family(ref) == "sideways"


def test_success_criteria_refuse_bad_tolerances():
    with pytest.raises(ValueError, match="position_tolerance_m"):
        SuccessCriteria(position_tolerance_m=0.0)
    with pytest.raises(ValueError, match="heading_tolerance_deg"):
        SuccessCriteria(heading_tolerance_deg=float("nan"))


@pytest.fixture(scope="module")
def default_walk_results():
    ref = [default_reference_path()]
    return {name: evaluate(name, ref, episodes=1, seed=3) for name in BASELINES}


def test_stand_still_pd_survives_but_scores_zero_success(default_walk_results):
    """The PD that holds the start posture does not fall, reaches the walk's end in time, and
    still fails: it ends about a walk's length from the reference's final base."""
    s = default_walk_results["stand_still"]["summary"]
    assert s["falls"] == 0 and s["completion_rate"] == 1.0
    assert s["success_rate"] == 0.0
    walked = float(np.linalg.norm(load_default_reference().q[-1][:2] - load_default_reference().q[0][:2]))
    assert s["final_position_error_m"] > 0.5 * walked


def test_expert_succeeds_and_its_final_errors_are_small(default_walk_results):
    s = default_walk_results["expert"]["summary"]
    assert s["success_rate"] == 1.0 and s["completion_rate"] == 1.0
    assert s["final_position_error_m"] < 0.02 and s["final_heading_error_deg"] < 2.0
    assert default_walk_results["expert"]["families"] == {"straight": s}


def test_open_loop_pd_is_evaluated_in_pd_mode(default_walk_results):
    r = default_walk_results["open_loop_pd"]
    ep = r["walks"][0]["episodes"][0]
    # its result is a measurement, whatever it is: consistent fields
    assert ep["success"] <= ep["completed"] and ep["completed"] != ep["fell"]
    assert r["summary"]["success_ci95"][0] <= r["summary"]["success_rate"] <= r["summary"]["success_ci95"][1]


def test_a_policy_that_falls_is_neither_completed_nor_successful():
    limp = Controller("limp", "torque", lambda env, obs: (lambda o: np.zeros(12, np.float32)))
    r = evaluate(limp, [default_reference_path()], episodes=2, seed=0)
    s = r["summary"]
    assert s["falls"] == 2 and s["completion_rate"] == 0.0 and s["success_rate"] == 0.0
    assert all(e["fell"] and not e["completed"] for e in r["walks"][0]["episodes"])
    assert s["duration_s"] < load_default_reference().duration / 2


def test_controller_and_env_modes_must_agree():
    from envs.hrp2_walk import HRP2WalkEnv
    from policies.evaluation import load_policy, run_episode
    with pytest.raises(ValueError, match="pd"):
        run_episode(HRP2WalkEnv(), load_policy("open_loop_pd"), seed=0)
    with pytest.raises(ValueError, match="unknown condition"):
        evaluate("expert", [default_reference_path()], condition="windy")


def test_table_lists_baselines_first_with_counts_and_intervals(default_walk_results):
    table = markdown_table(list(default_walk_results.values())[::-1])
    rows = table.splitlines()[2:]
    assert [row.split("|")[1].strip() for row in rows] == list(BASELINES)
    assert "(1/1; " in rows[0] and "0 % (0/1; " in rows[2]


def test_evaluate_script_runs_baselines_under_pushes(tmp_path):
    sys.path.insert(0, str(REPO / "scripts"))
    import evaluate as evaluate_script
    out = tmp_path / "eval"
    evaluate_script.main(["--policy", "stand_still", "--references", str(default_reference_path()),
                          "--episodes", "1", "--seed", "0", "--out", str(out), "--baselines",
                          "--domain-randomization", "--push"])
    results = json.loads((out / "results.json").read_text())
    assert results["condition"] == "randomized_push" and results["summary"]["success_rate"] == 0.0
    assert sorted(p.stem for p in (out / "baselines").glob("*.json")) == ["expert", "open_loop_pd"]
    assert len((out / "results.md").read_text().splitlines()) == 2 + 3
    with pytest.raises(SystemExit):
        evaluate_script.main(["--policy", "expert", "--references", str(default_reference_path()),
                              "--out", str(out), "--push"])


def test_mpc_expert_is_the_expert_action_of_an_mpc_env_and_not_a_cheap_baseline():
    """``mpc_expert`` acts through ``expert_action()`` of an env built with ``expert="mpc"``
    (the other controllers' envs keep the default ID expert); ``--baselines`` does not run it."""
    from policies.evaluation import CONTROLLERS, _env_keywords, load_policy
    mpc = load_policy("mpc_expert")
    assert mpc.action_mode == "torque" and set(BASELINES) < set(CONTROLLERS)
    assert "mpc_expert" in CONTROLLERS and "mpc_expert" not in BASELINES
    for condition in ("nominal", "randomized_hard_push"):
        assert _env_keywords(mpc, condition, None)["expert"] == "mpc"
        for name in BASELINES:
            assert "expert" not in _env_keywords(load_policy(name), condition, None)


@pytest.mark.slow
def test_evaluate_script_runs_the_mpc_expert_on_the_same_seeds(tmp_path):
    """--mpc-expert: the MPC expert walks the default walk beside the ID expert, on its seed,
    with a CoM RMS within 1 cm of the ID expert's (issue 26's nominal goal), and its episode
    folder records the env it ran in."""
    sys.path.insert(0, str(REPO / "scripts"))
    import evaluate as evaluate_script
    out = tmp_path / "eval"
    evaluate_script.main(["--policy", "expert", "--references", str(default_reference_path()),
                          "--episodes", "1", "--seed", "0", "--out", str(out), "--mpc-expert",
                          "--quiet"])
    expert = json.loads((out / "results.json").read_text())
    mpc = json.loads((out / "baselines" / "mpc_expert.json").read_text())
    assert mpc["policy"] == "mpc_expert" and mpc["summary"]["success_rate"] == 1.0
    assert [w["episodes"][0]["seed"] for w in mpc["walks"]] == [w["episodes"][0]["seed"] for w in expert["walks"]]
    assert abs(mpc["summary"]["com_rms_m"] - expert["summary"]["com_rms_m"]) < 0.01
    settings = json.loads((out / "baselines" / "mpc_expert" / "settings.json").read_text())
    assert settings["env_kwargs"]["expert"] == "mpc"


def test_evaluate_script_push_force_reaches_every_env_and_labels_the_condition(tmp_path, monkeypatch):
    """--push-force LOW HIGH: the policy's and the baselines' envs get pushes of that range, and
    every result says so (condition label and push_force_N); without --push it is refused."""
    sys.path.insert(0, str(REPO / "scripts"))
    import evaluate as evaluate_script
    import envs.hrp2_walk
    from envs.robustness import PushSettings
    original, forces = envs.hrp2_walk.HRP2WalkEnv, []

    class Recording(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            forces.append(self.push_settings.force)

    monkeypatch.setattr(envs.hrp2_walk, "HRP2WalkEnv", Recording)
    out = tmp_path / "eval"
    evaluate_script.main(["--policy", "stand_still", "--references", str(default_reference_path()),
                          "--episodes", "1", "--seed", "0", "--out", str(out), "--baselines",
                          "--domain-randomization", "--push", "--push-force", "200", "260"])
    assert forces == [(200.0, 260.0)] * 3 and PushSettings().force != (200.0, 260.0)
    for path in [out / "results.json", *(out / "baselines").glob("*.json")]:
        r = json.loads(path.read_text())
        assert r["condition"] == "randomized_push (200-260 N)" and r["push_force_N"] == [200, 260]
    assert "randomized_push (200-260 N)" in (out / "results.md").read_text()
    for bad in (["--domain-randomization", "--push-force", "200", "260"],
                ["--domain-randomization", "--push", "--push-force", "260", "200"]):
        with pytest.raises(SystemExit):
            evaluate_script.main(["--policy", "expert", "--references",
                                  str(default_reference_path()), "--out", str(out), *bad])


def test_bench_policy_times_policy_and_expert_on_the_same_states(tmp_path):
    sys.path.insert(0, str(REPO / "scripts"))
    import bench_policy
    result = bench_policy.main(["--episodes", "1", "--out", str(tmp_path / "b.json")])
    saved = json.loads((tmp_path / "b.json").read_text())
    steps = round(load_default_reference().duration / 0.02)
    for key in ("expert_qp", "policy_predict", "policy_forward"):
        assert saved[key]["calls"] == result["states"] == steps
        assert 0 < saved[key]["median_us"] <= saved[key]["p99_us"] <= saved[key]["max_us"]


def test_families_tables_and_summaries_by_hand(tmp_path):
    """Named families (one name for all, or per walk), the table's family order with its "all"
    row, a summary's rates, and the heading difference across ±180°."""
    import shutil
    from policies.evaluation import _angle_difference, summarise
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    shutil.copy(default_reference_path(), a)
    shutil.copy(default_reference_path(), b)
    named = evaluate("stand_still", [a, b], families={str(b): "out_of_distribution"})
    assert [w["family"] for w in named["walks"]] == ["straight", "out_of_distribution"]
    assert set(named["families"]) == {"straight", "out_of_distribution"}
    assert all(s["episodes"] == 1 for s in named["families"].values())
    one = evaluate("stand_still", [a], families="sideways", condition="randomized")
    assert one["walks"][0]["family"] == "sideways" and one["condition"] == "randomized"
    rows = markdown_table([named, one]).splitlines()[2:]
    assert [r.split("|")[2:4] for r in rows] == [
        [" nominal ", " straight "], [" nominal ", " out_of_distribution "], [" nominal ", " all "],
        [" randomized ", " sideways "]]
    episodes = [{"success": s, "completed": True, "fell": False, "final_position_error_m": 0.01 * i,
                 "final_heading_error_deg": 1.0, "com_rms_m": 0.01, "return": 1.0,
                 "joint_error_rad": 0.1, "sole_error_m": 0.01, "base_orientation_error_rad": 0.1,
                 "duration_s": 1.0} for i, s in enumerate((True, False, True, False))]
    s = summarise(episodes)
    assert s["success_count"] == 2 and s["success_rate"] == 0.5
    assert s["success_ci95"] == pytest.approx(list(wilson_interval(2, 4)))
    assert s["final_position_error_m"] == pytest.approx(0.015)
    with pytest.raises(ValueError, match="no episodes to summarise"):
        summarise([])
    assert math.degrees(_angle_difference(math.radians(179.0), math.radians(-179.0))) == pytest.approx(2.0)
    assert math.degrees(_angle_difference(3.0, -3.0)) == pytest.approx(math.degrees(2 * math.pi - 6.0))
    ref = load_default_reference()
    ref.meta["gait"] = {**ref.meta["gait"], "turn": 0.5}
    assert walk_family(ref) == "turning"
    with pytest.raises(ValueError, match="episodes must be an integer"):
        evaluate("expert", [a], episodes=1.5)


def test_an_episode_cut_short_near_the_end_is_not_a_completed_walk():
    from envs.hrp2_walk import HRP2WalkEnv
    from policies.evaluation import load_policy, run_episode
    steps = round(load_default_reference().duration / 0.02)
    result, _ = run_episode(HRP2WalkEnv(max_episode_steps=steps - 5), load_policy("expert"), seed=0)
    assert not result["fell"] and not result["completed"] and not result["success"]


def test_stand_still_pd_is_the_documented_joint_pd_on_the_first_posture():
    """τ = K_p (q_first − q) − K_d q̇ with the env's gains, normalised by τ_max and clipped."""
    from envs.hrp2_walk import HRP2WalkEnv
    from policies.evaluation import load_policy
    env = HRP2WalkEnv()
    obs, _ = env.reset(seed=0)
    controller = load_policy("stand_still")
    act = controller.start(env, obs)
    q_first = env.data.qpos[7:].copy()
    rng = np.random.default_rng(0)
    for scale in (0.002, 0.05):  # inside and beyond the torque limits
        env.data.qpos[7:] = q_first + rng.normal(0.0, scale, q_first.shape)
        env.data.qvel[6:] = rng.normal(0.0, 20 * scale, q_first.shape)
        tau = env.kp * (q_first - env.data.qpos[7:]) - env.kd * env.data.qvel[6:]
        expected = np.clip(tau / env.tau_max, -1.0, 1.0)
        np.testing.assert_allclose(act(obs), expected, rtol=1e-6, atol=1e-7)
    assert 0 < np.abs(expected).max() <= 1.0


def test_seed_table_gives_each_seed_its_mean_minimum_and_pooled_interval(tmp_path):
    """scripts/seed_table.py over three seeds' results: per family the per-seed counts, the mean
    and minimum of the seeds' rates and the pooled Wilson interval, by hand; mixed conditions
    are refused."""
    sys.path.insert(0, str(REPO / "scripts"))
    import seed_table
    from policies.evaluation import wilson_interval

    def result(k_straight, k_turning, condition="nominal"):
        fam = {"straight": {"episodes": 4, "success_count": k_straight},
               "turning": {"episodes": 4, "success_count": k_turning}}
        return {"policy": "p", "condition": condition, "families": fam,
                "summary": {"episodes": 8, "success_count": k_straight + k_turning}}

    for i, (a, b) in enumerate(((4, 4), (3, 4), (4, 2))):
        (tmp_path / f"s{i}.json").write_text(json.dumps(result(a, b)))
    table = seed_table.main(["--method", "m", str(tmp_path / "s*.json")])
    rows = {row.split("|")[3].strip(): row for row in table.splitlines()[2:]}
    assert set(rows) == {"straight", "turning", "all"}
    cells = [c.strip() for c in rows["straight"].split("|")[1:-1]]
    low, high = wilson_interval(11, 12)
    assert cells[3:] == ["4/4 / 3/4 / 4/4", f"{100 * (1 + 0.75 + 1) / 3:.1f} %", "75 %",
                         f"11/12 ({100 * low:.0f}-{100 * high:.0f} %)"]
    assert [c.strip() for c in rows["turning"].split("|")[1:-1]][5] == "50 %"
    assert [c.strip() for c in rows["all"].split("|")[1:-1]][3] == "8/8 / 7/8 / 6/8"
    (tmp_path / "s3.json").write_text(json.dumps(result(4, 4, "randomized")))
    with pytest.raises(SystemExit, match="different conditions"):
        seed_table.main(["--method", "m", str(tmp_path / "s*.json")])
    with pytest.raises(SystemExit, match="no file matches"):
        seed_table.main(["--method", "m", str(tmp_path / "none*.json")])


def test_condition_name_maps_the_flags_to_the_conditions():
    from policies.evaluation import condition_name
    assert condition_name(False, False) == "nominal"
    assert condition_name(True, False) == "randomized"
    assert condition_name(True, True) == "randomized_push"
    assert condition_name(True, True, (150, 250)) == "randomized_hard_push"
    assert condition_name(True, True, (200, 260)) is None
    assert condition_name(False, True) is None


def test_hard_push_condition_pushes_with_its_own_force_range(monkeypatch):
    """CONDITIONS["randomized_hard_push"]: domain randomisation and pushes of 150-250 N, above
    the default range."""
    import envs.hrp2_walk
    from envs.robustness import PushSettings
    from policies.evaluation import CONDITIONS, evaluate
    original, seen = envs.hrp2_walk.HRP2WalkEnv, []

    class Recording(original):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen.append((self.push_settings.force, self.domain_randomization is not None))

    monkeypatch.setattr(envs.hrp2_walk, "HRP2WalkEnv", Recording)
    out = evaluate("stand_still", [default_reference_path()], episodes=1,
                   condition="randomized_hard_push")
    assert seen == [((150.0, 250.0), True)]
    assert PushSettings().for_robot("hrp2_legs").force[1] <= 150.0  # (HRP-2's default range)
    assert out["condition"] == "randomized_hard_push" and "randomized_hard_push" in CONDITIONS
