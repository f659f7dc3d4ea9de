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


def _evaluate_candidate(path, references, conditions, episodes, seed, progress=False) -> dict:
    from policies.evaluation import evaluate
    results = {c: evaluate(str(path), list(references), episodes=episodes, seed=seed,
                           condition=c, progress=progress) for c in conditions}
    return {"policy": str(path), "score": list(validation_score(results, conditions)),
            "summaries": {c: results[c]["summary"] for c in conditions}}


def _evaluate_candidate_star(args) -> dict:
    import torch
    torch.set_num_threads(1)
    return _evaluate_candidate(*args)


def select_best(candidates: Sequence[str | Path], references: Sequence[str | Path],
                conditions: Sequence[str] = ("randomized_push", "nominal"), episodes: int = 2,
                seed: int = 500, progress: bool = False, workers: int = 1) -> dict:
    """Evaluate every candidate policy (PPO zips) on ``references`` under each condition and
    return ``{"best": path, "conditions", "episodes", "seed", "candidates": [{"policy",
    "score", "summaries": {condition: summary}}]}`` (candidates in the order given).

    Every candidate sees the same walks and reset seeds (``seed`` onwards), so the result does
    not depend on ``workers`` (candidates evaluated in that many processes)."""
    if not candidates:
        raise ValueError("no candidate policies to select from")
    if not references:
        raise ValueError("no validation walks to select on")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    jobs = [(str(p), [str(r) for r in references], tuple(conditions), episodes, seed)
            for p in candidates]
    if workers == 1:
        rows = [_evaluate_candidate(*job, progress=progress) for job in jobs]
    else:
        import multiprocessing
        with multiprocessing.get_context("forkserver").Pool(min(workers, len(jobs))) as pool:
            rows = pool.map(_evaluate_candidate_star, jobs, chunksize=1)
    best = max(range(len(rows)), key=lambda i: (tuple(rows[i]["score"]), -i))
    return {"best": rows[best]["policy"], "conditions": list(conditions), "episodes": episodes,
            "seed": seed, "references": [str(r) for r in references], "candidates": rows}


__all__ = ["select_best", "validation_score"]
