"""The predictor's free run: its measured drift, and the fine-tuning that keeps it short."""

import dataclasses

import pytest
import torch

from torchrl_hvac.configs import FreeRunConfig, PredictorConfig
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController, PredictorNet
from torchrl_hvac.trainers.closed_loop import pieces, trajectory_rows
from torchrl_hvac.trainers.data import collect
from torchrl_hvac.trainers.free_run import (
    Persistence,
    free_run_error,
    free_runs,
    roll_out,
    tune_free_run,
)


@pytest.fixture(scope="module")
def day():
    env = make_building("single_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
    return collect(env, OnOffController(1), 1440, progress=False)


def test_a_roll_out_reads_its_own_outputs_only_in_the_free_zones():
    rows = torch.zeros(1, 3 + 2, 2 + 2 * 2)
    rows[..., 1] = torch.arange(5.0)  # zone 1 warms a kelvin a minute, zone 2 stays at 0
    rows[..., 2] = 7.0
    free = torch.tensor([[True, False]])
    out = roll_out(Persistence(2), rows, free, k=3)
    # Persistence repeats the window's newest row: zone 1 is stuck at its last true reading
    # (2 K), zone 2 follows its true readings.
    assert out[0, :, 0].tolist() == [2.0, 2.0]
    assert out[0, :, 1].tolist() == [7.0, 7.0]


def test_persistence_drifts_by_what_the_zone_moved(day):
    drift = free_run_error(Persistence(1), day, k=20, minutes=30)
    assert set(drift) == {"runs", "one_zone"} and drift["runs"] > 0
    rows = trajectory_rows(pieces(day, 8))
    # After 30 minutes held at its start, the error is the zone's own 30-minute change.
    moved = (rows[:, 20 + 29 :, 1] - rows[:, 19:-30, 1]).abs().max().item()
    assert 0 < drift["one_zone"]["rmse"]["30"][0] <= moved + 1e-6
    assert drift["one_zone"]["rmse"]["15"][0] <= drift["one_zone"]["rmse"]["30"][0]


def test_free_runs_are_the_runs_free_run_error_summarises(day):
    rows, each, error = free_runs(
        Persistence(1), trajectory_rows(pieces(day, 8)), k=20, minutes=30, every=97
    )
    assert rows.shape[1:] == (20 + 30, 4) and error.shape == (len(rows), 30, 1)
    assert (each == 0).all()
    # Persistence's run from a start is the window's newest reading held: its error after m
    # minutes is that reading minus the truth m minutes on.
    torch.testing.assert_close(error[:, -1, 0], rows[:, 19, 1] - rows[:, -1, 1])
    summary = free_run_error(Persistence(1), day, k=20, minutes=30)
    assert summary["runs"] == len(rows)
    assert error[:, -1, 0].pow(2).mean().sqrt().item() == pytest.approx(
        summary["one_zone"]["rmse"]["30"][0]
    )


def test_free_run_error_refuses_pieces_shorter_than_the_run(day):
    with pytest.raises(ValueError, match="at least 220 minutes, got 181"):
        free_run_error(Persistence(1), day, k=20, minutes=200)


def test_tuning_shortens_the_drift_on_held_out_data_or_keeps_the_net(day):
    torch.manual_seed(0)
    net = PredictorNet(PredictorConfig(1, 20, (32,)))
    config = FreeRunConfig(
        minutes=20,
        steps=40,
        batch_size=16,
        lr=1e-3,
        check_every=20,
        horizon_minutes=60,
        progress=False,
    )
    before = {key: t.clone() for key, t in net.state_dict().items()}
    result = tune_free_run(net, day, config)
    m = result.metrics
    assert m["steps"] == 40 and len(m["val/free_run_rmse"]) == 2 and not m["diverged"]
    # An untrained net's free run is far off; 40 steps already cut it on the held-out piece.
    assert m["best_step"] in (20, 40) and m["tuned"] < 0.8 * m["untuned"]
    assert result.net is not net
    # The net given is never modified.
    assert all(torch.equal(before[key], t) for key, t in net.state_dict().items())
    untouched = tune_free_run(net, day, dataclasses.replace(config, steps=0))
    assert untouched.metrics["best_step"] == 0 and untouched.metrics["tuned"] == m["untuned"]


def test_free_run_config_refuses_nonsense():
    with pytest.raises(ValueError, match="minutes >= 1, steps >= 0"):
        FreeRunConfig(minutes=0)
    with pytest.raises(ValueError, match="free_p in \\[0, 1\\]"):
        FreeRunConfig(free_p=1.5)


def test_tuning_refuses_pieces_too_short_to_hold_a_part_out(day):
    net = PredictorNet(PredictorConfig(1, 20, (32,)))
    with pytest.raises(ValueError, match="needs pieces of 281 minutes at least, got 241"):
        tune_free_run(net, day[:241], FreeRunConfig(progress=False))
    # One day is enough: it is cut into pieces that each hold a part out.
    assert tune_free_run(net, day, FreeRunConfig(steps=0, progress=False)).metrics["steps"] == 0
