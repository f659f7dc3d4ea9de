"""`WalkingReference`: exact round trip, clear errors on bad files, time queries on the manifold."""

import json
import zipfile

import numpy as np
import pinocchio as pin
import pytest

from envs import robot
from planner.errors import ReferenceFileError
from planner.gait import build_gait
from planner.reference import WalkingReference


def make_reference(seed: int = 0) -> WalkingReference:
    """A reference with random contents of the right shapes (no physics: an I/O fixture)."""
    rng = np.random.default_rng(seed)
    model = robot.load_pinocchio_model()
    gait = build_gait()
    n = gait.n_knots
    q = np.array([pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
                  for _ in range(n + 1)])
    return WalkingReference(
        t=gait.t.copy(), q=q, v=rng.normal(size=(n + 1, model.nv)), tau=rng.normal(size=(n, 12)),
        contacts=gait.contacts.copy(), wrenches=rng.normal(size=(n, 2, 6)),
        com=rng.normal(size=(n + 1, 3)), momentum=rng.normal(size=(n + 1, 6)),
        centroidal_com=rng.normal(size=(n + 1, 3)), centroidal_momentum=rng.normal(size=(n + 1, 6)),
        centroidal_wrenches=rng.normal(size=(n, 2, 6)), footsteps=gait.footsteps.copy(),
        sole_positions=gait.sole_positions.copy(),
        meta={"robot": {"file": robot.ROBOT_XML.name, "sha256": robot.robot_sha256()},
              "iterations": [{"primal": 1.0, "dual": 0.5}]},
    )


def test_round_trip_is_exact(tmp_path):
    reference = make_reference()
    path = reference.save(tmp_path / "walk.npz")
    loaded = WalkingReference.load(path, robot_sha256=robot.robot_sha256())
    assert loaded.equals(reference)
    assert loaded.contacts.dtype == bool
    # readable without the code
    with np.load(path) as data:
        assert json.loads(str(data["meta"]))["robot"]["sha256"] == robot.robot_sha256()
        assert data["q"].shape == reference.q.shape


def test_missing_file(tmp_path):
    with pytest.raises(ReferenceFileError, match="does not exist"):
        WalkingReference.load(tmp_path / "nothing.npz")


def test_truncated_file(tmp_path):
    path = make_reference().save(tmp_path / "walk.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ReferenceFileError, match="truncated or corrupt"):
        WalkingReference.load(path)


def test_missing_key(tmp_path):
    path = make_reference().save(tmp_path / "walk.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "tau"}
    np.savez(path, **arrays)
    with pytest.raises(ReferenceFileError, match="tau"):
        WalkingReference.load(path)


def test_other_robot_is_refused(tmp_path):
    reference = make_reference()
    reference.meta["robot"]["sha256"] = "0" * 64
    path = reference.save(tmp_path / "walk.npz")
    with pytest.raises(ReferenceFileError, match="another robot|SHA-256"):
        WalkingReference.load(path, robot_sha256=robot.robot_sha256())


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    reference = make_reference()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(OSError):
        reference.save(tmp_path / "walk.npz")
    assert list(tmp_path.iterdir()) == []


def test_at_matches_knots_and_interpolates_on_the_manifold():
    reference = make_reference()
    model = robot.load_pinocchio_model()
    for k in (0, 5, reference.n_knots):
        sample = reference.at(reference.t[k])
        np.testing.assert_allclose(sample.q, reference.q[k], atol=1e-12)
        np.testing.assert_allclose(sample.v, reference.v[k], atol=1e-12)
    k = 7
    mid = reference.at(0.5 * (reference.t[k] + reference.t[k + 1]))
    assert np.linalg.norm(mid.q[3:7]) == pytest.approx(1.0)
    # equidistant from both knots in the configuration manifold
    d0 = np.linalg.norm(pin.difference(model, reference.q[k], mid.q)[3:6])
    d1 = np.linalg.norm(pin.difference(model, mid.q, reference.q[k + 1])[3:6])
    assert d0 == pytest.approx(d1, rel=1e-6)
    np.testing.assert_array_equal(mid.tau, reference.tau[k])
    np.testing.assert_array_equal(mid.contacts, reference.contacts[k])
    # clamped outside [0, T]
    np.testing.assert_allclose(reference.at(-1.0).q, reference.q[0])
    np.testing.assert_allclose(reference.at(1e3).q, reference.q[-1])


def test_wrong_shapes_are_refused():
    reference = make_reference()
    with pytest.raises(ReferenceFileError, match="wrenches"):
        WalkingReference(**{**{f: getattr(reference, f) for f in reference.__dataclass_fields__},
                            "wrenches": np.zeros((3, 2, 6))})


def test_a_reference_that_records_no_robot_says_how_to_fix_it(tmp_path):
    """A walk whose meta names no robot (neither fingerprint nor file) cannot be checked: loading
    it for the env's robot names that cause and the fix, not an opaque None SHA-256."""
    reference = make_reference()
    reference.meta["robot"] = {}
    path = reference.save(tmp_path / "walk.npz")
    with pytest.raises(ReferenceFileError, match="records no robot.*scripts/plan.py.*planner_arguments"):
        WalkingReference.load(path, **robot.robot_identity())
    assert WalkingReference.load(path).robot_sha256 is None  # still readable without a robot check


def test_a_plan_knows_its_robot_from_the_model_alone(tmp_path):
    """plan_walk given only the Pinocchio model (no robot_meta) records the model's
    fingerprint; the env accepts the walk for its own robot and refuses it, naming the cause,
    once the fingerprint is another model's (1 g more on one body)."""
    import gymnasium as gym

    import envs  # noqa: F401 (registers HRP2Walk-v0)
    from planner.admm import ADMMSettings, PlannerSettings, plan_walk
    from planner.gait import GaitParameters
    from planner.model_identity import model_fingerprint
    arguments = robot.planner_arguments()
    del arguments["robot_meta"]
    result = plan_walk(**arguments, gait=GaitParameters(n_steps=1, step_length=0.2),
                       settings=PlannerSettings(admm=ADMMSettings(max_iterations=2)))
    assert result.reference.meta["robot"] == {"model_fingerprint": model_fingerprint(arguments["model"])}
    path = result.reference.save(tmp_path / "walk.npz")
    env = gym.make("HRP2Walk-v0", reference=str(path))
    env.close()
    heavier = robot.load_pinocchio_model()
    heavier.inertias[2].mass += 1e-3
    result.reference.meta["robot"] = {"model_fingerprint": model_fingerprint(heavier)}
    other = result.reference.save(tmp_path / "other.npz")
    with pytest.raises(ReferenceFileError, match="another robot model"):
        gym.make("HRP2Walk-v0", reference=str(other))
    with pytest.raises(ReferenceFileError, match="another robot model"):
        gym.make("HRP2Walk-v0", reference=result.reference)


def test_model_fingerprint_changes_with_the_physics_and_not_with_the_name():
    """The same file loaded twice has one fingerprint; a mass off by 1e-12 kg, a joint limit, a
    body's CoM or a frame's placement each make another; the model's name does not."""
    from planner.model_identity import model_fingerprint
    reference = model_fingerprint(robot.load_pinocchio_model())
    assert model_fingerprint(robot.load_pinocchio_model()) == reference
    renamed = robot.load_pinocchio_model()
    renamed.name = "another name"
    assert model_fingerprint(renamed) == reference
    edits = {
        "mass": lambda m: setattr(m.inertias[3], "mass", m.inertias[3].mass + 1e-12),
        "limit": lambda m: m.upperPositionLimit.__setitem__(10, m.upperPositionLimit[10] + 1e-6),
        "com": lambda m: setattr(m.inertias[4], "lever", m.inertias[4].lever + np.array([0, 0, 1e-9])),
        "frame": lambda m: setattr(m.frames[m.getFrameId(robot.SOLE_FRAMES[0])], "placement",
                                   m.frames[m.getFrameId(robot.SOLE_FRAMES[0])].placement
                                   * __import__("pinocchio").SE3(np.eye(3), np.array([1e-6, 0, 0]))),
    }
    for name, edit in edits.items():
        model = robot.load_pinocchio_model()
        edit(model)
        assert model_fingerprint(model) != reference, name


def test_the_readme_planning_snippet_gives_a_walk_the_env_loads(tmp_path):
    """The README's Python planning example, then gym.make on its file (a one-step walk)."""
    import gymnasium as gym

    import envs  # noqa: F401 (registers HRP2Walk-v0)
    from planner.admm import ADMMSettings, PlannerSettings, plan_walk
    from planner.gait import GaitParameters
    result = plan_walk(**robot.planner_arguments(), gait=GaitParameters(n_steps=1, step_length=0.2),
                       settings=PlannerSettings(admm=ADMMSettings(max_iterations=2)))
    path = result.reference.save(tmp_path / "walk.npz")
    env = gym.make("HRP2Walk-v0", reference=str(path))
    try:
        env.reset(seed=0)
        assert env.unwrapped.reference.n_knots == result.reference.n_knots
    finally:
        env.close()
