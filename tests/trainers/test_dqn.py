"""make_dqn_trainer: stock TorchRL parts, a few hundred frames, checkpoints."""

import math

import pytest
import torch
from torchrl.trainers.algorithms import DQNTrainer

from torchrl_hvac.envs.spec import building_zones
from torchrl_hvac.modules import QNet, load_checkpoint
from torchrl_hvac.trainers.dqn import DQNConfig, make_dqn_trainer, train_dqn


def _config(tmp_path, **kwargs):
    settings = dict(
        preset="single_zone",
        num_envs=4,
        total_frames=320,
        frames_per_batch=64,
        optim_steps_per_batch=16,
        init_random_frames=64,
        eval_interval=0,
        eval_days=1,
        progress=False,
        log_dir=tmp_path,
    )
    settings.update(kwargs)
    return DQNConfig(**settings)


def test_trainer_is_the_stock_dqn_trainer_and_trains(tmp_path):
    trainer = make_dqn_trainer(_config(tmp_path, logger="none"))
    assert isinstance(trainer, DQNTrainer)
    qnet = trainer.loss_module.value_network
    before = [p.clone() for p in qnet.parameters()]
    trainer.train()
    assert trainer.collected_frames == 320 and len(trainer.replay_buffer) == 320
    loss = trainer.loss_module(trainer.replay_buffer.sample())["loss"]
    assert math.isfinite(loss.item())
    assert any(not torch.equal(a, b) for a, b in zip(before, qnet.parameters(), strict=True))


def test_train_dqn_evaluates_logs_and_checkpoints(tmp_path, capsys):
    result = train_dqn(_config(tmp_path, eval_interval=128, progress=True))
    assert [e["frames"] for e in result.metrics["eval"]] == [128, 256, 320]
    # each evaluation says where training stands, on stderr, terminal or log
    lines = [line for line in capsys.readouterr().err.splitlines() if "validation" in line]
    assert len(lines) == 3 and lines[0].startswith("train-dqn: frame 128 of 320 (40 %), ")
    assert "min left; validation return -" in lines[0] and "(frame 128)" in lines[0]
    assert len(result.metrics["final"]["theta"]) == 1
    # the evaluation that kept the network is the best of the three
    best = max(result.metrics["eval"], key=lambda e: e["return"])
    assert result.metrics["picked"] == best
    assert result.metrics["final"]["frames"] == best["frames"]
    net, meta = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=1)
    assert isinstance(net, QNet) and meta["eval"]["frames"] in (128, 256, 320)
    assert meta["preset"] == "single_zone"
    assert list((tmp_path / "dqn").rglob("*.csv"))  # the TorchRL CSV logger wrote scalars
    with pytest.raises(ValueError, match="made for n_zones=1, expected n_zones=4"):
        load_checkpoint(tmp_path / "qnet.pt", n_zones=4)


def test_bad_settings_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="must be a multiple of num_envs"):
        DQNConfig(num_envs=3, frames_per_batch=64)
    with pytest.raises(ValueError, match="logger must be one of"):
        DQNConfig(logger="wandb")
    with pytest.raises(ValueError, match=r"must be >= 1: \{'batch_size': 0\}"):
        DQNConfig(batch_size=0)


def test_training_can_start_from_a_saved_q_network(tmp_path):
    import tempfile

    from torchrl_hvac.modules import QNet, QNetConfig, load_checkpoint, save_checkpoint
    from torchrl_hvac.trainers.dqn import DQNConfig, checkpoint_meta, make_dqn_trainer, qnet_of
    from torchrl_hvac.transforms import make_env

    start = QNet(QNetConfig(n_observations=13, n_actions=16, hidden=(8, 8)))
    path = save_checkpoint(tmp_path / "start.pt", start, {"n_zones": 4})
    config = DQNConfig(
        num_envs=2,
        total_frames=64,
        frames_per_batch=32,
        init_random_frames=0,
        eval_interval=0,
        progress=False,
        logger="none",
        log_dir=tempfile.mkdtemp(),
        init_qnet=path,
    )
    trainer = make_dqn_trainer(config)
    loaded = qnet_of(trainer.loss_module.value_network)
    assert loaded.config.hidden == (8, 8)
    for a, b in zip(loaded.parameters(), start.parameters(), strict=True):
        assert torch.equal(a, b)
    # what such a run records about itself still loads with weights_only=True
    meta = checkpoint_meta(config, make_env("four_zone", seed=0))
    saved = save_checkpoint(tmp_path / "out.pt", loaded, meta)
    assert load_checkpoint(saved, kind="qnet")[1]["dqn"]["init_qnet"] == str(path)


def test_n_step_targets_reach_n_steps_ahead(tmp_path):
    trainer = make_dqn_trainer(_config(tmp_path, logger="none", n_steps=4, frames_per_batch=64))
    trainer.train()
    sample = trainer.replay_buffer.sample()
    # 16 steps per building per batch: all but a batch's last 3 steps look 4 steps ahead
    steps = sample["steps_to_next_obs"].flatten()
    assert steps.max().item() == 4 and steps.min().item() >= 1
    assert (steps == 4).float().mean().item() > 0.5
    # the estimator discounts the bootstrap by gamma ** steps (not gamma)
    estimator = trainer.loss_module.value_estimator
    with torch.no_grad():
        n_step = estimator.value_estimate(sample.clone())
        one_step = sample.clone()
        del one_step["steps_to_next_obs"]
        assert not torch.allclose(n_step, estimator.value_estimate(one_step))


def test_prioritized_replay_learns_priorities(tmp_path):
    trainer = make_dqn_trainer(_config(tmp_path, logger="none", prioritized=True))
    trainer.train()
    sample = trainer.replay_buffer.sample()
    weights = sample["priority_weight"]
    # importance weights from priorities the trainer fed back from the TD errors
    assert weights.shape == (DQNConfig().batch_size,) and weights.std().item() > 0


def test_n_steps_must_be_positive():
    with pytest.raises(ValueError, match=r"must be >= 1: \{'n_steps': 0\}"):
        DQNConfig(n_steps=0)


def test_mpc_demonstrations_come_first_in_the_replay_buffer(tmp_path):
    """``demo_days``: one day of the MPC on two buildings (2 × 96 steps) is in the buffer
    before the trainer's own 320 frames, with the training env's reward offset, and the MPC
    kept the zones in the band while it moved the airflow."""
    config = _config(
        tmp_path, logger="none", demo_days=1, demo_envs=2, reward_offset=1e-3, airflow_levels=3
    )
    trainer = make_dqn_trainer(config)
    demos = trainer.replay_buffer[:]
    assert len(demos) == 192
    assert sorted(demos["step_count"].flatten().tolist()) == sorted(list(range(96)) * 2)
    truth = demos["next", "truth", "zone_temperature"]
    assert truth.min() > 19.0 and truth.max() < 24.0
    assert demos["action"].unique().numel() > 1
    plain = make_dqn_trainer(
        _config(tmp_path, logger="none", demo_days=1, demo_envs=2, airflow_levels=3)
    ).replay_buffer[:]
    assert torch.allclose(
        demos["next", "reward"] - plain["next", "reward"],
        torch.full_like(plain["next", "reward"], 1e-3),
    )
    trainer.train()
    assert len(trainer.replay_buffer) == 192 + 320


def test_demonstrations_can_act_at_random_some_of_the_time(tmp_path):
    """``demo_epsilon``: that fraction of the demonstrations' steps takes a uniform action, so
    at 1.0 the three levels come up about equally often, where the MPC alone rarely takes one."""
    counts = {}
    for epsilon in (0.0, 1.0):
        config = _config(
            tmp_path,
            logger="none",
            demo_days=1,
            demo_envs=2,
            airflow_levels=3,
            demo_epsilon=epsilon,
        )
        actions = make_dqn_trainer(config).replay_buffer[:]["action"].flatten()
        counts[epsilon] = torch.bincount(actions, minlength=3)
    assert counts[1.0].sum() == 192 and (counts[1.0] > 40).all()
    assert counts[0.0].min() < 30
    with pytest.raises(ValueError, match=r"demo_epsilon must be in \[0, 1\], got 1.5"):
        DQNConfig(demo_epsilon=1.5)


def test_demonstrations_need_an_rc_preset_for_the_mpc(tmp_path):
    from torchrl_hvac.envs import BuildingSpec
    from torchrl_hvac.trainers.dqn import add_demonstrations, make_replay_buffer

    spec = BuildingSpec(
        name="small_office",
        backend="energyplus",
        model="small_office",
        options={"zones": ["Core_ZN"], "actuation": "setpoint", "setpoints_c": [26.0, 22.0]},
    ).to_json(tmp_path / "office.json")
    config = _config(tmp_path, preset=str(spec), backend="energyplus", demo_days=1)
    with pytest.raises(ValueError, match="building 'small_office' has none"):
        add_demonstrations(config, make_replay_buffer(config))


def test_demo_settings_are_checked():
    with pytest.raises(ValueError, match=r"demo_days must be in \[0, 122\].*got 200"):
        DQNConfig(demo_days=200)
    with pytest.raises(ValueError, match=r"must be >= 1: \{'demo_envs': 0\}"):
        DQNConfig(demo_envs=0)


def test_reward_offset_shifts_the_training_rewards_only(tmp_path):
    from torchrl_hvac.trainers.dqn import training_env

    plain = training_env(_config(tmp_path), 0, 2)
    shifted = training_env(_config(tmp_path, reward_offset=1e-3), 0, 2)
    actions = plain.full_action_spec.zero()
    rewards = [
        env.rollout(4, lambda td: td.update(actions.clone()))["next", "reward"]
        for env in (plain, shifted)
    ]
    assert torch.allclose(rewards[1] - rewards[0], torch.full_like(rewards[0], 1e-3))


def test_value_shaping_shapes_the_training_reward_and_not_the_validation(tmp_path):
    """``value_shaping``: the training env ends in ValueShaping (on July's shadow prices)
    before the offset, its rewards differ from the plain env's on the same
    seed and actions, and the validation week scores the plain reward."""
    from torchrl.envs import RewardScaling

    from torchrl_hvac.trainers.dqn import training_env
    from torchrl_hvac.transforms import ValueShaping

    config = _config(tmp_path, features="mass", value_shaping=True, reward_offset=1e-3)
    shaped = training_env(config, 0, 2)
    kinds = [type(t) for t in shaped.transform]
    assert kinds[-2:] == [ValueShaping, RewardScaling]
    plain = training_env(_config(tmp_path, features="mass", reward_offset=1e-3), 0, 2)
    actions = plain.full_action_spec.zero()
    rewards = [
        env.rollout(8, lambda td: td.update(actions.clone()))["next", "reward"]
        for env in (plain, shaped)
    ]
    assert not torch.allclose(rewards[0], rewards[1])
    trainer = make_dqn_trainer(config)
    assert not any(isinstance(t, ValueShaping) for t in trainer.evaluation.env.transform)
    trainer.train()


def test_a_factored_q_network_on_the_trend_observation_trains_and_reloads(tmp_path):
    """``factored=True`` with ``features="trend"``: the stock trainer trains the zone-shared
    network on the joint action, and the checkpoint rebuilds the env it needs."""
    from torchrl_hvac.trainers.dqn import qnet_env_options

    config = _config(
        tmp_path, preset="four_zone", features="trend", airflow_levels=3, factored=True
    )
    result = train_dqn(config)
    net, _ = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=4)
    assert net.config.factored_zones == 4 and net.config.n_actions == 81
    # each zone reads its estimate, its airflow and their last four frames
    assert all(len(zone) == 1 + 1 + 4 + 4 for zone in net.config.zone_columns)
    assert qnet_env_options(net, "four_zone") == {
        "features": "trend",
        "control_step_minutes": 15,
        "airflow_levels": 3,
    }
    assert len(result.metrics["final"]["theta"]) == 4


def test_a_dqn_on_the_mass_observation_trains_reloads_and_evaluates_under_faults(tmp_path):
    """``features="mass"``: the checkpoint rebuilds the mass estimate, which reads the estimate,
    so the same network runs behind FTF's or the raw sensor under faults."""
    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options
    from torchrl_hvac.transforms import IIDFault

    train_dqn(_config(tmp_path, preset="four_zone", features="mass", factored=True))
    net, _ = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=4)
    # each zone reads its estimate, its airflow and its mass
    assert all(len(zone) == 3 for zone in net.config.zone_columns)
    assert qnet_env_options(net, "four_zone") == {
        "features": "mass",
        "control_step_minutes": 15,
        "airflow_levels": 2,
    }
    day = evaluate(
        "dqn",
        "four_zone",
        [IIDFault(0.4)],
        parts=LearnedParts(qnet=net),
        period=Period("08-01", 1),
        progress=False,
    )
    assert day["cost"] > 0 and len(day["theta"]) == 4


@pytest.mark.parametrize(
    "preset, options",
    [
        ("four_zone", {"features": "tariff", "factored": True}),
        ("single_zone", {"features": "mass", "value_shaping": True}),  # the shaped recipe's
    ],
)
def test_a_setpoint_dqn_trains_reloads_and_evaluates(tmp_path, preset, options):
    """``setpoints``: the DQN picks each zone's setpoint, the building's loop tracks it; the
    checkpoint records the setpoints, so ``evaluate`` builds the env the network needs."""
    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    setpoints, n = (20.0, 22.0, 23.4), building_zones(preset)
    config = _config(tmp_path, preset=preset, setpoints=setpoints, **options)
    assert config.env_options()["setpoints_c"] == setpoints
    train_dqn(config)
    net, _ = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=n)
    assert net.config.n_actions == 3**n and net.config.setpoints_c == setpoints
    features = options["features"]
    assert qnet_env_options(net, preset) == {
        "features": features,
        "control_step_minutes": 15,
        "setpoint_deadband_c": 0.4,
        "setpoints_c": setpoints,
    }
    day = evaluate(
        "dqn", preset, parts=LearnedParts(qnet=net), period=Period("08-01", 1), progress=False
    )
    assert day["cost"] > 0 and len(day["theta"]) == n


def test_a_setpoint_dqn_on_an_hourly_control_step_trains_reloads_and_evaluates(tmp_path):
    """``control_step_minutes=60``: the DQN picks setpoints once an hour on the shaped
    recipe's observation (its potential read every hour from the 15-minute shadow prices),
    tracked by a loop with a 0.2 K half deadband; the checkpoint records the step and the
    deadband, so ``evaluate`` rebuilds the hourly env, and behind faults the tracker re-picks
    the setpoints every 60 minutes and switches at setpoint ± 0.2 K."""
    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.modules import SetpointTracker
    from torchrl_hvac.trainers.dqn import qnet_env_options
    from torchrl_hvac.transforms import IIDFault, make_env

    config = _config(
        tmp_path,
        setpoints=(19.6, 23.4),
        control_step_minutes=60,
        setpoint_deadband_c=0.2,
        features="mass",
        value_shaping=True,
        total_frames=128,
        init_random_frames=32,
    )
    result = train_dqn(config)
    assert result.metrics["frames"] >= 128
    net, _ = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=1)
    options = qnet_env_options(net, "single_zone")
    assert options == {
        "features": "mass",
        "control_step_minutes": 60,
        "setpoint_deadband_c": 0.2,
        "setpoints_c": (19.6, 23.4),
    }
    env = make_env("single_zone", period=Period("08-01", 1), **options)
    assert env.base_env.config.setpoint_deadband_c == 0.2
    assert env.rollout(3, break_when_any_done=False)["next", "kpi", "minutes"][-1].item() == 180
    day = Period("08-01", 1)
    clean = evaluate("dqn", "single_zone", parts=LearnedParts(qnet=net), period=day, progress=False)
    faulty = evaluate(
        "dqn", "single_zone", [IIDFault(0.2)], parts=LearnedParts(qnet=net), period=day,
        progress=False,
    )  # fmt: skip
    assert clean["cost"] > 0 and faulty["cost"] > 0
    tracked = make_env(
        "single_zone",
        period=day,
        step_minutes=1,
        features="mass",
        control_step_minutes=60,
        setpoint_deadband_c=0.2,
    )
    tracker = SetpointTracker.for_env(net, tracked)
    assert tracker.control_minutes == 60 and tracker.deadband_c == 0.2


def test_a_shared_setpoint_dqn_picks_one_for_the_building_and_evaluates(tmp_path):
    """``shared_action``: on four zones the DQN has 2 actions, one setpoint every zone takes;
    the checkpoint records it, so ``evaluate`` rebuilds the shared action, and behind faults
    the tracker gives every zone's loop the one setpoint."""
    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options
    from torchrl_hvac.transforms import IIDFault

    setpoints = (19.6, 23.6)
    config = _config(
        tmp_path, preset="four_zone", setpoints=setpoints, shared_action=True, features="tariff"
    )
    assert config.env_options()["shared_action"] is True
    train_dqn(config)
    net, _ = load_checkpoint(tmp_path / "qnet.pt", kind="qnet", n_zones=4)
    assert net.config.n_actions == 2 and net.config.shared_action
    assert qnet_env_options(net, "four_zone") == {
        "features": "tariff",
        "shared_action": True,
        "control_step_minutes": 15,
        "setpoint_deadband_c": 0.4,
        "setpoints_c": setpoints,
    }
    where = {"parts": LearnedParts(qnet=net), "period": Period("08-01", 1), "progress": False}
    clean = evaluate("dqn", "four_zone", **where, trajectory=True)
    faulty = evaluate("dqn", "four_zone", [IIDFault(0.2)], **where)
    assert clean["cost"] > 0 and faulty["cost"] > 0 and len(faulty["theta"]) == 4
    actions = clean["trajectory"]["action"]
    assert set(actions.unique().tolist()) <= {0, 1}


@pytest.mark.parametrize("minutes", [0, -15, 7.5, True, "60"])
def test_a_bad_control_step_is_a_clear_error(minutes):
    from torchrl_hvac.configs import QNetConfig

    with pytest.raises(ValueError, match="control_step_minutes must be a positive whole number"):
        DQNConfig(control_step_minutes=minutes)
    with pytest.raises(ValueError, match="QNetConfig control_step_minutes"):
        QNetConfig(control_step_minutes=minutes)


@pytest.mark.parametrize("kelvin", [-0.1, float("nan"), float("inf"), True, "0.2"])
def test_a_bad_setpoint_deadband_is_a_clear_error(kelvin):
    from torchrl_hvac.configs import QNetConfig

    with pytest.raises(ValueError, match="setpoint_deadband_c must be a finite number of kelvin"):
        DQNConfig(setpoints=(20.0, 23.0), setpoint_deadband_c=kelvin)
    with pytest.raises(ValueError, match="QNetConfig setpoint_deadband_c"):
        QNetConfig(setpoint_deadband_c=kelvin)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"setpoints": (20.0, 23.0), "airflow_levels": 5}, r"leave airflow_levels at 2, got 5"),
        ({"setpoint_deadband_c": 0.2}, r"deadband: give setpoints too"),
        ({"setpoints": (20.0, 23.0), "demo_days": 3}, r"acts on airflow levels, not setpoints"),
        ({"shared_action": True, "factored": True}, r"no zones to factor \(factored=True\)"),
        ({"shared_action": True, "demo_days": 3}, r"demonstrations act per zone \(demo_days=3\)"),
        ({"shared_action": "yes"}, r"DQNConfig shared_action must be True or False, got 'yes'"),
    ],
)
def test_bad_setpoint_settings_are_clear_errors(options, message):
    with pytest.raises(ValueError, match=message):
        DQNConfig(**options)


def test_a_shared_qnet_config_refuses_zones_to_factor_and_a_non_bool():
    from torchrl_hvac.configs import QNetConfig

    with pytest.raises(ValueError, match="a shared action is one for every zone"):
        QNetConfig(n_observations=4, n_actions=4, zone_columns=((0,), (1,)), shared_action=True)
    with pytest.raises(ValueError, match="QNetConfig shared_action must be True or False"):
        QNetConfig(shared_action=1)


def test_the_committed_setpoint_dqn_rebuilds_its_env_and_holds_the_band():
    """``results/rc/setpoint_dqn/single_zone_qnet.pt`` (docs/controllers.md, "Setpoints instead
    of airflow") still loads: its checkpoint names the walls' observation and the two
    setpoints, and on an August day the building's loop keeps the zone in band."""
    from pathlib import Path

    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    path = Path(__file__).parents[2] / "results" / "rc" / "setpoint_dqn" / "single_zone_qnet.pt"
    net, _ = load_checkpoint(path, kind="qnet", n_zones=1)
    assert qnet_env_options(net, "single_zone") == {"features": "mass", "setpoints_c": (19.6, 23.4)}
    day = evaluate(
        "dqn",
        "single_zone",
        parts=LearnedParts(qnet=net),
        period=Period("08-05", 1),
        progress=False,
    )
    assert day["theta"] == [0.0] and day["cost"] > 0


def test_the_committed_hourly_setpoint_dqn_rebuilds_its_step_and_undercuts_the_rule():
    """``results/rc/setpoint_dqn_hourly/single_zone_qnet.pt`` (docs/controllers.md, "An hourly
    setpoint schedule") records its hourly step, and on an August weekday it keeps the zone in
    band for less than the pre-cooling rule."""
    from pathlib import Path

    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    root = Path(__file__).parents[2] / "results" / "rc" / "setpoint_dqn_hourly"
    net, _ = load_checkpoint(root / "single_zone_qnet.pt", kind="qnet", n_zones=1)
    assert qnet_env_options(net, "single_zone") == {
        "features": "mass",
        "control_step_minutes": 60,
        "setpoints_c": (19.6, 23.4),
    }
    day = Period("08-04", 1)
    dqn = evaluate("dqn", "single_zone", parts=LearnedParts(qnet=net), period=day, progress=False)
    rule = evaluate("precool", "single_zone", period=day, progress=False)
    assert dqn["theta"] == [0.0] and rule["theta"] == [0.0]
    assert dqn["cost"] < rule["cost"] - 0.05  # 7.79 against 7.89 $


def test_the_committed_tight_loop_dqn_rebuilds_its_deadband_and_undercuts_the_rules():
    """``results/rc/setpoint_dqn_hourly_tight/single_zone_qnet.pt`` (docs/controllers.md, "A
    tighter loop") records its ± 0.2 K loop, and on an August weekday it keeps the zone in band
    for less than the issue's pre-cooling rule with either loop."""
    from pathlib import Path

    from torchrl_hvac.configs import RuleConfig
    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    root = Path(__file__).parents[2] / "results" / "rc" / "setpoint_dqn_hourly_tight"
    net, _ = load_checkpoint(root / "single_zone_qnet.pt", kind="qnet", n_zones=1)
    assert qnet_env_options(net, "single_zone") == {
        "features": "mass",
        "control_step_minutes": 60,
        "setpoint_deadband_c": 0.2,
        "setpoints_c": (19.6, 23.6),
    }
    day = Period("08-04", 1)
    dqn = evaluate("dqn", "single_zone", parts=LearnedParts(qnet=net), period=day, progress=False)
    tight = RuleConfig(
        off_below_c=23.4, precool_off_below_c=19.8, precool_on_above_c=20.2
    )  # the rule with the same loop
    for rules in (RuleConfig(), tight):
        rule = evaluate("precool", "single_zone", period=day, rules=rules, progress=False)
        assert dqn["theta"] == [0.0] and rule["theta"] == [0.0]
        # 7.67 against 7.89 and 7.72 $
        assert dqn["cost"] < rule["cost"] - 0.03, (dqn["cost"], rule["cost"])


def test_the_committed_shared_setpoint_dqn_rebuilds_its_action_and_undercuts_the_rule():
    """``results/rc/setpoint_dqn_hourly_shared/four_zone_qnet.pt`` (docs/controllers.md, "One
    setpoint for the building") records its one setpoint for the four zones and its ± 0.2 K
    loop, and on an August weekday it costs less than the issue's pre-cooling rule, out of
    band no more than the rule (both 2 minutes of zone 1 over the three replicas)."""
    from pathlib import Path

    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    root = Path(__file__).parents[2] / "results" / "rc" / "setpoint_dqn_hourly_shared"
    net, _ = load_checkpoint(root / "four_zone_qnet.pt", kind="qnet", n_zones=4)
    assert net.config.n_actions == 2
    assert qnet_env_options(net, "four_zone") == {
        "features": "mass",
        "shared_action": True,
        "control_step_minutes": 60,
        "setpoint_deadband_c": 0.2,
        "setpoints_c": (19.6, 23.6),
    }
    day = Period("08-04", 1)
    dqn = evaluate("dqn", "four_zone", parts=LearnedParts(qnet=net), period=day, progress=False)
    rule = evaluate("precool", "four_zone", period=day, progress=False)
    assert max(dqn["theta"]) <= max(rule["theta"]) < 0.05
    assert dqn["cost"] < rule["cost"] - 0.05, (dqn["cost"], rule["cost"])  # 7.81 against 7.92 $


@pytest.mark.energyplus
def test_the_committed_energyplus_setpoint_dqn_undercuts_the_thermostat_on_a_day():
    """``results/energyplus/setpoint_dqn/four_zone_qnet.pt`` (docs/controllers.md, "Picking
    setpoints") still loads, rebuilds its two setpoints on the EnergyPlus
    building, and on an August day costs less than the retuned thermostat, each zone within
    1 % out of band."""
    from pathlib import Path

    from torchrl_hvac.envs import Period
    from torchrl_hvac.evaluation import LearnedParts, evaluate
    from torchrl_hvac.trainers.dqn import qnet_env_options

    path = Path(__file__).parents[2] / "results/energyplus/setpoint_dqn/four_zone_qnet.pt"
    net, _ = load_checkpoint(path, kind="qnet", n_zones=4)
    assert qnet_env_options(net, "four_zone") == {"features": "tariff", "setpoints_c": (22.8, 23.1)}
    where = dict(backend="energyplus", period=Period("08-12", 1), replicas=1, progress=False)
    day = evaluate("dqn", "four_zone", parts=LearnedParts(qnet=net), **where)
    thermostat = evaluate("thermostat", "four_zone", **where)
    assert max(day["theta"]) <= 1.0 and thermostat["theta"] == [0.0] * 4
    assert day["cost"] < thermostat["cost"]
