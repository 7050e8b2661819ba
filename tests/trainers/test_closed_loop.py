"""Closed-loop training windows, the closed-loop selector's pairs, and the closed-loop report."""

import pytest
import torch

from tests.transforms.test_closed_loop import Gate
from torchrl_hvac import keys
from torchrl_hvac.configs import SelectorConfig, SelectorTrainingConfig
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController
from torchrl_hvac.trainers.closed_loop import (
    closed_loop_quality,
    closed_loop_report,
    closed_loop_windows,
    training_faults,
)
from torchrl_hvac.trainers.data import collect, windows, with_faults
from torchrl_hvac.trainers.free_run import Persistence
from torchrl_hvac.trainers.selector import closed_loop_pairs, train_selector
from torchrl_hvac.transforms import IIDFault


@pytest.fixture(scope="module")
def trajectory():
    env = make_building("single_zone", period=Period("07-01", 1), seed=0, step_minutes=1)
    return collect(env, OnOffController(1), 400, progress=False)


def test_closed_loop_windows_hold_predictions_where_readings_were_faulty(trajectory):
    out = closed_loop_windows(Persistence(1), trajectory, [[], [IIDFault(0.9)]], k=5, stride=1)
    assert out.shape == (2 * 8 * 50,)
    history = out.get(keys.HISTORY_STATES)
    truth = out.get(keys.TRUE_TEMPERATURE)
    # Clean or faulty, the windows stay on the true temperature: faults never enter them.
    assert (history[..., 1] - truth).abs().max() < 3.0
    faulty = out[1::2]
    assert faulty.get(keys.SENSOR_FAULT).float().mean() > 0.8
    assert (faulty.get(keys.SENSOR_TEMPERATURE) - faulty.get(keys.TRUE_TEMPERATURE)).abs().max() > 5
    # Minute-major order: consecutive windows of one setting are one minute apart.
    hours = out.get(keys.HISTORY_STATES)[0::2, -1, 0]
    assert torch.allclose(hours[1:50] - hours[:49], torch.full((49,), 1 / 60), atol=1e-4)


def test_training_faults_add_one_copy_per_attack(trajectory, monkeypatch):
    from torchrl_hvac.trainers import closed_loop

    assert [type(s[0]).__name__ for s in training_faults(attacks=True)[-4:]] == [
        "HoldAttack",
        "RampAttack",
        "ReplayAttack",
        "AdversarialAttack",
    ]
    assert len(training_faults(attacks=True)) == len(training_faults()) + 4
    # Frequent attacks and a short replay lag, so that 400 minutes show each of them.
    monkeypatch.setitem(closed_loop.ATTACK_TRAINING, "p", 0.05)
    monkeypatch.setitem(closed_loop.ATTACK_TRAINING, "replay_lag_minutes", 100)
    attacks = training_faults(attacks=True)[-4:]
    out = closed_loop_windows(Persistence(1), trajectory, attacks, k=5, stride=1, segments=1)
    out = out.reshape(-1, 4)  # minute-major, one column per attack
    fault = out.get(keys.SENSOR_FAULT)[..., 0]
    assert (fault.float().mean(0) > 0.3).all()
    reading = out.get(keys.SENSOR_TEMPERATURE)[..., 0]
    truth = out.get(keys.TRUE_TEMPERATURE)[..., 0]
    held = reading[:, 0][fault[:, 0]]
    assert ((held >= 21.0) & (held <= 23.0)).all()
    assert ((reading - truth).abs()[fault] > 0.0).float().mean() > 0.9
    # The ideal selector keeps the attacked readings out of the windows: the next window's
    # newest minute holds the prediction instead.
    newest = out.get(keys.HISTORY_STATES)[1:, :, -1, 1]
    kept = (newest - reading[:-1]).abs()[fault[:-1]] < 1e-6
    assert kept.float().mean() < 0.05


def test_closed_loop_windows_refuse_a_trajectory_too_short(trajectory):
    with pytest.raises(ValueError, match="too short"):
        closed_loop_windows(Persistence(1), trajectory[:10], k=5)


def test_the_closed_loop_selector_trains_on_recorded_pairs(trajectory):
    samples = closed_loop_windows(Persistence(1), trajectory, k=5, stride=2)
    config = SelectorTrainingConfig(
        network=SelectorConfig(1, 5, (8,) * 4, (16,), closed_loop=True),
        fault_p=0.5,
        predicted_pairs=3,
        epochs=1,
        progress=False,
    )
    pairs = closed_loop_pairs(samples, config, torch.Generator().manual_seed(0))
    assert len(pairs) == 3 * len(samples)
    assert torch.equal(pairs.first[: len(samples)], samples.get(keys.SENSOR_TEMPERATURE))
    result = train_selector(samples, config)
    assert result.net.config.closed_loop
    assert result.metrics["pairs_per_window"] == 3
    with pytest.raises(ValueError, match="closed_loop_windows"):
        train_selector(windows(trajectory, k=5), config)


def test_closed_loop_quality_counts_what_the_gate_let_through(trajectory):
    faulty = with_faults(trajectory, IIDFault(0.5), seed=0)
    quality = closed_loop_quality(Gate(0.5), Persistence(1), faulty, k=5, segments=4)
    assert quality["fault_share"][0] == pytest.approx(0.5, abs=0.1)
    assert quality["estimate_rmse"][0] < 1.0 < 5.0 < quality["raw_rmse"][0]
    assert 0 <= quality["let_through"][0] < 0.05
    report = closed_loop_report(Gate(0.5), Persistence(1), trajectory, k=5)
    assert set(report) == {"clean", "iid_p0.3", "iid_p0.8", "continuous_p0.1_d5"}
    assert report["clean"]["estimate_rmse"][0] < 0.1


@pytest.mark.slow
def test_pretrain_trains_the_closed_loop_pair_on_a_policy_mix(tmp_path):
    """(Slow: 25 s. The docs build runs pretrain's closed-loop path in tutorial 5.)"""
    from torchrl_hvac.evaluation.pair_rule import pair_meter
    from torchrl_hvac.modules import load_checkpoint
    from torchrl_hvac.trainers.pretrain import pretrain

    report = pretrain(
        "single_zone",
        tmp_path,
        days=2,
        eval_days=1,
        selector_epochs=1,
        predictor_epochs=2,
        policies="random,dqn",
        progress=False,
    )
    assert report["closed_loop"] and report["train"]["policies"] == "random,dqn"
    assert report["train"]["windows"] == 2 * 720
    selector, meta = load_checkpoint(tmp_path / "single_zone_selector.pt", kind="selector")
    assert selector.config.closed_loop and meta["closed_loop"]
    # Measured on the ON-OFF week and on the week the shipped DQN drives.
    for where in (report["selector"], report["dqn_week"]["selector"]):
        assert set(where) >= {"clean", "iid_p0.3", "iid_p0.8", "continuous_p0.1_d5"}
        assert where["iid_p0.3"]["estimate_rmse"][0] < where["iid_p0.3"]["raw_rmse"][0]
    assert len(report["dqn_week"]["predictor"]["rmse_last_reading"]) == 1
    # The predictor was fine-tuned on its free runs (300 steps), and its drift is measured.
    assert report["predictor"]["free_run_tuning"]["steps"] == 300
    assert report["dqn_week"]["predictor"]["free_run"]["one_zone"]["rmse"]["120"][0] > 0
    # The building's meter, fitted on the training days for the meter check, and kept.
    assert report["meter"]["error_w"]["held_out"] < 1.0  # W: the RC meter is linear
    assert report["meter"]["fitted_on"]["policies"] == "random,dqn"
    assert pair_meter(tmp_path / "single_zone_selector.pt").n_zones == 1
