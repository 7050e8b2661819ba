"""Sensor fault models and the SensorFault transform."""

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv

from torchrl_hvac import keys
from torchrl_hvac.modules import ConstantController
from torchrl_hvac.transforms import (
    BiasFault,
    ContinuousFault,
    DriftFault,
    DropoutFault,
    IIDFault,
    SensorFault,
    SpoofFault,
    StuckFault,
)

from .common import CONTROL_STEPS_FIRST, STEPS, TransformContract, building


class TestSensorFaultContract(TransformContract):
    def make_transform(self):
        return SensorFault(IIDFault(0.3), ContinuousFault(0.05, 4, hold=True), seed=0)


def rollout(*models, minutes=1440, batch_size=(8,), seed=0, fault_seed=0, step_minutes=1):
    """The per-minute series ``[*B, minutes, n]`` of a rollout, on a T = ``step_minutes`` env:
    ``("next", key)`` for each key of the step's minutes, flattened over the steps."""
    env = building(batch_size, step_minutes)
    if seed:
        env.set_seed(seed)
    env = TransformedEnv(env, SensorFault(*models, seed=fault_seed))
    td = env.rollout(minutes // step_minutes, ConstantController(0), break_when_any_done=False)
    flat = td["next", keys.MINUTES].flatten(-2, -1)  # [*B, steps, T] -> [*B, minutes]
    return TensorDict({"next": flat}, batch_size=flat.shape)


@STEPS
def test_iid_rate_within_a_binomial_bound(step_minutes):
    p = 0.2
    td = rollout(IIDFault(p), step_minutes=step_minutes)
    faults = td["next", keys.SENSOR_FAULT]
    n = faults.numel()
    assert abs(faults.float().mean().item() - p) < 4 * math.sqrt(p * (1 - p) / n)
    values = td["next", keys.SENSOR_TEMPERATURE][faults]
    assert values.min() >= 10.0 and values.max() <= 40.0
    clean = td["next", keys.SENSOR_TEMPERATURE][~faults]
    assert torch.equal(clean, td["next", keys.TRUE_TEMPERATURE][~faults])


@STEPS
def test_truth_is_bit_identical_with_and_without_faults(step_minutes):
    faulty = rollout(IIDFault(0.5), SpoofFault(0.1, 3, 15.0), step_minutes=step_minutes)
    clean = rollout(step_minutes=step_minutes)
    assert torch.equal(faulty["next", keys.TRUE_TEMPERATURE], clean["next", keys.TRUE_TEMPERATURE])
    assert not torch.equal(
        faulty["next", keys.SENSOR_TEMPERATURE], clean["next", keys.SENSOR_TEMPERATURE]
    )


def test_same_seed_same_faults_whatever_the_env_does():
    a = rollout(IIDFault(0.3), ContinuousFault(0.1, 3), seed=0, fault_seed=5)
    b = rollout(IIDFault(0.3), ContinuousFault(0.1, 3), seed=11, fault_seed=5)
    c = rollout(IIDFault(0.3), ContinuousFault(0.1, 3), seed=0, fault_seed=6)
    assert torch.equal(a["next", keys.SENSOR_FAULT], b["next", keys.SENSOR_FAULT])
    assert not torch.equal(a["next", keys.SENSOR_FAULT], c["next", keys.SENSOR_FAULT])


@pytest.mark.parametrize(
    "models",
    [
        lambda: [IIDFault(0.3)],
        lambda: [ContinuousFault(0.05, 7, hold=True)],
        lambda: [IIDFault(0.2), ContinuousFault(0.1, 3), StuckFault(0.02, 10)],
        lambda: [DropoutFault(0.1), DriftFault(0.5), BiasFault(0.3, zones=(2,))],
    ],
)
def test_same_faults_at_every_step_length(models):
    """Faults are a per-minute process: T = 1 and T = 15 see the very same minutes."""
    per_minute = rollout(*models(), minutes=600, fault_seed=3, step_minutes=1)
    block = rollout(*models(), minutes=600, fault_seed=3, step_minutes=15)
    assert torch.equal(per_minute["next", keys.SENSOR_FAULT], block["next", keys.SENSOR_FAULT])
    faulty = per_minute["next", keys.SENSOR_FAULT]
    # Readings where a fault wrote a value of its own (not truth + offset) agree exactly.
    sensor_1 = per_minute["next", keys.SENSOR_TEMPERATURE]
    sensor_15 = block["next", keys.SENSOR_TEMPERATURE]
    assert torch.equal(sensor_1.isnan(), sensor_15.isnan())
    finite = ~sensor_1.isnan()
    # Truth itself differs by float32 rounding between the two steppings (< 1e-3 K).
    assert torch.allclose(sensor_1[finite], sensor_15[finite], atol=2e-3)
    assert faulty.any()


def _runs(mask_over_time):
    """Lengths of the complete runs of True along dim 0 of a [T, ...] bool tensor (runs that
    touch the first or last minute are cut by the window and left out)."""
    lengths = []
    for series in mask_over_time.reshape(mask_over_time.shape[0], -1).T.tolist():
        run, start = 0, 0
        for t, value in enumerate(series):
            if value:
                start = t if run == 0 else start
                run += 1
            elif run:
                if start > 0:
                    lengths.append(run)
                run = 0
    return lengths


@STEPS
@pytest.mark.parametrize("duration", [2, 5, 20])
def test_continuous_faults_last_exactly_duration_minutes(duration, step_minutes):
    td = rollout(
        ContinuousFault(0.02, duration, hold=True), minutes=1440, step_minutes=step_minutes
    )
    faults = td["next", keys.SENSOR_FAULT].transpose(0, 1)  # [T, B, n]
    runs = _runs(faults)
    # A run can be two faults back to back (a new one may start the minute after one ends).
    assert runs and all(r % duration == 0 for r in runs)
    assert sum(r == duration for r in runs) > 0.8 * len(runs)
    held = td["next", keys.SENSOR_TEMPERATURE].transpose(0, 1)
    starts = faults[1:] & ~faults[:-1]
    t, b, z = starts.nonzero()[0].tolist()
    assert torch.all(held[t + 1 : t + 1 + duration, b, z] == held[t + 1, b, z])


@CONTROL_STEPS_FIRST
def test_continuous_duration_one_matches_iid_statistically(step_minutes):
    p = 0.15
    iid = rollout(IIDFault(p), step_minutes=step_minutes)["next", keys.SENSOR_FAULT].float()
    cont = rollout(ContinuousFault(p, 1), step_minutes=step_minutes)
    cont = cont["next", keys.SENSOR_FAULT].float()
    sigma = math.sqrt(p * (1 - p) / iid.numel())
    assert abs(iid.mean() - cont.mean()) < 5 * sigma
    assert abs(cont.mean() - p) < 4 * sigma
    assert not rollout(ContinuousFault(0.5, 0))["next", keys.SENSOR_FAULT].any()


def test_faults_carry_across_control_steps_and_end_with_the_episode():
    from torchrl_hvac.transforms import make_env

    env = make_env(
        "four_zone", faults=[ContinuousFault(0.01, 40, hold=True)], seed=0, period="august"
    )
    env.reset()
    fault = env.transform[0]
    env.rollout(10, break_when_any_done=False)
    assert (fault.models[0]._remaining > 15).any()  # a 40-minute fault spans control steps
    env.reset()
    assert (fault.models[0]._remaining <= 40).all()
    # after a full reset every fault began after the reset: none is older than one minute
    assert (fault.models[0]._remaining >= 39).sum() == (fault.models[0]._remaining > 0).sum()


@STEPS
def test_partial_reset_clears_fault_state_only_where_asked(step_minutes):
    env = TransformedEnv(
        building((3,), step_minutes), SensorFault(ContinuousFault(1.0, 1000), seed=0)
    )
    td = env.reset()
    for _ in range(5):
        td = env.step(td.set("action", torch.zeros(3, 4, dtype=torch.int64)))["next"]
    model = env.transform.models[0]
    before = model._remaining.clone()
    assert (before == 999 - 5 * step_minutes).all()
    after = env.reset(td.clone().set(keys.RESET, torch.tensor([[False], [True], [False]])))
    assert torch.equal(model._remaining[[0, 2]], before[[0, 2]])
    assert (model._remaining[1] == 999).all()
    # the reset's minute rows repeat the reset reading
    series = after[keys.minute_series(keys.SENSOR_FAULT)]
    assert series.shape == (3, step_minutes, 4) and series[1].all()


@STEPS
def test_other_fault_models(step_minutes):
    def rollout(*models, **options):
        return globals()["rollout"](*models, step_minutes=step_minutes, **options)

    td = rollout(BiasFault(1.5, zones=(1,)), minutes=30, batch_size=())
    sensor, truth = td["next", keys.SENSOR_TEMPERATURE], td["next", keys.TRUE_TEMPERATURE]
    assert torch.allclose(sensor[:, 1] - truth[:, 1], torch.full((30,), 1.5))
    assert torch.equal(sensor[:, [0, 2, 3]], truth[:, [0, 2, 3]])

    td = rollout(DriftFault(0.6), minutes=120, batch_size=())
    error = td["next", keys.SENSOR_TEMPERATURE] - td["next", keys.TRUE_TEMPERATURE]
    assert error[-1].mean().item() == pytest.approx(0.6 * 120 / 60, abs=1e-3)

    td = rollout(StuckFault(0.05, 10), minutes=600, batch_size=(4,))
    faults = td["next", keys.SENSOR_FAULT]
    sensor = td["next", keys.SENSOR_TEMPERATURE]
    b, t, z = faults.nonzero()[0].tolist()
    assert sensor[b, t, z] == sensor[b, t - 1, z]  # repeats the last good reading

    td = rollout(DropoutFault(0.3), minutes=200)
    nan = td["next", keys.SENSOR_TEMPERATURE].isnan()
    assert torch.equal(nan, td["next", keys.SENSOR_FAULT]) and nan.any()

    td = rollout(SpoofFault(0.05, 5, 16.0), minutes=300)
    attacked = td["next", keys.SENSOR_FAULT]
    assert (td["next", keys.SENSOR_TEMPERATURE][attacked] == 16.0).all() and attacked.any()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: IIDFault(1.5), r"probability must be in \[0, 1\], got 1.5"),
        (lambda: ContinuousFault(-0.1, 3), r"probability must be in \[0, 1\], got -0.1"),
        (lambda: ContinuousFault(0.1, -2), "duration must be a non-negative integer"),
        (lambda: IIDFault(0.1, low=30.0, high=20.0), "low <= high, got low=30.0, high=20.0"),
        (lambda: SensorFault("iid"), "takes FaultModel instances"),
    ],
)
def test_bad_fault_settings(make, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make()


def test_fault_zone_outside_the_building():
    env = TransformedEnv(building(), SensorFault(IIDFault(0.1, zones=(7,))))
    with pytest.raises(ValueError, match=r"fault zones \(7,\) must lie in \[0, 4\)"):
        env.reset()


def test_fault_state_lives_in_registered_buffers():
    from torchrl.envs import TransformedEnv

    from torchrl_hvac.transforms import DriftFault, StuckFault

    transform = SensorFault(
        ContinuousFault(0.2, 5, hold=True), StuckFault(0.2, 3), DriftFault(1.0), seed=0
    )
    env = TransformedEnv(building((2,)), transform)
    env.rollout(2)
    state = transform.state_dict()
    assert {
        "models.0._remaining",
        "models.0._value",
        "models.1._last_good",
        "models.2._minutes",
    } <= set(state)
    assert state["models.2._minutes"].shape == (2, 1) and (state["models.2._minutes"] == 31).all()
    # .to() moves them with the transform (to another dtype here: there is no GPU to move to)
    transform.models[2].to(torch.float64)
    assert transform.models[2]._minutes.dtype == torch.float64


def test_fault_model_and_estimate_hooks_are_abstract():
    from torchrl_hvac.transforms import FaultModel
    from torchrl_hvac.transforms.selector import EstimateTransform

    class NoApply(FaultModel):
        pass

    class NoEstimate(EstimateTransform):
        pass

    with pytest.raises(TypeError, match="abstract method apply"):
        NoApply()
    with pytest.raises(TypeError, match="abstract method estimate"):
        NoEstimate(in_keys=[], out_keys=[])


def test_the_docs_example_fault_model_runs_in_the_stack():
    """docs/faults.md's "Writing a fault model" example, as written there."""
    from torchrl_hvac.transforms import FaultModel

    class ClampedFault(FaultModel):
        def __init__(self, top, *, zones=None):
            super().__init__(zones=zones)
            self.top = float(top)

        def apply(self, reading, truth, generator):
            faulty = self._restrict(reading > self.top)
            return torch.where(faulty, torch.full_like(reading, self.top), reading), faulty

    env = TransformedEnv(building(), SensorFault(ClampedFault(21.0), seed=0))
    td = env.rollout(40)["next", "minutes"]
    reading, truth = td["sensor", "zone_temperature"], td["truth", "zone_temperature"]
    assert reading.max() == 21.0 and truth.max() > 21.0
    assert torch.equal(td["sensor", "fault"], truth > 21.0)
