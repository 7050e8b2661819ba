"""Setpoint actions: the building's per-minute deadband loop tracks the setpoint a zone's
action picks (``BuildingConfig.setpoints_c``)."""

import pytest
import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import BuildingConfig, Period, make_building
from torchrl_hvac.envs.building import BuildingEnv
from torchrl_hvac.modules import OnOffController

DAY = Period("08-03", 1)
SETPOINTS = (20.0, 23.4)


def _held(env, choice):
    """Rolls ``env`` through the day with every zone at setpoint index ``choice``."""
    action = torch.full((*env.batch_size, env.n_zones), choice, dtype=torch.int64)
    return env.rollout(10_000, lambda td: td.set(keys.ACTION, action), break_when_any_done=True)


def _fixed_setpoint_against_the_thermostat(preset, **where):
    """A day at setpoint 23.4 with the 0.4 K deadband against the rule on above 23.8 and off
    below 23.0 every minute: the same building, minute for minute."""
    env = make_building(preset, period=DAY, seed=0, setpoints_c=SETPOINTS, **where)
    rule_env = make_building(preset, period=DAY, seed=0, step_minutes=1, **where)
    try:
        ours = _held(env, 1)
        thermostat = OnOffController(env.n_zones, on_above=23.8, off_below=23.0)
        rule = rule_env.rollout(10_000, thermostat, break_when_any_done=True)
    finally:
        env.close()
        rule_env.close()
    assert len(ours) == 96 and len(rule) == 96 * 15
    for key in (keys.KPI_COST, keys.KPI_VIOLATION_MINUTES, keys.KPI_ENERGY):
        torch.testing.assert_close(ours[-1]["next", key], rule[-1]["next", key])
    # the airflow changes inside a step, minute by minute, as the thermostat's does
    airflow = ours["next", keys.minute_series(keys.AIRFLOW)].reshape(-1, env.n_zones)
    torch.testing.assert_close(airflow, rule["next", keys.AIRFLOW])
    assert 0 < (airflow > 0).float().mean() < 1
    temperature = ours["next", keys.minute_series(keys.TRUE_TEMPERATURE)].reshape(-1, env.n_zones)
    torch.testing.assert_close(temperature, rule["next", keys.TRUE_TEMPERATURE])


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_a_fixed_setpoint_is_the_band_edge_thermostat(preset):
    _fixed_setpoint_against_the_thermostat(preset)


@pytest.mark.energyplus
def test_a_fixed_setpoint_is_the_thermostat_on_energyplus():
    # EnergyPlus runs the loop one minute per request, as the thermostat's per-minute env does
    _fixed_setpoint_against_the_thermostat("four_zone", backend="energyplus")


@pytest.mark.fmu
def test_a_fixed_setpoint_is_the_thermostat_on_an_fmu():
    _fixed_setpoint_against_the_thermostat("single_zone", backend="fmu")


def test_the_setpoint_is_tracked_and_switching_it_moves_the_zone():
    env = make_building("single_zone", period=DAY, seed=0, setpoints_c=SETPOINTS)
    # 02:00-08:00, once the start has settled (the coil cannot hold 20 °C on an August noon)
    cold = _held(env, 0)["next", keys.TRUE_TEMPERATURE][8:32].squeeze(-1)
    warm = _held(env, 1)["next", keys.TRUE_TEMPERATURE][8:32].squeeze(-1)
    assert (cold - 20.0).abs().max() < 0.5
    # at 23.4 °C the night's zone floats below the deadband and the loop stays off
    assert warm.max() < 23.9 and warm.mean() > cold.mean() + 1.0
    assert env.action_spec.space.n == 2 and env.config.action_levels == 2


def test_per_minute_and_control_step_envs_agree():
    step = _held(make_building("four_zone", period=DAY, seed=3, setpoints_c=SETPOINTS), 0)
    minute = _held(
        make_building("four_zone", period=DAY, seed=3, setpoints_c=SETPOINTS, step_minutes=1), 0
    )
    torch.testing.assert_close(step[-1]["next", keys.KPI_COST], minute[-1]["next", keys.KPI_COST])


@pytest.mark.parametrize(
    "options, message",
    [
        ({"setpoints_c": (22.0,)}, r"at least 2 distinct setpoints.*\(22.0,\)"),
        ({"setpoints_c": (22.0, 22.0)}, r"at least 2 distinct setpoints.*\(22.0, 22.0\)"),
        ({"setpoints_c": ("warm", 22.0)}, r"setpoints_c must be a sequence of temperatures"),
        ({"setpoints_c": (20.0, 23.0), "setpoint_deadband_c": -0.1}, r"deadband_c must be >= 0"),
    ],
)
def test_bad_setpoints_are_clear_errors(options, message):
    with pytest.raises(ValueError, match=message):
        BuildingConfig(**options)


def test_out_of_range_setpoint_is_a_clear_error():
    env = make_building("single_zone", period=DAY, seed=0, setpoints_c=SETPOINTS)
    td = env.reset().set(keys.ACTION, torch.tensor([2]))
    with pytest.raises(ValueError, match=r"action setpoints must be integers in \[0, 1\]"):
        env.step(td)


class _WholeSteps(BuildingEnv):
    """A backend that can only advance whole steps (RC, EnergyPlus and the FMUs can do single
    minutes too)."""

    def _physics_reset(self, index, temperature_c):
        pass

    def _physics_block(self, levels, airflow_kg_per_s, minute):
        raise AssertionError("not reached")

    def _physics_temperature(self):
        return torch.zeros(self._n, self.n_zones)


def test_a_backend_without_minute_steps_refuses_setpoints():
    config = BuildingConfig(setpoints_c=SETPOINTS)
    with pytest.raises(ValueError, match=r"local loop every minute.*implement _physics_step"):
        _WholeSteps(1, torch.tensor([0.5]), config=config)


def test_the_gymnasium_adapter_offers_the_setpoints():
    from torchrl_hvac.envs.gym import GymBuildingEnv

    env = GymBuildingEnv("four_zone", period=DAY, setpoints_c=(20.0, 22.0, 23.4))
    assert list(env.action_space.nvec) == [3, 3, 3, 3]
    env.reset(seed=0)
    _, reward, *_ = env.step(env.action_space.sample())
    assert reward <= 0


@pytest.mark.energyplus
def test_energyplus_workers_run_the_loop_as_the_env_would():
    """The workers' loop inside EnergyPlus against the base class's, one request a minute,
    with the setpoints switching between steps and zones (the loop's state carries over)."""
    import types

    runs = []
    for generic in (False, True):
        env = make_building(
            "four_zone", backend="energyplus", period=DAY, seed=1, setpoints_c=SETPOINTS
        )
        if generic:
            env._setpoint_block = types.MethodType(BuildingEnv._setpoint_block, env)
        try:
            td, rows = env.reset(), []
            for step in range(24):
                choice = torch.tensor([(step // 3 + zone) % 2 for zone in range(4)])
                td = env.step(td.set(keys.ACTION, choice))["next"]
                rows.append(td[keys.MINUTES].select(keys.TRUE_TEMPERATURE, keys.AIRFLOW))
        finally:
            env.close()
        runs.append(torch.cat(rows))
    assert torch.equal(runs[0][keys.TRUE_TEMPERATURE], runs[1][keys.TRUE_TEMPERATURE])
    assert torch.equal(runs[0][keys.AIRFLOW], runs[1][keys.AIRFLOW])
    assert 0 < (runs[0][keys.AIRFLOW] > 0).float().mean() < 1
