"""Shared fixtures: small, fast buildings."""

import pytest
import torch

from torchrl_hvac.envs import Period, make_building


@pytest.fixture
def august_day():
    return Period(start="08-01", days=1)


@pytest.fixture
def four_zone(august_day):
    return make_building("four_zone", period=august_day, seed=0)


def constant_levels(env, level: int) -> torch.Tensor:
    return torch.full(env.action_spec.shape, level, dtype=torch.int64)
