"""Model-based control on the RC buildings: the perfect-foresight bound every controller is
measured against, the MPC baseline, the plan tracker that checks the bound in the env, and
the bound's shadow prices of the state (a potential for the DQN's reward shaping)."""

from torchrl_hvac.control.bound import BANDS, Bound, InfeasibleBand, perfect_foresight_bound
from torchrl_hvac.control.mpc import MPCController, PlanTracker
from torchrl_hvac.control.program import CoolingProgram, RCModel
from torchrl_hvac.control.values import StateValues, state_values

__all__ = [
    "BANDS",
    "Bound",
    "CoolingProgram",
    "InfeasibleBand",
    "MPCController",
    "PlanTracker",
    "RCModel",
    "StateValues",
    "perfect_foresight_bound",
    "state_values",
]
