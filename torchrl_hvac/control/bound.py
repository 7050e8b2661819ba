"""The perfect-foresight bound: the cheapest an RC building's period can be run in band.

:func:`perfect_foresight_bound` writes the evaluation period of an :class:`RCBuildingEnv` as one
linear program on the env's own model, inputs, tariff and start state, and solves it with
HiGHS (``scipy.optimize.linprog``):

* decision: the heat each zone's fan coil removes in each minute, ``q[t, i] >= 0`` (W), held
  over the minute;
* dynamics: the exact one-minute zero-order-hold map of the RC network without airflow, with
  ``q`` entering the air node as a heat sink (the same matrix exponential the env uses);
* capacity: ``q[t, i] <= ṁ_max,i · c_p · (T_air[t, i] − T_supply)``, the most the coil removes
  at full airflow from the air temperature at the minute's start (linear in the state);
* comfort: every zone's air temperature inside ``[comfort_low_c, comfort_high_c]`` at the end of
  every minute;
* cost: ``Σ price · (q / COP + fan power) / 60 000`` in $, where the fan power is relaxed to
  its least value for that heat, ``fan_power · q / (c_p · (comfort_high_c − T_supply))`` (the
  airflow that removes ``q`` with the zone at the top of the band).

What the relaxations give up, and so why the number is a bound rather than a plan the env can
replay exactly: the airflow is continuous in ``[0, ṁ_max]`` (the env has levels), and the fan's
cost is its least possible. The env's cooling also follows the air temperature inside the
minute where the LP holds ``q``; over one minute the two differ by well under 0.1 %.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K, RCBuildingEnv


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
        seconds: wall time of building and solving the program.
    """

    cost: float
    energy_kwh: float
    cooling_w: np.ndarray
    temperature_c: np.ndarray
    start_minute: int
    seconds: float


def _zoh(env: RCBuildingEnv) -> tuple[np.ndarray, np.ndarray]:
    """``(Φ [s, s], Γ [s, p])``: one minute of the network without airflow, inputs held."""
    network = env.network
    k, b = network.heat_flow_matrices(torch.zeros(env.n_zones, dtype=torch.float64))
    inverse_c = 1.0 / network.capacitances()
    s, p = network.n_states, network.n_inputs
    augmented = torch.zeros(s + p, s + p, dtype=torch.float64)
    augmented[:s, :s] = inverse_c[:, None] * k
    augmented[:s, s:] = inverse_c[:, None] * b
    exp = torch.linalg.matrix_exp(augmented * network.step_s)
    return exp[:s, :s].numpy(), exp[:s, s:].numpy()


def perfect_foresight_bound(env: RCBuildingEnv, *, building: int = 0) -> Bound:
    """Solves the period's program from the state ``env`` is in now (reset it first).

    Args:
        env: an RC building env, reset; its period, weather, tariff, comfort band and airflow
            are the program's.

    Keyword Args:
        building: which building of a batched env. Defaults to ``0``.

    Raises:
        TypeError: for an env that is not an :class:`RCBuildingEnv`.
        InfeasibleBand: when no schedule holds the band (the message names the zone and the
            minute where full airflow, or no airflow, first leaves it).
    """
    from scipy import sparse
    from scipy.optimize import linprog

    if not isinstance(env, RCBuildingEnv):
        raise TypeError(
            f"the bound needs the RC model's matrices: got a {type(env).__name__}, expected an "
            "RCBuildingEnv (make_building(..., backend='rc'))"
        )
    started = time.perf_counter()
    n, config, parameters = env.n_zones, env.config, env.parameters
    s = env.network.n_states
    minutes = env.period.minutes - int(env._elapsed[building])
    start = int(env._minute[building])
    x0 = env.state_c[building].double().numpy()
    w = env._inputs[start : start + minutes].double().numpy()  # [T, p]
    price = env._table[start : start + minutes, 2].double().numpy()  # $/kWh
    phi, gamma = _zoh(env)
    supply = config.supply_air_temperature_c
    low, high = config.comfort_low_c, config.comfort_high_c
    capacity = np.array([z.max_airflow_kg_per_s for z in parameters.zones])
    capacity = capacity * AIR_HEAT_CAPACITY_J_PER_KG_K / 1000.0  # kW per K of T_air − T_supply
    # q is solved in kW (W would leave the program badly scaled for the simplex).
    sink = -1000.0 * gamma[:, 2 : 2 + n]  # q removes heat from the air nodes: [s, n] per kW

    # Variables: q[0..T-1] (n each), then x[1..T] (s each).
    nq, nx = minutes * n, minutes * s
    q_index = np.arange(nq).reshape(minutes, n)
    x_index = nq + np.arange(nx).reshape(minutes, s)  # x_index[t] is x[t + 1]
    # Dynamics rows r(t, j): x[t+1]_j − Σ Φ_jk x[t]_k − Σ sink_ji q[t]_i = (Γ w[t])_j (+ Φ x0).
    rows, cols, vals = [], [], []
    row = np.arange(nx).reshape(minutes, s)
    rows.append(row.ravel())
    cols.append(x_index.ravel())
    vals.append(np.ones(nx))
    r, c = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
    later = row[1:, :, None].repeat(s, 2)  # rows of t = 1 .. T-1
    rows.append(later.ravel())
    cols.append(x_index[:-1][:, None, :].repeat(s, 1).ravel())
    vals.append(np.tile(-phi[r, c], (minutes - 1, 1, 1)).ravel())
    rq, cq = np.meshgrid(np.arange(s), np.arange(n), indexing="ij")
    rows.append(row[:, :, None].repeat(n, 2).ravel())
    cols.append(q_index[:, None, :].repeat(s, 1).ravel())
    vals.append(np.tile(-sink[rq, cq], (minutes, 1, 1)).ravel())
    a_eq = sparse.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nx, nq + nx)
    )
    b_eq = w @ gamma.T  # [T, s]
    b_eq[0] += phi @ x0
    b_eq = b_eq.ravel()
    # Capacity: q[t, i] − cap_i T_air[t, i] <= −cap_i T_supply (T_air[0] is the start state).
    ub_rows = np.arange(nq)
    air_later = x_index[:-1, :n]  # T_air[t] for t = 1 .. T-1 is x_index[t - 1]
    a_ub = sparse.csr_matrix(
        (
            np.concatenate([np.ones(nq), -np.tile(capacity, minutes - 1)]),
            (
                np.concatenate([ub_rows, ub_rows[n:]]),
                np.concatenate([q_index.ravel(), air_later.ravel()]),
            ),
        ),
        shape=(nq, nq + nx),
    )
    b_ub = np.tile(-capacity * supply, minutes)
    b_ub[:n] += capacity * x0[:n]
    bounds = np.empty((nq + nx, 2))
    bounds[:nq] = (0.0, np.inf)
    air = np.zeros((minutes, s), dtype=bool)
    air[:, :n] = True
    bounds[nq:] = (-np.inf, np.inf)
    bounds[nq:][air.ravel()] = (low, high)
    fan = parameters.fan_power_w_per_kg_per_s / (AIR_HEAT_CAPACITY_J_PER_KG_K * (high - supply))
    per_watt = 1.0 / parameters.cooling_cop + fan  # electric W per W of heat removed
    cost = np.concatenate([np.repeat(price, n) * per_watt / 60.0, np.zeros(nx)])
    result = linprog(
        cost, A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=b_eq, bounds=bounds, method="highs"
    )
    if result.status == 2:
        raise InfeasibleBand(
            _where_the_band_breaks(env, phi, gamma, sink, x0, w, capacity, minutes)
        )
    if result.status != 0:
        raise RuntimeError(f"the bound's linear program did not solve: {result.message}")
    q = 1000.0 * result.x[:nq].reshape(minutes, n)  # W
    temperature = result.x[nq:].reshape(minutes, s)[:, :n]
    return Bound(
        cost=float(result.fun),
        energy_kwh=float(q.sum() * per_watt / 60_000.0),
        cooling_w=q,
        temperature_c=temperature,
        start_minute=start,
        seconds=time.perf_counter() - started,
    )


def _where_the_band_breaks(env, phi, gamma, sink, x0, w, capacity, minutes) -> str:
    """The first zone and minute that leaves the band with full airflow (too hot) or with none
    (too cold): why no schedule exists."""
    config, n = env.config, env.n_zones
    supply = config.supply_air_temperature_c
    for label, full in (("even at full airflow", True), ("even with no cooling", False)):
        x = x0.copy()
        for t in range(minutes):
            q = np.maximum(capacity * (x[:n] - supply), 0.0) if full else np.zeros(n)
            x = phi @ x + gamma @ w[t] + sink @ q
            hot = x[:n] > config.comfort_high_c + 1e-9
            cold = x[:n] < config.comfort_low_c - 1e-9
            if (full and hot.any()) or (not full and cold.any()):
                zone = int(np.argmax(hot if full else cold))
                day, minute = divmod(int(env._minute[0]) + t + 1, 1440)
                side = "above" if full else "below"
                return (
                    f"no airflow schedule keeps every zone in [{config.comfort_low_c}, "
                    f"{config.comfort_high_c}] °C: {label}, zone {zone} goes {side} the band at "
                    f"minute {t + 1} of the period (day {day + 1} of the year, "
                    f"{minute // 60:02d}:{minute % 60:02d}), at {x[zone]:.2f} °C"
                )
    return "the comfort band cannot be held (HiGHS found the program infeasible)"
