"""A classical robust filter in the selector's place: the baseline the learned parts must beat.

:class:`HampelEstimate` is the Hampel identifier on the sensor stream: per zone, the median
``m`` and the scaled median absolute deviation ``s = 1.4826 · MAD`` of the k readings in
``("history","states")``; a reading further than ``n_sigmas · max(s, floor_k)`` from ``m`` is
an outlier and is replaced by ``m``. It needs no training and no model, which is why a
skeptical reader asks for it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchrl_hvac import keys
from torchrl_hvac.transforms.selector import EstimateTransform

#: 1 / Φ⁻¹(3/4), which makes the MAD a consistent estimate of a normal standard deviation.
MAD_SCALE = 1.4826


def hampel(
    history: torch.Tensor, reading: torch.Tensor, n_sigmas: float, floor_k: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(outlier [*B, n] bool, estimate [*B, n])`` of readings against history windows.

    A NaN reading counts as an outlier.
    """
    n = reading.shape[-1]
    window = history[..., 1 : 1 + n]
    median = window.median(-2).values
    spread = MAD_SCALE * (window - median.unsqueeze(-2)).abs().median(-2).values
    outlier = ~((reading - median).abs() <= n_sigmas * spread.clamp(min=floor_k))
    return outlier, torch.where(outlier, median, reading)


class HampelEstimate(EstimateTransform):
    """Writes ``("estimate","zone_temperature")``: the reading, or the window median if the
    Hampel identifier flags it; ``("proposal","use_predicted")`` marks the replaced zones.

    Place it where a :class:`~torchrl_hvac.transforms.ProposalSelector` would go (after the
    history, once per control step): ``make_env(..., selector=HampelEstimate())``.

    Keyword Args:
        n_sigmas: the outlier threshold in robust standard deviations. Defaults to ``3.0``.
        floor_k: the least spread assumed, K, so a flat window does not flag sensor noise.
            Defaults to ``0.5``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.transforms.filters import hampel
        >>> history = torch.full((1, 5, 4), 22.0)
        >>> history[0, :, 1] = torch.tensor([21.8, 22.0, 22.1, 22.2, 22.4])
        >>> hampel(history, torch.tensor([[35.0]]), 3.0, 0.5)[1]
        tensor([[22.1000]])
    """

    def __init__(self, *, n_sigmas: float = 3.0, floor_k: float = 0.5):
        if not n_sigmas > 0 or not floor_k >= 0:
            raise ValueError(
                f"HampelEstimate needs n_sigmas > 0 and floor_k >= 0, got {n_sigmas}, {floor_k}"
            )
        super().__init__(
            in_keys=[keys.HISTORY_STATES, keys.SENSOR_TEMPERATURE],
            out_keys=[keys.PROPOSAL_USE_PREDICTED, keys.ESTIMATE_TEMPERATURE],
        )
        self.n_sigmas, self.floor_k = float(n_sigmas), float(floor_k)

    def estimate(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        return hampel(
            keys.require(tensordict, keys.HISTORY_STATES, self),
            keys.require(tensordict, keys.SENSOR_TEMPERATURE, self),
            self.n_sigmas,
            self.floor_k,
        )
