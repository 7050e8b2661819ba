"""The shared early-stopping loop: best weights kept, patience, divergence, progress."""

import math

import pytest
import torch

from torchrl_hvac.trainers.fit import TrainingDiverged, fit


def _run(scores, **kwargs):
    """Fits a 1-weight net whose weight is set to the epoch number; scores are given."""
    net = torch.nn.Linear(1, 1, bias=False)
    calls = []

    def run_epoch(epoch, advance):
        calls.append(epoch)
        advance(2)
        with torch.no_grad():
            net.weight.fill_(epoch)
        return {"val/score": scores[epoch], "train/loss": 1.0}

    options = dict(
        name="toy",
        epochs=len(scores),
        batches_per_epoch=2,
        monitor="val/score",
        patience=None,
        lr=0.1,
        progress=False,
    )
    result = fit(net, run_epoch, **{**options, **kwargs})
    return net, result, calls


def test_keeps_the_best_epochs_weights():
    net, result, calls = _run([3.0, 1.0, 2.0, 1.5])
    assert result.best_epoch == 1 and net.weight.item() == 1.0 and calls == [0, 1, 2, 3]
    assert result.history["val/score"] == [3.0, 1.0, 2.0, 1.5] and result.epochs == 4
    assert not net.training


def test_patience_stops_after_that_many_epochs_without_progress():
    _, result, calls = _run([3.0, 1.0, 2.0, 2.0, 2.0, 0.5], patience=2)
    assert calls == [0, 1, 2, 3] and result.best_epoch == 1


def test_a_nan_score_ends_the_run_and_keeps_the_last_finite_best():
    net, result, calls = _run([3.0, 1.0, math.nan, 0.5])
    assert calls == [0, 1, 2] and result.diverged_epoch == 2 and net.weight.item() == 1.0


def test_no_finite_epoch_is_a_clear_error_naming_the_trainer_and_lr():
    with pytest.raises(
        TrainingDiverged,
        match=r"toy training diverged: held-out val/score is "
        r"nan after 1 epoch\(s\) \(lr=0.1\)",
    ):
        _run([math.nan, 1.0])


def test_a_csv_log_records_every_number(tmp_path):
    _run([2.0, 1.0], log_dir=tmp_path)
    logged = {p.relative_to(tmp_path).as_posix(): p for p in tmp_path.rglob("*.csv")}
    assert sorted(logged) == ["toy/scalars/train/loss.csv", "toy/scalars/val/score.csv"]
    assert len(logged["toy/scalars/val/score.csv"].read_text().splitlines()) == 2
