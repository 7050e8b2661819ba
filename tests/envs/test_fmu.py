"""The FMU backend: our RC building as a source FMU, built with fmpy, against the RC env."""

import os
import zipfile

import pytest
import torch
from fmpy.validation import validate_fmu
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.fmu import FMUBuildingEnv
from torchrl_hvac.envs.fmu_export import ASSETS, build_rc_fmu, source_files
from torchrl_hvac.envs.presets import PRESETS, preset_parameters
from torchrl_hvac.envs.rc import RCBuildingEnv
from torchrl_hvac.modules import OnOffController
from torchrl_hvac.transforms import IIDFault, make_env

from .common import (
    assert_faults_touch_only_the_faulty_readings,
    assert_parallel_workers_equal_a_single_env,
    stack_against_bare_building,
)

pytestmark = pytest.mark.fmu
DAY = Period("08-01", 1)


@pytest.fixture(scope="module", autouse=True)
def fresh_fmu_cache(tmp_path_factory):
    """Build the FMUs from source in this run (ParallelEnv workers inherit the variable)."""
    cache = tmp_path_factory.mktemp("cache")
    previous = os.environ.get("TORCHRL_HVAC_CACHE")
    os.environ["TORCHRL_HVAC_CACHE"] = str(cache)
    yield cache
    if previous is None:
        del os.environ["TORCHRL_HVAC_CACHE"]
    else:
        os.environ["TORCHRL_HVAC_CACHE"] = previous


@pytest.fixture(scope="module")
def four_zone_fmu():
    return build_rc_fmu(preset_parameters("four_zone"), "torchrl_hvac_four_zone")


@pytest.mark.parametrize("preset", PRESETS)
def test_committed_source_fmu_is_what_the_python_parameters_write(preset):
    files = source_files(preset_parameters(preset), f"torchrl_hvac_{preset}")
    for relative in ("modelDescription.xml", "sources/model_config.h"):
        assert (ASSETS / preset / relative).read_text() == files[relative], relative


def test_built_fmu_passes_fmpy_validation_and_is_cached(four_zone_fmu, fresh_fmu_cache):
    assert four_zone_fmu.parent == fresh_fmu_cache / "fmu"
    assert validate_fmu(str(four_zone_fmu)) == []
    with zipfile.ZipFile(four_zone_fmu) as archive:
        names = archive.namelist()
    assert "modelDescription.xml" in names and "sources/rc_building.c" in names
    assert any(name.startswith("binaries/") and name.endswith(".so") for name in names)
    again = build_rc_fmu(preset_parameters("four_zone"), "torchrl_hvac_four_zone")
    assert again == four_zone_fmu


@pytest.mark.parametrize("preset", PRESETS)
def test_fmu_env_matches_the_rc_env_within_1e4_kelvin_over_a_day(preset):
    rc = RCBuildingEnv(
        preset_parameters(preset), period=DAY, seed=3, dtype=torch.float64, step_minutes=1
    )
    fmu = make_building(preset, backend="fmu", period=DAY, seed=3, step_minutes=1)
    policy = OnOffController(rc.n_zones)
    a, b = rc.reset(), fmu.reset()
    worst, switches, last = 0.0, 0, None
    for _ in range(DAY.minutes):
        action = policy(a)["action"]
        switches += int(last is not None and not torch.equal(action, last))
        last = action
        a = rc.step(a.set("action", action))["next"]
        b = fmu.step(b.set("action", action.clone()))["next"]
        difference = a[keys.TRUE_TEMPERATURE] - b[keys.TRUE_TEMPERATURE]
        worst = max(worst, difference.abs().max().item())
    assert switches > 10  # the thermostat exercised both airflow levels
    assert worst < 1e-4
    torch.testing.assert_close(a[keys.KPI_COST], b[keys.KPI_COST], rtol=1e-5, atol=0)
    torch.testing.assert_close(a[keys.KPI_ENERGY], b[keys.KPI_ENERGY], rtol=1e-5, atol=0)
    fmu.close()


def test_block_steps_match_the_rc_env_in_float64():
    rc = RCBuildingEnv(preset_parameters("four_zone"), period=DAY, seed=3, dtype=torch.float64)
    fmu = make_building("four_zone", backend="fmu", period=DAY, seed=3)
    generator = torch.Generator().manual_seed(1)
    a, b = rc.reset(), fmu.reset()
    for _ in range(DAY.minutes // 15):
        action = torch.randint(0, 2, (4,), generator=generator)
        a = rc.step(a.set("action", action))["next"]
        b = fmu.step(b.set("action", action.clone()))["next"]
        series = keys.minute_series(keys.TRUE_TEMPERATURE)
        assert (a[series] - b[series]).abs().max() < 1e-4
    torch.testing.assert_close(a[keys.KPI_COST], b[keys.KPI_COST], rtol=1e-5, atol=0)
    fmu.close()


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("step_minutes", [1, 15])
def test_check_env_specs(preset, step_minutes):
    env = make_building(
        preset, backend="fmu", batch_size=(2,), period=DAY, seed=0, step_minutes=step_minutes
    )
    check_env_specs(env, seed=0)
    env.close()


def test_partial_reset_restarts_only_the_buildings_asked():
    env = make_building("single_zone", backend="fmu", batch_size=(2,), period=DAY, seed=0)
    td = env.reset()
    for _ in range(2):
        td = env.step(td.set("action", torch.ones(2, 1, dtype=torch.int64)))["next"]
    cooled = td[keys.TRUE_TEMPERATURE].clone()
    td.set("_reset", torch.tensor([[True], [False]]))
    out = env.reset(td)
    assert torch.equal(out[keys.TRUE_TEMPERATURE][1], cooled[1])
    assert not torch.equal(out[keys.TRUE_TEMPERATURE][0], cooled[0])
    assert out[keys.KPI_MINUTES][0].item() == 0 and out[keys.KPI_MINUTES][1].item() == 30
    env.close()


def test_the_full_fault_tolerant_stack_runs_on_the_fmu_backend():
    ours, plain = stack_against_bare_building("fmu")
    assert ours["next", "reward"].shape == (16, 1)
    assert_faults_touch_only_the_faulty_readings(ours, plain)


def _make_parallel():
    return make_building("single_zone", backend="fmu", period=DAY, seed=0)


def test_parallel_env_of_fmu_buildings():
    """Each worker's building simulates what the same building does in this process."""
    assert_parallel_workers_equal_a_single_env(_make_parallel)


def test_close_frees_the_instances_and_the_unpacked_fmu():
    env = make_building("single_zone", backend="fmu", period=DAY, seed=0)
    env.rollout(2)
    unpacked = env._unpacked
    assert unpacked is not None and os.path.isdir(unpacked)
    env.close()
    assert not os.path.exists(unpacked) and env._instances == []


def _mapping(**overrides):
    parameters = preset_parameters("single_zone")
    options = dict(
        zone_temperatures=["zone[1].T_air"],
        airflow_inputs=["zone[1].m_flow"],
        max_airflow_kg_per_s=[parameters.zones[0].max_airflow_kg_per_s],
        supply_temperature_input="T_supply",
        weather_inputs={"T_out": "outdoor_temperature"},
        power_outputs=["P_electric"],
        period=DAY,
        seed=0,
    )
    options.update(overrides)
    return options


@pytest.fixture(scope="module")
def single_zone_fmu():
    return build_rc_fmu(preset_parameters("single_zone"), "torchrl_hvac_single_zone")


def test_a_wrong_variable_name_lists_the_fmus_names_close_matches_first(single_zone_fmu):
    with pytest.raises(ValueError) as err:
        FMUBuildingEnv(single_zone_fmu, **_mapping(zone_temperatures=["zone[1].T_ai"]))
    message = str(err.value)
    assert "'zone[1].T_ai': the FMU's outputs are zone[1].T_air" in message
    with pytest.raises(ValueError, match="the FMU's inputs are T_out"):
        FMUBuildingEnv(
            single_zone_fmu, **_mapping(weather_inputs={"T_outdoor": "outdoor_temperature"})
        )
    with pytest.raises(ValueError, match="unknown weather signal"):
        FMUBuildingEnv(single_zone_fmu, **_mapping(weather_inputs={"T_out": "humidity"}))


@pytest.mark.parametrize("signal", ["kg_per_s", "fraction"])
def test_the_airflow_reaches_the_fmu_in_the_unit_asked(single_zone_fmu, signal):
    env = FMUBuildingEnv(single_zone_fmu, **_mapping(airflow_signal=signal))
    td = env.reset()
    env.step(td.set("action", torch.ones(1, dtype=torch.int64)))
    written = env._instances[0].fmu.getReal([env._vr.airflow[0]])[0]
    top = preset_parameters("single_zone").zones[0].max_airflow_kg_per_s
    assert written == pytest.approx(1.0 if signal == "fraction" else top, rel=1e-6)
    env.close()


def test_missing_and_corrupt_fmus_are_clear_errors(tmp_path, single_zone_fmu):
    with pytest.raises(FileNotFoundError, match="no FMU at"):
        FMUBuildingEnv(tmp_path / "missing.fmu", **_mapping())
    not_zip = tmp_path / "text.fmu"
    not_zip.write_text("not an archive")
    with pytest.raises(ValueError, match="is not an FMU: an FMU is a zip archive"):
        FMUBuildingEnv(not_zip, **_mapping())
    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(single_zone_fmu) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = data[: len(data) // 2]
            dst.writestr(item, data)
    with pytest.raises(ValueError, match="is not a readable FMU"):
        FMUBuildingEnv(broken, **_mapping())


@pytest.mark.parametrize("step_minutes", [1, 15])
def test_the_fault_tolerant_stack_passes_check_env_specs(step_minutes):
    env = make_env(
        "single_zone", "fmu", faults=[IIDFault(0.3)], period=DAY, seed=0, step_minutes=step_minutes
    )
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


def test_the_mapping_is_checked_on_its_own_before_any_fmu_is_opened(tmp_path):
    from torchrl_hvac.envs.fmu import FMUMapping

    missing = tmp_path / "no_such.fmu"  # never opened: the mapping fails first
    with pytest.raises(ValueError, match="one airflow input per zone temperature"):
        FMUBuildingEnv(
            missing, zone_temperatures=["a"], airflow_inputs=[], max_airflow_kg_per_s=[1]
        )
    with pytest.raises(ValueError, match=r"max_airflow_kg_per_s needs one value per zone \(2\)"):
        FMUMapping(("a", "b"), ("u", "v"), (0.5,))
    with pytest.raises(ValueError, match="needs one value per minute of the year"):
        FMUMapping(("a",), ("u",), (0.5,), boundary_inputs={"q": [0.0] * 10})
    assert FMUMapping(("a",), ("u",), (0.5,), initial_temperatures=["T0"]).initial == [["T0"]]
