"""Exceptions raised by the planner."""

from __future__ import annotations


class PlanningError(RuntimeError):
    """A subproblem failed: says which one, at which ADMM iteration, with the history so far."""

    def __init__(self, message: str, subproblem: str | None = None, iteration: int | None = None,
                 history: list | None = None):
        super().__init__(message)
        self.subproblem = subproblem
        self.iteration = iteration
        self.history = list(history or [])


class ReferenceFileError(ValueError):
    """A walking-reference file is missing, truncated, lacks a key or was made for another robot."""
