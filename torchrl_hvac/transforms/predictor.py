"""The temperature predictor as a transform: history window in, ``("proposal","predicted")`` out."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from torchrl_hvac import keys


class TemperaturePredictor(Transform):
    """Runs a predictor network on ``("history","states")``; writes ``("proposal","predicted")``.

    The module runs in eval mode under ``torch.no_grad``, batched over the env's batch, once per
    env step (one control step). Place it after the
    :class:`~torchrl_hvac.transforms.SensorHistory`, as :func:`~torchrl_hvac.transforms.make_env`
    does when given ``predictor=``.

    Args:
        module: maps ``[*B, k, 2+2n]`` histories to ``[*B, n]`` temperatures, e.g. a
            :class:`~torchrl_hvac.modules.PredictorNet`.

    Examples:
        >>> from torchrl_hvac.transforms import TemperaturePredictor
        >>> from torchrl_hvac.modules import PredictorConfig, PredictorNet
        >>> from torchrl_hvac.transforms import make_env
        >>> net = PredictorNet(PredictorConfig(n_zones=4, k=20))
        >>> env = make_env("four_zone", predictor=TemperaturePredictor(net), seed=0)
        >>> env.reset()["proposal", "predicted"].shape
        torch.Size([4])
    """

    def __init__(self, module: nn.Module):
        super().__init__(in_keys=[keys.HISTORY_STATES], out_keys=[keys.PROPOSAL_PREDICTED])
        self.module = module.eval()

    def _call(self, tensordict: TensorDictBase) -> TensorDictBase:
        history = keys.require(tensordict, keys.HISTORY_STATES, self)
        self.module.eval()
        with torch.no_grad():
            return tensordict.set(keys.PROPOSAL_PREDICTED, self.module(history))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        history = observation_spec[keys.HISTORY_STATES]
        n = (history.shape[-1] - 2) // 2
        observation_spec[keys.PROPOSAL_PREDICTED] = Unbounded(shape=(*history.shape[:-2], n))
        return observation_spec
