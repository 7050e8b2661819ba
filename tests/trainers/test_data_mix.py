"""Training data from a mix of policies: the mix, the days, the DQN's rollouts minute by minute."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_hvac import keys, pretrained
from torchrl_hvac.cli import main
from torchrl_hvac.envs import Period
from torchrl_hvac.modules import RandomAirflowController
from torchrl_hvac.trainers.data import (
    MIX_KEYS,
    collect_mix,
    day_policies,
    load_data,
    parse_policy_mix,
    rollout_minutes,
    windows,
)
from torchrl_hvac.transforms import make_env


def test_parse_policy_mix_and_its_errors():
    assert parse_policy_mix("onoff") == {"onoff": 1.0}
    assert parse_policy_mix("onoff:4, random:2,dqn:2") == {"onoff": 4.0, "random": 2.0, "dqn": 2.0}
    for bad, message in (
        ("onoff,mpc", "unknown data policy 'mpc'"),
        ("onoff:0", "weight > 0"),
        ("onoff:x", "weight > 0"),
        ("onoff,onoff", "appears once"),
    ):
        with pytest.raises(ValueError, match=message):
            parse_policy_mix(bad)


def test_day_policies_share_the_days_and_interleave_them():
    days = day_policies({"onoff": 4, "random": 2, "dqn": 2}, 8)
    assert sorted(days) == sorted(["onoff"] * 4 + ["random"] * 2 + ["dqn"] * 2)
    assert set(days[-3:]) >= {"random", "dqn"}  # the held-out tail sees the mix
    assert day_policies({"onoff": 1}, 3) == ["onoff"] * 3
    assert len(day_policies({"onoff": 1, "random": 1, "dqn": 1}, 7)) == 7


def test_random_airflow_holds_each_draw_and_varies():
    policy = RandomAirflowController(levels=3, hold_minutes=(4, 4), seed=1)
    td = TensorDict({keys.AIRFLOW: torch.zeros(2, 5)}, [2])
    actions = torch.stack([policy(td)["action"].clone() for _ in range(40)])
    assert torch.equal(actions[0], actions[3]) and actions.max() == 2 and actions.min() == 0
    blocks = actions.reshape(10, 4, 2, 5)
    assert (blocks == blocks[:, :1]).all()  # constant within each 4-minute hold
    with pytest.raises(ValueError, match="hold minutes"):
        RandomAirflowController(hold_minutes=(5, 2))


def test_collect_mix_days_and_the_dqns_minutes():
    qnet = pretrained.load("single_zone", "qnet")
    out = collect_mix("single_zone", "random,dqn", "07-01", 2, qnet=qnet, progress=False)
    assert out.shape == (2, 1441)
    assert set(MIX_KEYS) <= set(out.keys(True, True))
    hours = out.get(keys.HOUR_OF_DAY)[:, :, 0]
    assert torch.allclose(hours[:, 1] - hours[:, 0], torch.full((2,), 1 / 60), atol=1e-4)
    # The DQN holds its action for a control step: airflow changes only on step boundaries.
    airflow = out.get(keys.AIRFLOW)[1, 1:, 0].reshape(96, 15)
    assert (airflow == airflow[:, :1]).all()
    assert windows(out).reshape(-1).shape == (2 * 720,)
    with pytest.raises(ValueError, match="needs the Q-network"):
        collect_mix("single_zone", "dqn", "07-01", 1)


def test_collect_mix_spreads_its_days_every_n_days():
    spread = collect_mix("single_zone", "onoff", "07-01", 2, every=3, progress=False)
    later = collect_mix("single_zone", "onoff", "07-04", 1, seed=1, progress=False)
    # Day 1 is 07-04 with seed 1: the same day as a one-day mix from there.
    assert (spread[1] == later[0]).all()
    outdoor = spread.get(keys.OUTDOOR_TEMPERATURE)
    assert not torch.equal(outdoor[0], outdoor[1])
    with pytest.raises(ValueError, match="every must be a positive number of days, got 0"):
        collect_mix("single_zone", "onoff", "07-01", 2, every=0)


def test_rollout_minutes_needs_the_minutes():
    env = make_env("single_zone", period=Period("07-01", 1), seed=0)
    with pytest.raises(ValueError, match="keep_minutes=True"):
        rollout_minutes(env, env.rand_action, 1, progress=False)


def test_collect_cli_takes_a_policy_mix(tmp_path, capsys):
    out = tmp_path / "mix.pt"
    argv = ["collect", "--preset", "single_zone", "--days", "2", "--policies", "onoff,random"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    data, meta = load_data(out)
    assert data["trajectory"].shape == (2, 1441) and data["windows"].shape == (1440,)
    assert meta["policy"] == "onoff,random"
    assert "2880 minutes, 1440 windows" in capsys.readouterr().out
