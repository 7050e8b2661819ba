"""Model-based control on the RC buildings: the perfect-foresight bound every controller is
measured against."""

from torchrl_hvac.control.bound import Bound, InfeasibleBand, perfect_foresight_bound

__all__ = ["Bound", "InfeasibleBand", "perfect_foresight_bound"]
