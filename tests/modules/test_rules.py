"""Rule-based policies."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_hvac import keys
from torchrl_hvac.modules import ConstantController, OnOffController


def run(policy, temperature, airflow):
    td = TensorDict(
        {keys.SENSOR_TEMPERATURE: torch.tensor(temperature), keys.AIRFLOW: torch.tensor(airflow)},
        [len(temperature)],
    )
    return policy(td)[keys.ACTION]


def test_onoff_deadband():
    policy = OnOffController(1, on_above=23.0, off_below=21.0)
    temps = [[24.0], [22.0], [22.0], [20.0], [20.0], [float("nan")], [float("nan")]]
    flows = [[0.0], [0.0], [0.3], [0.3], [0.0], [0.3], [0.0]]
    # hot->on; in band and off->off; in band and on->on; cold->off; NaN keeps the state
    assert run(policy, temps, flows)[:, 0].tolist() == [1, 0, 1, 0, 0, 1, 0]


def test_onoff_uses_the_top_level_and_checks_thresholds():
    assert run(OnOffController(2, levels=3), [[30.0, 10.0]], [[0.0, 0.0]]).tolist() == [[2, 0]]
    with pytest.raises(ValueError, match="off_below < on_above"):
        OnOffController(1, on_above=20.0, off_below=22.0)


def test_constant_controller():
    assert run(ConstantController(1), [[1.0, 2.0]], [[0.0, 0.0]]).tolist() == [[1, 1]]
    with pytest.raises(ValueError, match="level must be >= 0"):
        ConstantController(-1)
