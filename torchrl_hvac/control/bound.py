"""The perfect-foresight bound: the cheapest an RC building's period can be run in band.

:func:`perfect_foresight_bound` writes the evaluation period of an :class:`RCBuildingEnv` as one
linear program on the env's own model, inputs, tariff and start state, and solves it with
HiGHS (``scipy.optimize.linprog``):

* decision: the heat each zone's fan coil removes, ``q[k, i] >= 0``, held over H minutes
  (``hold_minutes``: 15, the control step, by default; 1 is the per-minute program);
* dynamics, capacity and cost: those of :class:`~torchrl_hvac.control.program.CoolingProgram`
  (the exact zero-order-hold map of the network, the coil's full-airflow capacity, the fan's
  power relaxed to its least value for the heat removed);
* comfort: every zone's air temperature inside ``[comfort_low_c, comfort_high_c]`` at the end
  of every held block (``band="step"``, the default) or of every minute (``band="minute"``).

What the relaxations give up, and so why the number is a bound rather than a plan the env can
replay exactly: the airflow is continuous in ``[0, ṁ_max]`` (the env has levels), the fan's
cost is its least possible, and with ``band="step"`` a zone may leave the band inside a block
as long as it is back by the block's end. Each relaxation only lowers the optimum, so the cost
stays a lower bound on every controller that acts once per block. Holding q over 15 minutes
restricts the plan a little (August, one zone: 167.58 $ held 15 minutes, minute band, against
167.48 $ per minute) and makes the program 15 times smaller; checking the band once per block
costs 0.05 % of the bound (167.50 $) and makes the four-zone month a 32-second solve instead
of a quarter of an hour.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from torchrl_hvac.control.program import CoolingProgram, RCModel
from torchrl_hvac.envs.rc import RCBuildingEnv

#: Where :func:`perfect_foresight_bound` enforces the band.
BANDS = ("step", "minute")


class InfeasibleBand(ValueError):
    """No airflow schedule keeps every zone in the comfort band; says where it breaks."""


@dataclass
class Bound:
    """The solved program: its cost and the plan that reaches it.

    Attributes:
        cost: the least cost over the period, $.
        energy_kwh: the plan's electric energy (chiller plus relaxed fan), kWh.
        cooling_w: planned heat removed per minute and zone, ``[minutes, n]`` W.
        temperature_c: planned zone air temperatures at the end of each minute, ``[minutes, n]``.
        start_minute: minute of the year the period starts at.
        hold_minutes: how long each decision was held.
        seconds: wall time of building and solving the program.
    """

    cost: float
    energy_kwh: float
    cooling_w: np.ndarray
    temperature_c: np.ndarray
    start_minute: int
    hold_minutes: int
    seconds: float


def perfect_foresight_bound(
    env: RCBuildingEnv,
    *,
    hold_minutes: int | None = None,
    building: int = 0,
    band: str = "step",
    high_c: float | None = None,
) -> Bound:
    """Solves the period's program from the state ``env`` is in now (reset it first).

    Args:
        env: an RC building env, reset; its period, weather, tariff, comfort band and airflow
            are the program's.

    Keyword Args:
        hold_minutes: H, the minutes each decision is held (the band is still checked every
            minute, through the H-minute map). ``1`` is the per-minute bound (any controller);
            the control step (15) is the bound of controllers that act once per step, and a
            program 15 times smaller. Defaults to ``None``: ``config.control_step_minutes``.
        building: which building of a batched env. Defaults to ``0``.
        band: where the comfort band is enforced: ``"step"``, at the end of every held block
            (a looser program, so still a bound: August, one zone, 167.50 $ in 1.2 s; four
            zones 167.30 $ in 32 s), or ``"minute"``, at the end of every minute (the tighter
            bound: 167.58 $ in 12 s; four zones 167.38 $ in about 15 min). With
            ``hold_minutes=1`` both are the per-minute program. Defaults to ``"step"``.
        high_c: plan below this top of the band instead of the env's (a plan that a discrete
            controller can track without leaving the real band). Defaults to ``None``.

    Raises:
        TypeError: for an env that is not an :class:`RCBuildingEnv`.
        ValueError: for an ``hold_minutes`` that does not divide the period, or an unknown
            ``band``.
        InfeasibleBand: when no schedule holds the band (the message names the zone and the
            minute where full airflow, or no airflow, first leaves it).
    """
    model = RCModel(env)
    started = time.perf_counter()
    hold = int(hold_minutes if hold_minutes is not None else env.config.control_step_minutes)
    minutes = env.period.minutes - int(env._elapsed[building])
    if hold < 1 or minutes % hold:
        raise ValueError(
            f"hold_minutes must be a positive divisor of the period's {minutes} minutes, "
            f"got {hold_minutes}"
        )
    if band not in BANDS:
        raise ValueError(f"band must be one of {BANDS}, got {band!r}")
    start = int(env._minute[building])
    x0 = env.state_c[building].double().numpy()
    w, price = model.inputs(start, minutes), model.prices(start, minutes)
    program = CoolingProgram(
        model, hold, minutes // hold, every_minute=band == "minute", high_c=high_c
    )
    result, forced = program.solve(x0, w, price)
    if result.status == 2:
        raise InfeasibleBand(_where_the_band_breaks(model, program.high, x0, w, start))
    if result.status != 0:
        raise RuntimeError(f"the bound's linear program did not solve: {result.message}")
    q_kw, temperature = program.plan(result.x, x0, forced)
    return Bound(
        cost=float(result.fun),
        energy_kwh=float(q_kw.sum() * model.per_watt / 60.0),
        cooling_w=1000.0 * q_kw,
        temperature_c=temperature,
        start_minute=start,
        hold_minutes=hold,
        seconds=time.perf_counter() - started,
    )


def _where_the_band_breaks(
    model: RCModel, high: float, x0: np.ndarray, w: np.ndarray, start: int
) -> str:
    """The first zone and minute that leaves the band with full airflow (too hot) or with none
    (too cold): why no schedule exists."""
    n = model.n
    for label, full in (("even at full airflow", True), ("even with no cooling", False)):
        x = x0.copy()
        for t in range(w.shape[0]):
            q = np.maximum(model.capacity * (x[:n] - model.supply), 0.0) if full else 0 * x[:n]
            x = model.phi @ x + model.gamma @ w[t] + model.sink @ q
            outside = x[:n] > high + 1e-9 if full else x[:n] < model.low - 1e-9
            if outside.any():
                zone = int(np.argmax(outside))
                day, minute = divmod(start + t + 1, 1440)
                side = "above" if full else "below"
                return (
                    f"no airflow schedule keeps every zone in [{model.low}, {high}] °C: "
                    f"{label}, zone {zone} goes {side} the band at minute {t + 1} of the "
                    f"period (day {day + 1} of the year, {minute // 60:02d}:{minute % 60:02d}"
                    f"), at {x[zone]:.2f} °C"
                )
    return "the comfort band cannot be held (HiGHS found the program infeasible)"
