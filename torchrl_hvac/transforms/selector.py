"""What the controller sees: ``("estimate","zone_temperature")``.

:class:`SensorEstimate` is the plain copy used without fault tolerance (the paper's "DQN"
column): the raw reading, holding the last finite value when a sensor reports NaN.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from torchrl_hvac import keys
from torchrl_hvac.transforms.history import FALLBACK_TEMPERATURE_C


class SensorEstimate(Transform):
    """Copies ``("sensor","zone_temperature")`` to ``("estimate","zone_temperature")``.

    A NaN reading is replaced by the zone's last finite estimate (``fallback_c`` right after
    a reset), so the estimate is always finite.

    Keyword Args:
        fallback_c: estimate for a NaN reading with nothing earlier. Defaults to ``22.0``.

    Examples:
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
        self._last = None

    def _estimate(self, td: TensorDictBase, previous: torch.Tensor) -> TensorDictBase:
        reading = td.get(keys.SENSOR_TEMPERATURE)
        estimate = torch.where(reading.isnan(), previous, reading)
        self._last = estimate
        return td.set(keys.ESTIMATE_TEMPERATURE, estimate)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        reading = tensordict_reset.get(keys.SENSOR_TEMPERATURE)
        previous = torch.full_like(reading, self.fallback_c)
        mask = tensordict.get(keys.RESET, None) if tensordict is not None else None
        if mask is not None and self._last is not None and self._last.shape == reading.shape:
            previous = torch.where(mask.expand_as(reading), previous, self._last)
        return self._estimate(tensordict_reset, previous)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._estimate(next_tensordict, self._last)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reading = tensordict.get(keys.SENSOR_TEMPERATURE)
        return self._estimate(tensordict, torch.full_like(reading, self.fallback_c))

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = observation_spec[keys.SENSOR_TEMPERATURE].shape
        observation_spec[keys.ESTIMATE_TEMPERATURE] = Unbounded(shape=shape)
        return observation_spec
