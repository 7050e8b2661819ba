"""Plausible-value attacks: what each writes, where, for how long, and their bad input."""

import pytest
import torch

from torchrl_hvac.transforms import (
    AdversarialAttack,
    HoldAttack,
    RampAttack,
    ReplayAttack,
    SensorFault,
)


def _corrupt(model, truth, seed=0):
    """Runs ``model`` minute by minute over ``truth`` ``[N, T, n]``: ``(reading, fault)``."""
    model.bind(truth.shape[0], truth.shape[-1])
    model.reset(torch.arange(truth.shape[0]))
    generator = torch.Generator().manual_seed(seed)
    return model.apply_block(truth.clone(), truth, generator)


def _warming(minutes=600, zones=2, buildings=3):
    """Zones warming 0.6 K per hour from 22 °C, each building 0.1 K apart."""
    t = torch.arange(minutes, dtype=torch.float32)
    base = 22.0 + 0.01 * t
    offsets = 0.1 * torch.arange(buildings, dtype=torch.float32)
    return (base.view(1, -1, 1) + offsets.view(-1, 1, 1)).expand(buildings, minutes, zones).clone()


def _episodes(fault):
    """``(start, end)`` minute pairs of the faulty runs of a 1-D bool series."""
    runs, start = [], None
    for t, value in enumerate(fault.tolist() + [False]):
        if value and start is None:
            start = t
        elif not value and start is not None:
            runs.append((start, t))
            start = None
    return runs


def test_hold_attack_holds_one_in_band_value_per_attack_on_its_zones_only():
    truth = _warming()
    reading, fault = _corrupt(HoldAttack(0.01, 30, zones=(1,)), truth)
    assert not fault[..., 0].any() and fault[..., 1].any()
    assert torch.equal(reading[~fault], truth[~fault])
    for start, end in _episodes(fault[0, :, 1]):
        values = reading[0, start:end, 1]
        assert end - start <= 30
        assert torch.all(values == values[0]) and 21.0 <= values[0] <= 23.0


def test_ramp_attack_drifts_from_the_truth_at_its_rate():
    truth = _warming()
    reading, fault = _corrupt(RampAttack(0.01, 60, rate_per_hour=-1.5), truth)
    start, end = _episodes(fault[0, :, 0])[0]
    offset = reading[0, start:end, 0] - truth[0, start:end, 0]
    expected = -1.5 * torch.arange(1, end - start + 1) / 60.0
    assert torch.allclose(offset, expected, atol=1e-5)


def test_replay_attack_replays_the_readings_of_lag_minutes_before_and_nothing_earlier():
    truth = _warming(minutes=400)
    reading, fault = _corrupt(ReplayAttack(0.05, 20, lag_minutes=100), truth)
    assert not fault[:, :100].any()  # nothing recorded yet
    assert fault.any()
    at = fault.nonzero()
    for b, t, z in at.tolist():
        assert reading[b, t, z] == truth[b, t - 100, z]


def test_adversarial_attack_walks_to_the_mirrored_truth_within_the_band_at_its_rate():
    truth = torch.full((1, 300, 1), 23.5)  # warm: the attacker wants it to read cool
    model = AdversarialAttack(0.02, 120, low=19.0, high=24.0, rate_per_minute=0.1)
    reading, fault = _corrupt(model, truth)
    start, end = _episodes(fault[0, :, 0])[0]
    values = reading[0, start - 1 : end, 0]
    assert values.diff().abs().max() <= 0.1 + 1e-6  # no jump gives it away
    assert values.min() >= 19.0 and values.max() <= 24.0
    assert values[-1] == pytest.approx(19.5)  # 19 + 24 − 23.5, reached after 40 minutes


def test_attacks_are_reproducible_from_the_seed_and_stack_in_sensor_fault():
    truth = _warming(minutes=200)
    first = _corrupt(AdversarialAttack(0.02, 30), truth, seed=3)
    second = _corrupt(AdversarialAttack(0.02, 30), truth, seed=3)
    assert torch.equal(first[0], second[0]) and torch.equal(first[1], second[1])
    fault = SensorFault(HoldAttack(0.01, 30), RampAttack(0.01, 30), seed=0)
    assert "HoldAttack" in repr(fault) and "RampAttack" in repr(fault)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: ReplayAttack(0.1, 10, lag_minutes=0), "lag_minutes must be a positive integer"),
        (lambda: AdversarialAttack(0.1, 10, rate_per_minute=0.0), "rate_per_minute must be > 0"),
        (lambda: AdversarialAttack(0.1, 10, low=24.0, high=19.0), "low <= high"),
        (lambda: HoldAttack(1.5, 10), "fault probability must be in"),
        (lambda: RampAttack(0.1, -3), "non-negative integer of minutes"),
    ],
)
def test_attack_bad_input_names_the_value(build, message):
    with pytest.raises(ValueError, match=message):
        build()
