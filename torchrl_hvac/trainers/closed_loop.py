"""Training data for the closed-loop estimator: the windows it will see when it runs.

On a closed-loop history (:mod:`torchrl_hvac.transforms.closed_loop`) the predictor reads its
own earlier outputs wherever a reading was rejected, so a predictor trained only on sensor
windows meets at run time windows it has never seen, and its errors compound over a run of
faulty minutes (a one-step model rolled out). :func:`closed_loop_windows` plays the closed
loop over a clean trajectory under sensor faults — the predictor on the cleaned window, a
faulty reading replaced by the prediction (the ideal selector, which knows the fault flags)
— and returns every visited window with the truth, the raw reading and the prediction: the
selector trains on them to judge a reading against a cleaned window (the predictor trains on
clean windows: training it on its own closed-loop windows made it worse, docs/predictor.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from torchrl_hvac import keys
from torchrl_hvac.trainers.data import with_faults
from torchrl_hvac.trainers.selector import _finite_rmse
from torchrl_hvac.transforms.attacks import (
    AdversarialAttack,
    HoldAttack,
    RampAttack,
    ReplayAttack,
)
from torchrl_hvac.transforms.closed_loop import (
    DEFAULT_REANCHOR,
    PLAUSIBLE_C,
    Reanchor,
    clean_minutes,
    start_window,
)
from torchrl_hvac.transforms.faults import ContinuousFault, FaultModel, IIDFault
from torchrl_hvac.transforms.history import FALLBACK_TEMPERATURE_C, backfill, history_row

#: The IID fault rates the closed loop is played at (one copy of the trajectory each), from
#: clean to mostly faulty.
DEFAULT_FAULT_RATES = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9)
#: How often and how long the plausible-value attacks of training_faults(attacks=True) run.
#: 2-hour attacks on every zone, one starting every 4 hours on average (about a third of the
#: minutes attacked), the replay 12 hours back (a training piece is one day, so a day's lag
#: would replay nothing).
ATTACK_TRAINING = {"p": 1 / 240, "duration": 120, "replay_lag_minutes": 720}


def training_faults(attacks: bool = False) -> list[list[FaultModel]]:
    """The fault settings the closed loop is played under for the selector's training data:
    IID faults at :data:`DEFAULT_FAULT_RATES`, and with ``attacks`` one copy more per
    plausible-value attack (:mod:`torchrl_hvac.transforms.attacks`, at
    :data:`ATTACK_TRAINING`)."""
    settings = [[IIDFault(p)] if p > 0 else [] for p in DEFAULT_FAULT_RATES]
    if attacks:
        p, minutes = ATTACK_TRAINING["p"], ATTACK_TRAINING["duration"]
        lag = ATTACK_TRAINING["replay_lag_minutes"]
        settings += [
            [HoldAttack(p, minutes)],
            [RampAttack(p, minutes)],
            [ReplayAttack(p, minutes, lag_minutes=lag)],
            [AdversarialAttack(p, minutes)],
        ]
    return settings


@torch.no_grad()
def closed_loop_windows(
    predictor: nn.Module,
    trajectory: TensorDictBase,
    faults: Sequence[Sequence[FaultModel]] | None = None,
    *,
    k: int = 20,
    stride: int = 2,
    segments: int = 8,
    seed: int = 0,
) -> TensorDictBase:
    """The windows a closed-loop estimator visits on ``trajectory`` under each fault setting.

    The trajectory (``[T + 1]``, clean, from :func:`~torchrl_hvac.trainers.data.collect`) is
    cut into ``segments`` pieces run side by side (each starts from a window of its first true
    temperature), once per fault setting. Each minute the predictor reads the cleaned window;
    a faulty reading is replaced by the prediction, a healthy one kept.

    Args:
        predictor: the predictor network.
        trajectory: ``[T + 1]`` clean trajectory.
        faults: fault-model lists, one copy of the trajectory each. Defaults to
            :func:`training_faults` ``()``: IID faults at :data:`DEFAULT_FAULT_RATES`.

    Keyword Args:
        k: the window. Defaults to ``20``.
        stride: minutes between kept windows. Defaults to ``2``.
        segments: pieces run side by side. Defaults to ``8``.
        seed: seeds the faults. Defaults to ``0``.

    Returns:
        Windows ``[L]`` in time order (minute-major, so a time-ordered held-out split holds),
        with ``("history","states")`` (cleaned), ``("truth","zone_temperature")``,
        ``("sensor","zone_temperature")``, ``("sensor","fault")`` and
        ``("proposal","predicted")``.
    """
    if faults is None:
        faults = training_faults()
    parts = pieces(trajectory, segments)  # [P, L + 1]
    if parts.shape[-1] - 1 <= stride:
        raise ValueError(
            f"a {trajectory.shape[-1] - 1}-minute trajectory is too short for {segments} segments"
        )
    # One copy per fault setting: [settings · P, L + 1], setting-major.
    runs = torch.cat(
        [
            with_faults(parts, *models, seed=seed + i) if models else parts
            for i, models in enumerate(faults)
        ]
    )
    rows = trajectory_rows(runs)
    n = (rows.shape[-1] - 2) // 2
    minutes = rows.shape[1] - 1
    labels = runs[:, 1:]
    truth = labels.get(keys.TRUE_TEMPERATURE)
    fault = labels.get(keys.SENSOR_FAULT)
    reading = labels.get(keys.SENSOR_TEMPERATURE)
    # Each piece starts from the minute before it, read right.
    start = rows[:, 0].clone()
    start[:, 1 : 1 + n] = runs[:, 0].get(keys.TRUE_TEMPERATURE)
    history = torch.cat([backfill(start, k), rows[:, 1:].clone()], 1)  # [N, k + L, F]
    predicted = torch.empty_like(truth)
    was_training = predictor.training
    predictor.eval()
    for t in range(minutes):
        guess = predictor(history[:, t : t + k])
        predicted[:, t] = guess
        history[:, t + k, 1 : 1 + n] = torch.where(fault[:, t], guess, truth[:, t])
    predictor.train(was_training)
    ends = torch.arange(0, minutes, stride)
    index = ends[:, None] + torch.arange(k)[None, :]
    out = TensorDict(
        {
            keys.HISTORY_STATES: history[:, index],
            keys.TRUE_TEMPERATURE: truth[:, ends],
            keys.SENSOR_TEMPERATURE: reading[:, ends],
            keys.SENSOR_FAULT: fault[:, ends],
            keys.PROPOSAL_PREDICTED: predicted[:, ends],
        },
        batch_size=[history.shape[0], len(ends)],
    )
    # [fault settings, pieces, windows] -> piece-major time, then minute, then setting.
    out = out.reshape(len(faults), parts.shape[0], len(ends)).permute(1, 2, 0)
    return out.reshape(-1)


def pieces(trajectory: TensorDictBase, segments: int) -> TensorDictBase:
    """``[P, L + 1]`` pieces of a trajectory, each with the minute before its first: one
    trajectory ``[T + 1]`` cut into ``segments``, or the rows of ``[P, L + 1]`` (a policy mix's
    days) as they are."""
    if trajectory.batch_dims == 2:
        return trajectory
    if trajectory.batch_dims != 1:
        raise ValueError(
            f"expected a trajectory [T + 1] or days [P, T + 1], got shape {tuple(trajectory.shape)}"
        )
    minutes = (trajectory.shape[0] - 1) // segments
    index = torch.arange(segments)[:, None] * minutes + torch.arange(minutes + 1)[None, :]
    return trajectory[index]


def trajectory_rows(runs: TensorDictBase) -> torch.Tensor:
    """History rows ``[N, L + 1, F]`` of trajectories ``[N, L + 1]``."""
    top = runs.get(keys.MAX_AIRFLOW)[:, 0]
    return torch.stack(
        [history_row(run, m) for run, m in zip(runs.unbind(0), top.unbind(0), strict=True)]
    )


@torch.no_grad()
def closed_loop_quality(
    selector: nn.Module,
    predictor: nn.Module,
    trajectory: TensorDictBase,
    *,
    k: int = 20,
    segments: int = 8,
    reanchor: Reanchor | None = DEFAULT_REANCHOR,
    margin_k: float = 1.0,
    plausible_c: tuple[float, float] | None = PLAUSIBLE_C,
) -> dict[str, list[float]]:
    """How well the closed-loop estimator tracks the truth over a faulty trajectory (the
    closed-loop twin of :func:`~torchrl_hvac.trainers.selector.selection_quality`, with its
    argument order).

    ``trajectory`` ``[T + 1]`` (from :func:`~torchrl_hvac.trainers.data.with_faults`) is cut
    into ``segments`` pieces run side by side, each started as the transform starts at reset
    (:func:`~torchrl_hvac.transforms.closed_loop.start_window`), every minute cleaned by
    :func:`~torchrl_hvac.transforms.closed_loop.clean_minutes` (with ``reanchor`` and its range
    check ``plausible_c``).

    Returns per zone, over every minute: ``estimate_rmse`` and ``raw_rmse`` (K),
    ``let_through`` (share of faulty minutes whose estimate is the faulty reading and more
    than ``margin_k`` off), ``rejected_healthy`` (share of healthy minutes whose reading was
    not taken), ``fault_share`` and ``use_predicted``.
    """
    parts = pieces(trajectory, segments)
    rows = trajectory_rows(parts)
    labels = parts[:, 1:]
    truth = labels.get(keys.TRUE_TEMPERATURE)
    fault = labels.get(keys.SENSOR_FAULT)
    reading = labels.get(keys.SENSOR_TEMPERATURE)
    window, _ = start_window(rows[:, 0], k, FALLBACK_TEMPERATURE_C, PLAUSIBLE_C)
    _, _, series = clean_minutes(
        predictor, selector, window, rows[:, 1:], None, reanchor, plausible_c
    )
    estimate, use = series["estimate"], series["use_predicted"]
    error = estimate - truth
    raw_error = reading - truth
    kept_bad = fault & ~use & (raw_error.abs() > margin_k)
    flat = (0, 1)
    return {
        "estimate_rmse": error.pow(2).mean(flat).sqrt().tolist(),
        "raw_rmse": _finite_rmse(raw_error.reshape(-1, raw_error.shape[-1])).tolist(),
        "let_through": (kept_bad.sum(flat) / fault.sum(flat).clamp(min=1)).tolist(),
        "rejected_healthy": ((use & ~fault).sum(flat) / (~fault).sum(flat).clamp(min=1)).tolist(),
        "fault_share": fault.float().mean(flat).tolist(),
        "use_predicted": use.float().mean(flat).tolist(),
    }


def closed_loop_report(
    selector: nn.Module, predictor: nn.Module, trajectory: TensorDictBase, k: int, seed: int = 1
) -> dict[str, dict]:
    """:func:`closed_loop_quality` with no faults, IID faults at p = 0.3 and 0.8, and the
    paper's continuous faults (p₂ = 0.1, ϖ = 5 minutes), added to a clean trajectory."""
    settings = {
        "clean": [],
        "iid_p0.3": [IIDFault(0.3)],
        "iid_p0.8": [IIDFault(0.8)],
        "continuous_p0.1_d5": [ContinuousFault(0.1, 5)],
    }
    return {
        name: closed_loop_quality(
            selector,
            predictor,
            with_faults(trajectory, *models, seed=seed) if models else trajectory,
            k=k,
        )
        for name, models in settings.items()
    }
