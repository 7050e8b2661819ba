"""The perfect-foresight bound: the cheapest an RC building's period can be run in band.

:func:`perfect_foresight_bound` writes the evaluation period of an :class:`RCBuildingEnv` as one
linear program on the env's own model, inputs, tariff and start state, and solves it with
HiGHS (``scipy.optimize.linprog``):

* decision: the heat each zone's fan coil removes, ``q[k, i] >= 0``, held over H minutes
  (``hold_minutes``: 15, the control step, by default; 1 is the per-minute program);
* dynamics: the exact one-minute zero-order-hold map of the RC network without airflow, with
  ``q`` entering the air node as a heat sink (the same matrix exponential the env uses),
  composed over the H minutes, so the state is a variable only at block boundaries;
* capacity: in every minute ``q <= ṁ_max · c_p · (T_air − T_supply)``, the most the coil
  removes at full airflow from the air temperature at the minute's start (linear in the
  state);
* comfort: every zone's air temperature inside ``[comfort_low_c, comfort_high_c]`` at the end of
  every minute;
* cost: ``Σ price · (q / COP + fan power) / 60 000`` in $, where the fan power is relaxed to
  its least value for that heat, ``fan_power · q / (c_p · (comfort_high_c − T_supply))`` (the
  airflow that removes ``q`` with the zone at the top of the band).

What the relaxations give up, and so why the number is a bound rather than a plan the env can
replay exactly: the airflow is continuous in ``[0, ṁ_max]`` (the env has levels), and the fan's
cost is its least possible. The env's cooling also follows the air temperature inside the
minute where the program holds ``q``. Holding q over 15 minutes restricts the plan a little
(August, one zone: 167.58 $ held 15 minutes against 167.48 $ per minute) and makes the
program 15 times smaller, which is what lets HiGHS's interior-point solver do a month of four
zones.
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


def perfect_foresight_bound(
    env: RCBuildingEnv, *, hold_minutes: int | None = None, building: int = 0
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

    Raises:
        TypeError: for an env that is not an :class:`RCBuildingEnv`.
        ValueError: for an ``hold_minutes`` that does not divide the period.
        InfeasibleBand: when no schedule holds the band (the message names the zone and the
            minute where full airflow, or no airflow, first leaves it).
    """
    from scipy.optimize import linprog

    if not isinstance(env, RCBuildingEnv):
        raise TypeError(
            f"the bound needs the RC model's matrices: got a {type(env).__name__}, expected an "
            "RCBuildingEnv (make_building(..., backend='rc'))"
        )
    started = time.perf_counter()
    config = env.config
    hold = int(hold_minutes if hold_minutes is not None else config.control_step_minutes)
    minutes = env.period.minutes - int(env._elapsed[building])
    if hold < 1 or minutes % hold:
        raise ValueError(
            f"hold_minutes must be a positive divisor of the period's {minutes} minutes, "
            f"got {hold_minutes}"
        )
    start = int(env._minute[building])
    program = _Program(env, hold, start, minutes, env.state_c[building].double().numpy())
    result = linprog(
        program.cost,
        A_ub=program.a_ub,
        b_ub=program.b_ub,
        A_eq=program.a_eq,
        b_eq=program.b_eq,
        bounds=program.bounds,
        method="highs-ipm",
    )
    if result.status == 2:
        raise InfeasibleBand(program.where_the_band_breaks())
    if result.status != 0:
        raise RuntimeError(f"the bound's linear program did not solve: {result.message}")
    q_kw, temperature = program.plan(result.x)
    return Bound(
        cost=float(result.fun),
        energy_kwh=float(q_kw.sum() * program.per_watt / 60.0),
        cooling_w=1000.0 * q_kw,
        temperature_c=temperature,
        start_minute=start,
        hold_minutes=hold,
        seconds=time.perf_counter() - started,
    )


class _Program:
    """The linear program of one building's period with decisions held ``hold`` minutes.

    Variables: ``q[k]`` (kW per zone, the heat removed in block k) and ``x[k + 1]`` (the node
    temperatures at the end of block k). Minute j of block k has node temperatures
    ``P[j] x[k] + M[j] q[k] + c[k, j]``: ``P[j] = Φʲ``, ``M[j]`` the response to a held unit
    of cooling, ``c[k, j]`` the response to the weather and gains from zero.
    """

    def __init__(self, env: RCBuildingEnv, hold: int, start: int, minutes: int, x0: np.ndarray):
        from scipy import sparse

        config, parameters = env.config, env.parameters
        n, s = env.n_zones, env.network.n_states
        self.env, self.hold, self.start, self.minutes, self.x0 = env, hold, start, minutes, x0
        self.n, self.s, self.blocks = n, s, minutes // hold
        w = env._inputs[start : start + minutes].double().numpy()
        price = env._table[start : start + minutes, 2].double().numpy()  # $/kWh
        self.phi, self.gamma = _zoh(env)
        self.supply = config.supply_air_temperature_c
        self.low, self.high = config.comfort_low_c, config.comfort_high_c
        airflow = np.array([z.max_airflow_kg_per_s for z in parameters.zones])
        self.capacity = airflow * AIR_HEAT_CAPACITY_J_PER_KG_K / 1000.0  # kW per K above supply
        # q is solved in kW (W would leave the program badly scaled).
        self.sink = -1000.0 * self.gamma[:, 2 : 2 + n]  # [s, n]: a kW removed from each air node
        self.w = w
        k_blocks = self.blocks
        self.P, self.M = [np.eye(s)], [np.zeros((s, n))]
        for _ in range(hold):
            self.P.append(self.phi @ self.P[-1])
            self.M.append(self.phi @ self.M[-1] + self.sink)
        forced = (w @ self.gamma.T).reshape(k_blocks, hold, s)
        self.c = np.zeros((k_blocks, hold + 1, s))
        for j in range(1, hold + 1):
            self.c[:, j] = self.c[:, j - 1] @ self.phi.T + forced[:, j - 1]
        nq, nx = k_blocks * n, k_blocks * s
        self.q_index = np.arange(nq).reshape(k_blocks, n)
        self.x_index = nq + np.arange(nx).reshape(k_blocks, s)  # x_index[k] is x[k + 1]
        self.shape = nq + nx
        # Dynamics: x[k+1] − P[H] x[k] − M[H] q[k] = c[k, H] (+ P[H] x0 for k = 0).
        eye = np.eye(s)
        (rows, cols, vals), self.b_eq = self._rows(
            eye, -self.P[hold], -self.M[hold], self.c[:, hold]
        )
        self.b_eq[:s] += self.P[hold] @ x0  # the x[0] term of block 0 moves to the right
        self.a_eq = sparse.csr_matrix((vals, (rows, cols)), shape=(nx, self.shape))
        # Band at minutes 1..H and capacity at minutes 0..H-1 of every block.
        air = slice(0, n)
        p_band = np.concatenate([self.P[j][air] for j in range(1, hold + 1)])
        m_band = np.concatenate([self.M[j][air] for j in range(1, hold + 1)])
        c_band = self.c[:, 1:, :n].reshape(k_blocks, hold * n)
        p_start = np.concatenate([self.P[j][air] for j in range(hold)])
        m_start = np.concatenate([self.M[j][air] for j in range(hold)])
        c_start = self.c[:, :hold, :n].reshape(k_blocks, hold * n)
        capacity = np.tile(self.capacity, hold)[:, None]
        blocks = (
            (p_band, m_band, self.high - c_band),  # T_air <= high
            (-p_band, -m_band, c_band - self.low),  # T_air >= low
            (
                -capacity * p_start,
                np.tile(np.eye(n), (hold, 1)) - capacity * m_start,
                capacity[:, 0] * (c_start - self.supply),
            ),  # q <= cap (T_air − T_supply)
        )
        parts, rhs = [], []
        for coef_x, coef_q, bound in blocks:
            (rows, cols, vals), b = self._rows(None, coef_x, coef_q, bound)
            b[: coef_x.shape[0]] -= coef_x @ x0
            parts.append(sparse.csr_matrix((vals, (rows, cols)), shape=(b.size, self.shape)))
            rhs.append(b)
        self.a_ub, self.b_ub = sparse.vstack(parts).tocsr(), np.concatenate(rhs)
        fan = parameters.fan_power_w_per_kg_per_s / (
            AIR_HEAT_CAPACITY_J_PER_KG_K * (self.high - self.supply)
        )
        self.per_watt = 1.0 / parameters.cooling_cop + fan  # electric W per W of heat removed
        block_price = price.reshape(k_blocks, hold).sum(1)  # a held q pays every minute's price
        self.cost = np.concatenate([np.repeat(block_price, n) * self.per_watt / 60.0, np.zeros(nx)])
        self.bounds = [(0.0, None)] * nq + [(None, None)] * nx

    def _rows(self, coef_next, coef_x, coef_q, bound):
        """COO entries of one row block per decision block: ``coef_next`` on x[k+1] (or
        none), ``coef_x`` on x[k] (block 0's x0 is the caller's), ``coef_q`` on q[k]."""
        k_blocks, (rows_per_block, s), n = self.blocks, coef_x.shape, self.n
        row = np.arange(k_blocks * rows_per_block).reshape(k_blocks, rows_per_block)
        rows, cols, vals = [], [], []
        if coef_next is not None:
            r, c = np.nonzero(coef_next)
            rows.append(row[:, r].ravel())
            cols.append(self.x_index[:, c].ravel())
            vals.append(np.tile(coef_next[r, c], k_blocks))
        rows.append(row[1:, :, None].repeat(s, 2).ravel())
        cols.append(self.x_index[:-1][:, None, :].repeat(rows_per_block, 1).ravel())
        vals.append(np.tile(coef_x, (k_blocks - 1, 1, 1)).ravel())
        rows.append(row[:, :, None].repeat(n, 2).ravel())
        cols.append(self.q_index[:, None, :].repeat(rows_per_block, 1).ravel())
        vals.append(np.tile(coef_q, (k_blocks, 1, 1)).ravel())
        entries = (np.concatenate(rows), np.concatenate(cols), np.concatenate(vals))
        return entries, np.array(bound, dtype=np.float64).reshape(-1).copy()

    def plan(self, solution: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(q [minutes, n] kW, air temperatures at the end of each minute [minutes, n])``."""
        k_blocks, hold, n = self.blocks, self.hold, self.n
        q = solution[: k_blocks * n].reshape(k_blocks, n)
        x_end = solution[k_blocks * n :].reshape(k_blocks, self.s)
        x_start = np.concatenate([self.x0[None], x_end[:-1]])
        minutes = [
            x_start @ self.P[j][:n].T + q @ self.M[j][:n].T + self.c[:, j, :n]
            for j in range(1, hold + 1)
        ]
        temperature = np.stack(minutes, 1).reshape(-1, n)
        return np.repeat(q, hold, 0), temperature

    def where_the_band_breaks(self) -> str:
        """The first zone and minute that leaves the band with full airflow (too hot) or with
        none (too cold): why no schedule exists."""
        n = self.n
        for label, full in (("even at full airflow", True), ("even with no cooling", False)):
            x = self.x0.copy()
            for t in range(self.minutes):
                q = np.maximum(self.capacity * (x[:n] - self.supply), 0.0) if full else 0 * x[:n]
                x = self.phi @ x + self.gamma @ self.w[t] + self.sink @ q
                outside = x[:n] > self.high + 1e-9 if full else x[:n] < self.low - 1e-9
                if outside.any():
                    zone = int(np.argmax(outside))
                    day, minute = divmod(self.start + t + 1, 1440)
                    side = "above" if full else "below"
                    return (
                        f"no airflow schedule keeps every zone in [{self.low}, {self.high}] °C: "
                        f"{label}, zone {zone} goes {side} the band at minute {t + 1} of the "
                        f"period (day {day + 1} of the year, {minute // 60:02d}:{minute % 60:02d}"
                        f"), at {x[zone]:.2f} °C"
                    )
        return "the comfort band cannot be held (HiGHS found the program infeasible)"
