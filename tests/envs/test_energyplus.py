"""The EnergyPlus backend: our epJSON buildings and a reference building behind the env contract."""

import json
import time

import pytest
import torch
from pyenergyplus.dataset import ref_models
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv, EnergyPlusError
from torchrl_hvac.envs.energyplus_model import ASSETS, building_epjson, zone_names
from torchrl_hvac.envs.presets import PRESETS
from torchrl_hvac.modules import OnOffController
from torchrl_hvac.transforms import IIDFault, make_env

from .common import (
    assert_faults_touch_only_the_faulty_readings,
    assert_parallel_workers_equal_a_single_env,
    stack_against_bare_building,
)

pytestmark = pytest.mark.energyplus
DAY = Period("08-01", 1)


def _levels(env, level):
    return torch.full(env.action_spec.shape, level, dtype=torch.int64)


def _run(env, level, steps):
    """``steps`` env steps at a fixed level; the per-minute series ``[minutes]``."""
    td = env.reset()
    rows = []
    for _ in range(steps):
        td = env.step(td.set("action", _levels(env, level)))["next"]
        rows.append(td[keys.MINUTES])
    return torch.cat(rows)


@pytest.mark.parametrize("preset", PRESETS)
def test_committed_models_are_what_the_generator_writes(preset):
    committed = json.loads((ASSETS / f"{preset}.epJSON").read_text())
    assert committed == json.loads(json.dumps(building_epjson(preset)))


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("step_minutes", [1, 15])
def test_check_env_specs(preset, step_minutes):
    env = make_building(preset, backend="energyplus", period=DAY, seed=0, step_minutes=step_minutes)
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


def test_no_airflow_warms_the_zones_and_full_airflow_cools_them():
    env = make_building(
        "four_zone",
        backend="energyplus",
        period=Period("08-01", 1),
        seed=0,
        initial_temperature_range_c=(23.0, 23.0),
    )
    try:
        start = env.reset()[keys.TRUE_TEMPERATURE]
        assert torch.allclose(start, torch.full((4,), 23.0), atol=0.5)
        warm = _run(env, 0, 40)[keys.TRUE_TEMPERATURE]  # midnight to 10:00
        cool = _run(env, 1, 40)[keys.TRUE_TEMPERATURE]
    finally:
        env.close()
    assert (warm[-1] > 24.0).all() and (cool[-1] < 19.0).all()
    assert (warm[-1] - cool[-1] > 8.0).all()


def test_kpis_match_a_recomputation_from_the_minutes():
    env = make_building("single_zone", backend="energyplus", period=DAY, seed=1, step_minutes=1)
    policy = OnOffController(1)
    try:
        td = env.reset()
        rows = []
        for _ in range(240):
            td = env.step(policy(td))["next"]
            rows.append(td.exclude("action"))
    finally:
        env.close()
    rows = torch.stack(rows)
    power = rows[keys.POWER].double().squeeze(-1)
    price = rows[keys.PRICE].double().squeeze(-1)
    energy = (power / 60.0).sum()
    cost = (power / 60.0 * price).sum()
    temperature = rows[keys.TRUE_TEMPERATURE].double()
    violation = ((temperature < 19.0) | (temperature > 24.0)).double().sum()
    assert rows[keys.KPI_ENERGY][-1].item() == pytest.approx(energy.item(), rel=1e-5)
    assert rows[keys.KPI_COST][-1].item() == pytest.approx(cost.item(), rel=1e-5)
    assert rows[keys.KPI_VIOLATION_MINUTES][-1].item() == violation.item()
    assert energy > 0 and (power > 0).any() and (power == 0).any()


def test_same_seed_and_actions_give_identical_temperatures():
    runs = []
    for _ in range(2):
        env = make_building("single_zone", backend="energyplus", period=DAY, seed=5)
        try:
            runs.append(_run(env, 1, 8)[keys.TRUE_TEMPERATURE])
        finally:
            env.close()
    assert torch.equal(runs[0], runs[1])


def test_twenty_resets_back_to_back_do_not_deadlock():
    """A hang shows as the 19 later episodes taking far longer than the first one (which
    starts EnergyPlus and runs its warm-up, the dearest part); the bound is relative to that
    first episode on the same machine at the same moment, so load slows both alike."""
    env = make_building("single_zone", backend="energyplus", period=DAY, seed=0)
    seconds = []
    try:
        for episode in range(20):
            started = time.perf_counter()
            td = env.reset()
            for _ in range(3):
                td = env.step(td.set("action", _levels(env, episode % 2)))["next"]
            assert td[keys.KPI_MINUTES].item() == 45
            seconds.append(time.perf_counter() - started)
    finally:
        env.close()
    assert sum(seconds[1:]) < 19 * 5 * seconds[0] + 30.0, seconds


def test_per_minute_and_block_steps_simulate_the_same_building():
    results = []
    for step_minutes in (1, 15):
        env = make_building(
            "single_zone", backend="energyplus", period=DAY, seed=2, step_minutes=step_minutes
        )
        try:
            results.append(_run(env, 1, 45 // step_minutes)[keys.TRUE_TEMPERATURE])
        finally:
            env.close()
    assert results[0].shape == results[1].shape == (45, 1)
    assert torch.equal(results[0], results[1])


def test_training_episodes_continue_one_run_without_restarting():
    env = make_building(
        "single_zone", backend="energyplus", period="train", batch_size=(2,), seed=0
    )
    try:
        td = env.rollout(96 * 3, break_when_any_done=False)
        restarts = env.restarts
    finally:
        env.close()
    assert restarts == [1, 1]  # three episodes, one EnergyPlus start (and warm-up) each
    nxt = td["next"]
    ends = nxt[keys.DONE][..., 0]
    assert ends.sum() == 6 and (nxt[keys.KPI_MINUTES][ends] == 1440).all()
    # the second episode starts where the first ended: same clock, same temperatures
    first_end = nxt[:, 95]
    second_start = td[:, 96]
    assert torch.equal(second_start[keys.TRUE_TEMPERATURE], first_end[keys.TRUE_TEMPERATURE])
    assert (second_start[keys.HOUR_OF_DAY] == 0).all()
    assert (second_start[keys.KPI_MINUTES] == 0).all()


def test_restart_episodes_pay_a_run_each():
    env = EnergyPlusBuildingEnv(
        ASSETS / "single_zone.epJSON",
        zones=zone_names("single_zone"),
        max_airflow_kg_per_s=[0.3],
        episodes="restart",
        period="train",
        seed=0,
    )
    try:
        env.rollout(96 * 2, break_when_any_done=False)
        assert env.restarts == [2]
    finally:
        env.close()
    with pytest.raises(ValueError, match="episodes must be one of"):
        EnergyPlusBuildingEnv(
            ASSETS / "single_zone.epJSON",
            zones=["office"],
            max_airflow_kg_per_s=[0.5],
            episodes="sometimes",
        )


def test_the_fault_tolerant_stack_runs_on_energyplus():
    ours, plain = stack_against_bare_building("energyplus")
    assert ours["next", "reward"].shape == (16, 1) and keys.MINUTES not in ours["next"].keys()
    assert ours["next", keys.HISTORY_STATES].shape == (16, 20, 10)
    assert_faults_touch_only_the_faulty_readings(ours, plain)


def _make_parallel():
    return make_building("single_zone", backend="energyplus", period=DAY, seed=0)


def test_parallel_env_of_energyplus_buildings():
    """Each worker's building simulates what the same building does in this process."""
    assert_parallel_workers_equal_a_single_env(_make_parallel)


def test_batch_of_buildings_runs_one_worker_each():
    env = make_building("single_zone", backend="energyplus", batch_size=(2,), period=DAY, seed=0)
    try:
        td = env.rollout(3)
        processes = [w.process for w in env._workers]
        assert len(processes) == 2 and all(p.poll() is None for p in processes)
    finally:
        env.close()
    assert td[keys.TRUE_TEMPERATURE].shape == (2, 3, 1)
    assert all(p.poll() is not None for p in processes)  # no worker outlives close()


def test_a_reference_building_with_setpoint_actuation_steps_through_a_day():
    env = EnergyPlusBuildingEnv(
        ref_models["small_office"],
        zones=["Core_ZN", "Perimeter_ZN_1"],
        actuation="setpoint",
        setpoints_c=[26.0, 22.0],
        period=DAY,
        seed=0,
    )
    try:
        td = env.reset()
        cooler = []
        for step in range(96):
            level = 1 if 9 * 4 <= step < 17 * 4 else 0
            td = env.step(td.set("action", _levels(env, level)))["next"]
            if step == 16 * 4:
                cooler = td[keys.TRUE_TEMPERATURE]
    finally:
        env.close()
    assert td[keys.KPI_MINUTES].item() == 1440 and td["done"].item()
    assert (cooler < 23.0).all()  # the 22 °C setpoint held during the afternoon
    assert td[keys.KPI_ENERGY].item() > 0


def test_the_envs_setpoint_loop_and_energyplus_thermostats_are_one_or_the_other():
    from torchrl_hvac.envs import BuildingConfig

    with pytest.raises(ValueError, match=r"setpoints_c=\[20.0, 23.4\] runs the env's own"):
        EnergyPlusBuildingEnv(
            ref_models["small_office"],
            zones=["Core_ZN"],
            actuation="setpoint",
            setpoints_c=[26.0, 22.0],
            config=BuildingConfig(setpoints_c=(20.0, 23.4)),
            period=DAY,
        )


def test_bad_zone_names_and_actuators_list_what_the_model_has():
    import tempfile
    from pathlib import Path

    def scratch_folders():
        return set(Path(tempfile.gettempdir()).glob("torchrl_hvac_energyplus_*"))

    before = scratch_folders()
    with pytest.raises(
        ValueError, match=r"no zone\(s\) \['office_1'\].*its zones are \['office'\]"
    ):
        EnergyPlusBuildingEnv(
            ASSETS / "single_zone.epJSON",
            zones=["office_1"],
            max_airflow_kg_per_s=[0.5],
            period=DAY,
        )
    assert scratch_folders() <= before  # the refused model left no scratch folder behind
    with pytest.raises(ValueError, match=r"one ideal-loads name per zone \(1\)"):
        EnergyPlusBuildingEnv(
            ASSETS / "single_zone.epJSON",
            zones=["office"],
            ideal_loads=["a", "b"],
            max_airflow_kg_per_s=[0.5],
            period=DAY,
        )
    env = EnergyPlusBuildingEnv(
        ASSETS / "single_zone.epJSON",
        zones=["office"],
        ideal_loads=["office fancoil"],
        max_airflow_kg_per_s=[0.5],
        period=DAY,
    )
    try:
        message = (
            "Air Mass Flow Rate for 'office fancoil': it has that actuator for .'OFFICE FAN COIL'"
        )
        with pytest.raises(ValueError, match=message):
            env.reset()
    finally:
        env.close()


def test_a_broken_model_raises_with_the_err_file(tmp_path):
    model = building_epjson("single_zone")
    model["Window"]["office south window"]["building_surface_name"] = "no such wall"
    with pytest.raises(EnergyPlusError, match="Severe"):
        env = EnergyPlusBuildingEnv(
            model, zones=zone_names("single_zone"), max_airflow_kg_per_s=[0.5], period=DAY
        )
        try:
            env.reset()
        finally:
            env.close()
    with pytest.raises(FileNotFoundError, match="no EnergyPlus model"):
        EnergyPlusBuildingEnv(tmp_path / "missing.idf", zones=["a"], max_airflow_kg_per_s=[1.0])


@pytest.mark.parametrize("step_minutes", [1, 15])
def test_the_fault_tolerant_stack_passes_check_env_specs(step_minutes):
    env = make_env(
        "single_zone",
        "energyplus",
        faults=[IIDFault(0.3)],
        period=DAY,
        seed=0,
        step_minutes=step_minutes,
    )
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


def test_a_meter_fitted_on_energyplus_undoes_a_ramp_its_nameplate_is_refused():
    from torchrl_hvac import pretrained
    from torchrl_hvac.transforms import MeterModel, RampAttack
    from torchrl_hvac.transforms.closed_loop import Reanchor

    building = make_building("single_zone", backend="energyplus", period=DAY, seed=0)
    try:
        with pytest.raises(ValueError, match="fit the meter of this plant"):
            MeterModel.of(building)
        td = building.reset()
        rows = [td.select(keys.SENSOR_TEMPERATURE, keys.AIRFLOW, keys.POWER).unsqueeze(0)]
        for step in range(16):  # four hours, the fan on and off
            td = building.step(td.set("action", _levels(building, step % 3 > 0)))["next"]
            rows.append(td[keys.MINUTES].select(keys.SENSOR_TEMPERATURE, keys.AIRFLOW, keys.POWER))
    finally:
        building.close()
    four_hours = torch.cat(rows)
    meter = MeterModel.fit(four_hours)
    # EnergyPlus's ideal loads meter the zone as each minute began, not the mean of its ends.
    assert meter.end_weight[0] < 0.2 and meter.error_w(four_hours) < 8.0
    env = make_env(
        "single_zone",
        "energyplus",
        faults=[RampAttack(1.0, 240)],
        period=Period("08-02", 1),
        seed=0,
        predictor=pretrained.load("single_zone", "predictor"),
        selector=pretrained.load("single_zone", "selector"),
        reanchor=Reanchor(meter_k=0.2),
        meter=meter,
    )
    try:
        td = env.reset()
        for _ in range(8):  # two hours of ramp with the fan on
            td = env.step(td.set("action", torch.tensor(1)))["next"]
    finally:
        env.close()
    lie = td[keys.SENSOR_TEMPERATURE] - td[keys.TRUE_TEMPERATURE]
    seen = td[keys.ESTIMATE_TEMPERATURE] - td[keys.TRUE_TEMPERATURE]
    assert lie.abs().item() > 1.8 and seen.abs().item() < 0.25
