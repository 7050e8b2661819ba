"""Detection metrics: counts, episodes and delays on hand-made steps, and on a real stack."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys, pretrained
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import evaluate
from torchrl_hvac.evaluation.detection import DetectionCounter, detection_text
from torchrl_hvac.evaluation.run import LearnedParts
from torchrl_hvac.transforms import HoldAttack, make_env


def _step(fault, rejected, *, every_minute=True, error=1.0):
    """One step's ``"next"`` of one building and one zone: per-minute ``fault`` and
    ``rejected`` lists (``rejected`` only at the last minute unless ``every_minute``)."""
    t = len(fault)
    fault = torch.tensor(fault).view(1, t, 1)
    truth = torch.full((1, t, 1), 22.0)
    reading = truth + error * fault
    minutes = {
        keys.SENSOR_FAULT: fault,
        keys.SENSOR_TEMPERATURE: reading,
        keys.TRUE_TEMPERATURE: truth,
    }
    rejected = torch.tensor(rejected).view(1, -1, 1)
    if every_minute:
        minutes[keys.PROPOSAL_USE_PREDICTED] = rejected
    td = TensorDict({keys.PROPOSAL_USE_PREDICTED: rejected[:, -1]}, batch_size=[1])
    td[keys.MINUTES] = TensorDict(minutes, batch_size=[1, t])
    return td


def test_counts_and_delay_over_minutes_and_across_steps():
    counter = DetectionCounter()
    # An attack from minute 2 to minute 6 (across the step boundary), caught at minute 4;
    # one false alarm at minute 0.
    counter.add(_step([False, False, True, True], [True, False, False, False]))
    counter.add(_step([True, True, True, False], [True, True, False, False]))
    out = counter.summary()
    assert (out["tp"], out["fp"], out["fn"], out["episodes"]) == (2, 1, 3, 1)
    assert out["precision"] == pytest.approx(2 / 3)
    assert out["recall"] == pytest.approx(2 / 5)
    assert out["detected"] == 1.0
    assert out["delay_minutes"] == 2.0  # minute 4 − minute 2
    assert out["decisions"] == 8


def test_an_estimator_that_decides_once_a_step_is_judged_on_that_minute():
    counter = DetectionCounter()
    counter.add(_step([True, True, True, True], [True], every_minute=False))
    out = counter.summary()
    assert out["decisions"] == 1 and out["tp"] == 1
    assert out["delay_minutes"] == 3.0  # the attack began three minutes before the decision


def test_small_faults_do_not_count_against_the_material_recall():
    counter = DetectionCounter(material_k=0.5)
    counter.add(_step([True, True], [False, False], error=0.2))
    out = counter.summary()
    assert out["recall"] == 0.0 and out["recall_material"] is None
    assert out["detected"] == 0.0 and out["delay_minutes"] is None
    assert "0.0 % of 1 fault episodes caught" in detection_text(out)


def test_closed_loop_stack_writes_every_minutes_decision_when_it_keeps_the_minutes():
    env = make_env(
        "single_zone",
        faults=[HoldAttack(0.05, 30)],
        seed=0,
        period="august",
        keep_minutes=True,
        predictor=pretrained.load("single_zone", "predictor"),
        selector=pretrained.load("single_zone", "selector"),
    )
    check_env_specs(env)  # the per-minute decisions are in the spec
    td = env.rollout(6)
    series = td["next", keys.MINUTES, *keys.PROPOSAL_USE_PREDICTED]
    assert series.shape == (6, 15, 1)
    assert torch.equal(series[:, -1], td["next", *keys.PROPOSAL_USE_PREDICTED])
    estimate = td["next", keys.MINUTES, *keys.ESTIMATE_TEMPERATURE]
    assert torch.equal(estimate[:, -1], td["next", *keys.ESTIMATE_TEMPERATURE])


def test_evaluate_reports_detection_for_estimators_that_reject_and_not_for_the_raw_dqn():
    parts = LearnedParts(
        qnet=pretrained.load("single_zone", "qnet"),
        predictor=pretrained.load("single_zone", "predictor"),
        selector=pretrained.load("single_zone", "selector"),
    )
    attack = dict(parts=parts, replicas=1, period=Period("08-01", 1), progress=False)
    ftf = evaluate("ftf", "single_zone", [HoldAttack(0.01, 60)], **attack)
    raw = evaluate("dqn", "single_zone", [HoldAttack(0.01, 60)], **attack)
    assert "detection" not in raw
    assert ftf["detection"]["decisions"] == 1440  # every minute of the day
    assert ftf["detection"]["episodes"] > 0
