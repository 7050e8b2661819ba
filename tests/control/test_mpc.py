"""The MPC, the plan tracker, the rules and the bound row, each against the simulator."""

import numpy as np
import pytest
import torch

from torchrl_hvac import keys
from torchrl_hvac.configs import MPCConfig, RuleConfig
from torchrl_hvac.control import MPCController, PlanTracker
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.evaluation import evaluate
from torchrl_hvac.transforms import SpoofFault, StuckFault, make_env

TWO_DAYS = Period("08-01", 2)  # a Tuesday and a Wednesday: both with the afternoon peak


@pytest.fixture(scope="module")
def two_days():
    """Every rule and model-based controller over the same two days of the same buildings."""
    names = ("bound", "onoff", "thermostat", "precool", "mpc")
    runs = {name: evaluate(name, "single_zone", period=TWO_DAYS, progress=False) for name in names}
    return runs


def test_the_observer_predicts_the_rc_building_exactly():
    env = make_env("single_zone", period=TWO_DAYS, seed=0, batch_size=(2,))
    mpc = MPCController(make_building("single_zone", period=TWO_DAYS))
    td = env.reset()
    for _ in range(8):
        td = mpc(td)
        predicted = mpc._x[:, :1].copy()
        td = env.step_mdp(env.step(td))
        assert np.allclose(predicted, td[keys.TRUE_TEMPERATURE].numpy(), atol=1e-3)


def test_model_based_controllers_hold_the_band_between_the_bound_and_the_thermostat(two_days):
    bound, mpc = two_days["bound"], two_days["mpc"]
    for name in ("bound", "thermostat", "precool", "mpc"):
        assert two_days[name]["theta_mean"] == 0.0, name
    assert bound["held"]["theta_mean"] == 0.0
    # The bound is below everything played in the env; tracking it every minute comes close.
    for name in ("onoff", "thermostat", "precool", "mpc"):
        assert bound["bound"] < two_days[name]["cost"], name
    assert bound["bound"] < bound["cost"] < 1.08 * bound["bound"]
    assert bound["bound"] < bound["held"]["cost"]
    # On/off held a quarter of an hour: the MPC lands near the tracked plan held as long.
    assert mpc["cost"] == pytest.approx(bound["held"]["cost"], rel=0.03)
    assert len(bound["bound_per_replica"]) == 3


def test_precooling_before_the_peak_is_cheaper_than_riding_the_band_edge(two_days):
    assert two_days["precool"]["cost"] < two_days["thermostat"]["cost"] < two_days["onoff"]["cost"]


def test_a_spoofed_sensor_misleads_the_mpc_behind_the_raw_reading():
    stuck = [SpoofFault(p=0.01, duration=120, value=21.0)]  # "21 °C" for two hours at a time
    clean = evaluate("mpc", "single_zone", period=Period("08-01", 1), progress=False)
    fooled = evaluate("mpc", "single_zone", stuck, period=Period("08-01", 1), progress=False)
    assert fooled["theta_mean"] > clean["theta_mean"] + 1.0


def test_a_persistence_forecast_sees_yesterdays_weather():
    model = make_building("single_zone", period=TWO_DAYS)
    perfect = MPCController(model)
    persistence = MPCController(model, config=MPCConfig(forecast="persistence"))
    start = perfect.start_minute + 1440 + 600
    seen, truth = persistence._forecast(start, 60), perfect._forecast(start, 60)
    yesterday = perfect._forecast(start - 1440, 60)
    assert np.allclose(seen[:, 0], yesterday[:, 0])  # the outdoor temperature of yesterday
    assert not np.allclose(seen[:, 0], truth[:, 0])
    out = evaluate(
        "mpc",
        "single_zone",
        period=Period("08-01", 1),
        mpc=MPCConfig(forecast="persistence"),
        progress=False,
    )
    assert out["theta_mean"] < 1.0


def test_bad_settings_say_what_was_expected():
    with pytest.raises(ValueError, match="forecast must be one of"):
        MPCConfig(forecast="oracle")
    with pytest.raises(ValueError, match="horizon_hours > 0"):
        MPCConfig(horizon_hours=0)
    with pytest.raises(ValueError, match="off_below_c < on_above_c"):
        RuleConfig(on_above_c=22.0, off_below_c=23.0)
    with pytest.raises(ValueError, match="precool_hours"):
        RuleConfig(precool_hours=(12.0, 6.0))
    with pytest.raises(ValueError, match="starts on a fixed day"):
        MPCController(make_building("single_zone", period="train"))
    model = make_building("single_zone", period=TWO_DAYS)
    with pytest.raises(ValueError, match=r"plans must be \[buildings, minutes, 1\]"):
        PlanTracker(model, np.zeros((2, 10)))
    with pytest.raises(ValueError, match="needs a preset on backend='rc' and no fault models"):
        evaluate("bound", "single_zone", [StuckFault(0.1, 5)], period=TWO_DAYS)
    with pytest.raises(ValueError, match="act_minutes must be a positive integer or None"):
        MPCConfig(act_minutes=0)
    with pytest.raises(ValueError, match="needs an env of that step .got step_minutes=15."):
        MPCController(model, config=MPCConfig(act_minutes=1))
    with pytest.raises(ValueError, match="and a divisor of 15"):
        MPCController(model, config=MPCConfig(act_minutes=4), step_minutes=4)


def test_the_mpc_writes_a_joint_action_the_stack_accepts_for_four_zones():
    day = Period("08-01", 1)
    env = make_env("four_zone", period=day, seed=0)
    td = env.rollout(3, MPCController(make_building("four_zone", period=day)))
    assert td["action"].dtype == torch.int64 and td["action"].shape == (3,)
    assert (td["action"] < 16).all()


def test_finer_airflow_levels_bring_the_mpc_closer_to_the_bound(two_days):
    five = evaluate("mpc", "single_zone", period=TWO_DAYS, airflow_levels=5, progress=False)
    assert five["theta_mean"] == 0.0
    assert two_days["bound"]["bound"] < five["cost"] < 0.95 * two_days["mpc"]["cost"]


def test_a_dqn_is_evaluated_with_the_observation_and_levels_it_was_trained_with():
    from torchrl_hvac.evaluation import LearnedParts
    from torchrl_hvac.modules import QNet, QNetConfig

    qnet = QNet(QNetConfig(n_observations=9 + 1 + 3, n_actions=5, features="tariff"))
    out = evaluate(
        "dqn",
        "single_zone",
        parts=LearnedParts(qnet=qnet),
        period=Period("08-01", 1),
        replicas=1,
        progress=False,
    )
    assert 0 <= out["theta_mean"] <= 100
    odd = QNet(QNetConfig(n_observations=13, n_actions=7))
    with pytest.raises(ValueError, match="7 actions, which is no number of airflow levels"):
        evaluate("dqn", "four_zone", parts=LearnedParts(qnet=odd), period=Period("08-01", 1))
    with pytest.raises(ValueError, match="features must be one of"):
        QNetConfig(features="everything")


def test_a_warm_started_solve_finds_the_cold_solves_optimum_step_after_step():
    from torchrl_hvac.control.program import CoolingProgram, RCModel

    model = RCModel(make_building("four_zone", period=TWO_DAYS))
    program = CoolingProgram(model, 15, 48, every_minute=False, slack_usd_per_k=1.0)
    start, x = 213 * 1440, np.full(model.s, 23.5)
    for step in range(6):  # a receding horizon: the window moves a step, the state changes
        minute = start + 15 * step
        w, price = model.inputs(minute, 720), model.prices(minute, 720)
        cold, _ = program.solve(x, w, price)
        warm, _ = program.solve(x, w, price, warm=0)
        assert (cold.status, warm.status) == (0, 0)
        assert warm.fun == pytest.approx(cold.fun, rel=1e-9, abs=1e-12)
        x = warm.x[program.x_index[0]]  # the plan's state after its first step
    hard = CoolingProgram(model, 15, 8, every_minute=False, high_c=model.low + 0.1)
    w, price = model.inputs(start + 14 * 60, 120), model.prices(start + 14 * 60, 120)
    hot = np.full(model.s, 30.0)  # 30 °C, and a 0.1 K band the coils cannot reach in 15 min
    (warm, _), (cold, _) = hard.solve(hot, w, price, warm=0), hard.solve(hot, w, price)
    assert warm.status == cold.status == 2 and warm.x is None


def test_acting_every_minute_on_the_steps_plan_costs_less_and_holds_the_band(two_days):
    minute = evaluate(
        "mpc", "single_zone", period=TWO_DAYS, progress=False, mpc=MPCConfig(act_minutes=1)
    )
    assert minute["theta_mean"] == 0.0
    assert two_days["bound"]["bound"] < minute["cost"] < two_days["mpc"]["cost"]
