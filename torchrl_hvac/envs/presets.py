"""Named buildings and :func:`make_building`, the one entry point to every backend.

Both presets are a 10 m × 10 m, 3 m high single-storey office with 20 % glazing on every
facade, built from the same constructions (:class:`Constructions`):

* ``single_zone``: the whole floor is one zone (100 m², 6 m² of window on each facade);
* ``four_zone``: the floor is split into four 5 m × 5 m corner zones (25 m² each), each with two
  exterior facades (3 m² of window on each) and interior partitions to its two neighbours:
  zone 0 south-west, 1 south-east, 2 north-east, 3 north-west.

The RC parameters are derived from the geometry by :func:`zone_from_geometry`; see the
"Buildings" page of the docs for the resulting numbers and the August ON-OFF KPIs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import torch

from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.period import Period
from torchrl_hvac.envs.rc import (
    AIR_HEAT_CAPACITY_J_PER_KG_K,
    RCBuildingEnv,
    RCParameters,
    Window,
    ZoneParameters,
)
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather

AIR_DENSITY_KG_PER_M3 = 1.2
PRESETS = ("single_zone", "four_zone")
BACKENDS = ("rc", "fmu", "energyplus")


@dataclass(frozen=True)
class Constructions:
    """Envelope and interior properties shared by the presets.

    Keyword Args:
        wall_u_w_per_m2_k: opaque exterior wall. Defaults to ``0.5``.
        roof_u_w_per_m2_k: roof. Defaults to ``0.3``.
        window_u_w_per_m2_k: glazing. Defaults to ``2.5``.
        partition_u_w_per_m2_k: interior partitions, including door leakage. Defaults to ``2.5``.
        infiltration_ach: outdoor air changes per hour. Defaults to ``0.5``.
        mass_j_per_m2_k: structure heat capacity per floor area (ISO 13790 "medium" is 165 000).
            Defaults to ``150_000``.
        furnishing_factor: air node capacity as a multiple of the air's own. Defaults to ``5.0``.
        air_mass_w_per_m2_k: air ↔ structure conductance per floor area. Defaults to ``10.0``.
        airflow_kg_per_s_per_m2: fan coil airflow at full speed per floor area.
            Defaults to ``0.0055``.
    """

    wall_u_w_per_m2_k: float = 0.5
    roof_u_w_per_m2_k: float = 0.3
    window_u_w_per_m2_k: float = 2.5
    partition_u_w_per_m2_k: float = 2.5
    infiltration_ach: float = 0.5
    mass_j_per_m2_k: float = 150_000.0
    furnishing_factor: float = 5.0
    air_mass_w_per_m2_k: float = 10.0
    airflow_kg_per_s_per_m2: float = 0.0055


def zone_from_geometry(
    floor_area_m2: float,
    height_m: float,
    facades: dict[float, tuple[float, float]],
    constructions: Constructions,
) -> ZoneParameters:
    """Lumped parameters of a zone under a roof.

    Args:
        floor_area_m2: floor (and roof) area.
        height_m: ceiling height.
        facades: per facade azimuth (compass degrees), ``(gross wall area, window area)`` in m².
        constructions: the envelope properties.

    Examples:
        >>> zone = zone_from_geometry(25.0, 3.0, {180.0: (15.0, 3.0)}, Constructions())
        >>> round(zone.envelope_conductance_w_per_k, 2)  # 12 m² wall · 0.5 + 25 m² roof · 0.3
        13.5
    """
    c = constructions
    volume = floor_area_m2 * height_m
    opaque = sum(wall - window for wall, window in facades.values())
    glazed = sum(window for _, window in facades.values())
    air_w_per_k = AIR_DENSITY_KG_PER_M3 * AIR_HEAT_CAPACITY_J_PER_KG_K
    infiltration = c.infiltration_ach * volume / 3600.0 * air_w_per_k
    return ZoneParameters(
        floor_area_m2=floor_area_m2,
        air_capacitance_j_per_k=c.furnishing_factor * volume * air_w_per_k,
        mass_capacitance_j_per_k=c.mass_j_per_m2_k * floor_area_m2,
        air_mass_conductance_w_per_k=c.air_mass_w_per_m2_k * floor_area_m2,
        envelope_conductance_w_per_k=c.wall_u_w_per_m2_k * opaque
        + c.roof_u_w_per_m2_k * floor_area_m2,
        window_conductance_w_per_k=c.window_u_w_per_m2_k * glazed + infiltration,
        windows=tuple(Window(az, window) for az, (_, window) in facades.items() if window > 0),
        max_airflow_kg_per_s=c.airflow_kg_per_s_per_m2 * floor_area_m2,
    )


def preset_parameters(preset: str, constructions: Constructions | None = None) -> RCParameters:
    """The :class:`RCParameters` of a named building.

    Raises:
        ValueError: for an unknown preset; the message lists the valid ones.
    """
    c = constructions if constructions is not None else Constructions()
    height, glazing = 3.0, 0.2
    if preset == "single_zone":
        wall = 10.0 * height
        facades = {az: (wall, glazing * wall) for az in (0.0, 90.0, 180.0, 270.0)}
        return RCParameters(zones=(zone_from_geometry(100.0, height, facades, c),))
    if preset == "four_zone":
        wall = 5.0 * height
        corners = ((180.0, 270.0), (180.0, 90.0), (0.0, 90.0), (0.0, 270.0))
        zones = tuple(
            zone_from_geometry(25.0, height, {az: (wall, glazing * wall) for az in pair}, c)
            for pair in corners
        )
        partition = c.partition_u_w_per_m2_k * 5.0 * height
        ring = tuple((i, (i + 1) % 4, partition) for i in range(4))
        return RCParameters(zones=zones, adjacency=ring)
    raise ValueError(f"unknown building preset {preset!r}: expected one of {list(PRESETS)}")


def make_building(
    preset: str = "four_zone",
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
    """Builds a named building on a simulation backend.

    Args:
        preset: ``"single_zone"`` or ``"four_zone"``. Defaults to ``"four_zone"``.
        backend: the simulator. Defaults to ``"rc"``.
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
            ``comfort_low_c=20.0``) or of :class:`~torchrl_hvac.envs.rc.RCParameters` (e.g.
            ``cooling_cop=4.0``).

    Raises:
        ValueError: for an unknown preset, backend, weather or override; messages list the
            valid values.

    Examples:
        >>> env = make_building("single_zone", period="august", seed=0)
        >>> env.reset()["time", "hour_of_day"]
        tensor([0.])
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: expected one of {list(BACKENDS)}")
    parameters = preset_parameters(preset)
    config_fields = {f.name for f in fields(BuildingConfig)}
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
        from torchrl_hvac.envs.fmu import rc_fmu_env

        return rc_fmu_env(parameters, name=f"torchrl_hvac_{preset}", **common)
    return RCBuildingEnv(parameters, **common)


#: RCParameters fields the EnergyPlus backend takes (its physics is EnergyPlus's own).
ENERGYPLUS_PARAMETERS = ("cooling_cop", "fan_power_w_per_kg_per_s")


def _energyplus_building(preset, parameters, overrides, common):
    from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv
    from torchrl_hvac.envs.energyplus_model import ASSETS, zone_names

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
