"""`make_building`: a named building (:mod:`~torchrl_hvac.envs.presets`) on any backend.

The factory is the one module that imports every backend; the presets' data and the backends
import neither it nor each other, so there is no import circle to hold together.
"""

from __future__ import annotations

from dataclasses import fields, replace

import torch

from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv
from torchrl_hvac.envs.energyplus_model import ASSETS, zone_names
from torchrl_hvac.envs.fmu import rc_fmu_env
from torchrl_hvac.envs.period import Period
from torchrl_hvac.envs.presets import PRESETS, preset_parameters
from torchrl_hvac.envs.rc import RCBuildingEnv, RCParameters
from torchrl_hvac.envs.spec import BuildingSpec, resolve_building
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather

#: The simulators :func:`make_building` can put behind the env contract.
BACKENDS = ("rc", "fmu", "energyplus")
__all__ = ["BACKENDS", "PRESETS", "make_building"]


def make_building(
    preset: str | BuildingSpec = "four_zone",
    backend: str = "rc",
    batch_size: tuple[int, ...] | torch.Size = (),
    period: str | Period = "train",
    weather: str | Weather | None = None,
    seed: int | None = None,
    *,
    tariff: TimeOfUseTariff | None = None,
    step_minutes: int | None = None,
    **overrides,
) -> BuildingEnv:
    """Builds a named building on a simulation backend, or your own building.

    Args:
        preset: ``"single_zone"`` or ``"four_zone"``, or your own building: a
            :class:`~torchrl_hvac.envs.BuildingSpec` or the path of its ``.json``. Defaults to
            ``"four_zone"``.
        backend: the simulator of a preset (a spec names its own: leave this at its default
            or give the spec's). Defaults to ``"rc"``.
        batch_size: the batch of buildings simulated together. Defaults to ``()``.
        period: ``"train"`` (one day from a random start in June-September), ``"august"``
            (August 1-31) or a :class:`~torchrl_hvac.envs.Period`. Defaults to ``"train"``.
        weather: a name from :func:`~torchrl_hvac.envs.weather.weather_names`, an EPW path or a
            :class:`~torchrl_hvac.envs.weather.Weather`. Defaults to Fresno, CA TMY3.
        seed: seed of the env's own generator. Defaults to ``None``.

    Keyword Args:
        tariff: the electricity price. Defaults to :class:`TimeOfUseTariff` ``()``.
        step_minutes: T, the simulated minutes of one step (its per-minute series under
            ``"minutes"``); ``1`` for per-minute policies such as the ON-OFF thermostat.
            Defaults to ``None``: the control step, ``control_step_minutes`` (15).
        **overrides: fields of :class:`~torchrl_hvac.envs.building.BuildingConfig` (e.g.
            ``comfort_low_c=20.0``) or, for a preset, of
            :class:`~torchrl_hvac.envs.rc.RCParameters` (e.g. ``cooling_cop=4.0``).

    Raises:
        ValueError: for an unknown preset, backend, weather or override; messages list the
            valid values.

    Examples:
        >>> from torchrl_hvac.envs import make_building
        >>> env = make_building("single_zone", period="august", seed=0)
        >>> env.reset()["time", "hour_of_day"]
        tensor([0.])
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: expected one of {list(BACKENDS)}")
    config_fields = {f.name for f in fields(BuildingConfig)}
    building = resolve_building(preset)
    if isinstance(building, BuildingSpec):
        if backend not in ("rc", building.backend):
            raise ValueError(
                f"building {building.name!r} is a {building.backend} building; got "
                f"backend={backend!r}"
            )
        unknown = sorted(set(overrides) - config_fields)
        if unknown:
            raise ValueError(
                f"unknown building option(s) {unknown} for {building.name!r}: expected fields "
                f"of BuildingConfig {sorted(config_fields)} (its physics is its model's)"
            )
        return building.build(
            weather=weather,
            tariff=tariff,
            period=period,
            config=BuildingConfig(**overrides),
            batch_size=batch_size,
            seed=seed,
            step_minutes=step_minutes,
        )
    parameters = preset_parameters(preset)
    parameter_fields = {f.name for f in fields(RCParameters)} - {"zones"}
    unknown = set(overrides) - config_fields - parameter_fields
    if unknown:
        raise ValueError(
            f"unknown building option(s) {sorted(unknown)}: expected fields of BuildingConfig "
            f"{sorted(config_fields)} or RCParameters {sorted(parameter_fields)}"
        )
    config = BuildingConfig(**{k: v for k, v in overrides.items() if k in config_fields})
    parameters = replace(
        parameters, **{k: v for k, v in overrides.items() if k in parameter_fields}
    )
    common = dict(
        weather=weather,
        tariff=tariff,
        period=period,
        config=config,
        batch_size=batch_size,
        seed=seed,
        step_minutes=step_minutes,
    )
    if backend == "energyplus":
        return _energyplus_building(preset, parameters, overrides, common)
    if backend == "fmu":
        return rc_fmu_env(parameters, name=f"torchrl_hvac_{preset}", **common)
    return RCBuildingEnv(parameters, **common)


#: RCParameters fields the EnergyPlus backend takes (its physics is EnergyPlus's own).
ENERGYPLUS_PARAMETERS = ("cooling_cop", "fan_power_w_per_kg_per_s")


def _energyplus_building(preset, parameters, overrides, common):
    physics = {f.name for f in fields(RCParameters)} - {"zones"} - set(ENERGYPLUS_PARAMETERS)
    unsupported = sorted(set(overrides) & physics)
    if unsupported:
        raise ValueError(
            f"{unsupported} are RC-model parameters; the energyplus backend takes only "
            f"{list(ENERGYPLUS_PARAMETERS)} (edit the epJSON model for the rest)"
        )
    return EnergyPlusBuildingEnv(
        ASSETS / f"{preset}.epJSON",
        zones=zone_names(preset),
        max_airflow_kg_per_s=[z.max_airflow_kg_per_s for z in parameters.zones],
        cooling_cop=parameters.cooling_cop,
        fan_power_w_per_kg_per_s=parameters.fan_power_w_per_kg_per_s,
        **common,
    )
