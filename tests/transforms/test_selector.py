"""ProposalSelector inside a stack, and make_env with predictor and selector."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from tests.transforms.common import TransformContract
from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.modules import PredictorConfig, PredictorNet, SelectorConfig, SelectorNet
from torchrl_hvac.transforms import (
    IIDFault,
    ProposalSelector,
    SensorFault,
    SensorHistory,
    TemperaturePredictor,
    make_env,
)


def _nets(seed=0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        predictor = PredictorNet(PredictorConfig(n_zones=4, k=20, hidden=(32,)))
        selector = SelectorNet(SelectorConfig(n_zones=4, k=20, channels=(8,) * 4, hidden=(16,)))
    return predictor, selector


class TestProposalSelectorContract(TransformContract):
    def make_transform(self):
        predictor, selector = _nets()
        return [
            SensorFault(IIDFault(0.3), seed=0),
            SensorHistory(20),
            TemperaturePredictor(predictor),
            ProposalSelector(selector),
        ]


@pytest.mark.parametrize("batch_size", [(), (3,)])
def test_make_env_with_predictor_and_selector(batch_size):
    predictor, selector = _nets()
    env = make_env(
        "four_zone",
        faults=[IIDFault(0.3)],
        predictor=predictor,
        selector=selector,
        batch_size=batch_size,
        period=Period(start="08-01", days=1),
        seed=0,
    )
    check_env_specs(env, seed=0)
    td = env.rollout(3)["next"]
    use = td[keys.PROPOSAL_USE_PREDICTED]
    expected = torch.where(use, td[keys.PROPOSAL_PREDICTED], td[keys.SENSOR_TEMPERATURE])
    assert torch.equal(td[keys.ESTIMATE_TEMPERATURE], expected)
    logits = selector(
        td[keys.HISTORY_STATES], td[keys.SENSOR_TEMPERATURE], td[keys.PROPOSAL_PREDICTED]
    )
    assert torch.equal(use, logits[..., 1] > logits[..., 0])


def test_a_selector_network_without_a_predictor_is_a_clear_error():
    with pytest.raises(ValueError, match="pass predictor= too"):
        make_env("four_zone", selector=_nets()[1])
