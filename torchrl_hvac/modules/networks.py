"""The predictor (the paper's MLP) and the proposal selector (its Conv1d classifier).

Both read a ``("history","states")`` window ``[*B, k, 2 + 2n]`` (hour, n readings, outdoor
temperature, n airflow fractions per row, oldest first) and scale it by fixed physical
constants before the first layer, so no statistics have to travel with a checkpoint.

Zone readings enter relative to a per-zone *reference*: by default the median of the zone's k
readings in the window, which stays on the true temperature while fewer than half the readings
are faulty; ``reference="fixed"`` uses the paper's constant T_ofs = 22 °C instead, and
``reference="last"`` the window's newest row held near the median (a closed-loop window's
newest row is the loop's estimate). Relative readings are squashed (clipped to ±3 K for the
predictor, ``sign·log1p|x|`` for the selector) so that one reading 20 K off cannot swamp the
first layer. docs/predictor.md gives the measurements behind this default.
"""

from __future__ import annotations

import torch
from torch import nn

from torchrl_hvac.configs import (  # noqa: F401  (re-exported: their historical home)
    REFERENCES,
    PredictorConfig,
    QNetConfig,
    SelectorConfig,
    _check_reference,
)


def seeded(make, seed: int):
    """``make()`` with torch's global RNG seeded by ``seed`` and restored afterwards.

    Layers initialise from the global RNG; forking it makes a network a function of the seed
    without touching the caller's random state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return make()


def _check_history(history: torch.Tensor, k: int, features: int, name: str) -> None:
    if history.shape[-2:] != (k, features):
        raise ValueError(
            f"{name} expects histories [..., {k}, {features}], got {tuple(history.shape)}"
        )


class _HistoryScaling(nn.Module):
    """Fixed input scaling of a history window, and the per-zone reference temperature."""

    def __init__(self, n_zones: int, reference: str, offset_c: float, last_within_k: float = 0.5):
        super().__init__()
        _check_reference(reference)
        self.n_zones, self.reference, self.offset_c = n_zones, reference, float(offset_c)
        self.last_within_k = float(last_within_k)
        features = 2 + 2 * n_zones
        shift, scale = torch.zeros(features), torch.ones(features)
        scale[0] = 24.0
        shift[1 : 2 + n_zones] = offset_c
        scale[1 : 2 + n_zones] = 10.0
        self.register_buffer("input_shift", shift)
        self.register_buffer("input_scale", scale)

    def zone_reference(self, history: torch.Tensor) -> torch.Tensor:
        """``[*B, n]``: the window median per zone, its newest reading (held within
        ``last_within_k`` of the median), or T_ofs."""
        readings = history[..., 1 : 1 + self.n_zones]
        if self.reference == "fixed":
            return torch.full_like(readings[..., 0, :], self.offset_c)
        median = readings.median(-2).values
        if self.reference == "median":
            return median
        step = (readings[..., -1, :] - median).clamp(-self.last_within_k, self.last_within_k)
        return median + step

    def forward(self, history: torch.Tensor, reference: torch.Tensor, squash) -> torch.Tensor:
        x = (history - self.input_shift) / self.input_scale
        if self.reference != "fixed":
            readings = history[..., 1 : 1 + self.n_zones] - reference.unsqueeze(-2)
            x = torch.cat([x[..., :1], squash(readings), x[..., 1 + self.n_zones :]], -1)
        return x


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
        >>> import torch
        >>> from torchrl_hvac.configs import PredictorConfig
        >>> from torchrl_hvac.modules import PredictorNet
        >>> net = PredictorNet(PredictorConfig(n_zones=4, k=20))
        >>> net(torch.full((3, 20, 10), 22.0)).shape
        torch.Size([3, 4])
    """

    def __init__(self, config: PredictorConfig | None = None):
        super().__init__()
        self.config = config if config is not None else PredictorConfig()
        c = self.config
        self.scaling = _HistoryScaling(c.n_zones, c.reference, c.offset_c, c.last_within_k)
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
        >>> import torch
        >>> from torchrl_hvac.configs import SelectorConfig
        >>> from torchrl_hvac.modules import SelectorNet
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
        if self.config.reference != "fixed":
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


class QNet(nn.Module):
    """The DQN's MLP ``[9+n, 50, 100, 200, 400, mⁿ]``: one Q-value per joint action.

    Wrap it in TorchRL's ``QValueActor`` (as :func:`~torchrl_hvac.trainers.dqn.make_dqn_trainer`
    does) to act.

    Args:
        config: the shape. Defaults to :class:`QNetConfig` ``()``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.configs import QNetConfig
        >>> from torchrl_hvac.modules import QNet
        >>> QNet(QNetConfig(n_observations=13, n_actions=16))(torch.zeros(2, 13)).shape
        torch.Size([2, 16])
    """

    def __init__(self, config: QNetConfig | None = None):
        super().__init__()
        self.config = config if config is not None else QNetConfig()
        c = self.config
        if c.zone_columns:
            self._build_factored(c)
            return
        if not c.dueling:
            self.mlp = _mlp([c.n_observations, *c.hidden, c.n_actions])
            return
        self.trunk = nn.Sequential(_mlp([c.n_observations, *c.hidden]), nn.ReLU())
        self.value = nn.Linear(c.hidden[-1], 1)
        self.advantage = nn.Linear(c.hidden[-1], c.n_actions)

    def _build_factored(self, c: QNetConfig) -> None:
        n, m = c.factored_zones, c.zone_levels
        zone = torch.tensor(c.zone_columns)
        own = set(zone.flatten().tolist())
        others = [i for i in range(c.n_observations) if i not in own]
        shared = torch.tensor(others, dtype=torch.long)
        self.register_buffer("shared_columns", shared, persistent=False)
        self.register_buffer("zone_columns", zone, persistent=False)
        self.register_buffer("zone_one_hot", torch.eye(n), persistent=False)
        # each joint action's per-zone levels, in the env's own encoding
        from torchrl_hvac.transforms.actions import JointAction  # (transforms import modules)

        digits = JointAction(n, m).to_levels(torch.arange(c.n_actions))
        self.register_buffer("digits", digits, persistent=False)
        self.zone_mlp = _mlp([len(shared) + zone.shape[-1] + n, *c.hidden, m])

    def zone_values(self, observation: torch.Tensor) -> torch.Tensor:
        """A factored network's values per zone and level, ``[*B, n, m]``."""
        n = self.config.factored_zones
        batch = observation.shape[:-1]
        shared = observation[..., self.shared_columns].unsqueeze(-2).expand(*batch, n, -1)
        own = observation[..., self.zone_columns]
        one_hot = self.zone_one_hot.expand(*batch, n, n)
        return self.zone_mlp(torch.cat([shared, own, one_hot], dim=-1))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        if self.config.zone_columns:
            values = self.zone_values(observation)
            zones = torch.arange(self.config.factored_zones, device=observation.device)
            return values[..., zones, self.digits].sum(-1)
        if not self.config.dueling:
            return self.mlp(observation)
        h = self.trunk(observation)
        advantage = self.advantage(h)
        return self.value(h) + advantage - advantage.mean(-1, keepdim=True)
