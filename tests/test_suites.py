"""policies/suites.py: the shipped evaluation suites are valid walks, disjoint from every
sampled training walk by construction, and planned once into a cache keyed by what the plans
depend on (issue 16)."""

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
