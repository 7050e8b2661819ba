"""The predictor (the paper's MLP) and the proposal selector (its Conv1d classifier).

Both read a ``("history","states")`` window ``[*B, k, 2 + 2n]`` (hour, n readings, outdoor
temperature, n airflow fractions per row, oldest first) and scale it by fixed physical
constants before the first layer, so no statistics have to travel with a checkpoint.

Zone readings enter relative to a per-zone *reference*: by default the median of the zone's k
readings in the window, which stays on the true temperature while fewer than half the readings
are faulty; ``reference="fixed"`` uses the paper's constant T_ofs = 22 °C instead. Relative
readings are squashed (clipped to ±3 K for the predictor, ``sign·log1p|x|`` for the selector) so
that one reading 20 K off cannot swamp the first layer. docs/predictor.md gives the measurements
behind this default.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

REFERENCES = ("median", "fixed")


def seeded(make, seed: int):
    """``make()`` with torch's global RNG seeded by ``seed`` and restored afterwards.

    Layers initialise from the global RNG; forking it makes a network a function of the seed
    without touching the caller's random state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return make()


def _check_reference(reference: str) -> None:
    if reference not in REFERENCES:
        raise ValueError(f"reference must be one of {REFERENCES}, got {reference!r}")


def _check_history(history: torch.Tensor, k: int, features: int, name: str) -> None:
    if history.shape[-2:] != (k, features):
        raise ValueError(
            f"{name} expects histories [..., {k}, {features}], got {tuple(history.shape)}"
        )


class _HistoryScaling(nn.Module):
    """Fixed input scaling of a history window, and the per-zone reference temperature."""

    def __init__(self, n_zones: int, reference: str, offset_c: float):
        super().__init__()
        _check_reference(reference)
        self.n_zones, self.reference, self.offset_c = n_zones, reference, float(offset_c)
        features = 2 + 2 * n_zones
        shift, scale = torch.zeros(features), torch.ones(features)
        scale[0] = 24.0
        shift[1 : 2 + n_zones] = offset_c
        scale[1 : 2 + n_zones] = 10.0
        self.register_buffer("input_shift", shift)
        self.register_buffer("input_scale", scale)

    def zone_reference(self, history: torch.Tensor) -> torch.Tensor:
        """``[*B, n]``: the window median per zone, or T_ofs."""
        readings = history[..., 1 : 1 + self.n_zones]
        if self.reference == "median":
            return readings.median(-2).values
        return torch.full_like(readings[..., 0, :], self.offset_c)

    def forward(self, history: torch.Tensor, reference: torch.Tensor, squash) -> torch.Tensor:
        x = (history - self.input_shift) / self.input_scale
        if self.reference == "median":
            readings = history[..., 1 : 1 + self.n_zones] - reference.unsqueeze(-2)
            x = torch.cat([x[..., :1], squash(readings), x[..., 1 + self.n_zones :]], -1)
        return x


@dataclass(frozen=True)
class PredictorConfig:
    """Shape of a :class:`PredictorNet`; the defaults are the paper's table.

    Keyword Args:
        n_zones: n, zones predicted. Defaults to ``4``.
        k: history length in minutes. Defaults to ``20``.
        hidden: hidden layer widths. Defaults to ``(512, 256, 256, 256, 256)``.
        offset_c: T_ofs, the paper's fixed reference (used when ``reference="fixed"``, and
            to scale absolute temperatures). Defaults to ``22.0``.
        reference: what the network predicts the deviation from: ``"median"`` (the window's
            median reading per zone) or ``"fixed"`` (T_ofs, the paper). Defaults to
            ``"median"``.
        clip_k: relative readings are clipped to ±``clip_k`` K. Defaults to ``3.0``.
    """

    n_zones: int = 4
    k: int = 20
    hidden: tuple[int, ...] = (512, 256, 256, 256, 256)
    offset_c: float = 22.0
    reference: str = "median"
    clip_k: float = 3.0

    def __post_init__(self):
        if self.n_zones < 1 or self.k < 1 or not self.hidden or min(self.hidden) < 1:
            raise ValueError(
                f"PredictorConfig needs n_zones >= 1, k >= 1 and positive hidden widths, got "
                f"n_zones={self.n_zones}, k={self.k}, hidden={self.hidden}"
            )
        _check_reference(self.reference)
        if not self.clip_k > 0:
            raise ValueError(f"clip_k must be > 0 K, got {self.clip_k}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def features(self) -> int:
        """2 + 2n values per history row."""
        return 2 + 2 * self.n_zones


def _mlp(widths: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(widths) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class PredictorNet(nn.Module):
    """MLP ``[(2+2n)·k, 512, 256, 256, 256, 256, n]`` from a history window to T_pre.

    The output is the current temperature of each zone, ``[*B, n]`` in °C: the reference
    (window median, or T_ofs) plus what the last layer says — the paper's loss
    ``‖(T_pre + T_ofs) − T‖²`` with the offset made per zone.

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
        self.scaling = _HistoryScaling(c.n_zones, c.reference, c.offset_c)
        self.mlp = _mlp([c.features * c.k, *c.hidden, c.n_zones])

    def _squash(self, relative: torch.Tensor) -> torch.Tensor:
        return relative.clamp(-self.config.clip_k, self.config.clip_k)

    def forward(self, history: torch.Tensor) -> torch.Tensor:
        c = self.config
        _check_history(history, c.k, c.features, f"PredictorNet(n_zones={c.n_zones}, k={c.k})")
        reference = self.scaling.zone_reference(history)
        x = self.scaling(history, reference, self._squash)
        return self.mlp(x.flatten(-2)) + reference


def _signed_log1p(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.log1p(x.abs())


@dataclass(frozen=True)
class SelectorConfig:
    """Shape of a :class:`SelectorNet`; the widths are the paper's table.

    Keyword Args:
        n_zones: n. Defaults to ``4``.
        k: history length in minutes. Defaults to ``20``.
        channels: Conv1d output channels (the input has 2 + 2n). Defaults to
            ``(512, 256, 256, 128)``.
        hidden: fully connected widths after the 2n proposals are concatenated.
            Defaults to ``(256, 256, 256)``.
        kernel_size: Conv1d kernel, minutes (the paper does not say). Defaults to ``3``.
        stride: Conv1d stride: 2 halves the sequence at every layer, which keeps training
            on 2 CPU cores to minutes (the paper does not say). Defaults to ``2``.
        offset_c: T_ofs, used to scale absolute temperatures. Defaults to ``22.0``.
        reference: ``"median"`` or ``"fixed"``, as in :class:`PredictorConfig`; proposals are
            measured from the same reference. Defaults to ``"median"``.
    """

    n_zones: int = 4
    k: int = 20
    channels: tuple[int, ...] = (512, 256, 256, 128)
    hidden: tuple[int, ...] = (256, 256, 256)
    kernel_size: int = 3
    stride: int = 2
    offset_c: float = 22.0
    reference: str = "median"

    def __post_init__(self):
        widths = (*self.channels, *self.hidden)
        if self.n_zones < 1 or self.k < 1 or not self.channels or not self.hidden:
            raise ValueError(
                f"SelectorConfig needs n_zones >= 1, k >= 1, conv channels and hidden widths, "
                f"got n_zones={self.n_zones}, k={self.k}, channels={self.channels}, "
                f"hidden={self.hidden}"
            )
        if min(widths) < 1 or self.kernel_size < 1 or self.stride < 1:
            raise ValueError(
                f"widths, kernel_size and stride must be positive, got channels="
                f"{self.channels}, hidden={self.hidden}, kernel_size={self.kernel_size}, "
                f"stride={self.stride}"
            )
        _check_reference(self.reference)
        object.__setattr__(self, "channels", tuple(int(c) for c in self.channels))
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))

    @property
    def features(self) -> int:
        """2 + 2n values per history row (the first layer's input channels)."""
        return 2 + 2 * self.n_zones


class SelectorNet(nn.Module):
    """Scores two temperature proposals per zone against the recent history.

    Four Conv1d layers (``2+2n → 512 → 256 → 256 → 128``, ReLU) read the window as ``2 + 2n``
    channels over k minutes; their flattened features, concatenated with the 2n proposals,
    go through fully connected layers ``256, 256, 256`` (ReLU) to ``2n`` outputs: two logits per
    zone, ``[*B, n, 2]``, index 0 for the first proposal (the raw reading at run time) and 1 for
    the second (the prediction).

    Args:
        config: the shape. Defaults to :class:`SelectorConfig` ``()``.

    Examples:
        >>> net = SelectorNet(SelectorConfig(n_zones=4, k=20))
        >>> history = torch.full((3, 20, 10), 22.0)
        >>> net(history, torch.full((3, 4), 22.0), torch.full((3, 4), 35.0)).shape
        torch.Size([3, 4, 2])
    """

    def __init__(self, config: SelectorConfig | None = None):
        super().__init__()
        self.config = config if config is not None else SelectorConfig()
        c = self.config
        self.scaling = _HistoryScaling(c.n_zones, c.reference, c.offset_c)
        layers: list[nn.Module] = []
        length, width = c.k, c.features
        for channels in c.channels:
            layers += [
                nn.Conv1d(width, channels, c.kernel_size, c.stride, padding=c.kernel_size // 2),
                nn.ReLU(),
            ]
            length = (length + 2 * (c.kernel_size // 2) - c.kernel_size) // c.stride + 1
            width = channels
        self.conv = nn.Sequential(*layers)
        self.head = _mlp([width * length + 2 * c.n_zones, *c.hidden, 2 * c.n_zones])

    def _squash(self, relative: torch.Tensor) -> torch.Tensor:
        if self.config.reference == "median":
            return _signed_log1p(relative)
        return relative / self.scaling.input_scale[1]

    def forward(
        self, history: torch.Tensor, first: torch.Tensor, second: torch.Tensor
    ) -> torch.Tensor:
        c = self.config
        _check_history(history, c.k, c.features, f"SelectorNet(n_zones={c.n_zones}, k={c.k})")
        batch = history.shape[:-2]
        reference = self.scaling.zone_reference(history)
        x = self.scaling(history, reference, self._squash).reshape(-1, c.k, c.features)
        features = x.transpose(-1, -2)
        for layer in self.conv:
            conv = isinstance(layer, nn.Conv1d)
            features = _conv1d_as_gemm(layer, features) if conv else layer(features)
        features = features.flatten(1)
        proposals = torch.stack([first, second], -1).expand(*batch, c.n_zones, 2)
        relative = self._squash(proposals - reference.unsqueeze(-1)).reshape(-1, 2 * c.n_zones)
        logits = self.head(torch.cat([features, relative], -1))
        return logits.reshape(*batch, c.n_zones, 2)


def _conv1d_as_gemm(layer: nn.Conv1d, x: torch.Tensor) -> torch.Tensor:
    """``layer(x)`` for ``x`` ``[B, C, L]`` as one matrix product over the unfolded windows.

    The same weights and sums as ``nn.Conv1d``; for the selector's small inputs (a 20-minute
    window, a few buildings) it runs about twice as fast as torch's CPU convolution, whose
    per-call set-up dominates at this size (``benchmarks/evaluation_speed.py``).
    """
    (k,), (stride,), (padding,) = layer.kernel_size, layer.stride, layer.padding
    windows = nn.functional.pad(x, (padding, padding)).unfold(2, k, stride)  # [B, C, L', k]
    batch, channels, length, _ = windows.shape
    columns = windows.permute(0, 2, 1, 3).reshape(batch * length, channels * k)
    weight = layer.weight.view(layer.out_channels, channels * k)
    out = columns @ weight.T if layer.bias is None else torch.addmm(layer.bias, columns, weight.T)
    return out.view(batch, length, layer.out_channels).transpose(1, 2)


@dataclass(frozen=True)
class QNetConfig:
    """Shape of a :class:`QNet`; the defaults are the paper's four-zone table.

    Keyword Args:
        n_observations: inputs, 9 + n for the paper's state. Defaults to ``13``.
        n_actions: outputs, mⁿ joint airflow settings. Defaults to ``16``.
        hidden: hidden widths. Defaults to ``(50, 100, 200, 400)``.
    """

    n_observations: int = 13
    n_actions: int = 16
    hidden: tuple[int, ...] = (50, 100, 200, 400)

    def __post_init__(self):
        if self.n_observations < 1 or self.n_actions < 2 or min(self.hidden, default=1) < 1:
            raise ValueError(
                f"QNetConfig needs n_observations >= 1, n_actions >= 2 and positive widths, "
                f"got {self.n_observations}, {self.n_actions}, {self.hidden}"
            )
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))


class QNet(nn.Module):
    """The DQN's MLP ``[9+n, 50, 100, 200, 400, mⁿ]``: one Q-value per joint action.

    Wrap it in TorchRL's ``QValueActor`` (as :func:`~torchrl_hvac.trainers.dqn.make_dqn_trainer`
    does) to act.

    Args:
        config: the shape. Defaults to :class:`QNetConfig` ``()``.

    Examples:
        >>> QNet(QNetConfig(n_observations=13, n_actions=16))(torch.zeros(2, 13)).shape
        torch.Size([2, 16])
    """

    def __init__(self, config: QNetConfig | None = None):
        super().__init__()
        self.config = config if config is not None else QNetConfig()
        c = self.config
        self.mlp = _mlp([c.n_observations, *c.hidden, c.n_actions])

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.mlp(observation)
