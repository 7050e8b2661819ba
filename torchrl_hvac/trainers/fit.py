"""The one early-stopping loop of the supervised trainers (predictor and selector).

Each epoch runs the trainer's own pass and reports its numbers; the loop logs them, keeps the
weights of the epoch with the lowest held-out score, stops after ``patience`` epochs without a
better one, and stops at once when the score is not finite (the run diverged: every later
epoch would be NaN too). If no epoch gave a finite score there are no weights worth keeping,
and the loop says so instead of loading nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from torch import nn

from torchrl_hvac._io import progress_bar


def make_logger(name: str, log_dir: Path | None):
    """A TorchRL CSV logger writing under ``log_dir``, or ``None``."""
    if log_dir is None:
        return None
    from torchrl.record.loggers.csv import CSVLogger

    return CSVLogger(exp_name=name, log_dir=str(log_dir))


class TrainingDiverged(RuntimeError):
    """No epoch of a supervised trainer gave a finite held-out score."""


@dataclass
class FitResult:
    """What :func:`fit` returns: each reported number per epoch, and where it stopped."""

    history: dict[str, list[float]] = field(default_factory=dict)
    best_epoch: int = -1
    diverged_epoch: int | None = None

    @property
    def epochs(self) -> int:
        return len(next(iter(self.history.values()), []))


def fit(
    net: nn.Module,
    run_epoch: Callable[[int, Callable[[int], None]], dict[str, float]],
    *,
    name: str,
    epochs: int,
    batches_per_epoch: int,
    monitor: str,
    patience: int | None,
    lr: float,
    log_dir: Path | None = None,
    progress: bool = True,
) -> FitResult:
    """Runs up to ``epochs`` epochs and leaves ``net`` holding its best epoch's weights, in
    eval mode.

    Args:
        net: the network being trained.
        run_epoch: ``run_epoch(epoch, advance)`` trains one epoch, calling ``advance(batches)``
            as it goes (it moves the progress bar), and returns the epoch's numbers, which
            must include ``monitor``.

    Keyword Args:
        name: names the bar, the log and errors (``"predictor"``, ``"selector"``).
        epochs: the most epochs to run.
        batches_per_epoch: the bar's length per epoch.
        monitor: the held-out number to minimise.
        patience: epochs without a lower ``monitor`` before stopping; ``None`` never stops
            early (except on divergence).
        lr: the learning rate, quoted in the divergence error.
        log_dir: a TorchRL CSV log of every number; ``None`` logs nothing.
            Defaults to ``None``.
        progress: show a progress bar over batches. Defaults to ``True``.

    Raises:
        TrainingDiverged: if no epoch gave a finite ``monitor``.
    """
    logger = make_logger(name, log_dir)
    result = FitResult()
    best, best_state = math.inf, None
    bar = progress_bar(total=epochs * batches_per_epoch, desc=name, unit="batch", progress=progress)
    try:
        for epoch in range(epochs):
            values = run_epoch(epoch, bar.update)
            for key, value in values.items():
                result.history.setdefault(key, []).append(value)
                if logger is not None:
                    logger.log_scalar(key, value, step=epoch)
            score = values[monitor]
            bar.set_postfix(epoch=epoch + 1, **{key: f"{v:.4g}" for key, v in values.items()})
            if not math.isfinite(score):
                result.diverged_epoch = epoch
                break
            if score < best:
                best, result.best_epoch = score, epoch
                best_state = {key: t.clone() for key, t in net.state_dict().items()}
            elif patience is not None and epoch - result.best_epoch >= patience:
                break
    finally:
        bar.close()
    if best_state is None:
        raise TrainingDiverged(
            f"{name} training diverged: held-out {monitor} is {score} after {result.epochs} "
            f"epoch(s) (lr={lr}); lower the learning rate or check the data for NaN"
        )
    net.load_state_dict(best_state)
    net.eval()
    return result
