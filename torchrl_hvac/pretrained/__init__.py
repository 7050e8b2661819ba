"""Pretrained predictor and selector weights for the RC presets, and their measured quality.

The weights ship with the package (float16, a few MB). ``make pretrained-dqn`` trains the DQN
weights (``<preset>_qnet.pt``): the tuned recipe (:data:`torchrl_hvac.configs.TUNED_DQN`, five
airflow levels, the tariff observation, with :data:`~torchrl_hvac.configs.RC_DQN` on top: its
frames and seed, the walls' temperature in the observation and the bound's shadow prices as a
reward potential); the checkpoint's metadata holds the training settings and the validation result
of the kept policy. The paper's DQN is ``torchrl-hvac train-dqn --preset P`` (the defaults); its
former shipped weights are kept in ``results/rc/paper_dqn/``. ``make pretrained`` then runs
``torchrl-hvac pretrain --preset P --selector-epochs 15 --policies onoff:4,random:2,dqn:2 --out
torchrl_hvac/pretrained`` for each preset: 8 days from 07-01 (seed 0) driven by ON-OFF, random
airflow and the shipped DQN, the predictor and the selector trained on them, and both measured on
the August week from 08-01 (seed 1), which training never sees, run by ON-OFF and by the DQN. The
report (``<preset>.json``, read by :func:`report`) holds those numbers, the command and the
versions, and, where one was chosen for the pair on the July validation week, the closed
loop's rule with the controller's margin (:func:`reanchor`,
:mod:`torchrl_hvac.evaluation.pair_rule`).

Examples:
    >>> from torchrl_hvac import pretrained
    >>> pretrained.available()
    ('four_zone', 'single_zone')
    >>> pretrained.load("four_zone", "predictor").config.n_zones
    4
"""

from __future__ import annotations

import json
from pathlib import Path

from torch import nn

__all__ = ["PARTS", "available", "load", "reanchor", "report"]

#: The parts a preset ships: ``load(preset, part)`` takes one of them.
PARTS = ("predictor", "selector", "qnet")
_HERE = Path(__file__).parent


def available() -> tuple[str, ...]:
    """The presets with shipped weights."""
    return tuple(sorted(p.stem for p in _HERE.glob("*.json")))


def _check(preset: str) -> None:
    if preset not in available():
        raise ValueError(
            f"no pretrained weights for preset {preset!r}; available: {list(available())} "
            "(train your own with torchrl-hvac pretrain --preset NAME --out DIR)"
        )


def load(preset: str, part: str) -> nn.Module:
    """The pretrained ``part`` (``"predictor"``, ``"selector"`` or ``"qnet"``) of ``preset``,
    in eval mode.

    Raises:
        ValueError: for a preset without weights or an unknown part.
    """
    from torchrl_hvac.modules.checkpoint import load_checkpoint

    _check(preset)
    if part not in PARTS:
        raise ValueError(f"part must be one of {PARTS}, got {part!r}")
    path = _HERE / f"{preset}_{part}.pt"
    if not path.is_file():
        raise ValueError(f"no pretrained {part} for preset {preset!r} ({path.name} is missing)")
    net, _ = load_checkpoint(path, kind=part)
    return net


def report(preset: str) -> dict:
    """The measurements written when ``preset``'s weights were produced."""
    _check(preset)
    return json.loads((_HERE / f"{preset}.json").read_text())


def reanchor(preset: str):
    """The closed loop's rule chosen for ``preset``'s pair
    (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`, the default where none was): what
    ``torchrl-hvac evaluate`` and the reports run FTF under, and what to give
    :func:`~torchrl_hvac.transforms.make_env` for the same stack.

    >>> from torchrl_hvac import pretrained
    >>> pretrained.reanchor("single_zone").margin_k
    0.1
    """
    from torchrl_hvac.evaluation.pair_rule import pair_rule
    from torchrl_hvac.transforms.closed_loop import Reanchor

    _check(preset)
    return Reanchor.parse(pair_rule(_HERE / f"{preset}_selector.pt"))
