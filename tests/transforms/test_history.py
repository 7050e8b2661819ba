"""SensorHistory and SensorEstimate."""

import torch
from torchrl.envs import Compose, TransformedEnv

from torchrl_hvac import keys
from torchrl_hvac.modules import ConstantController
from torchrl_hvac.transforms import DropoutFault, SensorEstimate, SensorFault, SensorHistory

from .common import TransformContract, building


class TestSensorHistoryContract(TransformContract):
    def make_transform(self):
        return SensorHistory(5)


class TestSensorEstimateContract(TransformContract):
    def make_transform(self):
        return [SensorFault(DropoutFault(0.5), seed=0), SensorEstimate()]


def test_window_is_the_k_minutes_before_the_current_one_oldest_first():
    env = TransformedEnv(building(), SensorHistory(5))
    td = env.rollout(12, ConstantController(1))
    window = td["next", keys.HISTORY_STATES][-1]  # [5, 10] at minute 12: minutes 7..11
    expected_temps = td["next", keys.SENSOR_TEMPERATURE][-6:-1]
    assert torch.equal(window[:, 1:5], expected_temps)
    assert torch.allclose(window[:, 0], td["next", keys.HOUR_OF_DAY][-6:-1, 0])
    assert torch.equal(window[:, 5], td["next", keys.OUTDOOR_TEMPERATURE][-6:-1, 0])
    assert (window[:, 6:] == 1.0).all()  # full airflow as a fraction of the maximum
    assert not (window[:, 1:5] == td["next", keys.SENSOR_TEMPERATURE][-1]).all(-1).any()


def test_reset_backfills_with_the_clock_running_back():
    env = TransformedEnv(building(), SensorHistory(4))
    td = env.reset()
    window = td[keys.HISTORY_STATES]
    assert torch.allclose(
        window[:, 0], torch.tensor([24 - 4 / 60, 24 - 3 / 60, 24 - 2 / 60, 24 - 1 / 60])
    )
    assert (window[:, 1:5] == td[keys.SENSOR_TEMPERATURE]).all()


def test_partial_reset_clears_history_only_where_asked():
    env = TransformedEnv(building((2,)), SensorHistory(6))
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
        building((4,)),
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
