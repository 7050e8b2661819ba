"""Selector pairs, train_selector, selection quality."""

import pytest
import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController, PredictorConfig, PredictorNet, SelectorConfig
from torchrl_hvac.trainers.data import collect, windows, with_faults
from torchrl_hvac.trainers.selector import (
    SelectorTrainingConfig,
    make_pairs,
    selection_quality,
    train_selector,
)
from torchrl_hvac.transforms import IIDFault
from torchrl_hvac.transforms.selector import select

SMALL = SelectorConfig(n_zones=1, k=5, channels=(32, 32, 32, 32), hidden=(64, 64))


@pytest.fixture(scope="module")
def small_data():
    env = make_building("single_zone", period=Period(start="07-01", days=1), seed=0, step_minutes=1)
    return windows(collect(env, OnOffController(1), 1440, progress=False), k=5, stride=2)


def _config(**kwargs):
    return SelectorTrainingConfig(network=SMALL, progress=False, **kwargs)


def test_pairs_follow_the_papers_three_types_in_its_proportions():
    length, n = 50, 4
    histories = torch.full((length, 5, 2 + 2 * n), 22.0)
    truth = torch.full((length, n), 22.0)
    pairs = make_pairs(histories, truth, _config(), torch.Generator().manual_seed(0))
    assert len(pairs) == 10 * length  # 3 + 3 + 4 per window, no predictor
    first_normal = pairs.first == 22.0
    second_normal = pairs.second == 22.0
    assert first_normal.float().mean().item() == pytest.approx(0.3)
    assert second_normal.float().mean().item() == pytest.approx(0.3)
    assert not (first_normal & second_normal).any()
    assert torch.equal(pairs.label[first_normal], torch.zeros_like(pairs.label[first_normal]))
    assert torch.equal(pairs.label[second_normal], torch.ones_like(pairs.label[second_normal]))
    both = ~first_normal & ~second_normal
    closer = ((pairs.second - 22.0).abs() < (pairs.first - 22.0).abs()).long()
    assert torch.equal(pairs.label[both], closer[both])
    # the histories carry IID faults at P_sel = 0.3
    faulty = pairs.history[..., 1 : 1 + n] != 22.0
    assert faulty.float().mean().item() == pytest.approx(0.3, abs=0.02)


def test_run_time_pairs_use_the_predictor():
    length, n = 40, 1
    histories, truth = torch.full((length, 5, 4), 22.0), torch.full((length, n), 22.0)
    predictor = PredictorNet(PredictorConfig(n_zones=1, k=5, hidden=(8,)))
    pairs = make_pairs(histories, truth, _config(), torch.Generator().manual_seed(0), predictor)
    assert len(pairs) == 14 * length
    run_time = pairs[10 * length :]
    assert torch.allclose(run_time.second, predictor(run_time.history).detach())


def test_selector_picks_the_normal_value_on_clear_pairs(small_data):
    result = train_selector(small_data, _config(epochs=3, lr=1e-3))
    val = small_data[result.metrics["train_windows"] :]
    history, truth = val[keys.HISTORY_STATES], val[keys.TRUE_TEMPERATURE]
    hot = torch.full_like(truth, 40.0)
    for first, second, wanted in ((truth, hot, False), (hot, truth, True)):
        logits = result.net(history, first, second)
        assert (logits.argmax(-1).bool() == wanted).float().mean() > 0.99


def test_training_is_deterministic_under_a_seed(small_data):
    a = train_selector(small_data, _config(epochs=1, seed=2))
    b = train_selector(small_data, _config(epochs=1, seed=2))
    assert a.metrics["train/loss"] == b.metrics["train/loss"]
    assert all(
        torch.equal(x, y) for x, y in zip(a.net.parameters(), b.net.parameters(), strict=True)
    )


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match=r"fault probability must be in \[0, 1\], got 1.5"):
        SelectorTrainingConfig(fault_p=1.5)
    with pytest.raises(ValueError, match="at least one paper pair"):
        SelectorTrainingConfig(normal_pairs=0, faulty_pairs=0)


class _Oracle(torch.nn.Module):
    """Logits that prefer whichever proposal a ``truth`` tensor says is closer."""

    def __init__(self, truth):
        super().__init__()
        self.truth = truth

    def forward(self, history, first, second):
        return -torch.stack([(first - self.truth).abs(), (second - self.truth).abs()], -1)


class _Echo(torch.nn.Module):
    def __init__(self, value):
        super().__init__()
        self.value = value

    def forward(self, history):
        return self.value


def test_selection_quality_of_an_oracle_and_of_always_trusting_the_sensor():
    env = make_building("single_zone", period=Period(start="08-01", days=1), seed=0, step_minutes=1)
    trajectory = with_faults(
        collect(env, OnOffController(1), 600, progress=False), IIDFault(0.3), seed=0
    )
    samples = windows(trajectory, k=5)
    truth = samples[keys.TRUE_TEMPERATURE]
    predictor = _Echo(truth + 0.5)
    oracle = selection_quality(_Oracle(truth), predictor, samples)
    assert oracle["closer_pick"] == [1.0] and oracle["let_through"] == [0.0]
    assert oracle["use_predicted"][0] == pytest.approx(oracle["fault_share"][0], abs=0.02)
    trusting = selection_quality(_Oracle(samples[keys.SENSOR_TEMPERATURE]), predictor, samples)
    fault = samples[keys.SENSOR_FAULT]
    far = ((samples[keys.SENSOR_TEMPERATURE] - truth).abs() > 1.0) & fault
    assert trusting["let_through"][0] == pytest.approx((far.sum() / fault.sum()).item())
    assert trusting["use_predicted"] == [0.0]


def test_a_missing_reading_takes_the_prediction():
    reading = torch.tensor([[21.0, float("nan")]])
    predicted = torch.tensor([[25.0, 22.5]])
    use, estimate = select(_Oracle(torch.tensor([[21.0, 30.0]])), None, reading, predicted)
    assert use.tolist() == [[False, True]] and estimate.tolist() == [[21.0, 22.5]]


def test_a_selector_run_that_diverges_from_the_first_epoch_is_a_clear_error(small_data):
    from torchrl_hvac.trainers.fit import TrainingDiverged

    poisoned = small_data.clone()
    poisoned[keys.HISTORY_STATES][:, :, 0] = float("nan")  # NaN hours: NaN logits everywhere
    with pytest.raises(TrainingDiverged, match=r"selector training diverged.*lr=0.0001"):
        train_selector(poisoned[:200], _config(epochs=3))
