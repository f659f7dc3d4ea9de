"""Choosing the shipped seed on validation walks (policies.selection)."""

from __future__ import annotations

import pytest

from policies.selection import select_best, validation_score


def _result(success, completion=1.0, com_rms=0.01):
    return {"summary": {"success_rate": success, "completion_rate": completion,
                        "com_rms_m": com_rms}}


def test_validation_score_orders_by_the_first_condition_then_ties():
    conditions = ("randomized_push", "nominal")
    a = {"randomized_push": _result(0.9), "nominal": _result(0.5)}
    b = {"randomized_push": _result(0.8), "nominal": _result(1.0)}
    assert validation_score(a, conditions) > validation_score(b, conditions)
    # equal first-condition success: the second condition decides
    c = {"randomized_push": _result(0.9), "nominal": _result(0.75)}
    assert validation_score(c, conditions) > validation_score(a, conditions)
    # equal successes: survival, then the smaller CoM RMS
    d = {"randomized_push": _result(0.9, completion=0.95), "nominal": _result(0.75)}
    e = {"randomized_push": _result(0.9, com_rms=0.02), "nominal": _result(0.75)}
    assert validation_score(c, conditions) > validation_score(d, conditions)
    assert validation_score(c, conditions) > validation_score(e, conditions)
    assert validation_score(c, conditions) == (0.9, 0.75, 1.0, -0.01)


def test_validation_score_refuses_missing_conditions():
    with pytest.raises(ValueError, match="nominal"):
        validation_score({"randomized_push": _result(1.0)}, ("randomized_push", "nominal"))
    with pytest.raises(ValueError, match="no conditions"):
        validation_score({}, ())


def test_select_best_refuses_empty_inputs(tmp_path):
    with pytest.raises(ValueError, match="candidate"):
        select_best([], [tmp_path / "a.npz"])
    with pytest.raises(ValueError, match="validation walks"):
        select_best([tmp_path / "a.zip"], [])


def test_select_best_picks_the_better_policy_and_keeps_order_on_ties(monkeypatch, tmp_path):
    """With evaluation replaced by a table of known scores, the best candidate is chosen, and
    of two equal ones the first listed."""
    import policies.evaluation as evaluation
    table = {"p0": 0.5, "p1": 1.0, "p2": 1.0}
    calls = []

    def fake_evaluate(policy, references, episodes, seed, condition, progress=False):
        calls.append((policy, tuple(references), episodes, seed, condition))
        return _result(table[policy])

    monkeypatch.setattr(evaluation, "evaluate", fake_evaluate)
    out = select_best(["p0", "p1", "p2"], ["w0.npz", "w1.npz"], ("nominal",), episodes=3, seed=7)
    assert out["best"] == "p1"
    assert [row["score"][0] for row in out["candidates"]] == [0.5, 1.0, 1.0]
    # every candidate on the same walks and seeds
    assert {c[1:] for c in calls} == {(("w0.npz", "w1.npz"), 3, 7, "nominal")}


def test_select_best_gives_the_same_result_with_two_workers():
    """Real evaluations (the baselines as candidates, the default walk): two worker processes
    choose the same candidate with the same scores as one, and the expert beats standing."""
    from envs.default_reference import default_reference_path
    walks = [default_reference_path()]
    one = select_best(["stand_still", "expert"], walks, ("nominal",), episodes=1, seed=3)
    two = select_best(["stand_still", "expert"], walks, ("nominal",), episodes=1, seed=3,
                      workers=2)
    assert one["best"] == two["best"] == "expert"
    assert [c["score"] for c in one["candidates"]] == [c["score"] for c in two["candidates"]]
    with pytest.raises(ValueError, match="workers"):
        select_best(["expert"], walks, workers=0)
