"""The closed-loop history: rejected readings never enter it, re-anchoring, reset, make_env."""

from dataclasses import replace

import pytest
import torch
from torch import nn
from torchrl.envs.utils import check_env_specs

from tests.transforms.common import TransformContract
from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.modules import PredictorConfig, PredictorNet, SelectorConfig, SelectorNet
from torchrl_hvac.trainers.free_run import Persistence
from torchrl_hvac.transforms import (
    ClosedLoopEstimate,
    IIDFault,
    SensorFault,
    SensorHistory,
    make_env,
)
from torchrl_hvac.transforms.closed_loop import Reanchor, clean_minutes, start_window
from torchrl_hvac.transforms.history import backfill


class Gate(nn.Module):
    """Takes the prediction when the reading is more than ``tolerance`` K from it."""

    def __init__(self, tolerance: float = 1.0):
        super().__init__()
        self.tolerance = tolerance

    def forward(self, window, first, second):
        distance = (first - second).abs()
        return torch.stack([self.tolerance - distance, torch.zeros_like(distance)], -1)


def _rows(readings):
    """History rows [1, T, 4] of one zone (hour 12, outdoor 30, airflow 0) from readings."""
    t = len(readings)
    rows = torch.zeros(1, t, 4)
    rows[0, :, 0] = 12.0
    rows[0, :, 1] = torch.tensor(readings)
    rows[0, :, 2] = 30.0
    return rows


def _window(temperature, k=20):
    row = _rows([temperature])[:, 0]
    return backfill(row, k)


def test_a_rejected_reading_never_enters_the_history():
    rows = _rows([22.0, 35.0, 22.0, float("nan"), 22.0])
    history, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, None)
    assert history[0, 20:, 1].tolist() == [22.0] * 5
    assert series["use_predicted"][0, :, 0].tolist() == [False, True, False, True, False]
    assert series["estimate"].shape == (1, 5, 1)


def test_readings_that_agree_with_one_another_reanchor_a_drifted_window():
    # The window says 25 °C; the sensor says 22 °C every minute (and it is right).
    rows = _rows([22.0] * 8)
    rule = Reanchor(minutes=10, agree=5, tolerance_k=0.25, flat_k=0.0)
    _, _, stuck = clean_minutes(Persistence(1), Gate(), _window(25.0), rows, None, None)
    assert stuck["estimate"][0, :, 0].tolist() == [25.0] * 8
    _, memory, fixed = clean_minutes(Persistence(1), Gate(), _window(25.0), rows, None, rule)
    # Five rejected readings agree; the sixth is taken, and the window moves onto it.
    assert fixed["estimate"][0, :, 0].tolist() == [25.0] * 5 + [22.0] * 3
    assert fixed["use_predicted"][0, :, 0].tolist() == [True] * 5 + [False] * 3
    assert memory.residuals.shape == memory.readings.shape == (1, 10, 1)
    assert memory.rejected.tolist() == [[0.0]]


def test_a_flat_reading_never_reanchors_a_moving_one_does():
    # The window says 25 °C and the zone warms 0.05 K a minute (the persistence "predictor"
    # cannot know); a held sensor says 22.0 every minute, a healthy one 22 + 0.05 t.
    rule = Reanchor(minutes=10, agree=5, tolerance_k=0.25, flat_k=0.01)
    held = _rows([22.0] * 8)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(25.0), held, None, rule)
    assert series["use_predicted"][0, :, 0].all()
    moving = _rows([22.0 + 0.05 * t for t in range(8)])
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(25.0), moving, None, rule)
    assert series["use_predicted"][0, :, 0].tolist() == [True] * 5 + [False] * 3


def test_a_drift_budget_delays_reanchoring_until_the_estimate_could_have_drifted_that_far():
    # 3 K apart: with 0.1 K a minute, the readings are taken once 0.25 + 0.1 m >= 3 (m = 28).
    rows = _rows([22.0] * 32)
    rule = Reanchor(minutes=40, agree=5, tolerance_k=0.25, flat_k=0.0, drift_k_per_minute=0.1)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(25.0), rows, None, rule)
    assert series["use_predicted"][0, :, 0].tolist() == [True] * 28 + [False] * 4


class Rising(Persistence):
    """Predicts each zone's last temperature plus 0.5 K: a free run that drifts on its own."""

    def forward(self, window):
        return super().forward(window) + 0.5


def test_readings_that_agree_as_read_reanchor_an_estimate_that_drifts_on_its_own():
    # The zone holds 22.0-22.05 °C; the estimate starts 2 K off and rises 0.5 K a minute, so
    # each reading's offset from it grows and no two agree within 0.25 K; as read they do.
    rows = _rows([22.0 + 0.01 * (t % 6) for t in range(10)])
    offsets = Reanchor(minutes=10, agree=5, tolerance_k=0.25)
    _, _, series = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, offsets)
    assert series["use_predicted"][0, :, 0].all()
    as_read = Reanchor(minutes=10, agree=5, tolerance_k=0.25, raw_k=0.1)
    _, _, series = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, as_read)
    assert series["use_predicted"][0, :5, 0].all()
    assert series["estimate"][0, 5, 0] == rows[0, 5, 1]
    assert as_read.key() == {**offsets.key(), "raw_k": 0.1} and "raw_k" not in offsets.key()


def test_the_range_check_rejects_implausible_readings_whatever_the_selector_says():
    rows = _rows([22.0, 31.0, 14.0, 22.0])
    trusting = Gate(tolerance=100.0)  # would take every reading
    _, _, series = clean_minutes(Persistence(1), trusting, _window(22.0), rows, None, None)
    assert series["use_predicted"][0, :, 0].tolist() == [False, True, True, False]
    assert series["estimate"][0, :, 0].tolist() == [22.0] * 4
    _, _, raw = clean_minutes(Persistence(1), trusting, _window(22.0), rows, None, None, None)
    assert raw["estimate"][0, :, 0].tolist() == [22.0, 31.0, 14.0, 22.0]
    with pytest.raises(ValueError, match=r"plausible_c.*\(30.0, 15.0\)"):
        clean_minutes(Persistence(1), trusting, _window(22.0), rows, None, None, (30.0, 15.0))


def test_a_free_run_that_drifts_is_held_at_the_band_edge_and_reanchors_there():
    # The estimate starts 2 K off and rises 0.5 K a minute on its own; the zone holds
    # 22.0-22.05 °C, so every reading is rejected and no two offsets agree while it rises.
    rows = _rows([22.0 + 0.01 * (t % 6) for t in range(40)])
    rule = Reanchor(minutes=10, agree=5, tolerance_k=0.25)
    _, _, free = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, rule, None)
    assert free["use_predicted"][0, :, 0].all() and free["estimate"][0, -1, 0] > 40.0
    _, _, held = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, rule)
    assert held["estimate"].max() <= 30.0
    # Flat at 30 °C, the readings' offsets agree, and the zone's readings are taken again.
    assert not held["use_predicted"][0, -10:, 0].any()
    assert torch.allclose(held["estimate"][0, -10:, 0], rows[0, -10:, 1])


def test_a_zone_free_for_hold_after_minutes_holds_its_estimate_and_keys_results_only_then():
    # No reading is ever taken (NaN); the predictor alone would rise 0.5 K a minute.
    rows = _rows([float("nan")] * 8)
    rule = Reanchor(hold_after_minutes=3)
    _, _, series = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, rule)
    assert series["estimate"][0, :, 0].tolist() == [24.5, 25.0, 25.5] + [25.5] * 5
    _, _, free = clean_minutes(Rising(1), Gate(), _window(24.0), rows, None, Reanchor())
    assert free["estimate"][0, -1, 0] == 28.0
    assert rule.key() == {**Reanchor().key(), "hold_after_minutes": 3}
    assert "hold_after_minutes" not in Reanchor().key()
    with pytest.raises(ValueError, match="hold_after_minutes must be >= 1 or None, got 0"):
        Reanchor(hold_after_minutes=0)


def test_a_free_zone_is_shown_its_margin_toward_the_nearer_edge_and_the_window_is_not():
    # Readings taken for 2 minutes, then none (NaN) for 6: the zone runs on persistence.
    rows = _rows([23.0, 23.0] + [float("nan")] * 6)
    rule = Reanchor(margin_k=0.2, margin_k_per_hour=6.0, margin_max_k=0.6)
    history, _, series = clean_minutes(Persistence(1), Gate(), _window(23.0), rows, None, rule)
    shown = series["shown"][0, :, 0].tolist()
    # Free minute m (1-6) is shown 0.2 + 0.1 m K above 23 (the band's top is nearer), at most 0.6.
    assert shown == pytest.approx([23.0, 23.0, 23.3, 23.4, 23.5, 23.6, 23.6, 23.6])
    # The predictor never reads the margin, nor does the estimate the loop is judged by.
    assert (history[0, -8:, 1] == 23.0).all() and (series["estimate"] == 23.0).all()
    cold = _rows([20.0] + [float("nan")] * 2)  # nearer the band's bottom: moved down
    _, _, low = clean_minutes(Persistence(1), Gate(), _window(20.0), cold, None, rule)
    assert low["shown"][0, :, 0].tolist() == pytest.approx([20.0, 19.7, 19.6])
    assert rule.key() == {
        **Reanchor().key(),
        **{"margin_k": 0.2, "margin_k_per_hour": 6.0, "margin_max_k": 0.6},
        "margin_band_c": (19.0, 24.0),
    }
    assert "margin_k_per_hour" not in Reanchor(margin_k_per_hour=1.0).key()
    with pytest.raises(ValueError, match="0 <= margin_k <= margin_max_k"):
        Reanchor(margin_k=2.0)


ALARM = Reanchor(flat_k=0.0, cusum_k=0.01, cusum_h=0.3, cusum_tau_minutes=0)


def _ramp(minutes=40, rate=-0.05, after=20):
    """22 °C for 5 minutes, a ramp of ``rate`` K/min for ``minutes``, 22 °C for ``after``."""
    return [22.0] * 5 + [22.0 + rate * (m + 1) for m in range(minutes)] + [22.0] * after


def test_the_drift_alarm_catches_a_slow_ramp_rolls_it_back_and_rejoins_after_it():
    readings = _ramp()
    rows = _rows(readings)
    _, _, plain = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, None)
    assert plain["estimate"][0, 44, 0] == pytest.approx(20.0)  # followed it all the way
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, ALARM)
    use, estimate = series["use_predicted"][0, :, 0], series["estimate"][0, :, 0]
    fired = use.tolist().index(True)
    # Each minute leans 0.05 K, counted 0.03 (clipped) less 0.01: 0.3 K after 16 minutes.
    assert fired == 5 + 15
    assert use[fired:45].all()  # the rest of the ramp is rejected
    # The prediction (the window's 0.75 K of drift) rolled back by the 16 clipped residuals
    # summed, 0.48 K; then held there (persistence) for the rest of the ramp.
    assert estimate[fired].item() == pytest.approx(22.0 - 0.75 + 0.48, abs=1e-4)
    assert estimate[44].item() == pytest.approx(estimate[fired].item(), abs=1e-4)
    # After the ramp the readings stand steadily off the estimate: taken again.
    assert not use[-5:].any()
    assert estimate[-1].item() == pytest.approx(22.0)


def test_the_drift_alarm_stays_quiet_on_readings_that_do_not_lean():
    wobble = [22.0 + 0.02 * ((-1) ** m) for m in range(200)]
    rows = _rows(wobble)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, ALARM)
    assert not series["use_predicted"].any()


def test_the_drift_alarm_is_off_by_default_and_keys_results_only_when_on():
    assert Reanchor().cusum_k is None
    # The rule's key is what it was before the alarm existed, so results keyed then stay current.
    before = {"minutes", "agree", "tolerance_k", "span_minutes", "flat_k", "flat_minutes"}
    assert set(Reanchor().key()) == before | {"drift_k_per_minute"}
    assert ALARM.key()["cusum_k"] == 0.01 and ALARM.key()["rejoin_minutes"] == 30
    with pytest.raises(ValueError, match="cusum_k >= 0, cusum_h > 0"):
        Reanchor(cusum_k=0.01, cusum_h=0.0)
    with pytest.raises(ValueError, match="rejoin_minutes <= minutes"):
        Reanchor(cusum_k=0.01, rejoin_minutes=40)


CHECK = Reanchor(check_minutes=30, check_k=0.4)


def test_the_model_check_distrusts_a_ramp_rolls_it_back_and_trusts_the_zone_after_it():
    wobble = [22.0 + 0.02 * ((-1) ** m) for m in range(70)]  # moves: no flat line
    rows = _rows(_ramp(after=0) + wobble)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, CHECK)
    use, estimate = series["use_predicted"][0, :, 0], series["estimate"][0, :, 0]
    fired = use.tolist().index(True)
    # The shadow (persistence from 22 °C) and a reading 0.45 K under it: the ramp's 9th minute.
    assert fired == 5 + 8
    assert estimate[fired].item() == pytest.approx(22.0)  # the segment's drift undone
    assert use[fired:45].all() and estimate[fired:45].eq(22.0).all()
    # Trusted again once six readings after the ramp stand steadily off the estimate (the
    # ramp's own, 0.05 K a minute apart, never did: the slope test).
    back = 45 + 5
    assert use[:back].sum() == back - fired and not use[back:].any()
    assert torch.equal(estimate[back:], rows[0, back:, 1])


def test_the_model_check_does_not_undo_reanchoring_nor_fire_on_a_steady_zone():
    # A drifted window (25 °C) re-anchored onto healthy readings: no alarm after the shift.
    rows = _rows([22.0 + 0.01 * m for m in range(120)])
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(25.0), rows, None, CHECK)
    use = series["use_predicted"][0, :, 0]
    assert use[:5].all() and not use[6:].any()
    wobble = _rows([22.0 + 0.02 * ((-1) ** m) for m in range(200)])
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), wobble, None, CHECK)
    assert not series["use_predicted"].any()


def test_the_model_check_is_off_by_default_and_keys_results_only_when_on():
    assert Reanchor().check_minutes is None and "check_k" not in Reanchor().key()
    assert CHECK.key()["check_minutes"] == 30 and CHECK.key()["check_rejoin_k"] == 1.0
    assert CHECK.key()["check_rejoin_slope_k"] == 0.005
    with pytest.raises(ValueError, match="check_minutes >= 2"):
        Reanchor(check_minutes=1)
    with pytest.raises(ValueError, match="0 < check_k <= check_rejoin_k"):
        Reanchor(check_minutes=30, check_k=2.0)


def test_make_env_carries_the_model_check_over_steps_and_partial_resets():
    env = _persistence_loop(reanchor=CHECK, batch_size=(2,))
    td = env.rollout(4, break_when_any_done=False)
    loop = next(t for t in env.transform if isinstance(t, ClosedLoopEstimate))
    assert loop._memory.check.age.shape == (2,)
    step = td[:, -1]["next"].clone()
    step.set("_reset", torch.tensor([[True], [False]]))
    env.reset(step)
    assert loop._memory.check.age[0] == 0 and loop._memory.check.age[1] > 0


REPLAY = Reanchor(minutes=10, agree=5, tolerance_k=0.25, replay_minutes=40, replay_from_minutes=20)
HOLD = replace(REPLAY, replay_hold_minutes=60)  # the check, holding a caught zone an hour


def _day(minutes):
    """A healthy zone's readings: a slow wave, never a flat line, never retracing itself."""
    return [
        22.0 + 0.3 * torch.sin(torch.tensor(m / 7.0)).item() + 0.002 * m for m in range(minutes)
    ]


def test_the_replay_check_rejects_a_recording_and_never_reanchors_onto_it():
    healthy = _day(80)
    # From minute 50 the sensor replays what it said 40 minutes earlier (the check's longest
    # lag): rejected from the run's fifth minute on, and never re-anchored onto.
    readings = healthy[:50] + healthy[10:40]
    rows = _rows(readings)
    _, memory, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, REPLAY)
    use = series["use_predicted"][0, :, 0]
    assert not use[:54].any() and use[54:].all()
    assert memory.tape.readings.shape == (1, 40, 1) and memory.tape.runs.shape == (1, 21, 1)
    # The same readings without the check: the recording is taken as the truth.
    rule = Reanchor(minutes=10, agree=5, tolerance_k=0.25)
    _, _, taken = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, rule)
    assert not taken["use_predicted"].any()


def test_the_replay_check_stays_quiet_on_a_healthy_zone_and_lags_outside_its_range():
    rows = _rows(_day(120))
    for rule in (REPLAY, HOLD):  # and a hold holds nothing it never caught
        _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, rule)
        assert not series["use_predicted"].any()
    # A replay 10 minutes back is shorter than replay_from_minutes (20): not this check's.
    healthy = _day(80)
    rows = _rows(healthy[:50] + healthy[40:70])
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, REPLAY)
    assert not series["use_predicted"].any()
    # A value that does not move repeats itself at every lag: the flat-line rule's, not this.
    no_flat_line = replace(REPLAY, flat_minutes=0)
    rows = _rows([22.0] * 80)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, no_flat_line)
    assert not series["use_predicted"].any()


def _replay_over_a_lie():
    """Readings whose minutes 50-79 replay the truth of 40 minutes earlier, of which the
    loop saw minutes 20-29 only as a lie (35 °C), then today's zone, 0.5 K off the tape."""
    healthy = _day(80)
    seen = healthy[:20] + [35.0] * 10 + healthy[30:50]
    today = [healthy[39] + 0.5 + 0.002 * m for m in range(20)]
    return _rows(seen + healthy[10:40] + today)


def test_the_replay_hold_keeps_a_caught_zone_caught_through_what_its_tape_cannot_match():
    rows = _replay_over_a_lie()
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, REPLAY)
    use = series["use_predicted"][0, :, 0]
    # Without the hold: caught from minute 54, then the tape's lie (minutes 60-69 replay
    # minutes 20-29) matches nothing and gets through until the run builds up again.
    assert use[54:60].all() and not use[60:70].any() and use[74:80].all()
    _, memory, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, HOLD)
    use = series["use_predicted"][0, :, 0]
    # With it: caught from minute 54 to the tape's end, released by the jump back to today.
    assert use[20:30].all() and not use[30:54].any()  # the lie itself, then healthy
    assert use[54:80].all() and not use[80:].any()
    assert memory.tape.held.shape == (1, 1) and memory.tape.held.sum() == 0
    # A hold shorter than the lie lets its end through.
    short = replace(REPLAY, replay_hold_minutes=4)
    _, _, series = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, short)
    use = series["use_predicted"][0, :, 0]
    assert use[54:63].all() and not use[63:70].any()


def test_the_replay_check_is_off_by_default_and_keys_results_only_when_on():
    assert Reanchor().replay_minutes is None and "replay_k" not in Reanchor().key()
    assert REPLAY.key()["replay_minutes"] == 40 and REPLAY.key()["replay_run"] == 5
    assert Reanchor.parse("replay_minutes=1440").replay_from_minutes == 60
    with pytest.raises(ValueError, match="2 <= replay_from_minutes <= replay_minutes"):
        Reanchor(replay_minutes=30, replay_from_minutes=60)
    with pytest.raises(ValueError, match=r"3 <= replay_run <= minutes \+ 2"):
        Reanchor(replay_minutes=30, replay_run=2)  # one reading cannot move
    # The hold keys results only when on, so cells made under the check alone stay current.
    assert "replay_hold_minutes" not in REPLAY.key() and "replay_jump_k" not in REPLAY.key()
    hold = Reanchor.parse("replay_minutes=1440,replay_hold_minutes=120")
    assert hold.key()["replay_hold_minutes"] == 120 and hold.key()["replay_jump_k"] == 0.2
    assert "replay_jump_k" not in Reanchor(replay_hold_minutes=120).key()  # no check, no hold
    with pytest.raises(ValueError, match="replay_hold_minutes >= 1"):
        Reanchor(replay_minutes=30, replay_hold_minutes=0)


def test_make_env_carries_the_replay_tape_over_steps_and_forgets_it_on_a_reset():
    env = _persistence_loop(reanchor=Reanchor(replay_minutes=60), batch_size=(2,))
    td = env.rollout(3, break_when_any_done=False)  # 45 minutes after the reset
    loop = next(t for t in env.transform if isinstance(t, ClosedLoopEstimate))
    tape = loop._memory.tape.readings
    assert tape.shape == (2, 60, 4)
    assert tape[:, :15].isnan().all() and not tape[:, 15:].isnan().any()
    step = td[:, -1]["next"].clone()
    step.set("_reset", torch.tensor([[True], [False]]))
    env.reset(step)
    assert loop._memory.tape.readings[0].isnan().all()
    assert not loop._memory.tape.readings[1].isnan().all()


def test_random_faults_do_not_reanchor():
    generator = torch.Generator().manual_seed(0)
    readings = (10 + 30 * torch.rand(200, generator=generator)).tolist()
    rows = _rows(readings)
    _, _, plain = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None, None)
    _, _, guarded = clean_minutes(Persistence(1), Gate(), _window(22.0), rows, None)
    assert torch.equal(plain["estimate"], guarded["estimate"])


def test_start_window_believes_only_plausible_readings():
    row = torch.tensor([[12.0, 23.0, 35.0, float("nan"), 30.0, 0.0, 0.0, 0.0]])
    window, believed = start_window(row, 5, 22.0, (15.0, 30.0))
    assert believed.tolist() == [[True, False, False]]
    assert window[0, :, 1:4].tolist() == [[23.0, 22.0, 22.0]] * 5
    assert window.shape == (1, 5, 8)


def _nets(k=20):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        predictor = PredictorNet(PredictorConfig(n_zones=4, k=k, hidden=(32,)))
        config = SelectorConfig(4, k, channels=(8,) * 4, hidden=(16,), closed_loop=True)
        selector = SelectorNet(config)
    return predictor, selector


class TestClosedLoopContract(TransformContract):
    def make_transform(self):
        return [SensorFault(IIDFault(0.3), seed=0), ClosedLoopEstimate(*_nets())]


def _persistence_loop(**options):
    """The four-zone building under IID p = 0.5 behind a persistence-and-gate closed loop."""
    return make_env(
        "four_zone",
        faults=[IIDFault(0.5)],
        predictor=Persistence(4),
        selector=Gate(),
        closed_loop=True,
        period=Period("08-01", 1),
        seed=0,
        **options,
    )


def test_the_step_cleans_every_minute_of_the_block():
    td = _persistence_loop().rollout(6)
    # The history the controller's step saw holds no fault: readings were replaced.
    history = td["next", keys.HISTORY_STATES][..., 1:5]
    truth = td["next", keys.TRUE_TEMPERATURE]
    assert (history - truth.unsqueeze(-2)).abs().max() < 3.0
    assert td["next", keys.PROPOSAL_USE_PREDICTED].any()
    estimate = td["next", keys.ESTIMATE_TEMPERATURE]
    reading = td["next", keys.SENSOR_TEMPERATURE]
    used = td["next", keys.PROPOSAL_USE_PREDICTED]
    assert torch.equal(estimate[~used], reading[~used])


def test_make_env_passes_the_rule_and_a_free_zone_is_shown_its_margin():
    rule = Reanchor(margin_k=0.1, margin_k_per_hour=0.4, margin_max_k=0.8)
    env = _persistence_loop(reanchor=rule)
    assert next(t for t in env.transform if isinstance(t, ClosedLoopEstimate)).reanchor == rule
    td = env.rollout(6)
    used = td["next", keys.PROPOSAL_USE_PREDICTED]
    lead = (td["next", keys.ESTIMATE_TEMPERATURE] - td["next", keys.PROPOSAL_PREDICTED]).abs()
    assert used.any()
    assert ((lead[used] >= 0.1 - 1e-5) & (lead[used] <= 0.8 + 1e-5)).all()


def test_make_env_follows_the_selector_it_is_given():
    predictor, selector = _nets()
    closed = make_env("four_zone", predictor=predictor, selector=selector, seed=0)
    assert any(isinstance(t, ClosedLoopEstimate) for t in closed.transform)
    assert not any(isinstance(t, SensorHistory) for t in closed.transform)
    paper = make_env("four_zone", predictor=predictor, selector=selector, closed_loop=False)
    assert not any(isinstance(t, ClosedLoopEstimate) for t in paper.transform)
    check_env_specs(closed, seed=0)


def test_partial_reset_keeps_the_other_buildings_windows():
    predictor, selector = _nets()
    env = make_env(
        "four_zone",
        predictor=predictor,
        selector=selector,
        batch_size=(2,),
        seed=0,
        period=Period("08-01", 1),
    )
    td = env.rollout(3, break_when_any_done=False)
    before = td[:, -1]["next", keys.HISTORY_STATES].clone()
    step = td[:, -1]["next"].clone()
    step.set("_reset", torch.tensor([[True], [False]]))
    after = env.reset(step)[keys.HISTORY_STATES]
    assert torch.equal(after[1], before[1])
    assert not torch.equal(after[0], before[0])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"selector": None}, "pass both as networks"),
        ({"history": 10}, "k=20-minute windows"),
    ],
)
def test_bad_closed_loop_stacks_say_what_is_wrong(kwargs, message):
    predictor, selector = _nets()
    arguments = {"predictor": predictor, "selector": selector, "closed_loop": True, **kwargs}
    with pytest.raises(ValueError, match=message):
        make_env("four_zone", **arguments)


def test_a_rule_is_parsed_from_its_fields_and_a_bad_one_is_named():
    rule = Reanchor.parse("margin_k=0.1, margin_k_per_hour=0.4,flat_minutes=5,raw_k=None")
    assert rule == Reanchor(margin_k=0.1, margin_k_per_hour=0.4, flat_minutes=5)
    assert Reanchor.parse("") == Reanchor()
    with pytest.raises(ValueError, match="fields of .*'margin_k'.*; got 'margin=1'"):
        Reanchor.parse("margin=1")
    with pytest.raises(ValueError, match="margin_k of a re-anchoring rule is a number, got 'x'"):
        Reanchor.parse("margin_k=x")
    with pytest.raises(ValueError, match="0 <= margin_k <= margin_max_k"):
        Reanchor.parse("margin_k=3")


def test_bad_reanchor_and_plausible_band_are_refused():
    with pytest.raises(ValueError, match="agree <= minutes"):
        Reanchor(minutes=3, agree=5)
    with pytest.raises(ValueError, match="span_minutes <= minutes and flat_k >= 0, got 40"):
        Reanchor(span_minutes=40)
    with pytest.raises(ValueError, match="drift_k_per_minute must be > 0 or None, got -0.1"):
        Reanchor(drift_k_per_minute=-0.1)
    with pytest.raises(ValueError, match="raw_k must be > 0 K or None, got 0"):
        Reanchor(raw_k=0)
    with pytest.raises(ValueError, match="low < high"):
        ClosedLoopEstimate(*_nets(), plausible_c=(30.0, 15.0))
