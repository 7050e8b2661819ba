"""The temperature predictor network (the paper's MLP), with fixed physical input scaling."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class PredictorConfig:
    """Shape of a :class:`PredictorNet`; the defaults are the paper's table.

    Keyword Args:
        n_zones: n, zones predicted. Defaults to ``4``.
        k: history length in minutes. Defaults to ``20``.
        hidden: hidden layer widths. Defaults to ``(512, 256, 256, 256, 256)``.
        offset_c: T_ofs: the network predicts the deviation from this temperature.
            Defaults to ``22.0``.
    """

    n_zones: int = 4
    k: int = 20
    hidden: tuple[int, ...] = (512, 256, 256, 256, 256)
    offset_c: float = 22.0

    def __post_init__(self):
        if self.n_zones < 1 or self.k < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(
                f"PredictorConfig needs n_zones >= 1, k >= 1 and positive hidden widths, got "
                f"n_zones={self.n_zones}, k={self.k}, hidden={self.hidden}"
            )
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def features(self) -> int:
        """2 + 2n values per history row."""
        return 2 + 2 * self.n_zones


class PredictorNet(nn.Module):
    """MLP ``[(2+2n)·k, 512, 256, 256, 256, 256, n]`` from a history window to T_pre.

    The input is a ``("history","states")`` window ``[*B, k, 2 + 2n]``; the output the current
    temperature of each zone, ``[*B, n]`` in °C, as ``offset_c`` plus what the last layer says
    (the paper's loss ``‖(T_pre + T_ofs) − T‖²``). Inputs are scaled by fixed constants before
    the first layer: hour / 24, temperatures as (T − offset_c) / 10 K, airflow as is.

    Args:
        config: the shape. Defaults to :class:`PredictorConfig` ``()``.

    Examples:
        >>> net = PredictorNet(PredictorConfig(n_zones=4, k=20))
        >>> net(torch.full((3, 20, 10), 22.0)).shape
        torch.Size([3, 4])
    """

    def __init__(self, config: PredictorConfig | None = None):
        super().__init__()
        self.config = config if config is not None else PredictorConfig()
        c = self.config
        widths = [c.features * c.k, *c.hidden, c.n_zones]
        layers: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
            layers.append(nn.Linear(a, b))
            if i < len(widths) - 2:
                layers.append(nn.ReLU())
        self.mlp = nn.Sequential(*layers)
        n = c.n_zones
        scale = torch.ones(c.features)
        shift = torch.zeros(c.features)
        scale[0] = 24.0
        scale[1 : 2 + n] = 10.0
        shift[1 : 2 + n] = c.offset_c
        self.register_buffer("input_shift", shift)
        self.register_buffer("input_scale", scale)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        c = self.config
        if history.shape[-2:] != (c.k, c.features):
            raise ValueError(
                f"PredictorNet(n_zones={c.n_zones}, k={c.k}) expects histories [..., {c.k}, "
                f"{c.features}], got {tuple(history.shape)}"
            )
        x = (history - self.input_shift) / self.input_scale
        return self.mlp(x.flatten(-2)) + c.offset_c
