"""Planner datasets: walks sampled from a distribution, planned with ADMM, rolled out by the
env's expert with DART noise, stored walk by walk and assembled into a Minari dataset.

Layering: ``demos`` uses ``planner`` and ``envs``; neither knows of it.

- :mod:`demos.distribution`: :class:`WalkDistribution`, ranges over the gait parameters.
- :mod:`demos.walk`: :class:`GenerationConfig`, :func:`run_walk` (the unit of work) and the
  atomic per-walk storage.
- :mod:`demos.generate`: the run (process pool or Ray), resumable, with progress and summary.
- :mod:`demos.export`: the Minari dataset, its references, card and figure.
"""

from demos.distribution import WalkDistribution
from demos.walk import GenerationConfig, run_walk

__all__ = ["WalkDistribution", "GenerationConfig", "run_walk"]
