"""torchrl-hvac: sensor fault-tolerant HVAC control with TorchRL.

Importing the package registers the gymnasium ids ``torchrl_hvac/SingleZone-v0`` and
``torchrl_hvac/FourZone-v0``; nothing is read or built until an env is made.
"""

from importlib.metadata import PackageNotFoundError, version

from torchrl_hvac.envs.gym import register_gym_envs

try:
    __version__ = version("torchrl-hvac")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

register_gym_envs()

__all__ = ["__version__"]
