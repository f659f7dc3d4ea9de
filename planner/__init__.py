"""The ADMM consensus planner of Budhiraja, Carpentier & Mansard (ICRA 2019).

It takes a Pinocchio model, the names of its two sole frames and gait parameters, and knows
nothing of the simulator or the policies.
"""

from planner.consensus import Consensus, ConsensusWeights
from planner.errors import PlanningError, ReferenceFileError
from planner.gait import Gait, GaitParameters, build_gait
from planner.reference import WalkingReference

__version__ = "0.2.0"

__all__ = ["Consensus", "ConsensusWeights", "Gait", "GaitParameters", "PlanningError",
           "ReferenceFileError", "WalkingReference", "build_gait", "__version__"]
