"""The consensus-MPC expert: the inverse-dynamics QP tracking a plan re-planned online.

Every ``MPCSettings.period`` of walk time (10 Hz by default: every 5 control steps of the
default env) the expert re-plans the next 1.5 s of the walk from the measured state with
:class:`planner.mpc.ConsensusMPC`, and :class:`envs.expert.InverseDynamicsController` (the same
bounded QP as the ``"id"`` expert) tracks the latest plan: the walk's reference with the
re-planned horizon written over its knots. Between re-plans, and before the first one of an
episode, it tracks what it tracked last (the walk's own reference at the start).

To re-plan, the MPC needs the walk's solver state (its final dual, the centroidal multipliers,
the whole-body pre-impact states), which a reference file does not hold: the expert plans the
walk again from the gait in ``reference.meta["gait"]`` with the robot's planner settings, and
refuses a reference whose re-plan is not the file (planned by another version or other
settings: re-plan the file). That costs a plan and the horizons' builds (~4 s and ~5 s for the
default walk) once per reference and process.

What the QP tracks of a re-plan (``tracks``): ``"plan"`` (default) all of it, the joint motion
(q, v, τ) and the centroidal quantities (CoM, momentum, wrenches); ``"centroidal"`` only the
re-planned CoM, momentum and wrenches, with the walk's own joint motion. On pushes the first
survives 0.72-0.96x as hard as the ID expert on the walk's fixed plan, the second 0.98-1.02x:
the joint motion of one FDDP iteration from a pushed state is what lowers it (its dynamics
defect is ~0.6 after a push, 0.14 on the plan); docs/env.md gives the figures.

Settings: :class:`planner.mpc.MPCSettings`, the planner's defaults unless given (a dict of its
fields or an instance), so without step adjustment: with it, under the hard pushes of the
shipped suites, the expert survives about as often (48 against 46 of 80 episodes) but ends
more walks away from their goal (success 15/80 against 35/80), as a push in a walk's last step
moves its final footstep.

Deterministic: the MPC re-plans at fixed walk times from the state, so the same seed gives the
same episode. ``time_limit`` bounds a re-plan's wall time: a late re-plan is discarded (the
expert keeps the last plan and says so, ``last_status == "late"``), which makes episodes
depend on the machine's load; None (default) keeps every re-plan.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from planner.mpc import MPCSettings
from planner.reference import WalkingReference

TRACKS = {"plan": ("q", "v", "tau", "wrenches", "com", "momentum"),
          "centroidal": ("wrenches", "com", "momentum")}
"""``tracks`` values: the reference arrays a re-plan writes over (module docstring)."""
MPC_STATUSES = ("tracking", "replanned", "late", "failed")
"""``last_status`` values: no re-plan this step, a new plan, a re-plan past ``time_limit``
(discarded), a re-plan whose subproblem failed (discarded)."""


@dataclass
class _Walk:
    """One reference's MPC and the overlay arrays the controller tracks."""

    mpc: object
    overlay: dict


class MPCExpert:
    """Re-plans with :class:`planner.mpc.ConsensusMPC` and hands the plan to ``controller``."""

    def __init__(self, controller, robot, settings=None, time_limit: float | None = None,
                 tracks: str = "plan"):
        if settings is None:
            settings = MPCSettings()
        elif isinstance(settings, dict):
            fields = [f.name for f in dataclasses.fields(MPCSettings)]
            unknown = set(settings) - set(fields)
            if unknown:
                raise ValueError(f"unknown mpc settings {sorted(unknown)}; planner.mpc.MPCSettings has {fields}")
            settings = MPCSettings(**settings)
        elif not isinstance(settings, MPCSettings):
            raise ValueError(f"mpc settings must be None, a dict or a planner.mpc.MPCSettings, got {settings!r}")
        if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
            raise ValueError(f"mpc_time_limit must be None or a positive number of seconds, got {time_limit!r}")
        if tracks not in TRACKS:
            raise ValueError(f"mpc_tracks must be one of {tuple(TRACKS)}, got {tracks!r}")
        self.controller, self.robot, self.settings, self.time_limit = controller, robot, settings, time_limit
        self.tracks = tracks
        self._walks: dict[int, tuple[WalkingReference, _Walk]] = {}
        self.reference: WalkingReference | None = None
        self.walk: _Walk | None = None
        self.last_status = "tracking"
        self.last_cycle = None
        self.counts = dict.fromkeys(MPC_STATUSES, 0)
        self._next_replan = 0.0

    # ------------------------------------------------------------------ walks
    def use(self, reference: WalkingReference) -> None:
        """Track ``reference`` from now on (its MPC planned and built on first use)."""
        cached = self._walks.get(id(reference))
        if cached is None or cached[0] is not reference:
            cached = (reference, self._build(reference))
            self._walks[id(reference)] = cached
        self.reference, self.walk = reference, cached[1]

    def _build(self, reference: WalkingReference) -> _Walk:
        from planner.admm import ConsensusPlanner
        from planner.gait import GaitParameters
        from planner.mpc import ConsensusMPC

        gait = reference.meta.get("gait")
        if not isinstance(gait, dict):
            raise ValueError("the MPC expert re-plans the walk from reference.meta['gait'], which this "
                             "reference does not have")
        planner = ConsensusPlanner(**self.robot.planner_arguments(), gait=GaitParameters(**gait),
                                   settings=self.robot.planner_settings())
        plan = planner.plan("admm")
        if plan.reference.q.shape != reference.q.shape or np.abs(plan.reference.q - reference.q).max() > 1e-6:
            raise ValueError("the MPC expert's re-plan of this walk is not the reference (planned with another "
                             "planner version or other settings): re-plan the reference with this version "
                             "(scripts/plan.py) to use expert='mpc'")
        mpc = ConsensusMPC(planner, plan, self.settings)
        mpc.prepare()
        overlay = {name: np.array(getattr(reference, name), dtype=float)
                   for name in ("q", "v", "tau", "wrenches", "com", "momentum")}
        return _Walk(mpc, overlay)

    # ------------------------------------------------------------------ episodes
    def reset(self, start_time: float) -> None:
        """A new episode from walk time ``start_time`` [s]: back to the walk's own reference
        and the MPC's offline tapes; the first re-plan at the first period multiple ≥ it."""
        walk, reference = self.walk, self.reference
        walk.mpc.reset()
        for name, array in walk.overlay.items():
            array[:] = getattr(reference, name)
        self.controller.set_reference(reference)
        period = self.settings.period
        self._next_replan = period * math.ceil(start_time / period - 1e-9)
        self.last_status, self.last_cycle = "tracking", None
        self.counts = dict.fromkeys(MPC_STATUSES, 0)

    def update(self, q: np.ndarray, v: np.ndarray, time_s: float) -> str:
        """Re-plan from the state (``q``, ``v``: pinocchio convention) if a re-plan is due at
        walk time ``time_s`` [s]; returns (and keeps in ``last_status``) what happened."""
        from planner.errors import PlanningError

        mpc = self.walk.mpc
        if time_s < self._next_replan - 1e-9 or time_s > self.reference.duration - 2 * mpc.dt:
            self.last_status = "tracking"
            return self.last_status
        period = self.settings.period
        self._next_replan = period * (math.floor(time_s / period + 1e-9) + 1)
        try:
            cycle = mpc.cycle(q, v, time_s)
        except PlanningError:
            self.last_status = "failed"
        else:
            if self.time_limit is not None and cycle.wall_time > self.time_limit:
                self.last_status = "late"
            else:
                self._apply(cycle)
                self.last_status = "replanned"
            self.last_cycle = cycle
        self.counts[self.last_status] += 1
        return self.last_status

    def _apply(self, cycle) -> None:
        """Write the tracked part of the horizon over the walk's knots and track the result."""
        a, n = cycle.start_knot, cycle.n_knots
        overlay = self.walk.overlay
        planned = {"q": cycle.q, "v": cycle.v, "tau": cycle.tau, "wrenches": cycle.wrenches,
                   "com": cycle.wholebody.consensus.com, "momentum": cycle.wholebody.consensus.momentum}
        for name in TRACKS[self.tracks]:
            overlay[name][a:a + len(planned[name])] = planned[name]
        reference = self.reference
        plan = WalkingReference(
            t=reference.t, q=overlay["q"].copy(), v=overlay["v"].copy(), tau=overlay["tau"].copy(),
            contacts=reference.contacts, wrenches=overlay["wrenches"].copy(), com=overlay["com"].copy(),
            momentum=overlay["momentum"].copy(), centroidal_com=reference.centroidal_com,
            centroidal_momentum=reference.centroidal_momentum, centroidal_wrenches=reference.centroidal_wrenches,
            footsteps=reference.footsteps, sole_positions=reference.sole_positions, meta=reference.meta,
            sole_rotations=reference.sole_rotations, footstep_yaws=reference.footstep_yaws)
        self.controller.set_reference(plan)
