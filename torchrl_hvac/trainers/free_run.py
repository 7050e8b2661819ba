"""The predictor's free run: how far it drifts on its own outputs, and fine-tuning against it.

In the closed loop (:mod:`torchrl_hvac.transforms.closed_loop`) a zone whose readings are
rejected is estimated from a window that holds the predictor's own earlier outputs: under a
held-value attack that lasts two hours, 120 predictions in a row, each read by the next. A
predictor trained one minute ahead on clean windows is good for one minute (0.03 K) and
carries each minute's error into the next window; on the four-zone RC building its free run
of one zone drifted to 0.9-1.1 K RMS after two hours, leaning cold, and the DQN acting on it
let the zone warm out of the band (docs/predictor.md).

:func:`free_run_error` measures that drift on a clean trajectory: from starts spread over it,
one zone at a time (the others read their true temperatures, as healthy sensors give them) and
all zones together. :func:`tune_free_run` fine-tunes the predictor on the error summed over
roll-outs of :class:`~torchrl_hvac.configs.FreeRunConfig` ``minutes`` through its own outputs
(back-propagated through the roll-out, the output-error fit of system identification), with a
random subset of zones running free in each, and keeps the weights whose free run on held-out
days drifts least, the untuned ones if none does better.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torch import nn

from torchrl_hvac.configs import FreeRunConfig
from torchrl_hvac.trainers.closed_loop import pieces, trajectory_rows
from torchrl_hvac.trainers.fit import TrainingDiverged, fit

#: The minutes of a free run that :func:`free_run_error` reports the error at.
REPORT_MINUTES = (15, 30, 60, 120)
#: Minutes between the starts of two measured free runs (prime, so the starts fall at every
#: time of day over a week).
START_EVERY_MINUTES = 97


class Persistence(nn.Module):
    """The trivial predictor a free run has to beat: each zone's newest temperature in the
    window ``[..., k, 2+2n]``, held.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.trainers.free_run import Persistence
        >>> window = torch.zeros(1, 3, 4)
        >>> window[0, :, 1] = torch.tensor([21.0, 21.5, 22.0])
        >>> Persistence(1)(window)
        tensor([[22.]])
    """

    def __init__(self, n_zones: int):
        super().__init__()
        self.n_zones = n_zones

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        return window[..., -1, 1 : 1 + self.n_zones]


def roll_out(net: nn.Module, rows: torch.Tensor, free: torch.Tensor, k: int) -> torch.Tensor:
    """The predictions ``[B, H, n]`` of ``net`` rolled over ``rows`` ``[B, k + H, 2+2n]``.

    The first k rows are the window before the first predicted minute; from then on the
    zones where ``free`` ``[B, n]`` holds read the network's own outputs, the others the
    rows' temperatures. Differentiable (no ``no_grad`` here): the fine-tuning
    back-propagates through it.
    """
    n = free.shape[-1]
    steps = list(rows.unbind(1))
    out = []
    for t in range(rows.shape[1] - k):
        guess = net(torch.stack(steps[t : t + k], 1))
        row = steps[t + k]
        steps[t + k] = torch.cat(
            [row[:, :1], torch.where(free, guess, row[:, 1 : 1 + n]), row[:, 1 + n :]], -1
        )
        out.append(guess)
    return torch.stack(out, 1)


def _segments(rows: torch.Tensor, starts: torch.Tensor, pieces_of: torch.Tensor, length: int):
    """Rows ``[S, length, F]`` from ``rows`` ``[P, L, F]``, each from (piece, start)."""
    return rows[pieces_of[:, None], starts[:, None] + torch.arange(length)[None]]


def _measured_runs(rows: torch.Tensor, k: int, minutes: int, every: int):
    """The segments and free-zone masks :func:`free_run_error` rolls out: from every
    ``every``-th minute of each piece, once with each zone free alone and (for several zones)
    once with all free. Returns ``(segments [S, k + minutes, F], free [S, n], each)``, with
    ``each`` ``[S]`` the zone free alone (−1: all of them)."""
    pieces_count, length = rows.shape[:2]
    n = (rows.shape[-1] - 2) // 2
    if length < k + minutes:
        raise ValueError(
            f"a free run of {minutes} minutes after a {k}-minute window needs pieces of at "
            f"least {k + minutes} minutes, got {length}"
        )
    starts = torch.arange(0, length - k - minutes + 1, every)
    which = torch.arange(pieces_count).repeat_interleave(len(starts))
    at = starts.repeat(pieces_count)
    segments = _segments(rows, at, which, k + minutes)
    settings = list(range(n)) + ([-1] if n > 1 else [])
    free = torch.stack(
        [torch.ones(n, dtype=torch.bool) if z < 0 else torch.arange(n) == z for z in settings]
    )
    count = len(segments)
    segments = segments.repeat(len(settings), 1, 1)
    each = torch.tensor(settings).repeat_interleave(count)
    return segments, free.repeat_interleave(count, 0), each


@torch.no_grad()
def _errors(net: nn.Module, segments, free, k: int) -> torch.Tensor:
    """The free run's error ``[S, minutes, n]`` (NaN where a zone read its true value)."""
    was_training = net.training
    net.eval()
    n = free.shape[-1]
    error = torch.cat(
        [
            roll_out(net, seg, fr, k) - seg[:, k:, 1 : 1 + n]
            for seg, fr in zip(segments.split(2048), free.split(2048), strict=True)
        ]
    )
    net.train(was_training)
    return torch.where(free.unsqueeze(1), error, float("nan"))


def _score(error: torch.Tensor) -> float:
    """The root mean square error over every free zone-minute, as one number."""
    return error[~error.isnan()].pow(2).mean().sqrt().item()


def free_runs(net: nn.Module, rows: torch.Tensor, *, k: int, minutes: int, every: int) -> tuple:
    """The free runs :func:`free_run_error` summarises, run by run, to look into one.

    ``rows`` ``[P, L, 2+2n]`` are a clean trajectory's pieces as
    :func:`~torchrl_hvac.trainers.closed_loop.trajectory_rows` gives them (hour, temperatures,
    outdoor, airflows); a run starts every ``every`` minutes of each and runs ``minutes`` on
    a ``k``-minute window. Returns ``(segments, each, error)``: each run's rows ``[S, k +
    minutes, 2+2n]`` (the first k its window), the zone free alone in it ``[S]`` (−1: all of
    them), and its error against the truth ``[S, minutes, n]`` (NaN in the zones that read
    their true value). The runs are ordered by setting (zone 0 free, zone 1 free, ..., all),
    then by piece, then by start.
    """
    seg, free, each = _measured_runs(rows, k, minutes, every)
    return seg, each, _errors(net, seg, free, k)


def free_run_error(
    net: nn.Module,
    trajectory: TensorDictBase,
    *,
    k: int,
    minutes: int = REPORT_MINUTES[-1],
    every: int = START_EVERY_MINUTES,
    segments: int = 8,
) -> dict:
    """How far ``net``'s free run drifts from the truth over a clean ``trajectory``.

    Args:
        net: a predictor ``[*B, k, 2+2n] -> [*B, n]``.
        trajectory: a clean per-minute trajectory ``[T + 1]`` (cut into ``segments`` pieces)
            or days ``[P, L + 1]`` (a policy mix's, from
            :func:`~torchrl_hvac.trainers.data.collect_mix`), with the history keys.

    Keyword Args:
        k: the predictor's window, minutes.
        minutes: the longest free run. Defaults to ``120``.
        every: minutes between two starts. Defaults to ``97``.
        segments: pieces a single trajectory is cut into. Defaults to ``8``.

    Returns:
        ``{"one_zone": {...}, "all_zones": {...}, "runs": S}``, each with ``rmse`` and
        ``mean`` (K, per zone) at each of :data:`REPORT_MINUTES` within ``minutes`` (keys
        ``"15"``, ``"30"``...) and ``rmse_all`` (over every minute of the runs); ``one_zone``
        runs each zone free alone, ``all_zones`` (several zones only) all of them at once.

    Examples:
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.modules import OnOffController, PredictorNet
        >>> from torchrl_hvac.configs import PredictorConfig
        >>> from torchrl_hvac.trainers.data import collect
        >>> from torchrl_hvac.trainers.free_run import free_run_error
        >>> env = make_building("single_zone", period=Period("07-01", 1), seed=0,
        ...                     step_minutes=1)
        >>> day = collect(env, OnOffController(1), 1440, progress=False)
        >>> net = PredictorNet(PredictorConfig(1, 20, (32,)))
        >>> drift = free_run_error(net, day, k=20, minutes=30)
        >>> sorted(drift["one_zone"]["rmse"])
        ['15', '30']
    """
    rows = trajectory_rows(pieces(trajectory, segments))
    _, each, error = free_runs(net, rows, k=k, minutes=minutes, every=every)
    out: dict = {"runs": int((each == each[0]).sum())}
    for name, where in (("one_zone", each >= 0), ("all_zones", each < 0)):
        if not where.any():
            continue
        e = error[where]
        at = [m for m in REPORT_MINUTES if m <= minutes]
        out[name] = {
            "rmse": {str(m): e[:, m - 1].pow(2).nanmean(0).sqrt().tolist() for m in at},
            "mean": {str(m): e[:, m - 1].nanmean(0).tolist() for m in at},
            "rmse_all": e.pow(2).nanmean((0, 1)).sqrt().tolist(),
        }
    return out


def _part_minutes(k: int, config: FreeRunConfig) -> int:
    """The shortest part of a piece the tuning uses: a window and the longer of the roll-out
    and the measured run."""
    return k + max(config.minutes, config.horizon_minutes)


def _held_out(rows: torch.Tensor, k: int, config: FreeRunConfig):
    """``(train [P', m + 1, F], val [P, m + 1, F])``: each piece of ``rows`` ``[P, L, F]`` cut
    into up to 8 parts of m minutes, long enough for a window and the longer of the roll-out
    and the measured run; piece p holds out its part p mod (parts), so the held-out minutes
    come from every piece (every policy of a mix) and every time of day."""
    need = _part_minutes(k, config)
    parts = min(8, (rows.shape[1] - 1) // need)
    if parts < 2:
        raise ValueError(
            f"free-run tuning cuts each piece of the training data into parts of at least "
            f"{need} minutes (a {k}-minute window and {need - k} minutes of free run), one held "
            f"out, and needs pieces of {2 * need + 1} minutes at least, got {rows.shape[1]}"
        )
    m = (rows.shape[1] - 1) // parts
    index = torch.arange(parts)[:, None] * m + torch.arange(m + 1)[None, :]
    cut = rows[:, index]  # [P, parts, m + 1, F]
    held = torch.arange(rows.shape[0]) % parts
    keep = torch.arange(parts)[None, :] != held[:, None]
    return cut[keep], cut[torch.arange(rows.shape[0]), held]


@dataclass
class FreeRunResult:
    """What :func:`tune_free_run` returns: the kept network and its numbers."""

    net: nn.Module
    metrics: dict


def tune_free_run(
    net: nn.Module, trajectory: TensorDictBase, config: FreeRunConfig | None = None
) -> FreeRunResult:
    """Fine-tunes a predictor on its own free runs over ``trajectory``'s training days.

    Each day (each piece of a single trajectory) is cut into up to 8 parts and one part of
    each is held out, a different time of day for each day: every ``check_every`` steps the
    free run is measured there (:func:`free_run_error`'s runs, one zone free at a time and all
    together, over ``horizon_minutes``), and the weights of the best check are kept —
    ``net``'s own (a copy) if no check beats them or the tuning diverges.

    Args:
        net: the predictor, trained one minute ahead
            (:func:`~torchrl_hvac.trainers.predictor.train_predictor`); not modified.
        trajectory: the clean training days ``[P, L + 1]`` or one trajectory ``[T + 1]``
            (cut into up to 8 pieces).
        config: how. Defaults to :class:`~torchrl_hvac.configs.FreeRunConfig` ``()``.

    Returns:
        The network and ``metrics``: ``val/free_run_rmse`` per check, ``untuned`` and
        ``tuned`` (the held-out score before and after, K), ``best_step`` (0: the untuned
        weights were kept), ``steps`` run and ``diverged``.
    """
    config = config if config is not None else FreeRunConfig()
    k = net.config.k
    segments = 8
    if trajectory.batch_dims == 1:  # one trajectory: pieces long enough to hold a part out
        segments = max(1, min(8, (trajectory.shape[0] - 1) // (2 * _part_minutes(k, config))))
    train, val = _held_out(trajectory_rows(pieces(trajectory, segments)), k, config)
    n = (train.shape[-1] - 2) // 2
    length = k + config.minutes
    checks = _measured_runs(val, k, config.horizon_minutes, START_EVERY_MINUTES)[:2]
    untuned = _score(_errors(net, *checks, k))
    metrics = {"untuned": untuned, "tuned": untuned, "best_step": 0, "steps": 0, "diverged": False}
    tuned = copy.deepcopy(net)
    if config.steps == 0:
        return FreeRunResult(tuned.eval(), metrics)
    optimizer = torch.optim.Adam(tuned.parameters(), lr=config.lr)
    generator = torch.Generator().manual_seed(config.seed)
    epochs = math.ceil(config.steps / config.check_every)

    def run_epoch(epoch: int, advance) -> dict[str, float]:
        tuned.train()
        total, count = 0.0, min(config.check_every, config.steps - epoch * config.check_every)
        for _ in range(count):
            batch = config.batch_size
            which = torch.randint(0, len(train), (batch,), generator=generator)
            start = torch.randint(0, train.shape[1] - length + 1, (batch,), generator=generator)
            segment = _segments(train, start, which, length)
            free = torch.rand(batch, n, generator=generator) < config.free_p
            free[torch.arange(batch), torch.randint(0, n, (batch,), generator=generator)] = True
            guess = roll_out(tuned, segment, free, k)
            loss = (guess - segment[:, k:, 1 : 1 + n]).pow(2).mean()
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(tuned.parameters(), 1.0)
            optimizer.step()
            total += loss.item()
            advance(1)
        score = _score(_errors(tuned, *checks, k))
        return {"train/loss": total / count, "val/free_run_rmse": score}

    try:
        fitted = fit(
            tuned,
            run_epoch,
            name="free-run tuning",
            epochs=epochs,
            batches_per_epoch=config.check_every,
            monitor="val/free_run_rmse",
            patience=None,
            lr=config.lr,
            progress=config.progress,
        )
    except TrainingDiverged:
        metrics["diverged"] = True
        return FreeRunResult(copy.deepcopy(net).eval(), metrics)
    metrics["val/free_run_rmse"] = fitted.history["val/free_run_rmse"]
    metrics["steps"] = min(config.steps, fitted.epochs * config.check_every)
    metrics["diverged"] = fitted.diverged_epoch is not None
    best = fitted.history["val/free_run_rmse"][fitted.best_epoch]
    if not best < untuned:
        return FreeRunResult(copy.deepcopy(net).eval(), metrics)
    metrics["tuned"] = best
    metrics["best_step"] = min(config.steps, (fitted.best_epoch + 1) * config.check_every)
    return FreeRunResult(tuned, metrics)
