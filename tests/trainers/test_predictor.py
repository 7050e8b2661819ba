"""train_predictor and the TemperaturePredictor transform."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController, PredictorConfig, PredictorNet
from torchrl_hvac.trainers.data import collect, windows
from torchrl_hvac.trainers.predictor import (
    PredictorTrainingConfig,
    corrupt_histories,
    predictor_rmse,
    train_predictor,
)
from torchrl_hvac.transforms import IIDFault, TemperaturePredictor, make_env


@pytest.fixture(scope="module")
def small_data():
    env = make_building("single_zone", period=Period(start="07-01", days=2), seed=0, step_minutes=1)
    return windows(collect(env, OnOffController(1), 2880, progress=False), k=5, stride=2)


def _config(**kwargs):
    return PredictorTrainingConfig(
        network=PredictorConfig(n_zones=1, k=5, hidden=(64, 64)), progress=False, **kwargs
    )


def test_trained_predictor_beats_the_last_reading_under_faults(small_data):
    result = train_predictor(small_data, _config(epochs=15, fault_p=0.1, patience=None))
    val = small_data[result.metrics["train_windows"] :]
    history = corrupt_histories(val[keys.HISTORY_STATES], 0.1, torch.Generator().manual_seed(0))
    last_reading = history[:, -1, 1:2]
    baseline = (last_reading - val[keys.TRUE_TEMPERATURE]).pow(2).mean().sqrt()
    ours = predictor_rmse(result.net, val, fault_p=0.1, seed=0).mean()
    assert ours < 0.5 * baseline
    assert result.metrics["epochs"] == 15 and len(result.metrics["val/rmse_clean"]) == 1


def test_training_is_deterministic_under_a_seed(small_data):
    a = train_predictor(small_data, _config(epochs=2, seed=3))
    b = train_predictor(small_data, _config(epochs=2, seed=3))
    assert a.metrics["train/loss"] == b.metrics["train/loss"]
    assert all(
        torch.equal(x, y) for x, y in zip(a.net.parameters(), b.net.parameters(), strict=True)
    )


def test_mismatched_network_config_is_a_clear_error(small_data):
    config = PredictorTrainingConfig(network=PredictorConfig(n_zones=4, k=20), progress=False)
    with pytest.raises(
        ValueError, match=r"the data has k=5 .* \(n=1\); the network config has k=20, n=4"
    ):
        train_predictor(small_data, config)


def test_corrupt_histories_touches_only_readings():
    history = torch.full((100, 20, 10), 22.0)
    out = corrupt_histories(history, 0.3, torch.Generator().manual_seed(0))
    changed = out != history
    assert changed[..., 1:5].float().mean().item() == pytest.approx(0.3, abs=0.02)
    assert not changed[..., [0, 5, 6, 7, 8, 9]].any()


@pytest.mark.parametrize("batch_size", [(), (4,)])
def test_transform_inside_make_env(batch_size):
    net = PredictorNet(PredictorConfig(n_zones=4, k=20, hidden=(32,)))
    env = make_env(
        "four_zone",
        faults=[IIDFault(0.2)],
        predictor=net,
        batch_size=batch_size,
        period=Period(start="08-01", days=1),
        seed=0,
    )
    check_env_specs(env, seed=0)
    td = env.rollout(3)
    expected = net(td["next", keys.HISTORY_STATES]).detach()
    assert torch.allclose(td["next", keys.PROPOSAL_PREDICTED], expected)
    assert isinstance(env.transform[3], TemperaturePredictor)
