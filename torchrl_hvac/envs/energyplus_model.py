"""Our EnergyPlus buildings, written as epJSON from the RC presets' geometry and constructions.

``single_zone`` is a 10 m × 10 m × 3 m office box; ``four_zone`` splits it into four
5 m × 5 m corner zones (SW, SE, NE, NW) with interior partitions between neighbours. Every
exterior wall has a window of 20 % of its area (U 2.5 W/m²K, SHGC 0.4); walls (U ≈ 0.5) and
roof (U ≈ 0.3) are a 10 cm concrete layer inside insulation; the floor is an adiabatic 10 cm
concrete slab (the structure mass); infiltration 0.5 ACH; office equipment gains 15 W/m² on
weekdays 08–18 and 2 W/m² otherwise, half radiant. Each zone has a
``ZoneHVAC:IdealLoadsAirSystem`` whose supply air mass flow rate and temperature the env sets
every timestep through the EMS actuators ``Ideal Loads Air System`` / ``Air Mass Flow Rate``
and ``Air Temperature`` (the paper's fan-coil abstraction); its thermostat (heating 5 °C,
cooling 60 °C) never asks for anything by itself. ``Timestep`` is 60 per hour.

:func:`building_epjson` returns the model as a dict; :func:`export_presets` writes the committed
``assets/energyplus/<preset>.epJSON`` (a test checks they match).
"""

from __future__ import annotations

import json
from pathlib import Path

from torchrl_hvac.envs.presets import PRESETS, Constructions

ASSETS = Path(__file__).parent / "assets" / "energyplus"
HEIGHT_M = 3.0
GLAZING_FRACTION = 0.2
CONCRETE = {"conductivity": 1.13, "density": 2000.0, "specific_heat": 900.0, "thickness": 0.1}
INSULATION_CONDUCTIVITY = 0.04
FILM_RESISTANCE_M2_K_PER_W = 0.17  # inside + outside surface films of a wall, ASHRAE
OCCUPIED_FRACTION = 1.0
UNOCCUPIED_FRACTION = 2.0 / 15.0


def zone_names(preset: str) -> list[str]:
    """The EnergyPlus zone names of a preset, in the env's zone order."""
    if preset == "single_zone":
        return ["office"]
    if preset == "four_zone":
        return ["zone_sw", "zone_se", "zone_ne", "zone_nw"]
    raise ValueError(f"unknown building preset {preset!r}: expected one of {list(PRESETS)}")


def _insulation_thickness(u_w_per_m2_k: float) -> float:
    concrete = CONCRETE["thickness"] / CONCRETE["conductivity"]
    remaining = 1.0 / u_w_per_m2_k - FILM_RESISTANCE_M2_K_PER_W - concrete
    return max(remaining, 0.001) * INSULATION_CONDUCTIVITY


def _vertices(points) -> list[dict]:
    return [
        {"vertex_x_coordinate": x, "vertex_y_coordinate": y, "vertex_z_coordinate": z}
        for x, y, z in points
    ]


def _wall(x0, y0, x1, y1):
    """A vertical rectangle from (x0, y0) to (x1, y1), counter-clockwise seen from outside."""
    h = HEIGHT_M
    return [(x0, y0, h), (x0, y0, 0.0), (x1, y1, 0.0), (x1, y1, h)]


def building_epjson(preset: str, constructions: Constructions | None = None) -> dict:
    """The epJSON model of a preset (without RunPeriod: the env adds the period it runs).

    Args:
        preset: ``"single_zone"`` or ``"four_zone"``.
        constructions: envelope properties. Defaults to :class:`Constructions` ``()``.

    Examples:
        >>> from torchrl_hvac.envs.energyplus_model import building_epjson
        >>> model = building_epjson("four_zone")
        >>> sorted(model["Zone"])
        ['zone_ne', 'zone_nw', 'zone_se', 'zone_sw']
    """
    c = constructions if constructions is not None else Constructions()
    names = zone_names(preset)
    model: dict[str, dict] = {
        "Version": {"Version 1": {"version_identifier": "25.2"}},
        "Building": {
            "office": {
                "north_axis": 0.0,
                "terrain": "Suburbs",
                "solar_distribution": "FullExterior",
                "maximum_number_of_warmup_days": 25,
                "minimum_number_of_warmup_days": 6,
            }
        },
        "Timestep": {"Timestep 1": {"number_of_timesteps_per_hour": 60}},
        "GlobalGeometryRules": {
            "GlobalGeometryRules 1": {
                "starting_vertex_position": "UpperLeftCorner",
                "vertex_entry_direction": "Counterclockwise",
                "coordinate_system": "Relative",
            }
        },
        "SimulationControl": {
            "SimulationControl 1": {
                "do_zone_sizing_calculation": "No",
                "do_system_sizing_calculation": "No",
                "do_plant_sizing_calculation": "No",
                "run_simulation_for_sizing_periods": "No",
                "run_simulation_for_weather_file_run_periods": "Yes",
            }
        },
        "ScheduleTypeLimits": {
            "fraction": {
                "lower_limit_value": 0.0,
                "upper_limit_value": 1.0,
                "numeric_type": "Continuous",
            },
            "any": {"numeric_type": "Continuous"},
            "control type": {
                "lower_limit_value": 0,
                "upper_limit_value": 4,
                "numeric_type": "Discrete",
            },
        },
        "Schedule:Constant": {
            "always on": {"schedule_type_limits_name": "fraction", "hourly_value": 1.0},
            "dual setpoint": {"schedule_type_limits_name": "control type", "hourly_value": 4},
            "heating setpoint": {"schedule_type_limits_name": "any", "hourly_value": 5.0},
            "cooling setpoint": {"schedule_type_limits_name": "any", "hourly_value": 60.0},
        },
        "Schedule:Compact": {
            "office gains": {
                "schedule_type_limits_name": "fraction",
                "data": [
                    {"field": "Through: 12/31"},
                    {"field": "For: Weekdays"},
                    {"field": "Until: 08:00"},
                    {"field": UNOCCUPIED_FRACTION},
                    {"field": "Until: 18:00"},
                    {"field": OCCUPIED_FRACTION},
                    {"field": "Until: 24:00"},
                    {"field": UNOCCUPIED_FRACTION},
                    {"field": "For: AllOtherDays"},
                    {"field": "Until: 24:00"},
                    {"field": UNOCCUPIED_FRACTION},
                ],
            }
        },
        "Material": {
            "concrete": {"roughness": "MediumRough", **CONCRETE},
            "wall insulation": {
                "roughness": "MediumRough",
                "thickness": _insulation_thickness(c.wall_u_w_per_m2_k),
                "conductivity": INSULATION_CONDUCTIVITY,
                "density": 30.0,
                "specific_heat": 1400.0,
            },
            "roof insulation": {
                "roughness": "MediumRough",
                "thickness": _insulation_thickness(c.roof_u_w_per_m2_k),
                "conductivity": INSULATION_CONDUCTIVITY,
                "density": 30.0,
                "specific_heat": 1400.0,
            },
            "gypsum": {
                "roughness": "Smooth",
                "thickness": 0.0125,
                "conductivity": 0.16,
                "density": 800.0,
                "specific_heat": 1090.0,
            },
        },
        "WindowMaterial:SimpleGlazingSystem": {
            "glazing": {
                "u_factor": c.window_u_w_per_m2_k,
                "solar_heat_gain_coefficient": 0.4,
            }
        },
        "Construction": {
            "exterior wall": {"outside_layer": "wall insulation", "layer_2": "concrete"},
            "roof": {"outside_layer": "roof insulation", "layer_2": "concrete"},
            "floor slab": {"outside_layer": "concrete"},
            "partition": {"outside_layer": "gypsum", "layer_2": "gypsum"},
            "window": {"outside_layer": "glazing"},
        },
        "Zone": {},
        "BuildingSurface:Detailed": {},
        "Window": {},
        "ElectricEquipment": {},
        "ZoneInfiltration:DesignFlowRate": {},
        "ZoneHVAC:IdealLoadsAirSystem": {},
        "ZoneHVAC:EquipmentConnections": {},
        "ZoneHVAC:EquipmentList": {},
        "ZoneControl:Thermostat": {},
        "ThermostatSetpoint:DualSetpoint": {
            "wide band": {
                "heating_setpoint_temperature_schedule_name": "heating setpoint",
                "cooling_setpoint_temperature_schedule_name": "cooling setpoint",
            }
        },
        "Output:Variable": {},
        "Output:Diagnostics": {
            "Output:Diagnostics 1": {"diagnostics": [{"key": "DisplayExtraWarnings"}]}
        },
    }
    if preset == "single_zone":
        del model["Construction"]["partition"], model["Material"]["gypsum"]
    side = 10.0 if preset == "single_zone" else 5.0
    origins = {
        "office": (0.0, 0.0),
        "zone_sw": (0.0, 0.0),
        "zone_se": (5.0, 0.0),
        "zone_ne": (5.0, 5.0),
        "zone_nw": (0.0, 5.0),
    }
    surfaces = model["BuildingSurface:Detailed"]
    for name in names:
        x0, y0 = origins[name]
        x1, y1 = x0 + side, y0 + side
        model["Zone"][name] = {"x_origin": 0.0, "y_origin": 0.0, "z_origin": 0.0}
        surfaces[f"{name} floor"] = {
            "surface_type": "Floor",
            "construction_name": "floor slab",
            "zone_name": name,
            "outside_boundary_condition": "Adiabatic",
            "sun_exposure": "NoSun",
            "wind_exposure": "NoWind",
            "vertices": _vertices([(x0, y1, 0.0), (x1, y1, 0.0), (x1, y0, 0.0), (x0, y0, 0.0)]),
        }
        surfaces[f"{name} roof"] = {
            "surface_type": "Roof",
            "construction_name": "roof",
            "zone_name": name,
            "outside_boundary_condition": "Outdoors",
            "sun_exposure": "SunExposed",
            "wind_exposure": "WindExposed",
            "vertices": _vertices(
                [(x0, y0, HEIGHT_M), (x1, y0, HEIGHT_M), (x1, y1, HEIGHT_M), (x0, y1, HEIGHT_M)]
            ),
        }
        # Walls counter-clockwise from outside: south, east, north, west.
        walls = {
            "south": (x0, y0, x1, y0),
            "east": (x1, y0, x1, y1),
            "north": (x1, y1, x0, y1),
            "west": (x0, y1, x0, y0),
        }
        for facade, (ax, ay, bx, by) in walls.items():
            exterior = (
                (facade == "south" and y0 == 0.0)
                or (facade == "north" and y1 == 10.0)
                or (facade == "west" and x0 == 0.0)
                or (facade == "east" and x1 == 10.0)
            )
            surface = f"{name} {facade} wall"
            if exterior:
                surfaces[surface] = {
                    "surface_type": "Wall",
                    "construction_name": "exterior wall",
                    "zone_name": name,
                    "outside_boundary_condition": "Outdoors",
                    "sun_exposure": "SunExposed",
                    "wind_exposure": "WindExposed",
                    "vertices": _vertices(_wall(ax, ay, bx, by)),
                }
                width = ((bx - ax) ** 2 + (by - ay) ** 2) ** 0.5
                window_height = 1.5
                window_width = GLAZING_FRACTION * width * HEIGHT_M / window_height
                model["Window"][f"{name} {facade} window"] = {
                    "construction_name": "window",
                    "building_surface_name": surface,
                    "starting_x_coordinate": (width - window_width) / 2.0,
                    "starting_z_coordinate": 0.9,
                    "length": window_width,
                    "height": window_height,
                }
            else:
                neighbour = _neighbour(name, facade)
                opposite = {"south": "north", "north": "south", "east": "west", "west": "east"}
                surfaces[surface] = {
                    "surface_type": "Wall",
                    "construction_name": "partition",
                    "zone_name": name,
                    "outside_boundary_condition": "Surface",
                    "outside_boundary_condition_object": f"{neighbour} {opposite[facade]} wall",
                    "sun_exposure": "NoSun",
                    "wind_exposure": "NoWind",
                    "vertices": _vertices(_wall(ax, ay, bx, by)),
                }
        model["ElectricEquipment"][f"{name} equipment"] = {
            "zone_or_zonelist_or_space_or_spacelist_name": name,
            "schedule_name": "office gains",
            "design_level_calculation_method": "Watts/Area",
            "watts_per_floor_area": 15.0,
            "fraction_latent": 0.0,
            "fraction_radiant": 0.5,
            "fraction_lost": 0.0,
        }
        model["ZoneInfiltration:DesignFlowRate"][f"{name} infiltration"] = {
            "zone_or_zonelist_or_space_or_spacelist_name": name,
            "schedule_name": "always on",
            "design_flow_rate_calculation_method": "AirChanges/Hour",
            "air_changes_per_hour": c.infiltration_ach,
            "constant_term_coefficient": 1.0,
            "temperature_term_coefficient": 0.0,
            "velocity_term_coefficient": 0.0,
            "velocity_squared_term_coefficient": 0.0,
        }
        model["ZoneHVAC:IdealLoadsAirSystem"][f"{name} fan coil"] = {
            "zone_supply_air_node_name": f"{name} supply",
            "maximum_heating_supply_air_temperature": 50.0,
            "minimum_cooling_supply_air_temperature": 5.0,
            "maximum_heating_supply_air_humidity_ratio": 0.0156,
            "minimum_cooling_supply_air_humidity_ratio": 0.0077,
            "heating_limit": "NoLimit",
            "cooling_limit": "NoLimit",
            "dehumidification_control_type": "None",
            "humidification_control_type": "None",
        }
        model["ZoneHVAC:EquipmentConnections"][f"{name} connections"] = {
            "zone_name": name,
            "zone_conditioning_equipment_list_name": f"{name} equipment list",
            "zone_air_inlet_node_or_nodelist_name": f"{name} supply",
            "zone_air_node_name": f"{name} air",
            "zone_return_air_node_or_nodelist_name": f"{name} return",
        }
        model["ZoneHVAC:EquipmentList"][f"{name} equipment list"] = {
            "load_distribution_scheme": "SequentialLoad",
            "equipment": [
                {
                    "zone_equipment_object_type": "ZoneHVAC:IdealLoadsAirSystem",
                    "zone_equipment_name": f"{name} fan coil",
                    "zone_equipment_cooling_sequence": 1,
                    "zone_equipment_heating_or_no_load_sequence": 1,
                }
            ],
        }
        model["ZoneControl:Thermostat"][f"{name} thermostat"] = {
            "zone_or_zonelist_name": name,
            "control_type_schedule_name": "dual setpoint",
            "control_1_object_type": "ThermostatSetpoint:DualSetpoint",
            "control_1_name": "wide band",
        }
    return model


def _neighbour(name: str, facade: str) -> str:
    grid = {"zone_sw": (0, 0), "zone_se": (1, 0), "zone_ne": (1, 1), "zone_nw": (0, 1)}
    step = {"south": (0, -1), "north": (0, 1), "east": (1, 0), "west": (-1, 0)}[facade]
    i, j = grid[name]
    target = (i + step[0], j + step[1])
    return next(zone for zone, cell in grid.items() if cell == target)


def export_presets(folder: str | Path = ASSETS) -> list[Path]:
    """Writes ``folder/<preset>.epJSON`` for every preset (what is committed)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for preset in PRESETS:
        path = folder / f"{preset}.epJSON"
        path.write_text(json.dumps(building_epjson(preset), indent=1) + "\n")
        written.append(path)
    return written


if __name__ == "__main__":
    for written_path in export_presets():
        print(written_path)
