"""Building environments: the shared contract and its simulation backends."""

from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.factory import BACKENDS, make_building
from torchrl_hvac.envs.period import Period
from torchrl_hvac.envs.presets import PRESETS
from torchrl_hvac.envs.rc import RCBuildingEnv, RCParameters, ZoneParameters
from torchrl_hvac.envs.spec import BuildingSpec
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather, load_weather

__all__ = [
    "BACKENDS",
    "PRESETS",
    "BuildingConfig",
    "BuildingEnv",
    "BuildingSpec",
    "Period",
    "RCBuildingEnv",
    "RCParameters",
    "TimeOfUseTariff",
    "Weather",
    "ZoneParameters",
    "load_weather",
    "make_building",
]
