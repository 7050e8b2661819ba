"""HampelEstimate: the robust-filter baseline."""

import torch
from torchrl.envs.utils import check_env_specs

from tests.transforms.common import TransformContract
from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.transforms import HampelEstimate, IIDFault, SensorFault, SensorHistory, make_env
from torchrl_hvac.transforms.filters import hampel


class TestHampelEstimateContract(TransformContract):
    def make_transform(self):
        return [SensorFault(IIDFault(0.3), seed=0), SensorHistory(20), HampelEstimate()]


def test_outliers_are_replaced_by_the_window_median_and_normal_readings_kept():
    history = torch.full((3, 5, 4), 22.0)
    history[:, :, 1] = torch.tensor([21.0, 21.2, 21.4, 21.6, 21.8])
    reading = torch.tensor([[22.1], [35.0], [float("nan")]])
    outlier, estimate = hampel(history, reading, n_sigmas=3.0, floor_k=0.5)
    assert outlier.tolist() == [[False], [True], [True]]
    assert torch.allclose(estimate, torch.tensor([[22.1], [21.4], [21.4]]))


def test_in_make_env_the_estimate_is_far_closer_to_the_truth_than_the_sensor():
    env = make_env(
        "four_zone",
        faults=[IIDFault(0.2)],
        selector=HampelEstimate(),
        period=Period("08-01", 1),
        seed=0,
    )
    check_env_specs(env, seed=0)
    td = env.rollout(40)["next"]
    truth = td[keys.TRUE_TEMPERATURE]
    raw = (td[keys.SENSOR_TEMPERATURE] - truth).abs().mean()
    filtered = (td[keys.ESTIMATE_TEMPERATURE] - truth).abs().mean()
    assert filtered < 0.2 * raw
