"""Model-based policies on the RC model: receding-horizon MPC and a plan tracker.

Both are TensorDictModules for the :func:`~torchrl_hvac.transforms.make_env` stack: they read
a zone temperature (the estimate by default, so the same MPC runs behind the raw sensor, the
Hampel filter or the fault-tolerant predictor and selector) and ``"step_count"``, and write
the joint ``"action"``. Neither sees the simulator's state:

* **observer**: the policy keeps its own estimate of every thermal node of every building.
  At the first step of an episode all of a zone's nodes start at the zone's reading (the env
  starts each zone's nodes at one temperature); after each step the model predicts the new
  state from the applied airflow and the measured weather and scheduled gains of the minutes
  just simulated, and the air nodes are replaced by the readings (a NaN reading, a dropout,
  keeps the prediction). A wrong reading so misleads the observer, which is what a fault
  does to a model-based controller. How far the last prediction missed the reading (a wrong
  forecast, a wrong model) is added to the next step's prediction (offset-free control).
* **action**: of the mⁿ joint airflow settings, the one whose predicted air temperatures at
  the end of the step come closest (least squares over zones) to the target: for
  :class:`MPCController` the end of the first step of its plan, for :class:`PlanTracker` the
  precomputed plan's temperatures.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from torchrl_hvac import keys
from torchrl_hvac.configs import MPCConfig
from torchrl_hvac.control.program import CoolingProgram, RCModel
from torchrl_hvac.envs.period import MINUTES_PER_DAY
from torchrl_hvac.envs.rc import RCBuildingEnv

#: How many steps the episode has taken (written by TorchRL's ``StepCounter``).
STEP_COUNT = "step_count"


class _ModelPolicy(TensorDictModuleBase):
    """The observer and the action choice of the module docstring; subclasses give targets."""

    def __init__(self, model: RCBuildingEnv, step_minutes: int | None, in_key):
        super().__init__()
        self.rc = RCModel(model)
        first, last = model.period.start_days()
        if first != last:
            raise ValueError(
                f"{type(self).__name__} keeps its clock from the step count, so it needs a period "
                f"that starts on a fixed day; the model's period starts on any of days "
                f"{first}..{last}"
            )
        self.start_minute = first * MINUTES_PER_DAY
        self.step = int(step_minutes or model.config.control_step_minutes)
        self.n, self.s = model.n_zones, model.network.n_states
        # Per joint action: [air after each minute (T·n); mass after the last (n); cooling]
        # from [x (s); w of each minute (T·p)].
        block = model.network.block_transition(self.step).double().numpy()
        n, t = self.n, self.step
        self._end = np.concatenate(
            [block[:, (t - 1) * n : t * n], block[:, t * n : (t + 1) * n]], 1
        )
        self.in_keys = [in_key, STEP_COUNT]
        self.out_keys = [keys.ACTION]
        self._x: np.ndarray | None = None  # [N, s] the observer's state before this step
        #: the inputs the policy plans with, when not the true ones (a persistence forecast)
        self._forecast_table: np.ndarray | None = None
        self.guard_c = 0.0  # how far inside the band the chosen step must predict to end

    def _targets(self, x: np.ndarray, minute: np.ndarray, index: np.ndarray) -> np.ndarray:
        """``[N, n]``: the air temperatures each building should end this step at."""
        raise NotImplementedError

    def _forecast(self, start: int, minutes: int) -> np.ndarray:
        """The inputs the policy expects for these minutes (the true ones by default)."""
        if self._forecast_table is None:
            return self.rc.inputs(start, minutes)
        return np.take(self._forecast_table, np.arange(start, start + minutes), 0, mode="wrap")

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        reading = keys.require(tensordict, self.in_keys[0], type(self).__name__)
        count = keys.require(tensordict, STEP_COUNT, type(self).__name__)
        batch = reading.shape[:-1]
        reading = reading.reshape(-1, self.n).double().numpy()
        steps = count.reshape(-1).numpy().astype(np.int64)
        buildings = reading.shape[0]
        if self._x is None or self._x.shape[0] != buildings:
            self._x = np.zeros((buildings, self.s))
            steps = np.zeros_like(steps)  # a new batch: every building starts over
        fresh = steps == 0
        seen = np.isfinite(reading)
        x = self._x
        # How far the last step's prediction missed (weather forecast or model error), kept
        # as an offset on the next prediction: the usual offset-free correction.
        miss = np.where(seen, reading - x[:, : self.n], 0.0)
        miss[fresh] = 0.0
        # A fresh episode: every node at its zone's reading (a dropout: the band's middle).
        start = np.where(seen, reading, 0.5 * (self.rc.low + self.rc.high))
        x[fresh] = np.concatenate([start, start], 1)[fresh]
        x[:, : self.n] = np.where(seen, reading, x[:, : self.n])
        minute = self.start_minute + steps * self.step
        target = self._targets(x, minute, np.arange(buildings))
        inputs = np.stack([self._forecast(int(m), self.step).reshape(-1) for m in minute])
        z = np.concatenate([x, inputs], 1)  # [N, s + T·p]
        ends = np.einsum("crk,nk->ncr", self._end, z)  # [N, combos, air n + mass n]
        air = ends[:, :, : self.n] + miss[:, None]
        # Leaving the band outweighs any distance to the target (0.01 K inside its edges, so
        # the env's float32 arithmetic cannot tip an edge case out).
        high, low = self.rc.high - 0.01 - self.guard_c, self.rc.low + 0.01 + self.guard_c
        outside = (air - high).clip(0) + (low - air).clip(0)
        score = ((air - target[:, None]) ** 2 + 1e6 * outside).sum(-1)
        action = score.argmin(1)
        # The observer's prediction for the next call uses the weather that really came.
        actual = inputs
        if self._forecast_table is not None:
            actual = np.stack([self.rc.inputs(int(m), self.step).reshape(-1) for m in minute])
        chosen = self._end[action]  # [N, 2n, s + T·p]
        self._x = np.einsum("nrk,nk->nr", chosen, np.concatenate([x, actual], 1))
        tensordict.set(keys.ACTION, torch.from_numpy(action).reshape(batch))
        return tensordict


class MPCController(_ModelPolicy):
    """Receding-horizon MPC: every step, the cooling program over the next hours from the
    observer's state (:class:`~torchrl_hvac.configs.MPCConfig`).

    The program is :class:`~torchrl_hvac.control.program.CoolingProgram` with one block per
    control step, the band checked at each step's end and softened (``slack_usd_per_k``), and
    its top lowered by ``margin_c``; with ``forecast="persistence"`` it sees yesterday's
    weather at the same minutes (``RCNetwork.input_table(weather_delay=1440)``). With
    ``act_minutes`` (an env stepping that often, ``make_env(..., step_minutes=1)``) it still
    plans once per control step, at the step's first minute, and each time it acts plays the
    level that ends those minutes closest to the plan's temperature then (the plan's heat is
    continuous and held over the step; a finer action follows it, as a local loop follows a
    supervisory setpoint).

    Args:
        model: an RC building with the period, weather, tariff and band of the env it controls
            (for an EnergyPlus or FMU building: the RC preset of the same name, an
            approximation).

    Keyword Args:
        config: horizon, forecast, margin, slack. Defaults to :class:`MPCConfig` ``()``.
        step_minutes: the controlled env's step. Defaults to ``None``: the control step.
        in_key: the temperature it reads. Defaults to ``("estimate","zone_temperature")``.

    Examples:
        >>> from torchrl_hvac.control import MPCController
        >>> from torchrl_hvac.envs import Period, make_building
        >>> from torchrl_hvac.transforms import make_env
        >>> day = Period("08-01", 1)
        >>> mpc = MPCController(make_building("single_zone", period=day))
        >>> td = make_env("single_zone", period=day, seed=0).rollout(4, mpc)
        >>> td["action"].shape
        torch.Size([4])
    """

    def __init__(
        self,
        model: RCBuildingEnv,
        *,
        config: MPCConfig | None = None,
        step_minutes: int | None = None,
        in_key=keys.ESTIMATE_TEMPERATURE,
    ):
        super().__init__(model, step_minutes, in_key)
        self.config = config if config is not None else MPCConfig()
        self.guard_c = self.config.guard_c
        # It plans in control steps; with act_minutes it acts more often inside them.
        hold = self.step
        if self.config.act_minutes is not None:
            hold = int(model.config.control_step_minutes)
            if self.step != self.config.act_minutes or hold % self.step:
                raise ValueError(
                    f"the MPC acts every act_minutes={self.config.act_minutes} minutes inside "
                    f"its {hold}-minute control step: it needs an env of that step (got "
                    f"step_minutes={self.step}) and a divisor of {hold}"
                )
        blocks = max(1, math.ceil(self.config.horizon_hours * 60 / hold))
        self._plans: list = []  # per building, (the minute it was made, its minutes' targets)
        self.program = CoolingProgram(
            self.rc,
            hold,
            blocks,
            every_minute=False,
            slack_usd_per_k=self.config.slack_usd_per_k,
            high_c=self.rc.high - self.config.margin_c,
        )
        if self.config.forecast == "persistence":
            table = model.network.input_table(
                model.weather, model.period, self.rc.supply, weather_delay=MINUTES_PER_DAY
            )
            self._forecast_table = table.double().numpy()
        #: solves that did not finish (the policy then holds the reading as its target)
        self.failed_solves = 0

    def _solve(self, x0, minute: int, building: int):
        """The program from ``x0`` at ``minute`` (warm-started from ``building``'s last)."""
        program = self.program
        minutes = program.blocks * program.hold
        w = self._forecast(minute, minutes)
        result, c = program.solve(x0, w, self.rc.prices(minute, minutes), warm=building)
        if result.status != 0:
            self.failed_solves += 1
        return result, c

    def _targets(self, x, minute, index):
        program, n = self.program, self.n
        target = np.empty((x.shape[0], n))
        if program.hold == self.step:  # acts once per planned step: the step's end
            for i in index:
                result, _ = self._solve(x[i], int(minute[i]), i)
                ok = result.status == 0
                target[i] = (
                    result.x[program.x_index[0][:n]] if ok else np.minimum(x[i, :n], program.high)
                )
            return target
        # Acts inside the step: plans at the step's first minute, then follows that plan's
        # minutes (the program's continuous heat, held over the step) until the next step.
        if len(self._plans) != x.shape[0]:
            self._plans = [None] * x.shape[0]
        for i in index:
            now = int(minute[i])
            if (now - self.start_minute) % program.hold == 0 or self._plans[i] is None:
                result, c = self._solve(x[i], now, i)
                plan = None
                if result.status == 0:
                    plan = program.plan(result.x, x[i], c)[1][: program.hold]
                self._plans[i] = (now, plan)
            made, plan = self._plans[i]
            if plan is None:
                target[i] = np.minimum(x[i, :n], program.high)
            else:
                target[i] = plan[min(now - made + self.step - 1, program.hold - 1)]
        return target


def mpc_for(env, preset: str, period, config: MPCConfig | None = None, **building):
    """The :class:`MPCController` of ``env`` (a :func:`~torchrl_hvac.transforms.make_env`
    stack on ``preset`` over ``period``, any backend): its model is the RC preset of the same
    name with the env's period and weather and ``building``'s settings (``airflow_levels``),
    and it acts every env step."""
    from torchrl_hvac.envs import make_building

    model = make_building(preset, "rc", period=period, weather=env.base_env.weather, **building)
    return MPCController(model, config=config, step_minutes=env.base_env.step_minutes)


class PlanTracker(_ModelPolicy):
    """Plays a precomputed plan: each step, the action that ends closest to the plan's
    temperatures (how the perfect-foresight bound is checked against the simulator).

    Args:
        model: the RC building the plan was solved on (its period fixes the clock).
        plans: planned zone air temperatures at the end of every minute of the period, one
            plan per building, ``[N, minutes, n]`` (a :class:`~torchrl_hvac.control.Bound`'s
            ``temperature_c`` per building).

    Keyword Args:
        step_minutes: the controlled env's step: ``1`` tracks the plan every minute, the
            control step holds each action as long. Defaults to ``None``: the control step.
        in_key: the temperature it reads. Defaults to ``("truth","zone_temperature")``: the
            bound is checked without faults.
    """

    def __init__(
        self,
        model: RCBuildingEnv,
        plans: np.ndarray,
        *,
        step_minutes: int | None = None,
        in_key=keys.TRUE_TEMPERATURE,
    ):
        super().__init__(model, step_minutes, in_key)
        self.plans = np.asarray(plans, dtype=np.float64)
        if self.plans.ndim != 3 or self.plans.shape[2] != self.n:
            raise ValueError(
                f"plans must be [buildings, minutes, {self.n}] temperatures, got shape "
                f"{list(self.plans.shape)}"
            )

    def _targets(self, x, minute, index):
        if len(index) != self.plans.shape[0]:
            raise ValueError(
                f"PlanTracker has {self.plans.shape[0]} plans for a batch of {len(index)} buildings"
            )
        last = self.plans.shape[1] - 1
        end = np.minimum(minute - self.start_minute + self.step - 1, last)
        return self.plans[index, end]
