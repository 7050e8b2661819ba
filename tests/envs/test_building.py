"""The env contract shared by every backend, checked on the RC backend."""

import pytest
import torch
from torchrl.envs import ParallelEnv, SerialEnv
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import BuildingConfig, Period, TimeOfUseTariff, Weather, make_building
from torchrl_hvac.modules import ConstantController

from ..transforms.common import CONTROL_STEPS_FIRST


class RandomLevels:
    """A seeded random policy (TorchRL wraps plain callables, so this is a module)."""

    def __new__(cls, seed: int):
        from tensordict.nn import TensorDictModule

        generator = torch.Generator().manual_seed(seed)

        def levels(airflow):
            return torch.randint(0, 2, airflow.shape, generator=generator)

        return TensorDictModule(levels, in_keys=[keys.AIRFLOW], out_keys=[keys.ACTION])


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
@pytest.mark.parametrize("batch_size", [(), (8,), (2, 3)])
@pytest.mark.parametrize("step_minutes", [1, 15])
def test_check_env_specs(preset, batch_size, step_minutes):
    env = make_building(preset, batch_size=batch_size, seed=0, step_minutes=step_minutes)
    check_env_specs(env, seed=0)
    td = env.reset()
    for key in (keys.SENSOR_TEMPERATURE, keys.TRUE_TEMPERATURE, *keys.KPI_KEYS):
        assert key in td.keys(True)
    for key in keys.MINUTE_SERIES_KEYS:
        series = td[keys.minute_series(key)]
        assert series.shape == (*batch_size, step_minutes, td[key].shape[-1])
        assert torch.equal(series[..., -1, :], td[key])  # the last row is the top-level key


@CONTROL_STEPS_FIRST
def test_specs_in_serial_and_parallel_envs(step_minutes):
    def make():
        return make_building(
            "single_zone", period=Period(start="08-01", days=1), seed=0, step_minutes=step_minutes
        )

    check_env_specs(SerialEnv(2, make), seed=0)
    env = ParallelEnv(2, make, mp_start_method="spawn")
    try:
        check_env_specs(env, seed=0)
    finally:
        env.close()


@pytest.mark.parametrize("step_minutes", [1, 5, 15])
def test_episode_length_and_done_flags(step_minutes):
    env = make_building(
        "single_zone", period=Period(start="08-01", days=1), seed=0, step_minutes=step_minutes
    )
    td = env.rollout(2000, break_when_any_done=True)
    assert td.shape == (1440 // step_minutes,)
    done = td["next", keys.DONE][:, 0]
    assert done[-1] and not done[:-1].any()
    assert td["next", keys.TRUNCATED][-1] and not td["next", keys.TERMINATED].any()
    assert td["next", keys.HOUR_OF_DAY][-1].item() == 0.0  # midnight of the next day


def test_calendar_and_forecast_follow_the_clock():
    env = make_building("single_zone", period=Period(start="08-02", days=1), seed=0, step_minutes=1)
    td = env.rollout(30)
    hours = td["next", keys.HOUR_OF_DAY][:, 0]
    assert torch.allclose(hours, torch.arange(1, 31) / 60.0)
    # 2021-08-02 is a Monday.
    assert (td["next", keys.DAY_OF_WEEK] == 0).all()
    # The forecast 15 minutes ahead is what the weather is 15 minutes later.
    forecast = td["next", keys.FORECAST_OUTDOOR_TEMPERATURE][:15, 0]
    later = td["next", keys.OUTDOOR_TEMPERATURE][15:30, 0]
    assert torch.allclose(forecast, later)


def test_minute_series_follow_the_clock_inside_a_step():
    env = make_building("single_zone", period=Period(start="08-02", days=1), seed=0)
    td = env.rollout(4)["next"]
    hours = td[keys.minute_series(keys.HOUR_OF_DAY)][..., 0].reshape(-1)
    assert torch.allclose(hours, torch.arange(1, 61) / 60.0)
    assert torch.allclose(td[keys.HOUR_OF_DAY][:, 0], torch.arange(1, 5) / 4.0)
    # The forecast one control step ahead is the outdoor temperature after the next step.
    assert torch.allclose(
        td[keys.FORECAST_OUTDOOR_TEMPERATURE][:-1, 0], td[keys.OUTDOOR_TEMPERATURE][1:, 0]
    )


def test_minute_of_year_is_the_clock_in_the_batch_shape():
    """2021-08-02 is day 213 of the year (0-based); each step moves it 15 minutes."""
    env = make_building("single_zone", period=Period(start="08-02", days=1), batch_size=(2, 3))
    env.reset()
    start = 213 * 1440
    assert env.minute_of_year.shape == (2, 3) and (env.minute_of_year == start).all()
    env.rand_step()
    assert (env.minute_of_year == start + 15).all()


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_a_block_step_is_its_minutes(preset):
    """T = 15 under held actions equals T = 1 with each action repeated 15 times."""
    period = Period(start="08-03", days=1)
    block = make_building(preset, batch_size=(2,), period=period, seed=5)
    minute = make_building(preset, batch_size=(2,), period=period, seed=5, step_minutes=1)
    generator = torch.Generator().manual_seed(0)
    actions = torch.randint(0, 2, (20, 2, block.n_zones), generator=generator)
    td_block, td_minute = block.reset(), minute.reset()
    for action in actions:
        td_block = block.step(td_block.set(keys.ACTION, action))["next"]
        rewards, rows = [], []
        for _ in range(15):
            td_minute = minute.step(td_minute.set(keys.ACTION, action))["next"]
            rewards.append(td_minute[keys.REWARD])
            rows.append(td_minute[keys.TRUE_TEMPERATURE])
        series = td_block[keys.minute_series(keys.TRUE_TEMPERATURE)]
        # float32 rounding of one fused product vs 15 chained ones: well under 1e-3 K a day
        assert torch.allclose(series, torch.stack(rows, -2), atol=2e-3)
        assert torch.allclose(td_block[keys.REWARD], sum(rewards), rtol=1e-3, atol=1e-6)
    for key in keys.KPI_KEYS:  # degree-minutes carry the 1e-3 K rounding of ~40 warm minutes
        assert torch.allclose(td_block[key], td_minute[key], rtol=1e-3, atol=0.1), key
    assert torch.equal(td_block[keys.HOUR_OF_DAY], td_minute[keys.HOUR_OF_DAY])


def test_training_period_draws_start_days_per_building():
    env = make_building("single_zone", batch_size=(64,), period="train", seed=0)
    env.reset()
    days = env._minute // 1440
    first, last = Period.parse("train").start_days()
    assert days.min() >= first and days.max() <= last
    assert days.unique().numel() > 20


def test_same_seed_same_rollout():
    def rollout(seed):
        env = make_building("four_zone", batch_size=(3,), seed=seed)
        generator = torch.Generator().manual_seed(123)
        env.set_seed(seed)
        td = env.reset()
        out = []
        for _ in range(200):
            td["action"] = torch.randint(0, 2, (3, 4), generator=generator)
            _, td = env.step_and_maybe_reset(td)
            out.append(td.clone())
        return torch.stack(out)

    a, b, c = rollout(7), rollout(7), rollout(8)
    assert (a == b).all()
    assert not torch.equal(a[keys.TRUE_TEMPERATURE], c[keys.TRUE_TEMPERATURE])


def test_partial_reset_only_touches_masked_buildings():
    env = make_building("four_zone", batch_size=(3,), period=Period(start="08-01", days=1), seed=0)
    td = env.reset()
    td["action"] = torch.ones(3, 4, dtype=torch.int64)
    for _ in range(2):
        td = env.step(td)["next"].set("action", td["action"])
    before = td.clone()
    mask = torch.tensor([[True], [False], [True]])
    after = env.reset(td.clone().set(keys.RESET, mask))
    assert (
        after[keys.KPI_MINUTES][:, 0] == torch.tensor([0.0, 30.0, 0.0], dtype=torch.float64)
    ).all()
    assert torch.equal(after[keys.TRUE_TEMPERATURE][1], before[keys.TRUE_TEMPERATURE][1])
    assert torch.equal(after[keys.KPI_COST][1], before[keys.KPI_COST][1])
    assert (after[keys.HOUR_OF_DAY][:, 0] == torch.tensor([0.0, 0.5, 0.0])).all()


def test_kpis_on_a_hand_computed_case():
    """Everything at 30 °C with no gains: nothing moves while the fan coils are off."""
    weather = Weather.constant(outdoor_temperature_c=30.0)
    env = make_building(
        "four_zone",
        period=Period(start="08-01", days=1),
        weather=weather,
        tariff=TimeOfUseTariff(
            peak_usd_per_kwh=0.2, mid_peak_usd_per_kwh=0.2, off_peak_usd_per_kwh=0.2
        ),
        initial_temperature_range_c=(30.0, 30.0),
        internal_gain_occupied_w_per_m2=0.0,
        internal_gain_unoccupied_w_per_m2=0.0,
        seed=0,
    )
    off = env.rollout(6, policy=ConstantController(0))  # 6 steps of 15 minutes
    last = off[-1]["next"]
    assert torch.allclose(
        off["next", keys.minute_series(keys.TRUE_TEMPERATURE)], torch.full((6, 15, 4), 30.0)
    )
    assert torch.equal(
        last[keys.KPI_VIOLATION_MINUTES], torch.full((4,), 90.0, dtype=torch.float64)
    )
    # 6 K above the 24 °C bound for 90 minutes.
    assert torch.allclose(
        last[keys.KPI_VIOLATION_DEGREE_MINUTES], torch.full((4,), 540.0, dtype=torch.float64)
    )
    assert last[keys.KPI_ENERGY].item() == 0.0 and last[keys.KPI_COST].item() == 0.0
    # 4 zones × 6 K × 15 minutes of violation per step.
    assert torch.allclose(off["next", keys.REWARD], torch.full((6, 1), -6.25e-4 * 360.0))


def test_kpis_add_up_the_minutes():
    env = make_building("four_zone", period=Period(start="08-03", days=1), seed=3, step_minutes=1)
    td = env.rollout(600, policy=RandomLevels(seed=0))
    nxt = td["next"]
    energy = (nxt[keys.POWER].double() / 60.0).sum()
    cost = (nxt[keys.POWER].double() / 60.0 * td[keys.PRICE].double()).sum()
    truth = nxt[keys.TRUE_TEMPERATURE].double()
    outside = (truth < 19.0) | (truth > 24.0)
    degree = (19.0 - truth).clamp_min(0) + (truth - 24.0).clamp_min(0)
    last = nxt[-1]
    assert torch.allclose(last[keys.KPI_ENERGY][0], energy)
    assert torch.allclose(last[keys.KPI_COST][0], cost)
    assert torch.equal(last[keys.KPI_VIOLATION_MINUTES], outside.sum(0).double())
    assert torch.allclose(last[keys.KPI_VIOLATION_DEGREE_MINUTES], degree.sum(0), atol=1e-4)
    reward = -(
        1e-3 * nxt[keys.POWER] / 60.0 * td[keys.PRICE]
        + 6.25e-4 * degree.sum(-1, keepdim=True).float()
    )
    assert torch.allclose(nxt[keys.REWARD], reward, atol=1e-7)


def test_comfort_band_must_be_ordered():
    with pytest.raises(ValueError, match=r"comfort_low_c < comfort_high_c.*\[24.0, 24.0\]"):
        BuildingConfig(comfort_low_c=24.0, comfort_high_c=24.0)
    with pytest.raises(ValueError, match="comfort band"):
        make_building("single_zone", comfort_low_c=25.0)


def test_out_of_range_action_is_a_clear_error(four_zone):
    td = four_zone.reset().set("action", torch.tensor([0, 1, 2, 0]))
    with pytest.raises(ValueError, match=r"action levels must be integers in \[0, 1\].*\[0, 2\]"):
        four_zone.step(td)


@pytest.mark.parametrize(
    "action, message",
    [
        (torch.tensor([0.0, 1.0, 1.0, 0.0]), r"integer airflow levels.*float32"),
        (torch.tensor([0, float("nan"), 1, 0]), r"integer airflow levels.*float32"),
        (torch.tensor([0, 1]), r"action must have shape \[4\].*got \[2\]"),
    ],
)
def test_bad_actions_are_clear_errors(four_zone, action, message):
    td = four_zone.reset()
    with pytest.raises(ValueError, match=message):
        four_zone._step(td.set("action", action))


@pytest.mark.parametrize(
    "options, message",
    [
        ({"step_minutes": 7}, r"step_minutes=7 must divide the control step of 15"),
        ({"step_minutes": 0}, r"step_minutes must be a positive integer, got 0"),
        ({"step_minutes": 2.5}, r"step_minutes must be a positive integer, got 2.5"),
        ({"batch_size": (0,)}, r"batch_size must be a tuple of positive integers, got \(0,\)"),
    ],
)
def test_bad_env_options_are_clear_errors(options, message):
    with pytest.raises(ValueError, match=message):
        make_building("single_zone", **options)


def test_stepping_past_the_end_is_a_clear_error():
    env = make_building("single_zone", period=Period(start="08-01", days=1), seed=0)
    td = env.rollout(96)[-1]["next"].set("action", torch.zeros(1, dtype=torch.int64))
    with pytest.raises(RuntimeError, match="past the end"):
        env.step(td)
