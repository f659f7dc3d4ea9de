"""policies/suites.py: the shipped evaluation suites are valid walks, disjoint from every
sampled training walk by construction, and planned once into a cache keyed by what the plans
depend on; each robot has its own copy of every suite (the same gaits at its step width),
planned and cached for it."""

from __future__ import annotations

import math

import pytest

from demos.distribution import WalkDistribution
from envs import robot
from planner.gait import build_gait
from policies import suites
from policies.evaluation import FAMILIES, walk_family


def _half_grid(x: float, resolution: float = 1e-3) -> bool:
    """x is an odd multiple of resolution / 2 (never a rounded sampler value)."""
    k = x / (resolution / 2)
    return abs(k - round(k)) < 1e-6 and round(k) % 2 == 1


def test_every_suite_walk_is_off_the_samplers_grid_so_no_sample_equals_one():
    suite_gaits = [g for s in suites.SUITES.values() for g in s.walks.values()]
    assert all(_half_grid(g.step_length) for g in suite_gaits)
    from policies.walks import WHOLE_DISTRIBUTION
    for distribution in (WalkDistribution(), WHOLE_DISTRIBUTION):
        for seed in range(3):
            for i in range(300):
                g = distribution.sample(seed, i)
                assert not _half_grid(g.step_length)
                assert g not in suite_gaits


def _inside(distribution: WalkDistribution, gait) -> bool:
    return all(low <= getattr(gait, name) <= high
               for name, (low, high) in distribution.ranges().items())


def test_in_distribution_suites_lie_inside_the_training_distribution_and_ood_outside():
    """The shipped policy's distribution covers the straight, turning and sideways suites
    (every gait parameter within its range); each out-of-distribution walk leaves it."""
    from policies.walks import WHOLE_DISTRIBUTION
    for name in ("straight", "turning", "sideways"):
        for walk, gait in suites.SUITES[name].walks.items():
            assert _inside(WHOLE_DISTRIBUTION, gait), walk
    for walk, gait in suites.SUITES["out_of_distribution"].walks.items():
        assert not _inside(WHOLE_DISTRIBUTION, gait), walk


def test_suites_are_named_by_family_and_their_walks_are_of_that_family():
    assert set(suites.SUITES) == set(FAMILIES)
    for name in ("straight", "turning", "sideways"):
        for gait in suites.SUITES[name].walks.values():
            fake = type("R", (), {"meta": {"gait": {"turn": gait.turn, "lateral": gait.lateral}}})
            assert walk_family(fake) == name


def test_every_suite_walk_is_a_valid_gait_for_the_robot():
    for s in suites.SUITES.values():
        for name, gait in s.walks.items():
            build_gait(gait, sole_half_size=robot.SOLE_HALF_SIZE)  # raises if the soles meet


def test_each_robot_walks_the_same_gaits_at_its_step_width_all_valid_for_it():
    """Talos (step width 0.20 m, as HRP-2) walks the suites as written; G1 (0.24 m) every walk
    4 cm wider, the sharp turn's extra 2 cm kept; nothing else changes; each robot's gait
    validator (its legs' reach, its soles) accepts every walk of its suites."""
    import dataclasses

    from demos.walk import check_gait
    from envs.robots import ROBOTS
    for s in suites.SUITES.values():
        assert suites.suite_walks(s) == s.walks == suites.suite_walks(s, "talos_legs")
        g1 = suites.suite_walks(s, "g1_legs")
        assert g1.keys() == s.walks.keys()
        for name, gait in s.walks.items():
            assert g1[name].step_width == pytest.approx(gait.step_width + 0.04, abs=1e-12)
            assert dataclasses.replace(g1[name], step_width=gait.step_width) == gait
        for name in ROBOTS:
            for gait in suites.suite_walks(s, name).values():
                check_gait(gait, name)  # raises InvalidGait if refused
    assert suites.suite_walks(suites.SUITES["out_of_distribution"], "g1_legs")[
        "ood_sharp_turn_120"].step_width == pytest.approx(0.26)


def test_suite_keys_and_folders_are_per_robot_and_follow_its_identity(monkeypatch, tmp_path):
    from envs.robots import ROBOTS, Robot
    s = suites.SUITES["straight"]
    keys = {name: suites.suite_key(s, name) for name in ROBOTS}
    assert len(set(keys.values())) == len(ROBOTS)  # Talos too: the same gaits, another robot
    assert keys["hrp2_legs"] == suites.suite_key(s)
    folders = {name: suites.suite_folder("straight", tmp_path, name) for name in ROBOTS}
    assert folders["talos_legs"] == (tmp_path / "suites" / "talos_legs"
                                     / f"straight-{keys['talos_legs']}")
    assert folders["hrp2_legs"] == suites.suite_folder("straight", tmp_path)
    identity = Robot.identity
    monkeypatch.setattr(Robot, "identity", lambda self: {**identity(self),
                                                         "model_fingerprint": "0" * 64})
    assert suites.suite_key(s) != keys["hrp2_legs"]  # a changed model plans the suites anew


def test_suite_key_changes_with_the_walks_and_unknown_suites_are_refused(monkeypatch):
    s = suites.SUITES["straight"]
    key = suites.suite_key(s)
    assert len(key) == 16 and key == suites.suite_key(s)
    other = suites.Suite(s.name, s.description, dict(list(s.walks.items())[:2]))
    assert suites.suite_key(other) != key
    with pytest.raises(ValueError, match="unknown suite 'stairs'"):
        suites.suite("stairs")


def test_suite_references_are_planned_once_and_cached(tmp_path, monkeypatch):
    from planner.gait import GaitParameters
    tiny = suites.Suite("straight", "one short walk",
                        {"one_step": GaitParameters(n_steps=1, step_length=0.2005)})
    monkeypatch.setitem(suites.SUITES, "straight", tiny)
    monkeypatch.setenv("HRP2WALK_CACHE", str(tmp_path))
    paths = suites.suite_references("straight")
    assert len(paths) == 1 and paths[0].parent == suites.suite_folder("straight")
    assert paths[0].is_relative_to(tmp_path)
    mtime = paths[0].stat().st_mtime_ns
    assert suites.suite_references("straight") == paths
    assert paths[0].stat().st_mtime_ns == mtime  # not planned again
    from planner.reference import WalkingReference
    ref = WalkingReference.load(paths[0])
    assert math.isclose(ref.meta["gait"]["step_length"], 0.2005)
    # Talos's copy: its own folder, planned for Talos (the env of HRP-2 refuses it)
    from envs.robots import TALOS_LEGS
    talos = suites.suite_references("straight", robot="talos_legs")
    assert talos[0].parent == suites.suite_folder("straight", robot="talos_legs") != paths[0].parent
    WalkingReference.load(talos[0], **TALOS_LEGS.identity())
    assert WalkingReference.load(talos[0]).meta["robot"]["name"] == "talos_legs"
    from planner.errors import ReferenceFileError
    with pytest.raises(ReferenceFileError, match="another robot"):
        WalkingReference.load(talos[0], **robot.robot_identity())
