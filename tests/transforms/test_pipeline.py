"""make_env: the canonical stack."""

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.transforms import ContinuousFault, DropoutFault, IIDFault, SensorHistory, make_env

DAY = Period(start="08-01", days=1)
STACKS = {
    "clean": {},
    "iid": {"faults": [IIDFault(0.2)]},
    "mixed": {"faults": [ContinuousFault(0.1, 3, hold=True), DropoutFault(0.1)]},
}


@pytest.mark.parametrize("stack", list(STACKS))
@pytest.mark.parametrize("batch_size", [(), (3,)])
@pytest.mark.parametrize("step_minutes", [1, 15])
def test_check_env_specs_on_every_stack(stack, batch_size, step_minutes):
    env = make_env(
        "four_zone",
        batch_size=batch_size,
        period=DAY,
        seed=0,
        step_minutes=step_minutes,
        **STACKS[stack],
    )
    check_env_specs(env, seed=0)
    td = env.rollout(3)
    assert keys.MINUTES not in td.keys() and keys.MINUTES not in td["next"].keys()


def _make_faulty():
    return make_env("single_zone", faults=[IIDFault(0.2)], period=DAY, seed=0)


def test_parallel_env_of_two():
    env = ParallelEnv(2, _make_faulty, mp_start_method="spawn")
    try:
        check_env_specs(env, seed=0)
        env.set_seed(3)
        td = env.rollout(4)
        faults = td["next", keys.SENSOR_FAULT]
        assert not torch.equal(faults[0], faults[1])  # workers' faults differ
    finally:
        env.close()


def test_one_step_is_a_control_step_and_observation_has_9_plus_n_values():
    env = make_env("four_zone", period=DAY, seed=0)
    td = env.rollout(96, break_when_any_done=False)
    assert td["observation"].shape == (96, 13)
    assert (td["next", keys.KPI_MINUTES][:, 0] == 15 * torch.arange(1, 97)).all()
    assert td["next", keys.DONE][-1] and not td["next", keys.DONE][:-1].any()
    # The reward of a control step sums its 15 minutes.
    summed = td["next", keys.REWARD].sum()
    last = td[-1]["next"]
    expected = -(
        1e-3 * last[keys.KPI_COST] + 6.25e-4 * last[keys.KPI_VIOLATION_DEGREE_MINUTES].sum()
    )
    assert torch.allclose(summed.double(), expected.sum(), rtol=1e-4)


def test_faults_happen_every_minute_inside_a_control_step():
    env = make_env("four_zone", faults=[IIDFault(0.5)], period=DAY, seed=0)
    td = env.rollout(3)
    window = td["next", keys.HISTORY_STATES][-1]  # the 20 minutes before the current one
    truth_like = (window[:, 1:5] > 10) & (window[:, 1:5] < 40)
    assert truth_like.all()
    changes = (window[1:, 1:5] - window[:-1, 1:5]).abs() > 1.0
    assert changes.float().mean() > 0.3  # readings jump minute to minute


def test_nan_dropout_never_reaches_the_q_network_input():
    env = make_env("four_zone", faults=[DropoutFault(0.6)], batch_size=(4,), period=DAY, seed=0)
    td = env.rollout(40)
    assert td["next", keys.HISTORY_STATES].isfinite().all()
    assert td["observation"].isfinite().all() and td["next", "observation"].isfinite().all()


def test_stock_collector_with_a_random_policy():
    env = make_env("four_zone", faults=[IIDFault(0.2)], batch_size=(2,), period=DAY, seed=0)
    collector = Collector(env, policy=None, frames_per_batch=20, total_frames=60)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 3
    assert batches[0]["action"].shape == (2, 10)
    assert batches[-1]["next", "observation"].shape == (2, 10, 13)


def test_online_history_matches_the_offline_windows():
    from torchrl.envs import TransformedEnv

    from torchrl_hvac.envs import make_building
    from torchrl_hvac.modules import OnOffController
    from torchrl_hvac.trainers.data import collect, windows

    def env():
        return make_building("four_zone", period=DAY, seed=4, step_minutes=1)

    trajectory = collect(env(), OnOffController(4), 60, progress=False)
    offline = windows(trajectory, k=20, stride=1)
    online_env = TransformedEnv(env(), SensorHistory(20))
    online = online_env.rollout(60, OnOffController(4))
    assert torch.allclose(offline[keys.HISTORY_STATES], online["next", keys.HISTORY_STATES])
    assert torch.equal(offline[keys.TRUE_TEMPERATURE], online["next", keys.TRUE_TEMPERATURE])


def test_every_minute_of_every_step_reaches_the_history():
    """The history window is 20 consecutive minutes at every step (under the former 15-minute
    frame skip the first minute of every control step after the first was missing from it)."""
    env = make_env("four_zone", faults=[IIDFault(0.3)], period=DAY, seed=0)
    td = env.rollout(8)
    hours = td["next", keys.HISTORY_STATES][..., 0]
    steps = torch.remainder(hours[:, 1:] - hours[:, :-1], 24.0)
    assert torch.allclose(steps, torch.full_like(steps, 1 / 60), atol=1e-4)
    # and the window ends on the minute before the step's last one
    last = td["next", keys.HOUR_OF_DAY][:, 0]
    assert torch.allclose(torch.remainder(last - hours[:, -1], 24.0), torch.full((8,), 1 / 60))


def _every_transform():
    """The transforms with offline inputs (SensorHistory's own test is in test_history)."""
    from torchrl_hvac.modules import PredictorNet, SelectorNet
    from torchrl_hvac.transforms import (
        HampelEstimate,
        ProposalSelector,
        SensorEstimate,
        SensorFault,
        TemperaturePredictor,
    )

    return {
        "SensorFault": SensorFault(IIDFault(0.2), seed=0),
        "TemperaturePredictor": TemperaturePredictor(PredictorNet()),
        "ProposalSelector": ProposalSelector(SelectorNet()),
        "SensorEstimate": SensorEstimate(),
        "HampelEstimate": HampelEstimate(),
    }


@pytest.mark.parametrize("name", list(_every_transform()))
@pytest.mark.parametrize("call", ["reset", "step", "forward"])
def test_every_transform_names_a_missing_input_key(name, call):
    from tensordict import TensorDict

    transform = _every_transform()[name]
    td = TensorDict({"unrelated": torch.zeros(4)}, [])
    with pytest.raises(KeyError, match=rf"{name} needs \(.*\) in its input, which has unrelated$"):
        if call == "reset":
            transform._reset(td.clone(), td.clone())
        elif call == "step":
            transform._step(td.clone(), td.clone())
        else:
            transform(td.clone())


def test_selector_and_predictor_work_offline_on_a_stored_observation():
    """``forward`` (what a replay buffer's transform calls) equals what the env step wrote."""
    from torchrl_hvac.modules import PredictorNet, SelectorNet
    from torchrl_hvac.transforms import ProposalSelector, TemperaturePredictor

    torch.manual_seed(0)
    predictor, selector = TemperaturePredictor(PredictorNet()), ProposalSelector(SelectorNet())
    env = make_env("four_zone", predictor=predictor, selector=selector, period=DAY, seed=0)
    td = env.rollout(3)["next"][-1]
    offline = selector(predictor(td.exclude(keys.PROPOSAL_PREDICTED, keys.ESTIMATE_TEMPERATURE)))
    assert torch.equal(offline[keys.PROPOSAL_PREDICTED], td[keys.PROPOSAL_PREDICTED])
    assert torch.equal(offline[keys.ESTIMATE_TEMPERATURE], td[keys.ESTIMATE_TEMPERATURE])


def test_the_tariff_observation_adds_price_day_and_the_airflow_in_use():
    env = make_env("four_zone", period=DAY, seed=0, features="tariff", airflow_levels=5)
    assert env.action_spec.space.n == 5**4
    check_env_specs(env, seed=0)
    td = env.rollout(4, break_when_any_done=False)
    observation = td["next", "observation"]
    assert observation.shape == (4, 13 + 2 + 4)
    price = td["next", keys.PRICE]
    assert torch.allclose(observation[:, 13], (price[:, 0] - 0.25) / 0.15)
    # The airflow reads as the fraction of each zone's maximum: one of the five levels.
    fractions = observation[:, -4:]
    assert torch.allclose(fractions * 4, (fractions * 4).round(), atol=1e-5)
    assert ((fractions >= 0) & (fractions <= 1)).all()
    with pytest.raises(ValueError, match="features must be one of"):
        make_env("four_zone", period=DAY, features="everything")


def test_a_shared_action_is_one_setpoint_for_every_zone():
    env = make_env("four_zone", period=DAY, setpoints_c=(20.0, 23.4), shared_action=True)
    check_env_specs(env, seed=0)
    assert env.action_spec.space.n == 2 and env.shared_action
    assert not make_env("four_zone", period=DAY).shared_action
    with pytest.raises(ValueError, match="shared_action must be True or False, got 1"):
        make_env("four_zone", period=DAY, shared_action=1)


def test_the_trend_observation_stacks_the_last_hour_and_restarts_at_a_reset():
    """``features="trend"``: the tariff's observation plus each zone's estimate and airflow over
    the last four control steps, oldest first; a building's reset fills its frames afresh."""
    from torchrl_hvac.transforms.pipeline import TREND_STEPS

    env = make_env("single_zone", seed=0, features="trend", airflow_levels=3, batch_size=(2,))
    check_env_specs(env, seed=0)
    td = env.rollout(100, break_when_any_done=False)
    n = 1
    assert td["next", "observation"].shape[-1] == 9 + n + 2 + n + 2 * TREND_STEPS * n
    recent = td["next", keys.RECENT_ESTIMATES]
    estimate = td["next", keys.ESTIMATE_TEMPERATURE]
    # step t holds the estimates of steps t-3 .. t
    assert torch.equal(recent[:, 10], estimate[:, 7:11, 0])
    assert torch.equal(td["next", keys.RECENT_AIRFLOW][:, 10], td["next", keys.AIRFLOW][:, 7:11, 0])
    # the day ends after 96 steps; the next step's frames are the reset's, repeated
    assert td["next", keys.DONE][:, 95].all()
    after_reset = td[:, 96]
    first = after_reset[keys.ESTIMATE_TEMPERATURE]
    assert torch.equal(after_reset[keys.RECENT_ESTIMATES], first.expand(2, TREND_STEPS))
