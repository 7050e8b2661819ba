"""Named buildings: their geometry, constructions and RC parameters (the data layer).

The backends read these (the EnergyPlus models and the FMU are generated from the same
geometry); :func:`~torchrl_hvac.envs.make_building` in :mod:`torchrl_hvac.envs.factory` builds
a named building on a backend. This module imports no backend.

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

from dataclasses import dataclass

from torchrl_hvac.envs.rc import (
    AIR_HEAT_CAPACITY_J_PER_KG_K,
    RCParameters,
    Window,
    ZoneParameters,
)

AIR_DENSITY_KG_PER_M3 = 1.2
#: The named buildings every backend builds.
PRESETS = ("single_zone", "four_zone")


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
        >>> from torchrl_hvac.envs.presets import Constructions, zone_from_geometry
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
