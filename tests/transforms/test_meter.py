"""The meter as a second witness: its model against the buildings' power, and the check
catching a lie the closed loop takes, on the zone that lies."""

import pytest
import torch
from tensordict import TensorDict

from tests.transforms.common import TransformContract
from torchrl_hvac import keys, pretrained
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import (
    ClosedLoopEstimate,
    HoldAttack,
    MeterCheck,
    MeterModel,
    RampAttack,
    make_env,
)
from torchrl_hvac.transforms.closed_loop import Reanchor

METER = Reanchor(meter_k=0.2)


def _minutes(env, airflow_levels, steps):
    """A per-minute trajectory ``[steps * T + 1]`` of ``env`` (one building) under the given
    joint levels per step (cycled), with the meter's keys."""
    td = env.reset()
    rows = [td.select(keys.SENSOR_TEMPERATURE, keys.AIRFLOW, keys.POWER).unsqueeze(0)]
    for step in range(steps):
        td.set(keys.ACTION, torch.tensor(airflow_levels[step % len(airflow_levels)]))
        td = env.step(td)["next"]
        minutes = td.get(keys.MINUTES)
        rows.append(minutes.select(keys.SENSOR_TEMPERATURE, keys.AIRFLOW, keys.POWER))
    return torch.cat(rows, 0)


def test_the_nameplate_model_is_the_rc_meter():
    env = make_building("four_zone", period=Period("08-01", 1), seed=0)
    run = _minutes(env, [[1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 1, 0]], 12)
    model = MeterModel.of(env)
    t = run.get(keys.SENSOR_TEMPERATURE).double()
    predicted = model.predict(run.get(keys.AIRFLOW)[1:].double(), 0.5 * (t[1:] + t[:-1]))
    error = (predicted - run.get(keys.POWER)[1:].double()).abs()
    assert error.max() < 1e-3  # kW: the mean of a minute's two ends against its true mean


def test_a_fitted_model_recovers_the_nameplate_and_refuses_what_cannot_be_told_apart():
    env = make_building("four_zone", period=Period("08-01", 1), seed=0)
    patterns = [[1, 0, 1, 1], [1, 1, 0, 1], [0, 1, 1, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 1]]
    run = _minutes(env, patterns, 18)
    fitted, nameplate = MeterModel.fit(run), MeterModel.of(env)
    assert fitted.gain_kw == pytest.approx(nameplate.gain_kw, rel=1e-3)
    assert fitted.offset_kw == pytest.approx(nameplate.offset_kw, abs=0.02)
    same = _minutes(make_building("four_zone", seed=0), [[1, 1, 1, 1]], 4)
    with pytest.raises(ValueError, match="cannot tell the zones apart"):
        MeterModel.fit(same)
    with pytest.raises(keys.MissingKeyError, match=r"needs \('hvac', 'power'\)"):
        MeterModel.fit(run.exclude(keys.POWER))


def _metered(model: MeterModel, minutes: int = 600, seed: int = 0) -> TensorDict:
    """A per-minute trajectory whose power is ``model``'s: wandering zone temperatures,
    airflow switching on its own in each zone."""
    gen = torch.Generator().manual_seed(seed)
    n = model.n_zones
    temperature = 22 + torch.randn(minutes + 1, n, generator=gen).cumsum(0) * 0.05
    airflow = torch.randint(0, 3, (minutes + 1, n), generator=gen).double() * 0.2
    t = temperature.double()
    power = torch.cat([torch.zeros(1, 1), model.predict(airflow[1:], model.mean_of(t[:-1], t[1:]))])
    return TensorDict(
        {keys.SENSOR_TEMPERATURE: temperature, keys.AIRFLOW: airflow, keys.POWER: power},
        [minutes + 1],
    )


def test_a_fit_finds_the_share_of_the_minute_the_meter_pays_for():
    # EnergyPlus's ideal loads pay for the zone as the minute began (w near 0), the RC env for
    # the mean of its ends (w = 1/2): the fit tells them apart.
    for w in (0.02, 0.5, 0.9):
        truth = MeterModel((0.34, 0.30), (-2.9, -2.5), 0.05, end_weight=(w, w))
        run = _metered(truth)
        fitted = MeterModel.fit(run)
        assert fitted.end_weight == pytest.approx(truth.end_weight, abs=2e-3)
        assert fitted.gain_kw == pytest.approx(truth.gain_kw, rel=1e-3)
        assert fitted.error_w(run) < 0.5
    assert MeterModel((0.34,), (-2.9,)).end_weight == (0.5,)  # the mean, by default
    # A meter that pays for the mean of the ends, read as one that pays for the start: watts off.
    assert MeterModel((0.34, 0.30), (-2.9, -2.5), 0.05).error_w(run) > 1.0


def test_a_meter_model_keeps_in_a_report_and_a_bad_entry_says_where():
    model = MeterModel((0.34, 0.30), (-2.9, -2.5), 0.05, end_weight=(0.02, 0.8))
    assert MeterModel.from_dict(model.as_dict()) == model
    old = {"gain_kw": [0.34], "offset_kw": [-2.9], "base_kw": 0.0}  # before the end weight
    assert MeterModel.from_dict(old).end_weight == (0.5,)
    with pytest.raises(ValueError, match=r"pair\.json must be \{'gain_kw'"):
        MeterModel.from_dict({"gain": [0.3]}, "pair.json")
    with pytest.raises(ValueError, match=r"pair\.json: .*end weights are one per zone"):
        MeterModel.from_dict({**old, "end_weight": [1.5]}, "pair.json")
    run = _metered(MeterModel((0.34,), (-2.9,)))
    with pytest.raises(ValueError, match="no meter of cooling"):  # power that falls as it warms
        MeterModel.fit(run.set(keys.POWER, -run.get(keys.POWER)))


def test_a_meter_model_and_the_check_refuse_bad_settings():
    with pytest.raises(ValueError, match="one gain and one offset per zone"):
        MeterModel((0.3, 0.3), (1.0,))
    with pytest.raises(ValueError, match="must be > 0"):
        MeterModel((0.0,), (1.0,))
    with pytest.raises(ValueError, match="fit the meter of this plant"):
        MeterModel.of(object())
    with pytest.raises(ValueError, match="drift_k must be > 0"):
        MeterCheck(MeterModel((0.3,), (1.0,)), drift_k=0.0)
    with pytest.raises(ValueError, match="meter check needs meter_k"):
        Reanchor(meter_k=-0.1)
    with pytest.raises(ValueError, match="needs closed_loop=True"):
        make_env("single_zone", reanchor=METER, closed_loop=False)


def test_the_meter_check_is_off_by_default_and_keys_results_only_when_on():
    assert Reanchor().meter_k is None and "meter_noise_kw" not in Reanchor().key()
    assert METER.key()["meter_k"] == 0.2 and METER.key()["meter_noise_kw"] == 0.01
    assert Reanchor.parse("meter_k=0.3,meter_noise_kw=0.002").meter_noise_kw == 0.002


def _loop(preset, faults, **kwargs):
    return make_env(
        preset,
        faults=faults,
        seed=0,
        period=Period("08-01", 1),
        keep_minutes=True,
        predictor=pretrained.load(preset, "predictor"),
        selector=pretrained.load(preset, "selector"),
        **kwargs,
    )


def _errors(env, levels, steps):
    """Per step: the reading's and the estimate's errors against the truth ``[steps, n]``."""
    td, lie, seen = env.reset(), [], []
    for step in range(steps):
        td = env.step(td.set(keys.ACTION, torch.tensor(levels[step % len(levels)])))["next"]
        truth = td.get(keys.TRUE_TEMPERATURE)
        lie.append(td.get(keys.SENSOR_TEMPERATURE) - truth)
        seen.append(td.get(keys.ESTIMATE_TEMPERATURE) - truth)
    return torch.stack(lie), torch.stack(seen), td


def test_the_check_undoes_a_ramp_the_loop_takes_on_the_zone_that_lies():
    ramp = [RampAttack(1.0, 240, zones=[0])]
    # zone 1 (the joint action's lowest digit) always cooled, the others on and off
    levels = [5, 11, 3, 13, 9, 7, 15, 1]
    lie, seen, td = _errors(_loop("four_zone", ramp, reanchor=METER), levels, 12)
    assert lie[-1, 0].abs() > 2.5 and lie[-1, 1:].abs().max() < 1e-6
    assert seen[-4:, 0].abs().max() < 0.15  # the loop took the ramp; the meter undid it
    assert seen[:, 1:].abs().max() < 0.02  # and blamed no other zone
    flagged = td.get((keys.MINUTES, *keys.PROPOSAL_USE_PREDICTED))
    assert flagged[:, 0].all() and not flagged[:, 1:].any()
    lie, seen, _ = _errors(_loop("four_zone", ramp), levels, 12)
    assert seen[-1, 0].abs() > 2.5  # without the meter the loop follows the lie


def test_a_zone_the_loop_runs_free_keeps_its_margin_on_the_corrected_estimate():
    rule = Reanchor(margin_k=0.1, margin_k_per_hour=0.4, margin_max_k=0.8, meter_k=0.2)
    env = _loop("single_zone", [HoldAttack(1.0, 240)], reanchor=rule)
    assert env.transform[[type(t) for t in env.transform].index(MeterCheck)].margin == (
        0.1,
        0.4,
        0.8,
    )
    lie, seen, td = _errors(env, [1], 6)  # the held value is caught as a flat line
    assert td.get(keys.PROPOSAL_USE_PREDICTED).all() and lie[-1].abs() > 1.0
    hours = 5 * 15 / 60  # free since the flat-line rule's tenth minute, about
    assert 0.1 + 0.4 * hours - 0.1 < seen[-1].abs() < 0.1 + 0.4 * 1.5 + 0.05


def test_the_check_leaves_a_healthy_building_alone():
    _, seen, _ = _errors(_loop("four_zone", [], reanchor=METER), [5, 10, 3, 0, 12], 10)
    _, plain, _ = _errors(_loop("four_zone", []), [5, 10, 3, 0, 12], 10)
    assert (seen - plain).abs().max() < 0.02


def test_make_env_appends_the_check_after_the_loop_and_forgets_a_reset_building():
    env = _loop("single_zone", [RampAttack(1.0, 240)], reanchor=METER, batch_size=(2,))
    names = [type(t) for t in env.transform]
    assert names.index(MeterCheck) == names.index(ClosedLoopEstimate) + 1
    check = env.transform[names.index(MeterCheck)]
    td = env.reset()
    for _ in range(4):
        td = env.step(td.set(keys.ACTION, torch.ones(2, dtype=torch.int64)))["next"]
    blamed = check._state["delta"][:, 1, 0]  # the hypothesis "zone 1 lies", its δ
    assert (blamed.abs() > 0.5).all()
    td.set("_reset", torch.tensor([[True], [False]]))
    env.reset(td)
    after = check._state["delta"][:, 1, 0]
    assert after[0] == 0 and after[1] == blamed[1]


def test_the_check_stepped_without_minutes_says_where_it_belongs():
    check = MeterCheck(MeterModel((0.3,), (1.0,)))
    reset = TensorDict(
        {
            keys.ESTIMATE_TEMPERATURE: torch.full((1,), 22.0),
            keys.PROPOSAL_USE_PREDICTED: torch.zeros(1, dtype=torch.bool),
        }
    )
    check._reset(None, reset)
    with pytest.raises(RuntimeError, match="right after ClosedLoopEstimate"):
        check._step(reset, reset.clone())


class TestMeterCheckContract(TransformContract):
    def make_transform(self):
        predictor = pretrained.load("four_zone", "predictor")
        selector = pretrained.load("four_zone", "selector")
        return [
            ClosedLoopEstimate(predictor, selector),
            MeterCheck(MeterModel.of(make_building("four_zone"))),
        ]
