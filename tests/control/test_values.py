"""The bound's shadow prices: derivatives of the optimal cost, and what pre-cooling is worth."""

import numpy as np
import pytest
from scipy.optimize import linprog

from torchrl_hvac.control import CoolingProgram, RCModel, state_values
from torchrl_hvac.envs import Period, make_building


def test_each_dual_is_what_a_kelvin_more_at_that_block_costs():
    """ν[k, j] against the optimal cost re-solved with node j 0.01 K warmer at the end of
    block k (its dynamics row's right-hand side moved), at night, mid-morning and the peak."""
    env = make_building("single_zone", period=Period("08-02", 2), seed=0)
    env.reset()
    model = RCModel(env)
    start, minutes, hold = int(env._minute[0]), env.period.minutes, 15
    w, price = model.inputs(start, minutes), model.prices(start, minutes)
    program = CoolingProgram(model, hold, minutes // hold, every_minute=False)
    x0 = env.state_c[0].double().numpy()
    base, _ = program.solve(x0, w, price)
    nu = base.duals.reshape(-1, model.s)
    cost, b_ub, b_eq, _ = program._right_hand_side(x0, w, price)
    for block, node in [(12, 0), (12, 1), (40, 1), (60, 0), (100, 1)]:
        moved = b_eq.copy()
        moved[block * model.s + node] += 0.01
        result = linprog(
            cost, A_ub=program.a_ub, b_ub=b_ub, A_eq=program.a_eq, b_eq=moved,
            bounds=program.bounds, method="highs",
        )  # fmt: skip
        assert (result.fun - base.fun) / 0.01 == pytest.approx(nu[block, node], rel=1e-3)
    # warmer walls at 10:00 on a weekday cost more than at 03:00: pre-cooling pays
    assert nu[40, 1] > 1.5 * nu[12, 1] > 0


def test_cold_walls_are_worth_most_before_the_weekday_peak():
    env = make_building("single_zone", period=Period("07-05", 14), seed=0)
    env.reset()
    values = state_values(env)
    assert values.table.shape == (7, 96, 2) and np.isfinite(values.table).all()
    assert values.days == 11 and values.cost > 0
    mass = values.table[..., 1]
    # Monday: more at 11:45 (the peak starts at noon) than at 03:00 or at 20:00
    assert mass[0, 47] > 1.5 * mass[0, 12] and mass[0, 47] > 1.5 * mass[0, 80]
    # Saturday has no peak: its walls' value stays flat
    assert mass[5].max() < 1.3 * mass[5].min()


def test_state_values_needs_whole_days_enough_for_a_week():
    env = make_building("single_zone", period=Period("08-01", 3), seed=0)
    env.reset()
    with pytest.raises(ValueError, match="at least 10 whole days"):
        state_values(env)


def test_the_shadow_prices_read_on_a_longer_control_step():
    """``every(60)``: the value at the start of each hour is the 15-minute table's there, and
    ValueShaping takes it on an hourly building; a step that is no multiple of 15 or does not
    divide the day is refused."""
    from torchrl_hvac.transforms import ValueShaping

    env = make_building("single_zone", period=Period("07-05", 14), seed=0)
    env.reset()
    values = state_values(env)
    hourly = values.every(60)
    assert hourly.step_minutes == 60 and hourly.table.shape == (7, 24, 2)
    assert np.array_equal(hourly.table, values.table[:, ::4]) and hourly.cost == values.cost
    shaping = ValueShaping(hourly, cost_weight=1e-3, gamma=0.96)
    assert shaping.step_minutes == 60
    for bad in (20, 100, 7 * 60):
        with pytest.raises(ValueError, match=f"multiple of it and divides the day, got {bad}"):
            values.every(bad)
