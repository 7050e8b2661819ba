"""What a kelvin of each node is worth: the bound's shadow prices, by time of week.

The perfect-foresight program (:mod:`~torchrl_hvac.control.bound`) has one equality row per
held block and state node, ``x[k + 1] = Φᴴ x[k] + M q[k] + c[k]``. Its dual value ``ν[k]`` is
the optimal cost's derivative with respect to that row's right-hand side, so it is what one
kelvin more of each node at the end of block k costs over the rest of the period ($/K): the
price of the cooling it would take later, or, for the walls, the peak-hour cooling that cold
stored in them saves. Pre-cooling pays because ``ν`` of the mass rises through the morning
toward the afternoon peak.

:func:`state_values` solves the program over a training period and averages ``ν`` by day of
week and control step of the day, dropping the first day (the start state's transient) and
the last two (the period's end makes stored cold worthless). The result is a linear estimate
of the cost-to-go, ``V(x, t) ≈ ν(t) · x``, which
:class:`~torchrl_hvac.transforms.ValueShaping` turns into a potential for reward shaping.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from torchrl_hvac.control.program import CoolingProgram, RCModel
from torchrl_hvac.envs import Period
from torchrl_hvac.envs.rc import RCBuildingEnv

MINUTES_PER_DAY = 24 * 60
#: Days of the program left out of the average, for the start's transient and the period's end.
SKIP_FIRST_DAYS, SKIP_LAST_DAYS = 1, 2


@dataclass(frozen=True)
class StateValues:
    """The bound's shadow prices of the state nodes, averaged by time of week.

    Attributes:
        table: ``[7, steps_per_day, s]`` $/K, indexed by day of week (0 = Monday), control
            step of the day and state node (air nodes first, then the mass nodes, as
            :attr:`~torchrl_hvac.envs.rc.RCBuildingEnv.state_c`); the value of the state at
            the *start* of that step.
        step_minutes: minutes per control step.
        year: the calendar year the days of the week come from.
        cost: the program's optimal cost over the period, $.
        days: the days averaged.
        seconds: wall time of building and solving the program.
    """

    table: np.ndarray
    step_minutes: int
    year: int
    cost: float
    days: int
    seconds: float

    def every(self, step_minutes: int) -> StateValues:
        """The table on a longer control step of ``step_minutes``: the value at the start of
        each of its steps, which is the value at the start of this table's step there.

        Raises:
            ValueError: for a step that is not a multiple of this table's or does not divide
                the day.
        """
        step = int(step_minutes)
        if step != step_minutes or step % self.step_minutes or MINUTES_PER_DAY % step:
            raise ValueError(
                f"shadow prices on a {self.step_minutes}-minute step can be read every "
                f"step_minutes that is a multiple of it and divides the day, got {step_minutes}"
            )
        table = self.table[:, :: step // self.step_minutes]
        return replace(self, table=table, step_minutes=step)

    def index(self, minute_of_year: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(day of week, step of day)`` of each minute of the year."""
        minute = np.asarray(minute_of_year)
        _, day_of_week = Period(year=self.year).calendar()
        dow = day_of_week[minute % len(day_of_week)]
        return dow, (minute % MINUTES_PER_DAY) // self.step_minutes


def state_values(env: RCBuildingEnv, *, building: int = 0) -> StateValues:
    """Solves the perfect-foresight program over ``env``'s period from the state it is in
    (reset it first) and averages the dynamics rows' dual values by time of week
    (module docstring).

    Args:
        env: an RC building env, reset, with a fixed period of at least 10 days (the
            training months: ``Period(start="06-01", days=122)``).

    Keyword Args:
        building: which building of a batched env. Defaults to ``0``.

    Raises:
        TypeError: for an env that is not an :class:`RCBuildingEnv`.
        ValueError: for a period of fewer than 10 days, or one that does not start at
            midnight.
        RuntimeError: when the program does not solve (the band cannot be held).
    """
    model = RCModel(env)
    started = time.perf_counter()
    hold = int(env.config.control_step_minutes)
    minutes = env.period.minutes - int(env._elapsed[building])
    start = int(env._minute[building])
    days = minutes // MINUTES_PER_DAY
    if days < 10 or start % MINUTES_PER_DAY:
        raise ValueError(
            f"state_values needs at least 10 whole days from midnight to average over a "
            f"week, got {minutes} minutes from minute {start % MINUTES_PER_DAY} of the day"
        )
    x0 = env.state_c[building].double().numpy()
    w, price = model.inputs(start, minutes), model.prices(start, minutes)
    program = CoolingProgram(model, hold, minutes // hold, every_minute=False)
    result, _ = program.solve(x0, w, price)
    if result.status != 0 or result.duals is None:
        raise RuntimeError(f"the program did not solve: {result.message}")
    # ν[k] is the value of x[k + 1], the state at the start of block k + 1.
    nu = result.duals.reshape(-1, model.s)
    steps = MINUTES_PER_DAY // hold
    first, last = SKIP_FIRST_DAYS * steps, (days - SKIP_LAST_DAYS) * steps
    at = start + hold * (np.arange(first, last) + 1)  # the minute each kept value applies at
    values = StateValues(np.zeros((7, steps, model.s)), hold, env.period.year, 0.0, 0, 0.0)
    dow, step = values.index(at)
    table, count = np.zeros((7, steps, model.s)), np.zeros((7, steps, 1))
    np.add.at(table, (dow, step), nu[first:last])
    np.add.at(count, (dow, step), 1.0)
    return StateValues(
        table=table / np.maximum(count, 1.0),
        step_minutes=hold,
        year=env.period.year,
        cost=float(result.fun),
        days=days - SKIP_FIRST_DAYS - SKIP_LAST_DAYS,
        seconds=time.perf_counter() - started,
    )
