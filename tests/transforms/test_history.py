"""SensorHistory and SensorEstimate."""

import pytest
import torch
from torchrl.envs import Compose, TransformedEnv

from torchrl_hvac import keys
from torchrl_hvac.modules import ConstantController
from torchrl_hvac.transforms import DropoutFault, SensorEstimate, SensorFault, SensorHistory

from .common import STEPS, TransformContract, building


class TestSensorHistoryContract(TransformContract):
    def make_transform(self):
        return SensorHistory(5)


class TestSensorEstimateContract(TransformContract):
    def make_transform(self):
        return [SensorFault(DropoutFault(0.5), seed=0), SensorEstimate()]


def test_window_is_the_k_minutes_before_the_current_one_oldest_first():
    env = TransformedEnv(building((), step_minutes=1), SensorHistory(5))
    td = env.rollout(12, ConstantController(1))
    window = td["next", keys.HISTORY_STATES][-1]  # [5, 10] at minute 12: minutes 7..11
    expected_temps = td["next", keys.SENSOR_TEMPERATURE][-6:-1]
    assert torch.equal(window[:, 1:5], expected_temps)
    assert torch.allclose(window[:, 0], td["next", keys.HOUR_OF_DAY][-6:-1, 0])
    assert torch.equal(window[:, 5], td["next", keys.OUTDOOR_TEMPERATURE][-6:-1, 0])
    assert (window[:, 6:] == 1.0).all()  # full airflow as a fraction of the maximum
    assert not (window[:, 1:5] == td["next", keys.SENSOR_TEMPERATURE][-1]).all(-1).any()


@pytest.mark.parametrize("k", [4, 15, 20, 40])
@pytest.mark.parametrize("step_minutes", [3, 15])
def test_window_from_blocks_equals_the_per_minute_window(k, step_minutes):
    """k < T, k = T and k > T: built from blocks, the window is the per-minute one."""
    minutes = 120
    faults = dict(seed=4)
    per_minute = TransformedEnv(
        building((2,), step_minutes=1),
        Compose(SensorFault(DropoutFault(0.2), **faults), SensorHistory(k)),
    )
    block = TransformedEnv(
        building((2,), step_minutes=step_minutes),
        Compose(SensorFault(DropoutFault(0.2), **faults), SensorHistory(k)),
    )
    a = per_minute.rollout(minutes, ConstantController(1))
    b = block.rollout(minutes // step_minutes, ConstantController(1))
    windows_1 = a["next", keys.HISTORY_STATES][:, step_minutes - 1 :: step_minutes]
    windows_t = b["next", keys.HISTORY_STATES]
    assert windows_t.shape == (2, minutes // step_minutes, k, 10)
    assert torch.equal(windows_1[..., 0], windows_t[..., 0])  # the clock
    assert torch.equal(windows_1[..., 6:], windows_t[..., 6:])  # the airflow
    # readings: truth differs by float32 rounding between the two steppings
    assert torch.allclose(windows_1[..., 1:6], windows_t[..., 1:6], atol=2e-3)


def test_reset_backfills_with_the_clock_running_back():
    env = TransformedEnv(building(), SensorHistory(4))
    td = env.reset()
    window = td[keys.HISTORY_STATES]
    assert torch.allclose(
        window[:, 0], torch.tensor([24 - 4 / 60, 24 - 3 / 60, 24 - 2 / 60, 24 - 1 / 60])
    )
    assert (window[:, 1:5] == td[keys.SENSOR_TEMPERATURE]).all()


@STEPS
def test_partial_reset_clears_history_only_where_asked(step_minutes):
    env = TransformedEnv(building((2,), step_minutes), SensorHistory(6))
    td = env.reset()
    for _ in range(10):
        td = env.step(td.set("action", torch.ones(2, 4, dtype=torch.int64)))["next"]
    before = td[keys.HISTORY_STATES].clone()
    out = env.reset(td.clone().set(keys.RESET, torch.tensor([[True], [False]])))
    assert torch.equal(out[keys.HISTORY_STATES][1], before[1])
    assert (out[keys.HISTORY_STATES][0, :, 6:] == 0).all()  # fresh: no airflow yet
    assert not torch.equal(out[keys.HISTORY_STATES][0], before[0])


def test_nan_readings_never_leave_history_or_estimate():
    env = TransformedEnv(
        building((4,), step_minutes=1),
        Compose(SensorFault(DropoutFault(0.7), seed=0), SensorHistory(5), SensorEstimate()),
    )
    td = env.rollout(200, ConstantController(0))
    assert td["next", keys.SENSOR_TEMPERATURE].isnan().any()
    assert torch.isfinite(td["next", keys.HISTORY_STATES]).all()
    assert torch.isfinite(td["next", keys.ESTIMATE_TEMPERATURE]).all()
    sensor = td["next", keys.SENSOR_TEMPERATURE]
    estimate = td["next", keys.ESTIMATE_TEMPERATURE]
    finite = ~sensor.isnan()
    assert torch.equal(estimate[finite], sensor[finite])
    b, t, z = (~finite[:, 1:]).nonzero()[0].tolist()  # a NaN after the first minute
    assert estimate[b, t + 1, z] == estimate[b, t, z]  # holds the last estimate


def test_history_and_collect_need_a_bounded_airflow_spec():
    from torchrl.data import Unbounded

    from torchrl_hvac.modules import OnOffController
    from torchrl_hvac.trainers.data import collect

    def unbounded(env):
        spec = env.observation_spec.clone()
        spec[keys.AIRFLOW] = Unbounded(shape=spec[keys.AIRFLOW].shape)
        env.observation_spec = spec
        return env

    message = r"needs a bounded \('hvac', 'airflow'\) spec"
    with pytest.raises(ValueError, match=message):
        TransformedEnv(unbounded(building()), SensorHistory(5)).reset()
    with pytest.raises(ValueError, match=message):
        collect(unbounded(building((), step_minutes=1)), OnOffController(4), 10, progress=False)


def test_history_names_a_missing_key():
    from torchrl_hvac.transforms.history import history_rows

    td = building().reset().exclude(keys.minute_series(keys.OUTDOOR_TEMPERATURE))
    with pytest.raises(KeyError, match=r"SensorHistory needs \('minutes', 'weather'"):
        history_rows(td, torch.ones(4))


def test_history_state_is_a_registered_buffer():
    env = TransformedEnv(building((2,)), SensorHistory(6))
    env.reset()
    state = env.transform.state_dict()
    assert state["_states"].shape == (2, 7, 10)  # the k minutes and the current one
