"""Smoke tests of ``envs/rollout.py`` and the scripts ``plan.py``, ``demo.py``, ``audit.py``,
``rollout.py`` and ``robots_figure.py``:
each runs on a short walk at a low resolution, and its outputs are checked for content (files
present, frame counts equal to the episode's length, JSON fields with plausible physical
values), not only for existence.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from envs.default_reference import default_reference_path, standing_reference
from envs.hrp2_walk import HRP2WalkEnv

REPO = Path(__file__).resolve().parents[1]
ROBOT_WALK_S = 0.3
"""[s] the demo test's stand in for each robot's default walk (filming G1's meshes in software
takes ~0.15 s a frame even at 64 × 48)."""
SMALL = {"width": 64, "height": 48}


def _scripts():
    if str(REPO / "scripts") not in sys.path:
        sys.path.insert(0, str(REPO / "scripts"))


def _video_frames(path: Path) -> tuple[int, tuple]:
    import imageio.v2 as imageio
    reader = imageio.get_reader(str(path))
    try:
        frames = [frame for frame in reader]
    finally:
        reader.close()
    return len(frames), frames[0].shape


def _png(path: Path) -> bool:
    return Path(path).is_file() and Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def standing_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("stand") / "stand.npz"
    standing_reference(0.3).save(path)
    return path


def test_rollout_records_films_and_plots_an_episode(tmp_path):
    from envs.rollout import expert_policy, plot_trajectory, rollout, write_video
    reference = standing_reference(0.3)
    env = HRP2WalkEnv(reference=reference, render_mode="rgb_array", **SMALL)
    traj = rollout(env, expert_policy(env), seed=0, render=True)
    n = round(reference.duration / env.dt)
    assert len(traj.time) == len(traj.rewards) == n and traj.truncated and not traj.terminated
    np.testing.assert_allclose(traj.time, env.dt * np.arange(1, n + 1), atol=1e-9)
    assert len(traj.frames) == n + 1 and traj.frames[0].shape == (48, 64, 3)
    assert traj.frames[0].std() > 0  # a picture, not a blank
    # the summary against the arrays: standing still, the CoM stays within a few mm
    s = traj.summary()
    assert s["steps"] == n and s["duration_s"] == pytest.approx(reference.duration)
    com_rms = math.sqrt(np.mean(np.sum((traj.com - traj.com_ref) ** 2, axis=1)))
    assert s["com_rms_m"] == pytest.approx(com_rms) and com_rms < 0.005
    assert s["final_base_error_m"] == pytest.approx(np.linalg.norm(traj.base[-1] - traj.base_ref[-1]))
    assert 0.5 * n < s["return"] <= n
    np.testing.assert_allclose(traj.com_ref, np.tile(reference.com[0], (n, 1)), atol=1e-9)
    video = write_video(traj.frames, tmp_path / "v" / "stand.mp4", fps=env.metadata["render_fps"])
    count, shape = _video_frames(video)
    assert count == n + 1 and shape == (48, 64, 3)
    assert _png(plot_trajectory(traj, tmp_path / "track.png", title="standing"))
    # max_steps cuts the episode short
    short = rollout(HRP2WalkEnv(reference=reference), lambda obs: np.zeros(12), seed=0, max_steps=3)
    assert len(short.time) <= 3


def test_push_recovery_bisection_brackets_the_largest_survived_push():
    from envs.rollout import max_survived_push, survives_push
    env = HRP2WalkEnv(reference=standing_reference(0.6))
    assert survives_push(env, (20.0, 0.0, 0.0), start_time=0.1, duration=0.1)
    assert not survives_push(env, (3000.0, 0.0, 0.0), start_time=0.1, duration=0.1)
    force = max_survived_push(env, (1.0, 0.0, 0.0), start_time=0.1, duration=0.1, high=3000.0,
                              resolution=200.0)
    assert 20.0 <= force < 3000.0
    assert survives_push(env, (force, 0.0, 0.0), start_time=0.1, duration=0.1)
    assert not survives_push(env, (force + 200.0, 0.0, 0.0), start_time=0.1, duration=0.1)


def test_rollout_script_writes_video_plot_and_summary(standing_file, tmp_path, capsys):
    _scripts()
    import rollout as rollout_script
    out = tmp_path / "out"
    summary = rollout_script.main(["--reference", str(standing_file), "--out", str(out),
                                   "--width", "64", "--height", "48"])
    printed = capsys.readouterr().out
    report, _, written = printed.rpartition("}\n")
    assert json.loads(report + "}") == summary
    # then what it wrote, one line a file
    assert written.splitlines() == [f"wrote {out / 'expert_tracking.png'}", f"wrote {out / 'expert.mp4'}"]
    n = round(0.3 / 0.02)
    assert summary["steps"] == n and summary["truncated"] and not summary["terminated"]
    assert summary["duration_s"] == pytest.approx(0.3)
    assert 0.0 <= summary["com_rms_m"] < 0.005 and summary["final_base_error_m"] < 0.01
    assert Path(summary["video"]) == out / "expert.mp4"
    count, shape = _video_frames(out / "expert.mp4")
    assert count == n + 1 and shape == (48, 64, 3)
    assert _png(summary["plot"]) and Path(summary["plot"]) == out / "expert_tracking.png"
    # without video: no MP4
    summary = rollout_script.main(["--reference", str(standing_file), "--out",
                                   str(tmp_path / "nv"), "--no-video"])
    capsys.readouterr()
    assert "video" not in summary and not (tmp_path / "nv" / "expert.mp4").exists()


def test_plan_script_quiet_compare_runs_every_method_and_prints_only_what_it_wrote(
        tmp_path, monkeypatch, capsys):
    """A one-step walk, two ADMM iterations: ``--compare`` plans it with each of
    ``planner.admm.METHODS`` once (its help names them), ``--quiet`` leaves only the lines of
    the files written and the audit, and every file it names is there."""
    _scripts()
    import plan as plan_script
    from planner.admm import METHODS, ConsensusPlanner
    from planner.reference import WalkingReference
    planned = []
    original = ConsensusPlanner.plan

    def recording(self, method, *args, **kwargs):
        planned.append(method)
        return original(self, method, *args, **kwargs)

    monkeypatch.setattr(ConsensusPlanner, "plan", recording)
    out, plots = tmp_path / "walk.npz", tmp_path / "figures"
    assert plan_script.main(["--steps", "1", "--step-length", "0.2", "--max-admm-iterations", "2",
                             "--out", str(out), "--plots", str(plots), "--compare", "--quiet"]) == 0
    assert planned == list(METHODS)
    lines = capsys.readouterr().out.splitlines()
    figures = [plots / name for name in ("fig2_residual.png", "fig3_com_xy.png",
                                         "fig4_residue_time.png", "methods_comparison.png")]
    assert lines[0].startswith(f"wrote {out} (") and lines[1].startswith("audit (Pinocchio")
    assert lines[2:] == [f"wrote {figure}" for figure in figures]
    assert all(_png(figure) for figure in figures)
    assert WalkingReference.load(out).meta["method"] == "admm"
    help_text = plan_script.build_parser().format_help()
    compare_help = help_text.split("\n  --compare", 1)[1].split("\n  --", 1)[0]
    assert all(method in compare_help for method in METHODS)


def test_audit_script_reports_the_shipped_walk_and_refuses_a_broken_file(tmp_path, capsys):
    _scripts()
    import audit as audit_script
    from planner.audit import WalkAudit
    path = default_reference_path()
    out = tmp_path / "audit.json"
    assert audit_script.main([str(path), "--json", str(out)]) == 0
    *lines, wrote = capsys.readouterr().out.strip().splitlines()
    assert wrote == f"wrote {out}"
    line = json.loads(lines[-1])
    report = json.loads(out.read_text())[str(path)]
    assert line == {"reference": str(path), **report}
    assert report.pop("robot") == "hrp2_legs"  # the robot whose model the walk records
    assert set(report) == {f for f in WalkAudit.__dataclass_fields__}
    # plausible values of a planned walk (units as planner/audit.py documents them)
    assert 0.05 < report["min_knee_flexion"] < 2.0  # [rad] bent, not folded
    assert 0.0 <= report["com_height_peak_to_peak"] < 0.05  # [m]
    assert 0.0 <= report["stance_sole_drift"] < 0.01  # [m]
    assert 0.0 < report["touchdown_speed"] < 1.0  # [m/s]
    assert 0.0 <= report["final_rest"] < 0.05
    assert 0.0 <= report["cone_violation"] < 1.0  # [N]
    assert report["stored_com_error"] < 1e-6 and report["stored_momentum_error"] < 1e-4
    broken = tmp_path / "broken.npz"
    broken.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(SystemExit) as exit_info:
        audit_script.main([str(broken)])
    assert exit_info.value.code == 2
    assert f"error: argument REFERENCE: walking reference {broken}" in capsys.readouterr().err


@pytest.mark.slow
def test_demo_script_plans_walks_films_and_summarises(tmp_path, monkeypatch, capsys):
    """``make demo`` on a one-step walk (for the default walk and the evaluation walk alike) at
    64 × 48 pixels: the reference, the figures, both videos (one frame per step plus the first)
    and a summary whose values match the rollout; then one walk per robot, each robot's default
    walk (here a stand of ROBOT_WALK_S: ``tests/test_robots_env.py`` walks the default walks),
    walked to its end and filmed. Slow: it plans with ADMM and both baselines (~70 s on a
    loaded 2-core machine)."""
    _scripts()
    import demo as demo_script
    import envs.default_reference
    import policies.walks
    from envs.robots import ROBOTS
    from planner.gait import GaitParameters
    from planner.reference import WalkingReference
    short = GaitParameters(n_steps=1, step_length=0.2)
    monkeypatch.setattr(demo_script, "GaitParameters", lambda: short)
    monkeypatch.setattr(policies.walks, "sample_gaits", lambda n, seed, distribution=None: [short] * n)
    asked = []

    def robot_walk(robot):
        asked.append(robot.name)
        return standing_reference(ROBOT_WALK_S, robot=robot)

    monkeypatch.setattr(envs.default_reference, "load_default_reference", robot_walk)
    out = tmp_path / "demo"
    code = demo_script.main(["--out", str(out), "--width", "64", "--height", "48"])
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and not summary["terminated"] and summary["truncated"]
    walk = WalkingReference.load(out / "walk.npz")
    n = round(walk.duration / 0.02)
    assert summary["steps"] == n and summary["duration_s"] == pytest.approx(walk.duration)
    assert summary["com_rms_m"] < 0.02 and summary["final_base_error_m"] < 0.05
    assert summary["planning_wall_s"] > 0 and 0 <= summary["final_primal_residual"] < 1.0
    count, shape = _video_frames(out / "expert.mp4")
    assert count == n + 1 and shape == (48, 64, 3)
    policy = summary["policy"]
    count, _ = _video_frames(out / "policy.mp4")
    assert count == policy["steps"] + 1
    assert WalkingReference.load(out / "eval_walk.npz").duration == pytest.approx(walk.duration)
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert {"expert_tracking.png", "policy_tracking.png"} <= set(pngs) and len(pngs) >= 5
    assert all(_png(out / p) for p in pngs)
    # then one walk per robot: the expert on its default walk (here a short stand), filmed
    assert asked == list(ROBOTS) and list(summary["robots"]) == list(ROBOTS)
    for name, robot in ROBOTS.items():
        walked = summary["robots"][name]
        n = round(ROBOT_WALK_S / 0.02)
        assert not walked["terminated"] and walked["truncated"] and walked["steps"] == n, name
        assert walked["com_rms_m"] < 0.02, name
        assert Path(walked["video"]) == out / "robots" / f"{name}.mp4"
        count, shape = _video_frames(out / "robots" / f"{name}.mp4")
        # the reset's frame, then one every ROBOT_VIDEO_STRIDE steps
        assert count == n // demo_script.ROBOT_VIDEO_STRIDE + 1 and shape == (48, 64, 3), name


def test_robots_figure_shows_each_robot_on_the_same_walk(tmp_path, capsys):
    """``robots_figure.py`` on a one-step walk (two ADMM iterations) at 160 × 120 pixels a frame:
    one PNG, the frames side by side (three frames wide, a title band above them), each frame
    a picture and each title written; a line per robot, then the file it wrote."""
    _scripts()
    import robots_figure
    from PIL import Image
    from envs.robots import ROBOTS
    out = tmp_path / "figures" / "robots.png"
    assert robots_figure.main(["--out", str(out), "--width", "160", "--height", "120",
                               "--steps", "1", "--max-admm-iterations", "2"]) == 0
    *lines, wrote = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == list(ROBOTS)
    assert all("walked to the end" in line for line in lines), lines
    assert wrote.startswith(f"wrote {out} (") and _png(out)
    assert [p.name for p in out.parent.iterdir()] == ["robots.png"]  # no temporary file left
    image = np.asarray(Image.open(out).convert("RGB")).astype(float)
    assert image.shape[1] == 3 * 160 and 120 < image.shape[0] <= 2 * 120
    band = image.shape[0] - 120
    for i in range(3):
        frame = image[band:, 160 * i:160 * (i + 1)]
        title = image[:band, 160 * i:160 * (i + 1)]
        assert frame.std() > 10, f"panel {i} is blank"
        assert title.min() < 128 < title.max(), f"panel {i} has no title"
    panels = [image[band:, 160 * i:160 * (i + 1)] for i in range(3)]
    assert all(np.abs(panels[i] - panels[j]).mean() > 1 for i in range(3) for j in range(i))


def test_robots_report_plans_audits_and_walks_each_robot(tmp_path, capsys):
    """``robots_report.py`` on Talos's default walk, 2 episodes a condition: the JSON holds a
    converged plan whose audited figures (Pinocchio, from the saved trajectory) meet the
    physics bounds and the consensus goals, the expert's counts add up to the episodes run,
    and the table has the one row, with those figures."""
    _scripts()
    import robots_report
    out = tmp_path / "report"
    assert robots_report.main(["--robot", "talos_legs", "--walk", "default", "--episodes", "2",
                               "--workers", "1", "--out", str(out)]) == 0
    figures = json.loads((out / "robots.json").read_text())
    assert list(figures) == ["talos_legs"] and list(figures["talos_legs"]) == ["default"]
    walk = figures["talos_legs"]["default"]
    assert walk["stop_reason"].startswith("converged")
    assert walk["fddp_first_solve"] <= walk["fddp_total"] and walk["admm_iterations"] >= 2
    assert walk["min_knee_flexion_rad"] >= 0.3 and walk["com_height_peak_to_peak_m"] < 0.03
    assert walk["stance_sole_drift_m"] < 5e-4 and walk["touchdown_speed_m_s"] < 0.15
    assert walk["com_gap_m"] < 1e-4 and walk["angular_momentum_gap_of_peak"] < 5e-3
    assert 0 < walk["wrench_gap_n"] < 0.1
    assert walk["joint_range_margin_rad"] > 0 and walk["torque_limit_margin_nm"] > 0
    for condition in robots_report.CONDITIONS:
        counts = walk["expert"][condition]
        assert counts["episodes"] == 2 and 0 <= counts["walked"] <= 2
    assert walk["expert"]["reset_noise"]["walked"] == 2  # 20/20 in tests/test_robots_env.py
    rows = [line for line in (out / "robots.md").read_text().splitlines()
            if line.startswith("| talos_legs")]
    assert len(rows) == 1 and f"| {walk['admm_iterations']} |" in rows[0]
    assert capsys.readouterr().out.rstrip().endswith(f"{out / 'robots.md'}")


@pytest.mark.slow
def test_bench_mpc_times_both_mpcs_and_draws_the_duals_figure(tmp_path, capsys):
    """The MPC benchmark's closed loops: every cycle timed beside the whole-body-only MPC, the
    consensus with zeroed duals worse than with shifted ones, the push visible in its loop."""
    _scripts()
    import bench_mpc
    out, figure = tmp_path / "mpc.json", tmp_path / "mpc.png"
    report = bench_mpc.main(["--out", str(out), "--figure", str(figure)])
    assert json.loads(out.read_text())["windows"] == report["windows"] and _png(figure)
    shifted, zeroed = report["nominal, shifted duals"], report["nominal, zeroed duals"]
    pushed = report["pushed, shifted duals"]
    assert len(shifted["cycles"]["peer_cpu_ms"]) == shifted["summary"]["cycles"] == report["windows"]
    assert shifted["summary"]["com_gap_median_m"] < zeroed["summary"]["com_gap_median_m"]
    assert pushed["summary"]["com_gap_max_m"] > shifted["summary"]["com_gap_max_m"]
    assert "wrote" in capsys.readouterr().out
