"""Model-based control on the RC buildings: the perfect-foresight bound every controller is
measured against, the MPC baseline and the plan tracker that checks the bound in the env."""

from torchrl_hvac.control.bound import BANDS, Bound, InfeasibleBand, perfect_foresight_bound
from torchrl_hvac.control.mpc import MPCController, PlanTracker
from torchrl_hvac.control.program import CoolingProgram, RCModel

__all__ = [
    "BANDS",
    "Bound",
    "CoolingProgram",
    "InfeasibleBand",
    "MPCController",
    "PlanTracker",
    "RCModel",
    "perfect_foresight_bound",
]
