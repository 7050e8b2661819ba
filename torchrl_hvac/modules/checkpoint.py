"""Checkpoints: weights plus the config that built them, written atomically, read safely."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch
from torch import nn

from torchrl_hvac._io import atomic_write, read_torch
from torchrl_hvac.modules.networks import (
    PredictorConfig,
    PredictorNet,
    QNet,
    QNetConfig,
    SelectorConfig,
    SelectorNet,
)

_KINDS = {
    "predictor": (PredictorNet, PredictorConfig),
    "selector": (SelectorNet, SelectorConfig),
    "qnet": (QNet, QNetConfig),
}
_TUPLE_FIELDS = ("hidden", "channels", "setpoints_c")


def save_checkpoint(
    path: str | Path, net: nn.Module, meta: dict | None = None, *, half: bool = False
) -> Path:
    """Writes ``net``'s weights and config to ``path`` atomically.

    Args:
        path: the file.
        net: a :class:`~torchrl_hvac.modules.PredictorNet`,
            :class:`~torchrl_hvac.modules.SelectorNet` or :class:`~torchrl_hvac.modules.QNet`.
        meta: JSON-able facts to keep with it (building preset, training data...).
            Defaults to ``None``.

    Keyword Args:
        half: store floating-point weights as float16, halving the file (the shipped
            pretrained weights); :func:`load_checkpoint` returns float32 either way.
            Defaults to ``False``.
    """
    kind = next((k for k, (cls, _) in _KINDS.items() if isinstance(net, cls)), None)
    if kind is None:
        raise TypeError(f"cannot checkpoint a {type(net).__name__}: expected one of {list(_KINDS)}")
    payload = {
        "kind": kind,
        "config": dataclasses.asdict(net.config),
        "state_dict": {
            name: t.half() if half and t.is_floating_point() else t
            for name, t in net.state_dict().items()
        },
        "meta": dict(meta or {}),
    }
    return atomic_write(path, lambda tmp: torch.save(payload, tmp))


def load_checkpoint(
    path: str | Path,
    *,
    n_zones: int | None = None,
    k: int | None = None,
    kind: str | None = None,
) -> tuple[nn.Module, dict]:
    """Rebuilds a network from a checkpoint: ``(net, meta)``, the net in eval mode.

    Keyword Args:
        kind: if given, ``"predictor"``, ``"selector"`` or ``"qnet"``, what the checkpoint
            must hold.
            Defaults to ``None``.
        n_zones: if given, the number of zones the checkpoint must be for. Defaults to ``None``.
        k: if given, the history length it must be for. Defaults to ``None``.

    Raises:
        ValueError: for a missing or foreign file, a checkpoint of another kind, or one made
            for another n or k.
    """
    path = Path(path)
    payload = read_torch(path, "checkpoint")
    try:
        net_type, config_type = _KINDS[payload["kind"]]
        config = payload["config"]
        tuples = {name: tuple(config[name]) for name in _TUPLE_FIELDS if name in config}
        config = config_type(**{**config, **tuples})
    except (KeyError, TypeError) as err:
        raise ValueError(
            f"{str(path)!r} is not a torchrl-hvac checkpoint: bad or missing entry {err}"
        ) from None
    if kind is not None and payload["kind"] != kind:
        raise ValueError(f"checkpoint {str(path)!r} holds a {payload['kind']}, expected a {kind}")
    meta = payload["meta"]
    for name, wanted in (("n_zones", n_zones), ("k", k)):
        have = getattr(config, name, meta.get(name))  # a Q-network keeps n_zones in meta
        if wanted is not None and have != wanted:
            raise ValueError(
                f"checkpoint {str(path)!r} was made for {name}={have}, expected {name}={wanted}"
            )
    net = net_type(config)
    net.load_state_dict(payload["state_dict"])
    return net.eval(), meta
