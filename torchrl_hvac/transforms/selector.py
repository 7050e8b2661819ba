"""What the controller sees: ``("estimate","zone_temperature")``.

:class:`SensorEstimate` is the plain copy used without fault tolerance (the paper's "DQN"
column): the raw reading, holding the last finite value when a sensor reports NaN.
:class:`ProposalSelector` is the paper's selector (the "FTF" column): per zone it chooses
between the raw reading and the predictor's ``("proposal","predicted")``.
"""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform
from torchrl.envs.transforms.utils import _get_reset

from torchrl_hvac import keys
from torchrl_hvac.transforms.history import FALLBACK_TEMPERATURE_C


class SensorEstimate(Transform):
    """Copies ``("sensor","zone_temperature")`` to ``("estimate","zone_temperature")``.

    A NaN reading is replaced by the zone's last finite estimate (``fallback_c`` right after
    a reset), so the estimate is always finite.

    Keyword Args:
        fallback_c: estimate for a NaN reading with nothing earlier. Defaults to ``22.0``.

    Examples:
        >>> from torchrl_hvac.transforms import SensorEstimate
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_hvac.envs import make_building
        >>> env = TransformedEnv(make_building("single_zone", seed=0), SensorEstimate())
        >>> td = env.reset()
        >>> bool((td["estimate", "zone_temperature"] == td["sensor", "zone_temperature"]).all())
        True
    """

    def __init__(self, *, fallback_c: float = FALLBACK_TEMPERATURE_C):
        super().__init__(in_keys=[keys.SENSOR_TEMPERATURE], out_keys=[keys.ESTIMATE_TEMPERATURE])
        self.fallback_c = float(fallback_c)
        self.register_buffer("_last", None)  # the last estimate, per building

    def _estimate(self, td: TensorDictBase, previous: torch.Tensor) -> TensorDictBase:
        reading = keys.require(td, keys.SENSOR_TEMPERATURE, self)
        estimate = torch.where(reading.isnan(), previous, reading)
        self._last = estimate
        return td.set(keys.ESTIMATE_TEMPERATURE, estimate)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        reading = keys.require(tensordict_reset, keys.SENSOR_TEMPERATURE, self)
        previous = torch.full_like(reading, self.fallback_c)
        partial = tensordict is not None and tensordict.get(keys.RESET, None) is not None
        if partial and self._last is not None and self._last.shape == reading.shape:
            mask = _get_reset(keys.RESET, tensordict)
            previous = torch.where(mask.unsqueeze(-1).expand_as(reading), previous, self._last)
        return self._estimate(tensordict_reset, previous)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._estimate(next_tensordict, self._last)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reading = keys.require(tensordict, keys.SENSOR_TEMPERATURE, self)
        return self._estimate(tensordict, torch.full_like(reading, self.fallback_c))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec[keys.SENSOR_TEMPERATURE].shape
        observation_spec[keys.ESTIMATE_TEMPERATURE] = Unbounded(shape=shape)
        return observation_spec


@torch.no_grad()
def select(
    selector: nn.Module, history: torch.Tensor, reading: torch.Tensor, predicted: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """The run-time choice: ``(use_predicted [*B, n] bool, estimate [*B, n])``.

    A missing (NaN) reading always takes the prediction.
    """
    missing = reading.isnan()
    logits = selector(history, torch.where(missing, predicted, reading), predicted)
    use_predicted = (logits[..., 1] > logits[..., 0]) | missing
    return use_predicted, torch.where(use_predicted, predicted, reading)


class EstimateTransform(Transform, metaclass=abc.ABCMeta):
    """Base of the transforms that choose the controller's estimate per zone.

    Subclasses implement :meth:`estimate` ``(tensordict) -> (use_other [*B, n] bool,
    estimate [*B, n])``; this class writes ``("proposal","use_predicted")`` and
    ``("estimate","zone_temperature")`` on every step and reset, and declares their specs.
    """

    @abc.abstractmethod
    def estimate(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """``(use_other [*B, n] bool, estimate [*B, n])`` for one observation."""

    def _call(self, tensordict: TensorDictBase) -> TensorDictBase:
        use_other, estimate = self.estimate(tensordict)
        tensordict.set(keys.PROPOSAL_USE_PREDICTED, use_other)
        return tensordict.set(keys.ESTIMATE_TEMPERATURE, estimate)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec[keys.SENSOR_TEMPERATURE].shape
        observation_spec[keys.PROPOSAL_USE_PREDICTED] = Binary(
            n=shape[-1], shape=shape, dtype=torch.bool
        )
        observation_spec[keys.ESTIMATE_TEMPERATURE] = Unbounded(shape=shape)
        return observation_spec


class ProposalSelector(EstimateTransform):
    """Chooses, per zone, the raw reading or the prediction as the controller's estimate.

    Reads ``("history","states")``, ``("sensor","zone_temperature")`` and
    ``("proposal","predicted")`` (so it goes after a
    :class:`~torchrl_hvac.transforms.TemperaturePredictor`); writes
    ``("proposal","use_predicted")`` and ``("estimate","zone_temperature")``. The module runs in
    eval mode under ``torch.no_grad``, batched; a NaN reading always takes the prediction.

    Args:
        module: maps ``(history [*B, k, 2+2n], raw [*B, n], predicted [*B, n])`` to logits
            ``[*B, n, 2]`` (index 1: use the prediction), e.g. a
            :class:`~torchrl_hvac.modules.SelectorNet`.

    Examples:
        >>> from torchrl_hvac.transforms import ProposalSelector
        >>> from torchrl_hvac.modules import PredictorNet, SelectorNet
        >>> from torchrl_hvac.transforms import make_env
        >>> env = make_env("four_zone", predictor=PredictorNet(),
        ...                selector=ProposalSelector(SelectorNet()), seed=0)
        >>> env.reset()["proposal", "use_predicted"].shape
        torch.Size([4])
    """

    def __init__(self, module: nn.Module):
        super().__init__(
            in_keys=[keys.HISTORY_STATES, keys.SENSOR_TEMPERATURE, keys.PROPOSAL_PREDICTED],
            out_keys=[keys.PROPOSAL_USE_PREDICTED, keys.ESTIMATE_TEMPERATURE],
        )
        self.module = module.eval()

    def estimate(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        self.module.eval()
        return select(
            self.module,
            keys.require(tensordict, keys.HISTORY_STATES, self),
            keys.require(tensordict, keys.SENSOR_TEMPERATURE, self),
            keys.require(tensordict, keys.PROPOSAL_PREDICTED, self),
        )
