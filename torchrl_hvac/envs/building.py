"""The building environment contract that every backend (RC, EnergyPlus, FMU) shares.

One env step is one control step: :class:`BuildingEnv` advances ``step_minutes`` (T) simulated
minutes under the action held for all of them and hands the minutes over as a block, the
per-minute series under ``"minutes"`` (``[*B, T, ...]``) and the step's last minute at the top
level. It owns everything that is not physics: the clock and the episode period, the weather
and tariff lookups, the forecasts, the reward, the per-minute KPIs, the specs, seeding and
partial resets. A backend implements:

* ``_physics_reset(index, temperature_c)``: restart the buildings at flat batch positions
  ``index`` with all thermal nodes at ``temperature_c`` (``[len(index), n]``);
* ``_physics_block(levels, airflow_kg_per_s, minute)``: advance every building by T minutes
  under the given per-zone airflow, starting at minute-of-year ``minute``; return the zone air
  temperatures at the end of each minute ``[N, T, n]`` and the mean electric power over each
  minute ``[N, T, 1]`` in kW. A backend that can only do one minute implements
  ``_physics_step(levels, airflow_kg_per_s, minute)`` (``[N, n]``, ``[N, 1]``) instead and
  gets the block from the generic loop of the base class;
* ``_physics_temperature()``: the current zone air temperatures ``[N, n]``.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_hvac import keys
from torchrl_hvac.envs.period import MINUTES_PER_DAY, Period
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather, load_weather


def deadband_on(temperature, was_on, on_above, off_below) -> torch.Tensor:
    """A cooling deadband: on above ``on_above``, off below ``off_below``, otherwise as before
    (``was_on``). A NaN reading (sensor dropout) compares False both ways: the zone keeps its
    state. The rules' thermostats and the setpoint loop share it."""
    return (temperature > on_above) | (was_on & ~(temperature < off_below))


def setpoint_thresholds(
    setpoints_c: torch.Tensor, choice: torch.Tensor, deadband_c: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The loop thresholds ``(on_above, off_below)`` of setpoint indices ``choice`` into the
    float32 ``setpoints_c``: each setpoint ± ``deadband_c``, rounded as the loop compares
    them (the building's loop and :class:`~torchrl_hvac.modules.SetpointTracker` share it)."""
    setpoint = setpoints_c[choice]
    return setpoint + deadband_c, setpoint - deadband_c


@dataclass(frozen=True)
class BuildingConfig:
    """Settings shared by every building backend; the defaults are the paper's.

    Keyword Args:
        comfort_low_c: lower comfort bound T_l in °C. Defaults to ``19.0``.
        comfort_high_c: upper comfort bound T_u in °C. Defaults to ``24.0``.
        cost_weight: α, the weight of the cost term R_c (in $) in the reward.
            Defaults to ``1e-3``.
        violation_weight: β, the weight of the violation term R_v (in K per minute) in the
            reward. Defaults to ``6.25e-4``.
        airflow_levels: m, the number of discrete airflow levels per zone, evenly spaced from
            0 to the zone's maximum airflow. Defaults to ``2`` (off / on).
        supply_air_temperature_c: temperature of the air the fan coils supply. Defaults to
            ``10.0``.
        forecast_steps: h, the number of future control steps in the forecasts.
            Defaults to ``3``.
        control_step_minutes: Δt_c, the spacing of forecast points and the controller's step
            in minutes. Defaults to ``15``.
        initial_temperature_range_c: every thermal node starts uniformly in this range at
            reset. Defaults to ``(21.0, 25.0)``.
        setpoints_c: the zone setpoints a supervisory action picks from, °C. When given, the
            action of a zone is the index of its setpoint for the step, and every minute a local
            deadband loop (the zone's thermostat) runs its airflow: full above ``setpoint +
            setpoint_deadband_c``, off below ``setpoint − setpoint_deadband_c``, otherwise as
            the minute before, on the zone's own reading after the minute before. Defaults to
            ``()``: the action is the airflow level, held over the step.
        setpoint_deadband_c: half the width of the local loop's deadband, K. Defaults to
            ``0.4`` (the band-edge thermostat's 23.0–23.8 °C around 23.4 °C).
    """

    comfort_low_c: float = 19.0
    comfort_high_c: float = 24.0
    cost_weight: float = 1e-3
    violation_weight: float = 6.25e-4
    airflow_levels: int = 2
    supply_air_temperature_c: float = 10.0
    forecast_steps: int = 3
    control_step_minutes: int = 15
    initial_temperature_range_c: tuple[float, float] = (21.0, 25.0)
    setpoints_c: tuple[float, ...] = ()
    setpoint_deadband_c: float = 0.4

    def __post_init__(self):
        if not self.comfort_low_c < self.comfort_high_c:
            raise ValueError(
                f"comfort band needs comfort_low_c < comfort_high_c, got "
                f"[{self.comfort_low_c}, {self.comfort_high_c}]"
            )
        if not isinstance(self.airflow_levels, int) or self.airflow_levels < 2:
            raise ValueError(f"airflow_levels must be an integer >= 2, got {self.airflow_levels!r}")
        if self.forecast_steps < 0 or self.control_step_minutes < 1:
            raise ValueError(
                f"forecast_steps must be >= 0 and control_step_minutes >= 1, got "
                f"{self.forecast_steps} and {self.control_step_minutes}"
            )
        low, high = self.initial_temperature_range_c
        if low > high:
            raise ValueError(f"initial_temperature_range_c must be (low, high), got {(low, high)}")
        try:
            setpoints = tuple(float(c) for c in self.setpoints_c)
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"setpoints_c must be a sequence of temperatures in °C, got {self.setpoints_c!r}"
            ) from err
        object.__setattr__(self, "setpoints_c", setpoints)
        if len(setpoints) == 1 or len(set(setpoints)) != len(setpoints):
            raise ValueError(
                f"setpoints_c must hold at least 2 distinct setpoints (or none), got {setpoints}"
            )
        if not self.setpoint_deadband_c >= 0:
            raise ValueError(
                f"setpoint_deadband_c must be >= 0 K, got {self.setpoint_deadband_c!r}"
            )

    @property
    def action_levels(self) -> int:
        """How many choices one zone's action has (its setpoints, or else its airflow levels)."""
        return len(self.setpoints_c) or self.airflow_levels


class BuildingEnv(EnvBase):
    """A batch of buildings stepped one control step (``T = step_minutes`` minutes) at a time.

    Env card (``n`` zones, ``h`` forecast steps, batch shape ``*B``, ``T`` minutes per step):

    ======================================  ===========  ==========  ======================
    observation key                         shape        unit        range
    ======================================  ===========  ==========  ======================
    ``("sensor","zone_temperature")``       ``[*B, n]``  °C          what thermostats read
    ``("sensor","fault")``                  ``[*B, n]``  bool        all False (no faults)
    ``("truth","zone_temperature")``        ``[*B, n]``  °C          true zone air
    ``("weather","outdoor_temperature")``   ``[*B, 1]``  °C
    ``("weather","solar_irradiance")``      ``[*B, 1]``  W/m²        global horizontal, >= 0
    ``("forecast","outdoor_temperature")``  ``[*B, h]``  °C          next h control steps
    ``("forecast","solar_irradiance")``     ``[*B, h]``  W/m²
    ``("time","hour_of_day")``              ``[*B, 1]``  h           [0, 24)
    ``("time","day_of_week")``              ``[*B, 1]``  day         0 (Monday) ... 6
    ``("hvac","airflow")``                  ``[*B, n]``  kg/s        last minute's airflow
    ``("hvac","power")``                    ``[*B, 1]``  kW          last minute's mean power
    ``("tariff","price")``                  ``[*B, 1]``  $/kWh       price of the next minute
    ``("kpi", ...)``                        see keys     see keys    cumulative since reset
    ``("minutes", <key>)``                  ``[*B, T,    as <key>    the step's minutes, for
                                            ...]``                   the keys below
    ======================================  ===========  ==========  ======================

    Every top-level key describes the step's last minute. ``"minutes"`` carries, for each of
    ``("sensor","zone_temperature")``, ``("sensor","fault")``, ``("truth","zone_temperature")``,
    ``("weather","outdoor_temperature")``, ``("weather","solar_irradiance")``,
    ``("time","hour_of_day")``, ``("hvac","airflow")`` and ``("hvac","power")``
    (:data:`~torchrl_hvac.keys.MINUTE_SERIES_KEYS`), the value after each minute of the step,
    oldest first, so row ``T − 1`` equals the top-level key. After a reset, when no minute has
    been simulated yet, its T rows all repeat the reset observation.

    * **Action**: ``"action"``, ``[*B, n]`` integers in ``[0, m)``: the airflow level of each
      zone, level ``j`` meaning ``j / (m - 1)`` of the zone's maximum airflow. With
      ``config.setpoints_c`` (k setpoints), integers in ``[0, k)``: each zone's setpoint for
      the step, which a per-minute deadband loop tracks with the top airflow level or none
      (:class:`BuildingConfig`); ``("hvac","airflow")`` then changes minute by minute.
    * **Reward** of a step: the sum over its T minutes of ``α·R_c + β·R_v``, with
      ``R_c = −(cost of the minute in $)`` and ``R_v = −Σᵢ (max(T_l − Tᵢ, 0) + max(Tᵢ − T_u,
      0))`` on the true temperatures at the end of the minute, so the reward is always
      ``<= 0``: the step's cost and degree-minutes.
    * **KPIs**: ``violation_minutes`` and ``violation_degree_minutes`` per zone,
      ``energy_kwh``, ``cost`` ($) and ``minutes`` since reset, in float64, accumulated minute
      by minute.
    * **Start state**: midnight of the period's start day (drawn per batch element when the
      period has no fixed start), every thermal node uniform in
      ``initial_temperature_range_c``.
    * **Episode end**: ``done`` and ``truncated`` after ``period.days`` days, on a step
      boundary; ``terminated`` is never set (the building goes on, the episode is a time
      limit).

    Args:
        n_zones: number of thermal zones.
        max_airflow_kg_per_s: maximum supply airflow per zone, ``[n]``.

    Keyword Args:
        weather: a weather name, EPW path or :class:`~torchrl_hvac.envs.weather.Weather`.
            Defaults to Fresno, CA TMY3.
        tariff: the electricity price. Defaults to :class:`TimeOfUseTariff` ``()``.
        period: ``"train"``, ``"august"`` or a :class:`~torchrl_hvac.envs.Period`.
            Defaults to ``"train"``.
        config: shared settings. Defaults to :class:`BuildingConfig` ``()``.
        batch_size: the batch of buildings. Defaults to ``()``.
        seed: seed of the env's own generator. Defaults to ``None`` (non-deterministic).
        step_minutes: T, the simulated minutes of one step; it must divide
            ``config.control_step_minutes`` and so the period. ``1`` gives the per-minute env
            (the ON-OFF thermostat, data collection). Defaults to ``None``:
            ``config.control_step_minutes``.
    """

    def __init__(
        self,
        n_zones: int,
        max_airflow_kg_per_s: torch.Tensor,
        *,
        weather: str | Weather | None = None,
        tariff: TimeOfUseTariff | None = None,
        period: str | Period = "train",
        config: BuildingConfig | None = None,
        batch_size: tuple[int, ...] | torch.Size = (),
        seed: int | None = None,
        step_minutes: int | None = None,
    ):
        batch_size = _check_batch_size(batch_size)
        super().__init__(batch_size=batch_size, device="cpu")
        self.n_zones = int(n_zones)
        self.config = config if config is not None else BuildingConfig()
        self.weather = load_weather(weather)
        self.tariff = tariff if tariff is not None else TimeOfUseTariff()
        self.period = Period.parse(period)
        self.step_minutes = _check_step_minutes(
            self.config.control_step_minutes if step_minutes is None else step_minutes,
            self.config.control_step_minutes,
            self.period,
        )
        self._n = max(math.prod(self.batch_size), 1)
        max_airflow = torch.as_tensor(max_airflow_kg_per_s, dtype=torch.float32).reshape(-1)
        if max_airflow.shape != (self.n_zones,) or (max_airflow <= 0).any():
            raise ValueError(
                f"max_airflow_kg_per_s must be {self.n_zones} positive values, got "
                f"{max_airflow.tolist()}"
            )
        fractions = torch.linspace(0.0, 1.0, self.config.airflow_levels)
        self.airflow_levels_kg_per_s = max_airflow[:, None] * fractions[None, :]
        if self.config.setpoints_c and type(self)._physics_step is BuildingEnv._physics_step:
            raise ValueError(
                f"setpoints_c runs a local loop every minute, and {type(self).__name__} "
                "advances whole steps only: implement _physics_step, or leave setpoints_c empty"
            )
        self._setpoints = torch.tensor(self.config.setpoints_c, dtype=torch.float32)
        self._build_tables()
        self._rng = torch.Generator()
        self._make_spec()
        self._init_state()
        self.set_seed(seed)

    def _build_tables(self) -> None:
        """Per-minute lookup table of (outdoor temperature, GHI, price, hour, day of week)."""
        hour, day_of_week = self.period.calendar()
        price = self.tariff.price(hour, day_of_week)
        table = [
            self.weather.minutely_outdoor_temperature(),
            self.weather.minutely_ghi(),
            price,
            hour,
            day_of_week,
        ]
        step, t = self.config.control_step_minutes, self.step_minutes
        # A step from minute m reads rows m .. m + T (the minutes it simulates and the one it
        # ends on) and the forecast points m + T + step·j, j = 1 .. h.
        forecast = t + step * torch.arange(1, self.config.forecast_steps + 1)
        self._offsets = torch.cat([torch.arange(t + 1), forecast])
        self._reset_offsets = torch.cat([torch.zeros(1, dtype=torch.int64), forecast - t])
        # Pad with the year's start so forecasts near December 31 wrap without a modulo.
        table = np.stack(table, axis=-1)
        pad = int(self._offsets[-1]) + 1
        self._table = torch.from_numpy(np.concatenate([table, table[:pad]])).float()

    def _make_spec(self) -> None:
        shape = self.batch_size
        n, h = self.n_zones, self.config.forecast_steps
        f64 = torch.float64

        def scalar(**kwargs):
            return Unbounded(shape=(*shape, 1), **kwargs)

        def per_minute(prefix: tuple[int, ...]) -> dict:
            top = self.airflow_levels_kg_per_s[:, -1]
            return {
                keys.SENSOR_TEMPERATURE: Unbounded(shape=(*prefix, n)),
                keys.SENSOR_FAULT: Binary(n=n, shape=(*prefix, n), dtype=torch.bool),
                keys.TRUE_TEMPERATURE: Unbounded(shape=(*prefix, n)),
                keys.OUTDOOR_TEMPERATURE: Unbounded(shape=(*prefix, 1)),
                keys.SOLAR_IRRADIANCE: Unbounded(shape=(*prefix, 1)),
                keys.HOUR_OF_DAY: Bounded(low=0.0, high=24.0, shape=(*prefix, 1)),
                keys.AIRFLOW: Bounded(
                    low=0.0, high=top.expand(*prefix, n).clone(), shape=(*prefix, n)
                ),
                keys.POWER: Unbounded(shape=(*prefix, 1)),
            }

        series = (*shape, self.step_minutes)
        self.observation_spec = Composite(
            {
                **per_minute(tuple(shape)),
                keys.MINUTES: Composite(per_minute(series), shape=series),
                keys.FORECAST_OUTDOOR_TEMPERATURE: Unbounded(shape=(*shape, h)),
                keys.FORECAST_SOLAR_IRRADIANCE: Unbounded(shape=(*shape, h)),
                keys.DAY_OF_WEEK: Bounded(low=0.0, high=6.0, shape=(*shape, 1)),
                keys.PRICE: scalar(),
                keys.KPI_VIOLATION_MINUTES: Unbounded(shape=(*shape, n), dtype=f64),
                keys.KPI_VIOLATION_DEGREE_MINUTES: Unbounded(shape=(*shape, n), dtype=f64),
                keys.KPI_ENERGY: scalar(dtype=f64),
                keys.KPI_COST: scalar(dtype=f64),
                keys.KPI_MINUTES: scalar(dtype=f64),
            },
            shape=shape,
        )
        self.action_spec = Categorical(
            n=self.config.action_levels, shape=(*shape, n), dtype=torch.int64
        )
        self.reward_spec = Unbounded(shape=(*shape, 1))
        self.done_spec = Composite(
            {
                key: Categorical(n=2, shape=(*shape, 1), dtype=torch.bool)
                for key in (keys.DONE, keys.TERMINATED, keys.TRUNCATED)
            },
            shape=shape,
        )

    def _init_state(self) -> None:
        n, zones = self._n, self.n_zones
        self._minute = torch.zeros(n, dtype=torch.int64)
        self._elapsed = torch.zeros(n, dtype=torch.int64)
        self._airflow = torch.zeros(n, zones)
        self._power = torch.zeros(n, 1)
        self._kpi_violation_minutes = torch.zeros(n, zones, dtype=torch.float64)
        self._kpi_violation_degree_minutes = torch.zeros(n, zones, dtype=torch.float64)
        self._kpi_energy = torch.zeros(n, 1, dtype=torch.float64)
        self._kpi_cost = torch.zeros(n, 1, dtype=torch.float64)
        self._kpi_minutes = torch.zeros(n, 1, dtype=torch.float64)
        self._fault = torch.zeros(n, zones, dtype=torch.bool)
        self._not_done = torch.zeros(n, 1, dtype=torch.bool)
        self._low = self.config.comfort_low_c
        self._high = self.config.comfort_high_c

    # -- backend hooks -----------------------------------------------------------------------

    @abc.abstractmethod
    def _physics_reset(self, index: torch.Tensor, temperature_c: torch.Tensor) -> None:
        """Restarts the buildings at flat positions ``index`` with every thermal node at
        ``temperature_c`` ``[len(index), n]``."""

    def _physics_block(
        self, levels: torch.Tensor, airflow_kg_per_s: torch.Tensor, minute: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """T minutes under held airflow: ``(temperature [N, T, n], power [N, T, 1])``.

        The generic form, for backends that can only do one minute: T calls of
        :meth:`_physics_step`. Backends that can advance a block natively override it.
        """
        temperatures, powers = [], []
        for offset in range(self.step_minutes):
            temperature, power = self._physics_step(levels, airflow_kg_per_s, minute + offset)
            temperatures.append(temperature)
            powers.append(power)
        return torch.stack(temperatures, 1), torch.stack(powers, 1)

    def _physics_step(
        self, levels: torch.Tensor, airflow_kg_per_s: torch.Tensor, minute: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        raise NotImplementedError(
            f"{type(self).__name__} must implement _physics_block or _physics_step"
        )

    @abc.abstractmethod
    def _physics_temperature(self) -> torch.Tensor:
        """The zone temperatures now, ``[N, n]`` °C."""

    def _release(self) -> None:
        """Frees what the backend holds outside Python (processes, libraries, files); a no-op
        by default. :meth:`close` and garbage collection call it; it must be idempotent and
        work on a half-constructed env."""

    # -- lifetime ----------------------------------------------------------------------------

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Frees the backend's resources (``_release``), then closes the env."""
        self._release()
        super().close(raise_if_closed=raise_if_closed)

    def __del__(self):
        try:
            self._release()
        except Exception:  # noqa: BLE001 — never raise from a finaliser
            pass
        super().__del__()

    # -- EnvBase -----------------------------------------------------------------------------

    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            self._rng.seed()
        else:
            self._rng.manual_seed(int(seed))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get(keys.RESET, None)
        if mask is None:
            index = torch.arange(self._n)
        else:
            index = mask.reshape(self._n).nonzero().squeeze(-1)
        count = index.numel()
        if count:
            first, last = self.period.start_days()
            start_day = torch.randint(first, last + 1, (count,), generator=self._rng)
            low, high = self.config.initial_temperature_range_c
            temperature = low + (high - low) * torch.rand(count, self.n_zones, generator=self._rng)
            self._minute[index] = start_day * MINUTES_PER_DAY
            self._elapsed[index] = 0
            self._airflow = self._airflow.index_fill(0, index, 0.0)
            self._power = self._power.index_fill(0, index, 0.0)
            for name in (
                "_kpi_violation_minutes",
                "_kpi_violation_degree_minutes",
                "_kpi_energy",
                "_kpi_cost",
                "_kpi_minutes",
            ):
                setattr(self, name, getattr(self, name).index_fill(0, index, 0.0))
            self._physics_reset(index, temperature)
        lookup = self._lookup(self._minute, self._reset_offsets)  # [N, 1 + h, 5]
        t = self.step_minutes
        out = self._observation(
            self._physics_temperature().unsqueeze(1).expand(-1, t, -1),
            self._power.unsqueeze(1).expand(-1, t, -1),
            lookup[:, :1].expand(-1, t, -1),
            lookup[:, 1:],
        )
        done = self._elapsed.unsqueeze(-1) >= self.period.minutes
        out.update(
            {
                keys.DONE: self._view(done),
                keys.TRUNCATED: self._view(done.clone()),
                keys.TERMINATED: self._view(self._not_done.clone()),
            }
        )
        return out

    def _levels(self, action: torch.Tensor | None) -> torch.Tensor:
        """The action as ``[N, n]`` integer levels (or setpoint indices), or a clear error."""
        expected = (*self.batch_size, self.n_zones)
        what = "setpoint" if self.config.setpoints_c else "airflow level"
        top = self.config.action_levels - 1
        if action is None:
            raise KeyError(f"step() needs an {keys.ACTION!r} entry of shape {list(expected)}")
        if tuple(action.shape) != expected:
            raise ValueError(
                f"action must have shape {list(expected)} (one {what} per zone), got "
                f"{list(action.shape)}"
            )
        if action.dtype.is_floating_point or action.dtype.is_complex or action.dtype == torch.bool:
            raise ValueError(
                f"action must hold integer {what}s in [0, {top}], got dtype {action.dtype}"
            )
        levels = action.reshape(self._n, self.n_zones).long()
        low, high = torch.aminmax(levels)
        if low < 0 or high > top:
            raise ValueError(
                f"action {'setpoints' if self.config.setpoints_c else 'levels'} must be "
                f"integers in [0, {top}], got values in "
                f"[{int(low)}, {int(high)}]"
            )
        return levels

    def _deadband(self, choice: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Each zone's loop thresholds for setpoint indices ``choice``: ``(on_above,
        off_below)``, ``[N, n]`` float32 (what the loop compares its readings with)."""
        return setpoint_thresholds(self._setpoints, choice, self.config.setpoint_deadband_c)

    def _setpoint_block(
        self, choice: torch.Tensor, minute: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """T minutes of each zone's local deadband loop around its chosen setpoint:
        ``(temperature [N, T, n], power [N, T, 1], airflow [N, T, n])``.

        Each minute a zone runs its top airflow level if its reading after the minute before
        is above ``setpoint + deadband``, none below ``setpoint − deadband``, and what it ran
        the minute before in between (the rules' :class:`~torchrl_hvac.modules.OnOffController`
        logic, so a fixed setpoint is that thermostat).
        """
        on_above, off_below = self._deadband(choice)
        top = self.config.airflow_levels - 1
        full = self.airflow_levels_kg_per_s[:, -1]
        temperature, on = self._physics_temperature(), self._airflow > 0
        temperatures, powers, airflows = [], [], []
        for offset in range(self.step_minutes):
            on = deadband_on(temperature, on, on_above, off_below)
            airflow = on * full
            temperature, power = self._physics_step(on.long() * top, airflow, minute + offset)
            temperatures.append(temperature)
            powers.append(power)
            airflows.append(airflow)
        return torch.stack(temperatures, 1), torch.stack(powers, 1), torch.stack(airflows, 1)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        levels = self._levels(tensordict.get(keys.ACTION, None))
        if bool((self._elapsed >= self.period.minutes).any()):
            raise RuntimeError(
                f"step() past the end of a {self.period.days}-day episode: reset the finished "
                "buildings first (collectors and rollout() do this for you)"
            )
        t = self.step_minutes
        minute = self._minute
        if self.config.setpoints_c:
            temperature, power, airflows = self._setpoint_block(levels, minute)
            airflow = airflows[:, -1]
        else:
            airflow = self.airflow_levels_kg_per_s.gather(1, levels.T).T
            # [N, T, n], [N, T, 1]
            temperature, power = self._physics_block(levels, airflow, minute)
            airflows = airflow.unsqueeze(1).expand(-1, t, -1)
        lookup = self._lookup(minute, self._offsets)  # rows m .. m + T, then the forecasts
        price = lookup[:, :t, 2:3]
        energy = power / 60.0
        cost = energy * price
        violation = (self._low - temperature).clamp_min(0) + (temperature - self._high).clamp_min(0)
        self._kpi_violation_minutes = self._kpi_violation_minutes + (violation > 0).sum(1)
        self._kpi_violation_degree_minutes = (
            self._kpi_violation_degree_minutes + violation.double().sum(1)
        )
        self._kpi_energy = self._kpi_energy + energy.double().sum(1)
        self._kpi_cost = self._kpi_cost + cost.double().sum(1)
        self._kpi_minutes = self._kpi_minutes + float(t)
        self._minute = minute + t
        self._elapsed = self._elapsed + t
        self._airflow, self._power = airflow, power[:, -1]
        reward = -(
            self.config.cost_weight * cost.sum(1)
            + self.config.violation_weight * violation.sum((1, 2)).unsqueeze(-1)
        )
        out = self._observation(
            temperature, power, lookup[:, 1 : t + 1], lookup[:, t + 1 :], airflows
        )
        done = self._elapsed.unsqueeze(-1) >= self.period.minutes
        out.update(
            {
                keys.REWARD: self._view(reward),
                keys.DONE: self._view(done),
                keys.TRUNCATED: self._view(done),
                keys.TERMINATED: self._view(self._not_done),
            }
        )
        return out

    @property
    def minute_of_year(self) -> torch.Tensor:
        """The minute of the year each building's clock is at, ``[*B]`` (int64; a copy).

        After a reset, the first minute of the episode; after a step, the first minute of the
        next step (the step just simulated ended one minute before it).
        """
        return self._view(self._minute.clone())

    def _lookup(self, minute: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
        """Table rows ``minute + offsets``: ``[N, len(offsets), 5]``."""
        index = (minute[:, None] + offsets).view(-1)
        return self._table.index_select(0, index).view(self._n, -1, self._table.shape[1])

    def _view(self, tensor: torch.Tensor) -> torch.Tensor:
        """A flat ``[N, ...]`` tensor in the batch shape (on the hot path: no copy)."""
        if len(self.batch_size) == 1:
            return tensor
        if not self.batch_size:
            return tensor[0]
        return tensor.reshape(*self.batch_size, *tensor.shape[1:])

    def _observation(
        self,
        temperature: torch.Tensor,
        power: torch.Tensor,
        now: torch.Tensor,
        forecast: torch.Tensor,
        airflow: torch.Tensor | None = None,
    ) -> TensorDictBase:
        """The observation of a step from its per-minute ``temperature`` ``[N, T, n]``,
        ``power`` ``[N, T, 1]``, table rows ``now`` ``[N, T, 5]`` (after each minute),
        ``forecast`` ``[N, h, 5]`` and ``airflow`` ``[N, T, n]`` (``None``: the held one)."""
        view = self._view
        t = self.step_minutes
        if airflow is None:
            airflow = self._airflow.unsqueeze(1).expand(-1, t, -1)
        fault = self._fault.unsqueeze(1).expand(-1, t, -1)
        series = {
            keys.SENSOR_TEMPERATURE: temperature.clone(),
            keys.SENSOR_FAULT: fault,
            keys.TRUE_TEMPERATURE: temperature,
            keys.OUTDOOR_TEMPERATURE: now[:, :, 0:1],
            keys.SOLAR_IRRADIANCE: now[:, :, 1:2],
            keys.HOUR_OF_DAY: now[:, :, 3:4],
            keys.AIRFLOW: airflow,
            keys.POWER: power,
        }
        minutes = _tensordict(
            {key: view(value) for key, value in series.items()}, (*self.batch_size, t)
        )
        last = {key: view(value[:, -1]) for key, value in series.items()}
        last[keys.SENSOR_TEMPERATURE] = last[keys.SENSOR_TEMPERATURE].clone()
        return _tensordict(
            {
                **last,
                keys.MINUTES: minutes,
                keys.FORECAST_OUTDOOR_TEMPERATURE: view(forecast[:, :, 0]),
                keys.FORECAST_SOLAR_IRRADIANCE: view(forecast[:, :, 1]),
                keys.DAY_OF_WEEK: view(now[:, -1, 4:5]),
                keys.PRICE: view(now[:, -1, 2:3]),
                keys.KPI_VIOLATION_MINUTES: view(self._kpi_violation_minutes),
                keys.KPI_VIOLATION_DEGREE_MINUTES: view(self._kpi_violation_degree_minutes),
                keys.KPI_ENERGY: view(self._kpi_energy),
                keys.KPI_COST: view(self._kpi_cost),
                keys.KPI_MINUTES: view(self._kpi_minutes),
            },
            self.batch_size,
        )


def _tensordict(entries: dict, batch_size) -> TensorDict:
    """A TensorDict of ``entries`` (tuple keys nest) built without per-entry checks: every
    value is made here with the right shape, and this runs once per env step."""
    tree: dict = {}
    for key, value in entries.items():
        node = tree
        if isinstance(key, tuple):
            for part in key[:-1]:
                node = node.setdefault(part, {})
            key = key[-1]
        node[key] = value
    size = torch.Size(batch_size)

    def build(node: dict) -> TensorDict:
        return TensorDict._new_unsafe(
            {k: build(v) if isinstance(v, dict) else v for k, v in node.items()},
            batch_size=size,
        )

    return build(tree)


def _check_batch_size(batch_size) -> torch.Size:
    try:
        size = torch.Size(batch_size)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"batch_size must be a tuple of positive integers, got {batch_size!r}"
        ) from err
    if any(d < 1 for d in size):
        raise ValueError(f"batch_size must be a tuple of positive integers, got {tuple(size)}")
    return size


def _check_step_minutes(step_minutes, control_step_minutes: int, period: Period) -> int:
    if isinstance(step_minutes, bool) or int(step_minutes) != step_minutes or step_minutes < 1:
        raise ValueError(f"step_minutes must be a positive integer, got {step_minutes!r}")
    step_minutes = int(step_minutes)
    if control_step_minutes % step_minutes:
        raise ValueError(
            f"step_minutes={step_minutes} must divide the control step of "
            f"{control_step_minutes} minutes (forecasts and controllers run on it)"
        )
    if period.minutes % step_minutes:
        raise ValueError(
            f"step_minutes={step_minutes} must divide the {period.days}-day period "
            f"({period.minutes} minutes) so that episodes end on a step boundary"
        )
    return step_minutes
