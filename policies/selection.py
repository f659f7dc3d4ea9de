"""Choosing the policy to ship among training seeds, on validation walks only.

A training run is repeated over several seeds; the one shipped is the one that does best on
*validation* walks (walks of the training distribution held out from training), never on the
evaluation walks or the shipped suites, which then measure it without bias.

**Score** (:func:`validation_score`, higher is better, compared as a tuple): success rate
under each condition in the order given (the first, e.g. ``randomized_push``, decides;
the others break ties), then survival (completion) under the first, then the negated CoM
RMS under the first [m]. Ties beyond that keep the first candidate listed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence


def validation_score(results: Mapping[str, Mapping], conditions: Sequence[str]) -> tuple:
    """The score of one candidate from its ``{condition: evaluate(...) result}``."""
    if not conditions:
        raise ValueError("no conditions to score on")
    missing = [c for c in conditions if c not in results]
    if missing:
        raise ValueError(f"results lack the conditions {missing}")
    first = results[conditions[0]]["summary"]
    return (*(float(results[c]["summary"]["success_rate"]) for c in conditions),
            float(first["completion_rate"]), -float(first["com_rms_m"]))


def select_best(candidates: Sequence[str | Path], references: Sequence[str | Path],
                conditions: Sequence[str] = ("randomized_push", "nominal"), episodes: int = 2,
                seed: int = 500, progress: bool = False) -> dict:
    """Evaluate every candidate policy (PPO zips) on ``references`` under each condition and
    return ``{"best": path, "conditions", "episodes", "seed", "candidates": [{"policy",
    "score", "summaries": {condition: summary}}]}`` (candidates in the order given).

    Every candidate sees the same walks and reset seeds (``seed`` onwards)."""
    from policies.evaluation import evaluate
    if not candidates:
        raise ValueError("no candidate policies to select from")
    if not references:
        raise ValueError("no validation walks to select on")
    rows = []
    for path in candidates:
        results = {c: evaluate(str(path), list(references), episodes=episodes, seed=seed,
                               condition=c, progress=progress) for c in conditions}
        rows.append({"policy": str(path), "score": list(validation_score(results, conditions)),
                     "summaries": {c: results[c]["summary"] for c in conditions}})
    best = max(range(len(rows)), key=lambda i: (tuple(rows[i]["score"]), -i))
    return {"best": rows[best]["policy"], "conditions": list(conditions), "episodes": episodes,
            "seed": seed, "references": [str(r) for r in references], "candidates": rows}


__all__ = ["select_best", "validation_score"]
