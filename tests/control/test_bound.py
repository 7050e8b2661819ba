"""The perfect-foresight bound: below every real controller, in band, clear when infeasible."""

import numpy as np
import pytest

from torchrl_hvac.control import InfeasibleBand, perfect_foresight_bound
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K
from torchrl_hvac.evaluation import evaluate

DAY = Period("08-01", 1)


@pytest.fixture(scope="module")
def day_bound():
    env = make_building("single_zone", period=DAY, seed=0, step_minutes=1)
    env.reset()
    return env, perfect_foresight_bound(env, band="minute")


def test_the_plan_keeps_the_band_within_the_coils_capacity(day_bound):
    env, bound = day_bound
    assert bound.cooling_w.shape == bound.temperature_c.shape == (1440, 1)
    assert bound.temperature_c.min() >= 19.0 - 1e-6 and bound.temperature_c.max() <= 24.0 + 1e-6
    top = env.parameters.zones[0].max_airflow_kg_per_s * AIR_HEAT_CAPACITY_J_PER_KG_K
    start = np.concatenate([env.state_c[0, :1].numpy(), bound.temperature_c[:-1, 0]])
    supply = env.config.supply_air_temperature_c
    assert (bound.cooling_w[:, 0] <= top * (start - supply) + 1e-3).all()
    assert (bound.cooling_w >= -1e-6).all()


def test_the_bound_is_below_what_the_thermostat_pays_the_same_day(day_bound):
    _, bound = day_bound
    onoff = evaluate("onoff", "single_zone", replicas=1, seed=0, period=DAY, progress=False)
    assert onoff["theta_mean"] == 0.0  # the thermostat holds the band: the same constraint
    assert 0.5 * onoff["cost"] < bound.cost < onoff["cost"]


def test_a_band_the_plant_cannot_hold_says_which_zone_and_when():
    # 18.5 °C supply air cannot hold 20 °C through an August morning
    env = make_building(
        "single_zone",
        period=DAY,
        seed=0,
        step_minutes=1,
        comfort_low_c=19.0,
        comfort_high_c=20.0,
        supply_air_temperature_c=18.5,
        initial_temperature_range_c=(19.4, 19.6),
    )
    env.reset()
    message = r"even at full airflow, zone 0 goes above the band at minute \d+ .*\d\d:\d\d"
    with pytest.raises(InfeasibleBand, match=message):
        perfect_foresight_bound(env)


def test_only_the_rc_model_has_the_matrices():
    env = make_building("single_zone", "fmu", period=DAY, seed=0)
    try:
        with pytest.raises(TypeError, match="expected an RCBuildingEnv"):
            perfect_foresight_bound(env)
    finally:
        env.close()


def test_checking_the_band_once_per_step_is_a_slightly_looser_bound(day_bound):
    env, minute_band = day_bound
    step_band = perfect_foresight_bound(env)
    assert step_band.cost <= minute_band.cost <= 1.01 * step_band.cost
    ends = step_band.temperature_c[14::15]  # the band holds where the program checks it
    assert ends.min() >= 19.0 - 1e-6 and ends.max() <= 24.0 + 1e-6
    with pytest.raises(ValueError, match="band must be one of"):
        perfect_foresight_bound(env, band="hour")


def test_holding_decisions_for_the_control_step_costs_a_little_more_than_per_minute(day_bound):
    env, held = day_bound
    per_minute = perfect_foresight_bound(env, hold_minutes=1)
    assert held.hold_minutes == 15 and per_minute.hold_minutes == 1
    assert per_minute.cost <= held.cost <= 1.02 * per_minute.cost
    with pytest.raises(ValueError, match="hold_minutes must be a positive divisor of the period"):
        perfect_foresight_bound(env, hold_minutes=7)
