"""torchrl-hvac: sensor fault-tolerant HVAC control with TorchRL.

The main entry points are importable from the top level and load on first use (importing the
package itself imports neither torch nor TorchRL, so the command line starts fast):

=========================  ==================================================================
``make_building``          a named building on a backend (:mod:`torchrl_hvac.envs`)
``make_env``               the fault-tolerant stack on it (:mod:`torchrl_hvac.transforms`)
``evaluate``               a controller over a period under faults (:mod:`torchrl_hvac.evaluation`)
``LearnedParts``           the trained networks a controller uses
``Period``                 the simulated days
=========================  ==================================================================

Importing the package registers the gymnasium ids ``torchrl_hvac/SingleZone-v0`` and
``torchrl_hvac/FourZone-v0`` (gymnasium also finds them through the package's entry point);
nothing is read or built until an env is made.

Examples:
    >>> import torchrl_hvac
    >>> torchrl_hvac.make_env is torchrl_hvac.transforms.make_env
    True
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

from torchrl_hvac.gym_ids import register_gym_envs

try:
    __version__ = version("torchrl-hvac")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

register_gym_envs()

#: Top-level name -> the module that defines it.
_EXPORTS = {
    "make_building": "torchrl_hvac.envs",
    "Period": "torchrl_hvac.envs",
    "make_env": "torchrl_hvac.transforms",
    "evaluate": "torchrl_hvac.evaluation",
    "LearnedParts": "torchrl_hvac.evaluation",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'torchrl_hvac' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
