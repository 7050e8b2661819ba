"""make_building: presets, periods, overrides and the errors users meet."""

import pytest

from torchrl_hvac.envs import PRESETS, Period, make_building
from torchrl_hvac.envs.presets import Constructions, preset_parameters, zone_from_geometry


def test_presets_have_their_zones():
    assert make_building("single_zone").n_zones == 1
    env = make_building("four_zone")
    assert env.n_zones == 4 and len(env.parameters.adjacency) == 4
    assert set(PRESETS) == {"single_zone", "four_zone"}


def test_four_zones_split_the_single_zone_floor():
    single = preset_parameters("single_zone").zones[0]
    four = preset_parameters("four_zone").zones
    assert sum(z.floor_area_m2 for z in four) == pytest.approx(single.floor_area_m2)
    glazing = sum(w.area_m2 for z in four for w in z.windows)
    assert glazing == pytest.approx(sum(w.area_m2 for w in single.windows))


def test_geometry_gives_documented_conductances():
    zone = zone_from_geometry(25.0, 3.0, {180.0: (15.0, 3.0), 270.0: (15.0, 3.0)}, Constructions())
    assert zone.envelope_conductance_w_per_k == pytest.approx(0.5 * 24.0 + 0.3 * 25.0)
    infiltration = 0.5 * 75.0 / 3600.0 * 1.2 * 1005.0
    assert zone.window_conductance_w_per_k == pytest.approx(2.5 * 6.0 + infiltration)


def test_overrides_reach_the_config_and_the_parameters():
    env = make_building("single_zone", cooling_cop=4.5, comfort_high_c=25.0, airflow_levels=3)
    assert env.parameters.cooling_cop == 4.5
    assert env.config.comfort_high_c == 25.0
    assert env.action_spec.space.n == 3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"preset": "office"}, r"unknown building preset 'office'.*single_zone.*four_zone"),
        ({"backend": "modelica"}, r"unknown backend 'modelica'.*'rc'"),
        ({"weather": "atlantis"}, r"unknown weather 'atlantis'"),
        ({"period": "winter"}, r"unknown period 'winter'.*august.*train"),
        ({"capacitance": 3.0}, r"unknown building option\(s\) \['capacitance'\]"),
        ({"cooling_cop": -1.0}, r"cooling_cop must be > 0, got -1.0"),
        ({"solar_heat_gain_coefficient": 1.5}, r"solar_heat_gain_coefficient must be in \[0, 1\]"),
    ],
)
def test_bad_input_gives_a_clear_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_building(**kwargs)


def test_periods():
    assert Period.parse("august").minutes == 31 * 1440
    with pytest.raises(ValueError, match="'MM-DD'"):
        Period(start="August 1")
    with pytest.raises(ValueError, match="runs past December 31"):
        Period(start="12-30", days=5)
    with pytest.raises(ValueError, match="positive integer"):
        Period(days=0)


def test_the_presets_data_layer_imports_no_backend_and_nothing_imports_inside_functions():
    """The data (presets.py) is imported by the backends; the factory imports the backends.
    Nothing in envs/ needs a function-local import of the package to break a circle."""
    import ast
    from pathlib import Path

    import torchrl_hvac.envs as envs

    folder = Path(envs.__file__).parent
    top_level = {}
    for path in folder.glob("*.py"):
        tree = ast.parse(path.read_text())
        top_level[path.stem] = {
            node.module for node in tree.body if isinstance(node, ast.ImportFrom) and node.module
        }
        for function in ast.walk(tree):
            if isinstance(function, ast.FunctionDef | ast.AsyncFunctionDef):
                for node in ast.walk(function):
                    if isinstance(node, ast.ImportFrom) and (node.module or "").startswith(
                        "torchrl_hvac"
                    ):
                        raise AssertionError(f"{path.name}:{node.lineno} imports {node.module}")
    backends = {
        "torchrl_hvac.envs.energyplus",
        "torchrl_hvac.envs.fmu",
        "torchrl_hvac.envs.factory",
    }
    assert not top_level["presets"] & backends
    assert backends - {"torchrl_hvac.envs.factory"} <= top_level["factory"]
