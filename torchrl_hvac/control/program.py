"""The cooling linear program on an RC building's own model, shared by the bound and the MPC.

:class:`RCModel` takes from an :class:`~torchrl_hvac.envs.rc.RCBuildingEnv` what a planner
needs: the exact one-minute map of the network without airflow, the coils' capacity, the
comfort band, the electric watts per watt of heat removed and the per-minute inputs and
prices. :class:`CoolingProgram` writes K decision blocks of H minutes over that model as one
sparse linear program whose matrices do not depend on the start state, the weather or the
prices, so a receding-horizon controller builds it once and changes only its right-hand side
and cost:

* decision: ``q[k, i] >= 0``, the heat (kW) zone i's coil removes, held over block k;
* dynamics: the state at each block's end, ``x[k + 1] = Φᴴ x[k] + M q[k] + c[k]`` with ``c``
  the response to the weather and gains (exact, composed minute by minute);
* comfort: every zone's air temperature in the band at the end of every minute (or only at
  the end of each block, ``every_minute=False``), optionally softened by a slack paid per
  kelvin;
* capacity: ``q <= ṁ_max · c_p · (T_air − T_supply)`` at the start of every minute (or of
  each block), the most the coil removes at full airflow;
* cost: ``Σ price · q · (1 / COP + fan) / 60`` in $, the fan's power relaxed to its least
  value for that heat, ``fan_power / (c_p · (comfort_high − T_supply))`` per watt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K, RCBuildingEnv


class RCModel:
    """The planning model of an RC building env: its matrices, coil, band, inputs and prices.

    Args:
        env: the RC building whose model, weather, gains, tariff and comfort band are used.

    Raises:
        TypeError: for an env that is not an :class:`RCBuildingEnv`.
    """

    def __init__(self, env: RCBuildingEnv):
        if not isinstance(env, RCBuildingEnv):
            raise TypeError(
                f"the program needs the RC model's matrices: got a {type(env).__name__}, "
                "expected an RCBuildingEnv (make_building(..., backend='rc'))"
            )
        config, parameters, network = env.config, env.parameters, env.network
        self.n, self.s = env.n_zones, network.n_states
        k, b = network.heat_flow_matrices(torch.zeros(self.n, dtype=torch.float64))
        inverse_c = 1.0 / network.capacitances()
        s, p = self.s, network.n_inputs
        augmented = torch.zeros(s + p, s + p, dtype=torch.float64)
        augmented[:s, :s] = inverse_c[:, None] * k
        augmented[:s, s:] = inverse_c[:, None] * b
        exp = torch.linalg.matrix_exp(augmented * network.step_s)
        #: One minute without airflow, ``x' = Φ x + Γ w`` (inputs held over the minute)
        self.phi, self.gamma = exp[:s, :s].numpy(), exp[:s, s:].numpy()
        #: the state's response to one kW removed from each zone's air node over a minute
        self.sink = -1000.0 * self.gamma[:, 2 : 2 + self.n]
        airflow = np.array([z.max_airflow_kg_per_s for z in parameters.zones])
        #: kW the coil removes at full airflow per kelvin of air above the supply temperature
        self.capacity = airflow * AIR_HEAT_CAPACITY_J_PER_KG_K / 1000.0
        self.supply = config.supply_air_temperature_c
        self.low, self.high = config.comfort_low_c, config.comfort_high_c
        fan = parameters.fan_power_w_per_kg_per_s / (
            AIR_HEAT_CAPACITY_J_PER_KG_K * (self.high - self.supply)
        )
        #: electric W per W of heat removed (chiller plus the relaxed fan)
        self.per_watt = 1.0 / parameters.cooling_cop + fan
        self._inputs = env.inputs
        self._price = env._table[:, 2]

    def inputs(self, start: int, minutes: int) -> np.ndarray:
        """The network inputs of ``minutes`` minutes from minute-of-year ``start``, ``[T, p]``."""
        index = torch.arange(start, start + minutes) % self._inputs.shape[0]  # wraps at Dec 31
        return self._inputs[index].double().numpy()

    def prices(self, start: int, minutes: int) -> np.ndarray:
        """The price of each of those minutes, $/kWh."""
        index = torch.arange(start, start + minutes) % self._inputs.shape[0]
        return self._price[index].double().numpy()


class CoolingProgram:
    """K blocks of H held minutes of :class:`RCModel` as one sparse LP (module docstring).

    Variables, in order: ``q[k]`` (n per block, kW), ``x[k + 1]`` (s per block, °C) and, with
    a ``slack_usd_per_k``, ``σ[k]`` (n per block, K: how far block k's zones may leave the
    band, paid at that price).

    Args:
        model: the building's planning model.
        hold: H, minutes per block.
        blocks: K.

    Keyword Args:
        every_minute: check the band and the capacity every minute (``True``) or only at each
            block's end and start. Defaults to ``True``.
        slack_usd_per_k: soften the band at this price per kelvin and block; ``None`` keeps it
            hard. Defaults to ``None``.
        high_c: the band's top used by the program (a controller plans below the real top
            to leave room for its discrete airflow). Defaults to ``None``: the model's.
    """

    def __init__(
        self,
        model: RCModel,
        hold: int,
        blocks: int,
        *,
        every_minute: bool = True,
        slack_usd_per_k: float | None = None,
        high_c: float | None = None,
    ):
        from scipy import sparse

        n, s = model.n, model.s
        self.model, self.hold, self.blocks = model, hold, blocks
        self.high = model.high if high_c is None else float(high_c)
        self.slack = slack_usd_per_k
        self.P, self.M = [np.eye(s)], [np.zeros((s, n))]
        for _ in range(hold):
            self.P.append(model.phi @ self.P[-1])
            self.M.append(model.phi @ self.M[-1] + model.sink)
        nq, nx = blocks * n, blocks * s
        n_slack = blocks * n if slack_usd_per_k is not None else 0
        self.q_index = np.arange(nq).reshape(blocks, n)
        self.x_index = nq + np.arange(nx).reshape(blocks, s)  # x_index[k] is x[k + 1]
        self.slack_index = nq + nx + np.arange(n_slack).reshape(blocks, -1)
        self.shape = nq + nx + n_slack
        # Dynamics: x[k+1] − P[H] x[k] − M[H] q[k] = c[k, H] (+ P[H] x0 for k = 0).
        rows, cols, vals = self._rows(np.eye(s), -self.P[hold], -self.M[hold])
        self.a_eq = sparse.csr_matrix((vals, (rows, cols)), shape=(nx, self.shape))
        # The band at the checked minutes, the capacity at the minute before each.
        self.band_minutes = list(range(1, hold + 1)) if every_minute else [hold]
        start_minutes = [j - 1 for j in self.band_minutes]
        air = slice(0, n)
        p_band = np.concatenate([self.P[j][air] for j in self.band_minutes])
        m_band = np.concatenate([self.M[j][air] for j in self.band_minutes])
        p_start = np.concatenate([self.P[j][air] for j in start_minutes])
        m_start = np.concatenate([self.M[j][air] for j in start_minutes])
        self._capacity = np.tile(model.capacity, len(start_minutes))[:, None]
        per_zone = np.tile(np.eye(n), (len(self.band_minutes), 1))
        slack = -per_zone if slack_usd_per_k is not None else None
        self._ub_x = (p_band, -p_band, -self._capacity * p_start)
        parts = [
            self._rows(None, p_band, m_band, slack),  # T_air <= high (+ σ)
            self._rows(None, -p_band, -m_band, slack),  # T_air >= low (− σ)
            self._rows(None, -self._capacity * p_start, per_zone - self._capacity * m_start),
        ]
        self.a_ub = sparse.vstack(
            [
                sparse.csr_matrix((v, (r, c)), shape=(blocks * len(per_zone), self.shape))
                for r, c, v in parts
            ]
        ).tocsr()
        self.bounds = [(0.0, None)] * nq + [(None, None)] * nx + [(0.0, None)] * n_slack
        self._solvers: dict = {}  # solve(..., warm=key)'s solvers

    def _rows(self, coef_next, coef_x, coef_q, coef_slack=None):
        """COO entries of one row block per decision block: ``coef_next`` on x[k+1] (or
        none), ``coef_x`` on x[k] (block 0's x0 goes to the right-hand side), ``coef_q`` on
        q[k] and ``coef_slack`` on σ[k]."""
        k_blocks, (rows_per_block, s) = self.blocks, coef_x.shape
        row = np.arange(k_blocks * rows_per_block).reshape(k_blocks, rows_per_block)
        rows, cols, vals = [], [], []
        for coef, index in ((coef_next, self.x_index), (coef_q, self.q_index)):
            if coef is not None:
                r, c = np.nonzero(coef)
                rows.append(row[:, r].ravel())
                cols.append(index[:, c].ravel())
                vals.append(np.tile(coef[r, c], k_blocks))
        if coef_slack is not None:
            r, c = np.nonzero(coef_slack)
            rows.append(row[:, r].ravel())
            cols.append(self.slack_index[:, c].ravel())
            vals.append(np.tile(coef_slack[r, c], k_blocks))
        rows.append(row[1:, :, None].repeat(s, 2).ravel())
        cols.append(self.x_index[:-1][:, None, :].repeat(rows_per_block, 1).ravel())
        vals.append(np.tile(coef_x, (k_blocks - 1, 1, 1)).ravel())
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)

    def forced(self, w: np.ndarray) -> np.ndarray:
        """``c [K, H + 1, s]``: each block's state response to its inputs ``w [K·H, p]`` from
        a zero state without cooling, after each of its minutes."""
        k_blocks, hold, s = self.blocks, self.hold, self.model.s
        step = (w @ self.model.gamma.T).reshape(k_blocks, hold, s)
        c = np.zeros((k_blocks, hold + 1, s))
        for j in range(1, hold + 1):
            c[:, j] = c[:, j - 1] @ self.model.phi.T + step[:, j - 1]
        return c

    def solve(self, x0: np.ndarray, w: np.ndarray, price: np.ndarray, *, warm=None):
        """Solves from state ``x0 [s]`` with inputs ``w [K·H, p]`` and prices ``[K·H]``.

        Keyword Args:
            warm: ``None`` solves from scratch (scipy's ``linprog``, HiGHS); any other
                hashable names a solver kept by this program (:class:`WarmSolver`) that starts
                from the basis of its last solve: a receding-horizon controller passes the
                building's index, so each building's solve starts from its previous step's.
                Defaults to ``None``.

        Returns:
            ``(result, c)``: the :class:`LPResult`; ``c`` is :meth:`forced` ``(w)``.
        """
        cost, b_ub, b_eq, c = self._right_hand_side(x0, w, price)
        if warm is not None:
            if warm not in self._solvers:
                self._solvers[warm] = WarmSolver(self.a_ub, self.a_eq, self.bounds)
            return self._solvers[warm].solve(cost, b_ub, b_eq), c
        from scipy.optimize import linprog

        result = linprog(
            cost,
            A_ub=self.a_ub,
            b_ub=b_ub,
            A_eq=self.a_eq,
            b_eq=b_eq,
            bounds=self.bounds,
            method="highs-ipm" if self.blocks > 200 else "highs",
        )
        duals = result.eqlin.marginals if result.status == 0 else None
        return LPResult(result.status, result.x, result.fun, result.message, duals), c

    def _right_hand_side(self, x0, w, price):
        """``(cost, b_ub, b_eq, c)`` of the program from ``x0``, ``w`` and ``price``."""
        model, n = self.model, self.model.n
        c = self.forced(w)
        b_eq = c[:, self.hold].reshape(-1).copy()
        b_eq[: model.s] += self.P[self.hold] @ x0
        c_band = c[:, self.band_minutes, :n].reshape(self.blocks, -1)
        c_start = c[:, [j - 1 for j in self.band_minutes], :n].reshape(self.blocks, -1)
        rhs = [
            self.high - c_band,
            c_band - model.low,
            self._capacity[:, 0] * (c_start - model.supply),
        ]
        for b, coef_x in zip(rhs, self._ub_x, strict=True):
            b[0] -= coef_x @ x0
        b_ub = np.concatenate([b.reshape(-1) for b in rhs])
        block_price = price.reshape(self.blocks, self.hold).sum(1)  # a held q pays each minute
        cost = np.zeros(self.shape)
        cost[self.q_index] = (block_price * model.per_watt / 60.0)[:, None]
        if self.slack is not None:
            cost[self.slack_index] = self.slack
        return cost, b_ub, b_eq, c

    def plan(self, solution: np.ndarray, x0: np.ndarray, c: np.ndarray):
        """``(q [K·H, n] kW, air temperatures at the end of each minute [K·H, n])``."""
        n, s = self.model.n, self.model.s
        nq = self.blocks * n
        q = solution[:nq].reshape(self.blocks, n)
        x_end = solution[nq : nq + self.blocks * s].reshape(self.blocks, s)
        x_start = np.concatenate([x0[None], x_end[:-1]])
        minutes = [
            x_start @ self.P[j][:n].T + q @ self.M[j][:n].T + c[:, j, :n]
            for j in range(1, self.hold + 1)
        ]
        return np.repeat(q, self.hold, 0), np.stack(minutes, 1).reshape(-1, n)


@dataclass(frozen=True)
class LPResult:
    """A solve's outcome, with scipy's ``linprog`` status codes.

    Args:
        status: ``0`` optimal, ``2`` infeasible, ``3`` unbounded, ``4`` any other failure.
        x: the solution (``None`` unless optimal).
        fun: the optimal cost, $ (``None`` unless optimal).
        message: the solver's word on it.
        duals: the optimal cost's derivative with respect to each equality row's right-hand
            side (the dynamics rows' shadow prices, $/K; :mod:`~torchrl_hvac.control.values`),
            from a solve from scratch; ``None`` otherwise.
    """

    status: int
    x: np.ndarray | None
    fun: float | None
    message: str
    duals: np.ndarray | None = None


class WarmSolver:
    """One HiGHS instance (``highspy``) holding a program's matrices: each solve changes only
    the costs and the row bounds and starts the dual simplex from the last solve's basis.
    A receding horizon's programs differ little from one control step to the next, so this
    takes a few pivots where a solve from scratch takes hundreds: 13–16 times faster on both
    presets (four zones about 5 ms against 80 ms a solve, ``benchmarks/mpc_speed.py``).

    Args:
        a_ub, a_eq: the inequality (``A_ub x <= b_ub``) and equality rows, sparse.
        bounds: ``(low, high)`` per variable, ``None`` for none.
    """

    def __init__(self, a_ub, a_eq, bounds):
        import highspy
        from scipy import sparse

        self._highspy, inf = highspy, highspy.kHighsInf
        matrix = sparse.vstack([a_ub, a_eq]).tocsc()
        self._n_ub, self._rows = a_ub.shape[0], np.arange(matrix.shape[0], dtype=np.int32)
        self._columns = np.arange(matrix.shape[1], dtype=np.int32)
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = matrix.shape[1], matrix.shape[0]
        lp.col_lower_ = np.array([-inf if low is None else low for low, _ in bounds])
        lp.col_upper_ = np.array([inf if high is None else high for _, high in bounds])
        lp.col_cost_ = np.zeros(matrix.shape[1])
        lp.row_lower_ = np.full(matrix.shape[0], -inf)
        lp.row_upper_ = np.full(matrix.shape[0], inf)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = matrix.indptr
        lp.a_matrix_.index_ = matrix.indices
        lp.a_matrix_.value_ = matrix.data
        self._highs = highspy.Highs()
        self._highs.setOptionValue("output_flag", False)
        self._highs.passModel(lp)

    def solve(self, cost: np.ndarray, b_ub: np.ndarray, b_eq: np.ndarray) -> LPResult:
        """Solves with these costs and right-hand sides."""
        highs, status = self._highs, self._highspy.HighsModelStatus
        lower = np.concatenate([np.full(self._n_ub, -self._highspy.kHighsInf), b_eq])
        highs.changeColsCost(len(self._columns), self._columns, cost)
        highs.changeRowsBounds(len(self._rows), self._rows, lower, np.concatenate([b_ub, b_eq]))
        highs.run()
        outcome = highs.getModelStatus()
        message = highs.modelStatusToString(outcome)
        if outcome != status.kOptimal:
            code = {status.kInfeasible: 2, status.kUnbounded: 3}.get(outcome, 4)
            return LPResult(code, None, None, message)
        x = np.array(highs.getSolution().col_value)
        return LPResult(0, x, float(highs.getInfo().objective_function_value), message)
