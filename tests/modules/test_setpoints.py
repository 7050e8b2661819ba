"""SetpointTracker: a setpoint Q-network's zone loops run behind the sensor stack, one minute
at a time, and without faults they are the building's own loops, minute for minute."""

from pathlib import Path

import pytest
import torch
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys, pretrained
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.modules import QNet, QNetConfig, SetpointTracker
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.dqn import actor_from_qnet, qnet_env_options
from torchrl_hvac.transforms import BiasFault, make_env

RESULTS = Path(__file__).parents[2] / "results"
DAYS = Period("08-01", 2)


def _committed(path: Path):
    net, _ = load_checkpoint(path, kind="qnet")
    return net


class _Scrambler(nn.Module):
    """A stand-in setpoint network whose greedy action jumps with every observation, so that
    the four zones' setpoints change step by step in many patterns."""

    def __init__(self, preset: str, setpoints=(22.0, 23.4), shared: bool = False):
        super().__init__()
        env = make_env(preset, features="tariff", setpoints_c=setpoints, shared_action=shared)
        self.config = QNetConfig(
            n_observations=env.observation_spec[keys.OBSERVATION].shape[-1],
            n_actions=env.action_spec.space.n,
            features="tariff",
            setpoints_c=setpoints,
            shared_action=shared,
        )

    def forward(self, observation):
        pick = (observation.abs().sum(-1) * 1e3).long() % self.config.n_actions
        return nn.functional.one_hot(pick, self.config.n_actions).float()


@torch.no_grad()
def _both_ways(net, preset: str, period: Period, **where):
    """The building's loop (control-step env) and the tracker (one-minute stack), rolled out
    over ``period`` on the same building: ``(control_step, per_minute)`` rollouts."""
    options = qnet_env_options(net, preset)
    airflow = {k: v for k, v in options.items() if k not in ("setpoints_c", "shared_action")}
    same = {"period": period, "seed": 0, **where}
    building = make_env(preset, **same, **options, keep_minutes=True)
    tracked = make_env(preset, **same, **airflow, step_minutes=1)
    steps = period.minutes // building.base_env.step_minutes
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            ours = building.rollout(steps, actor_from_qnet(net, building))
            policy = SetpointTracker.for_env(net, tracked)
            theirs = tracked.rollout(period.minutes, policy)
    finally:
        building.close()
        tracked.close()
    return ours, theirs


def _agree(ours, theirs, n: int) -> None:
    for key in (keys.KPI_COST, keys.KPI_VIOLATION_MINUTES, keys.KPI_ENERGY):
        torch.testing.assert_close(ours[..., -1]["next", key], theirs[..., -1]["next", key])
    for key in (keys.TRUE_TEMPERATURE, keys.AIRFLOW):
        minutes = ours["next", keys.minute_series(key)]
        minutes = minutes.reshape(*minutes.shape[:-3], -1, n)
        torch.testing.assert_close(minutes, theirs["next", key])


def test_the_tracker_is_the_buildings_loop_for_the_committed_rc_network():
    net = _committed(RESULTS / "rc" / "setpoint_dqn" / "single_zone_qnet.pt")
    ours, theirs = _both_ways(net, "single_zone", DAYS, batch_size=(2,))
    _agree(ours, theirs, 1)
    airflow = theirs["next", keys.AIRFLOW]
    assert 0 < (airflow > 0).float().mean() < 1


def test_the_tracker_re_picks_on_the_networks_own_step():
    """The hourly network (``control_step_minutes=60``): the tracker re-picks every 60
    minutes, and is the building's hourly loop minute for minute."""
    net = _committed(RESULTS / "rc" / "setpoint_dqn_hourly" / "single_zone_qnet.pt")
    ours, theirs = _both_ways(net, "single_zone", DAYS)
    assert ours.shape[-1] == 48 and theirs.shape[-1] == 48 * 60
    _agree(ours, theirs, 1)


def test_the_tracker_decodes_each_zones_setpoint():
    net = _Scrambler("four_zone")
    ours, theirs = _both_ways(net, "four_zone", Period("08-01", 1))
    picked = ours["action"]  # the joint setpoint actions the building's env took
    assert picked.unique().numel() > 8
    _agree(ours, theirs, 4)


def test_the_tracker_gives_every_zone_a_shared_setpoint():
    """``shared_action``: one setpoint of two for the building, the same in every zone's loop."""
    net = _Scrambler("four_zone", shared=True)
    assert qnet_env_options(net, "four_zone")["shared_action"] is True
    ours, theirs = _both_ways(net, "four_zone", Period("08-01", 1))
    assert set(ours["action"].unique().tolist()) == {0, 1}
    _agree(ours, theirs, 4)
    with pytest.raises(ValueError, match=r"2 setpoints for 4 zones make 16"):
        SetpointTracker(net, setpoints_c=(22.0, 23.4), n_zones=4)


@pytest.mark.energyplus
def test_the_tracker_is_the_buildings_loop_on_energyplus():
    net = _committed(RESULTS / "energyplus" / "setpoint_dqn" / "four_zone_qnet.pt")
    ours, theirs = _both_ways(net, "four_zone", Period("08-12", 1), backend="energyplus")
    _agree(ours, theirs, 4)


def test_under_faults_the_loop_acts_on_the_reading_it_is_shown():
    """A sensor that reads 2 K warm makes the DQN's loop cool the zone below its setpoint;
    behind FTF the loop reads the estimate instead."""
    net = _committed(RESULTS / "rc" / "setpoint_dqn" / "single_zone_qnet.pt")
    parts = LearnedParts(
        qnet=net,
        predictor=pretrained.load("single_zone", "predictor"),
        selector=pretrained.load("single_zone", "selector"),
    )
    where = {"parts": parts, "period": Period("08-01", 1), "replicas": 1, "progress": False}
    clean = evaluate("dqn", "single_zone", **where, trajectory=True)
    warm = evaluate("dqn", "single_zone", [BiasFault(2.0)], **where, trajectory=True)
    truth = [run["trajectory"]["next", keys.TRUE_TEMPERATURE].mean() for run in (clean, warm)]
    assert truth[1] < truth[0] - 1.0
    assert warm["cost"] > clean["cost"]
    behind = evaluate("ftf", "single_zone", [BiasFault(2.0)], **where)
    assert behind["cost"] > 0 and "estimator" in behind


def test_a_tracker_on_the_wrong_stack_is_a_clear_error():
    net = _committed(RESULTS / "rc" / "setpoint_dqn" / "single_zone_qnet.pt")
    control_step = make_env("single_zone", features="mass")
    with pytest.raises(ValueError, match=r"one-minute stack with airflow actions"):
        SetpointTracker.for_env(net, control_step)
    paper = make_env("single_zone", step_minutes=1)
    with pytest.raises(ValueError, match=r"Q-network has \d+ inputs; the env observes \d+"):
        SetpointTracker.for_env(net, paper)
    with pytest.raises(ValueError, match=r"4 actions; 2 setpoints for 1 zones make 2"):
        SetpointTracker(
            QNet(QNetConfig(n_observations=3, n_actions=4)), setpoints_c=(20, 23), n_zones=1
        )
    trend = QNet(QNetConfig(n_observations=3, n_actions=2, features="trend", setpoints_c=(20, 23)))
    with pytest.raises(ValueError, match=r"features='trend' stacks the last control steps"):
        SetpointTracker.for_env(trend, paper)
