"""Real EnergyPlus buildings behind the env contract, through EnergyPlus's Python API.

Every building of the batch runs in its own worker *process*, which owns one EnergyPlus
state at a time and runs each episode in its main thread. Running EnergyPlus again from a new
thread of the same process can deadlock (NREL/EnergyPlus issue 9453), and the GIL makes a
thread handshake cost more than EnergyPlus's own minute; a process per building avoids both and
lets a batch of buildings simulate in parallel. The env and a worker trade small messages over a
pipe:

* ``run``: start a run (a fresh EnergyPlus state, the model with the run's RunPeriod);
  warm-up and sizing timesteps are skipped, and the worker answers with the zone temperatures
  when the run period's warm-up is complete;
* ``act``: hold these actuator values for the next T minutes; the worker answers with the T
  per-minute readings (zone temperatures, cooling or HVAC power);
* ``stop`` / ``close``: end the run early / end the worker.

One env step (T = ``step_minutes`` minutes) is one ``act`` per building, all buildings
simulating their block in parallel: with T = 15 the exchange and TorchRL's step are paid once
per 15 simulated minutes (0.4 of a plain EnergyPlus run for one building,
docs/buildings.md); T = 1 serves per-minute policies (the ON-OFF thermostat).

A run is not always an episode. With ``episodes="continue"`` (the default) and a period with a
random start (``"train"``), a run covers the period's whole window of start days, and a reset
of a building whose run can hold another episode does not restart EnergyPlus: the episode
starts where the building is, at the current time and temperatures. A run restarts (with its
warm-up) only when the next episode would not fit in it, or with ``episodes="restart"``.
"""

from __future__ import annotations

import datetime
import difflib
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path

import torch

from torchrl_hvac.envs._energyplus_worker import SPIN_S, spin
from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.period import MINUTES_PER_DAY, Period
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather, load_weather

ACTUATIONS = ("airflow", "setpoint")
EPISODES = ("continue", "restart")
WORKER_SCRIPT = Path(__file__).with_name("_energyplus_worker.py")
ZONE_TEMPERATURE = "Zone Mean Air Temperature"
IDEAL_LOADS_COOLING = "Zone Ideal Loads Supply Air Sensible Cooling Rate"
FACILITY_HVAC_POWER = ("Facility Total HVAC Electricity Demand Rate", "Whole Building")
START_TIMEOUT_S = 600.0
STEP_TIMEOUT_S = 300.0
_WEEKDAYS = ("Monday", "Tuesday", "Wednesday", "Thursday", "Friday", "Saturday", "Sunday")


class EnergyPlusError(RuntimeError):
    """EnergyPlus failed; the message carries the tail of its ``.err`` file."""


def epw_path(weather: str | Path | Weather | None) -> Path:
    """The EPW file of a weather name (``pyenergyplus.dataset``) or path."""
    if isinstance(weather, Weather):
        raise ValueError(
            "the EnergyPlus backend needs an EPW file: pass the weather as a name from "
            "pyenergyplus.dataset.weather_files or a path, not a Weather object"
        )
    from pyenergyplus.dataset import weather_files

    text = "usa_ca_fresno" if weather is None else str(weather)
    if text in weather_files:
        return Path(weather_files[text])
    path = Path(text)
    if path.is_file():
        return path
    raise ValueError(
        f"unknown weather {text!r}: expected an EPW path or one of {sorted(weather_files)}"
    )


def _err_tail(folder: Path, lines: int = 25) -> str:
    err = folder / "eplusout.err"
    if not err.is_file():
        return "(no eplusout.err was written)"
    text = err.read_text(errors="replace").splitlines()
    severe = [line for line in text if "** Severe" in line or "**  Fatal" in line]
    return "\n".join((severe[:10] + ["..."] if severe else []) + text[-lines:])


def load_model(model: str | Path | dict, scratch: Path) -> dict:
    """An EnergyPlus model as an epJSON dict: a dict, an ``.epJSON`` file, or an ``.idf`` file
    (converted by EnergyPlus itself, ``--convert-only``)."""
    if isinstance(model, dict):
        return json.loads(json.dumps(model))
    path = Path(model)
    if not path.is_file():
        raise FileNotFoundError(f"no EnergyPlus model at {path}")
    if path.suffix.lower() == ".epjson":
        try:
            return json.loads(path.read_text())
        except ValueError as err:
            raise ValueError(f"{path} is not valid epJSON: {err}") from err
    if path.suffix.lower() != ".idf":
        raise ValueError(f"{path}: expected an .idf or .epJSON EnergyPlus model")
    from pyenergyplus.api import EnergyPlusAPI

    api = EnergyPlusAPI()
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    out = scratch / "convert"
    out.mkdir(parents=True, exist_ok=True)
    code = api.runtime.run_energyplus(state, ["--convert-only", "-d", str(out), str(path)])
    api.state_manager.delete_state(state)
    converted = out / f"{path.stem}.epJSON"
    if code != 0 or not converted.is_file():
        raise EnergyPlusError(f"EnergyPlus could not read {path}:\n{_err_tail(out)}")
    return json.loads(converted.read_text())


def prepare_model(model: dict, period: Period, start_day: int, days: int) -> dict:
    """A copy of ``model`` running ``days`` days from 0-based day ``start_day`` of the year,
    one-minute timesteps, weather-file run period only (sizing still as the model asks)."""
    out = json.loads(json.dumps(model))
    first = datetime.date(2021, 1, 1) + datetime.timedelta(days=int(start_day))
    last = first + datetime.timedelta(days=int(days) - 1)
    if last.year != first.year:
        raise ValueError(f"an EnergyPlus episode cannot cross the year end ({first} + {days} days)")
    weekday = datetime.date(period.year, first.month, first.day).weekday()
    out["RunPeriod"] = {
        "episode": {
            "begin_month": first.month,
            "begin_day_of_month": first.day,
            "end_month": last.month,
            "end_day_of_month": last.day,
            "day_of_week_for_start_day": _WEEKDAYS[weekday],
            "use_weather_file_holidays_and_special_days": "No",
            "use_weather_file_daylight_saving_period": "No",
            "apply_weekend_holiday_rule": "No",
            "use_weather_file_rain_indicators": "Yes",
            "use_weather_file_snow_indicators": "Yes",
        }
    }
    out["Timestep"] = {"Timestep 1": {"number_of_timesteps_per_hour": 60}}
    controls = out.setdefault("SimulationControl", {"SimulationControl 1": {}})
    for control in controls.values():
        control["run_simulation_for_sizing_periods"] = "No"
        control["run_simulation_for_weather_file_run_periods"] = "Yes"
    for name in ("Output:Table:SummaryReports", "OutputControl:Table:Style", "Output:SQLite"):
        out.pop(name, None)
    return out


class _Worker:
    """The env's side of one worker process (``_energyplus_worker.py``)."""

    def __init__(self, spin_s: float = 0.0):
        self.spin_s = spin_s
        ours, theirs = socket.socketpair()
        self.process = subprocess.Popen(
            [sys.executable, str(WORKER_SCRIPT), str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            stdin=subprocess.DEVNULL,
        )
        theirs.close()
        self.conn = Connection(ours.detach())
        self.running = False
        self.output_dir: Path | None = None
        self.last_day = -1  # the last day of the year the current run simulates
        self.starts = 0  # EnergyPlus runs started, warm-up each

    def _receive(self, timeout: float):
        spin(self.conn, self.spin_s)
        if not self.conn.poll(timeout):
            raise EnergyPlusError(
                f"EnergyPlus did not answer within {timeout:.0f} s:\n{_err_tail(self.output_dir)}"
            )
        try:
            return self.conn.recv()
        except EOFError as err:
            raise EnergyPlusError(
                f"the EnergyPlus worker died:\n{_err_tail(self.output_dir)}"
            ) from err

    def start(self, spec: dict, last_day: int) -> list[float]:
        self.stop()
        self.output_dir = Path(spec["output_dir"])
        self.conn.send(("run", spec))
        kind, payload = self._receive(START_TIMEOUT_S)
        if kind == "missing":
            self._receive(START_TIMEOUT_S)  # the stopped run reports that it ended
            raise ValueError("the EnergyPlus model lacks what the env needs: " + "; ".join(payload))
        if kind != "ready":
            raise EnergyPlusError(
                f"EnergyPlus stopped before the run period began (exit code {payload}):\n"
                f"{_err_tail(self.output_dir)}"
            )
        self.running, self.last_day = True, int(last_day)
        self.starts += 1
        return payload

    def request(self, values: list[float], minutes: int) -> None:
        self.conn.send(("act", values, int(minutes)))

    def request_loop(self, on_above, off_below, top, supply: float, on, minutes: int) -> None:
        """``minutes`` of the setpoint loop run in the worker (its rows end with the airflows)."""
        self.conn.send(("loop", on_above, off_below, top, float(supply), on, int(minutes)))

    def collect(self) -> list[list[float]]:
        kind, payload = self._receive(STEP_TIMEOUT_S)
        if kind != "rows":
            self.running = False
            raise EnergyPlusError(
                f"EnergyPlus ended the run early (exit code {payload}):\n"
                f"{_err_tail(self.output_dir)}"
            )
        return payload

    def stop(self) -> None:
        if self.running:
            self.conn.send(("stop",))
            self.running = False
            kind, _ = self._receive(START_TIMEOUT_S)
            if kind not in ("ended", "failed"):
                raise EnergyPlusError(f"unexpected message {kind!r} while stopping a run")

    def close(self) -> None:
        if self.process.poll() is None:
            try:
                if self.running:
                    self.conn.send(("stop",))
                    if self.conn.poll(30.0):
                        self.conn.recv()
                self.conn.send(("close",))
            except (OSError, EOFError):
                pass
            try:
                self.process.wait(timeout=30.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=5.0)
        self.conn.close()
        self.running = False


@dataclass(frozen=True)
class EnergyPlusControl:
    """What the env reads and actuates in an EnergyPlus model, checked on its own
    (:meth:`check_levels` against the env's levels, :meth:`check_model` against a model);
    the keyword arguments of :class:`EnergyPlusBuildingEnv` of the same names."""

    zones: tuple[str, ...]
    actuation: str = "airflow"
    ideal_loads: tuple[str, ...] | None = None
    max_airflow_kg_per_s: tuple[float, ...] | None = None
    setpoints_c: tuple[float, ...] | None = None
    cooling_cop: float = 3.0
    fan_power_w_per_kg_per_s: float = 500.0

    def __post_init__(self):
        n = len(self.zones)
        if not n:
            raise ValueError("give at least one zone name")
        if self.actuation not in ACTUATIONS:
            raise ValueError(f"actuation must be one of {ACTUATIONS}, got {self.actuation!r}")
        if self.actuation == "airflow":
            if self.max_airflow_kg_per_s is None or len(self.max_airflow_kg_per_s) != n:
                raise ValueError(f"airflow actuation needs max_airflow_kg_per_s for {n} zone(s)")
            if len(self.ideal_load_names) != n:
                raise ValueError(
                    f"give one ideal-loads name per zone ({n}), got {list(self.ideal_load_names)}"
                )
        elif self.setpoints_c is None:
            raise ValueError("setpoint actuation needs setpoints_c, one per level")
        if not self.cooling_cop > 0:
            raise ValueError(f"cooling_cop must be > 0, got {self.cooling_cop}")

    @property
    def n_zones(self) -> int:
        return len(self.zones)

    @property
    def ideal_load_names(self) -> tuple[str, ...]:
        """Each zone's ideal-loads object, as given or ``"<zone> fan coil"`` (our models)."""
        if self.ideal_loads is not None:
            return self.ideal_loads
        return tuple(f"{zone} fan coil" for zone in self.zones)

    @property
    def top_levels(self) -> list[float]:
        """The highest level per zone, in kg/s for airflow and 1 (a fraction) for setpoints."""
        if self.actuation == "airflow":
            return list(self.max_airflow_kg_per_s)
        return [1.0] * self.n_zones

    def check_levels(self, levels: int) -> None:
        """Setpoint actuation needs one setpoint per airflow level of the env."""
        if self.actuation == "setpoint" and len(self.setpoints_c) != levels:
            raise ValueError(
                f"setpoint actuation needs setpoints_c, one per level ({levels}), "
                f"got {list(self.setpoints_c)}"
            )

    def check_model(self, model: dict) -> None:
        """Every zone must be in the epJSON ``model`` (case-insensitively, as EnergyPlus)."""
        have = list(model.get("Zone", {}))
        lower = {z.lower(): z for z in have}
        missing = [z for z in self.zones if z.lower() not in lower]
        if missing:
            hints = {z: difflib.get_close_matches(z, have, n=3, cutoff=0.4) for z in missing}
            raise ValueError(
                f"the EnergyPlus model has no zone(s) {missing} (close: {hints}); its zones "
                f"are {have}"
            )

    def actuators(self) -> tuple[tuple[str, str, str], ...]:
        """The EMS actuators written every minute, ``(component, control, name)``."""
        if self.actuation == "airflow":
            return tuple(
                ("Ideal Loads Air System", control, name)
                for name in self.ideal_load_names
                for control in ("Air Mass Flow Rate", "Air Temperature")
            )
        return tuple(("Zone Temperature Control", "Cooling Setpoint", zone) for zone in self.zones)

    def readings(self) -> tuple[tuple[str, str], ...]:
        """The output variables read every minute: zone temperatures, then power terms."""
        if self.actuation == "airflow":
            extra = tuple((IDEAL_LOADS_COOLING, name) for name in self.ideal_load_names)
        else:
            extra = (FACILITY_HVAC_POWER,)
        return tuple((ZONE_TEMPERATURE, zone) for zone in self.zones) + extra


class EnergyPlusBuildingEnv(BuildingEnv):
    """An EnergyPlus model as a building: the env contract on a real EnergyPlus simulation.

    Observations, action, reward, KPIs, start state and episode end are those of
    :class:`~torchrl_hvac.envs.building.BuildingEnv` (its env card). Each building of the batch
    is an EnergyPlus run in its own worker process with one-minute EnergyPlus timesteps; an env
    step hands the worker the held action and gets back the step's T minutes in one exchange.
    During EnergyPlus's warm-up days each zone's thermostat holds the env's drawn reset
    temperature (±0.25 K, through the ``Zone Temperature Control`` actuators, released when the
    run period begins), so a run starts near the drawn temperatures with the structure in
    equilibrium with them. With ``episodes="continue"`` later episodes of the same run start
    where the building is (see the module docstring).

    Actuation:

    * ``"airflow"``: each zone's ``ZoneHVAC:IdealLoadsAirSystem`` named ``ideal_loads[i]``
      gets its supply air mass flow rate (the chosen level, kg/s) and temperature
      (``config.supply_air_temperature_c``) every timestep through the EMS actuators
      ``Ideal Loads Air System`` / ``Air Mass Flow Rate`` and ``Air Temperature``. Electric
      power is the ideal loads' sensible cooling ``/ cooling_cop`` plus
      ``fan_power_w_per_kg_per_s × ṁ``, the RC env's convention.
    * ``"setpoint"``: for models with real HVAC, each zone's ``Zone Temperature Control`` /
      ``Cooling Setpoint`` actuator gets ``setpoints_c[level]``; power is EnergyPlus's
      ``Facility Total HVAC Electricity Demand Rate``. ``("hvac","airflow")`` then reports the
      level as a fraction of the highest.

    Args:
        model: an ``.idf`` or ``.epJSON`` path, or an epJSON dict.

    Keyword Args:
        zones: the EnergyPlus zone names to read and control, in the env's zone order.
        actuation: ``"airflow"`` or ``"setpoint"``. Defaults to ``"airflow"``.
        ideal_loads: ``"airflow"`` only: the ideal-loads object of each zone. Defaults to
            ``None``: ``"<zone> fan coil"`` (our models' names).
        max_airflow_kg_per_s: ``"airflow"`` only: the airflow of the top level, per zone.
        setpoints_c: ``"setpoint"`` only: the cooling setpoint of each level, from level 0 up
            (so a higher level cools more). Defaults to ``None``.
        cooling_cop: chiller COP of the ``"airflow"`` power. Defaults to ``3.0``.
        fan_power_w_per_kg_per_s: fan power of the ``"airflow"`` power. Defaults to ``500.0``.
        episodes: ``"continue"`` (a reset continues the running EnergyPlus simulation when
            the next episode fits in it: no restart, no warm-up; the episode starts at the
            building's current time and temperatures) or ``"restart"`` (every reset starts a
            fresh run at a drawn start day and drawn temperatures). Only periods with a random
            start can continue. Defaults to ``"continue"``.
        keep_output: keep EnergyPlus's output folder (printed in errors) instead of deleting
            it on close. Defaults to ``False``.
        weather: a name from ``pyenergyplus.dataset.weather_files`` or an EPW path.
            Defaults to Fresno, CA TMY3.
        tariff: electricity price. Defaults to :class:`TimeOfUseTariff` ``()``.
        period: ``"train"``, ``"august"`` or a :class:`Period`. Defaults to ``"train"``.
        config: shared settings. Defaults to :class:`BuildingConfig` ``()``.
        batch_size: the batch of buildings (one worker process each). Defaults to ``()``.
        seed: seed of the env's generator. Defaults to ``None``.
        step_minutes: T, minutes per env step. Defaults to ``None`` (the control step).

    Raises:
        FileNotFoundError: for a missing model or weather file.
        ValueError: for bad arguments, and at the first reset for zones, actuators or
            variables the model does not have (the message lists what it has).
        EnergyPlusError: when EnergyPlus fails; the message carries its ``.err`` file's tail.

    Examples:
        >>> from torchrl_hvac.envs import Period, make_building
        >>> env = make_building("single_zone", backend="energyplus", period=Period("08-01", 1))
        >>> env.rollout(3)["next", "minutes", "truth", "zone_temperature"].shape
        torch.Size([3, 15, 1])
        >>> env.close()
    """

    def __init__(
        self,
        model: str | Path | dict,
        *,
        zones: Sequence[str],
        actuation: str = "airflow",
        ideal_loads: Sequence[str] | None = None,
        max_airflow_kg_per_s: Sequence[float] | None = None,
        setpoints_c: Sequence[float] | None = None,
        cooling_cop: float = 3.0,
        fan_power_w_per_kg_per_s: float = 500.0,
        episodes: str = "continue",
        keep_output: bool = False,
        weather: str | Path | None = None,
        tariff: TimeOfUseTariff | None = None,
        period: str | Period = "train",
        config: BuildingConfig | None = None,
        batch_size: tuple[int, ...] | torch.Size = (),
        seed: int | None = None,
        step_minutes: int | None = None,
    ):
        self._workers: list[_Worker] = []
        self._scratch: Path | None = None
        if episodes not in EPISODES:
            raise ValueError(f"episodes must be one of {EPISODES}, got {episodes!r}")
        config = config if config is not None else BuildingConfig()
        control = EnergyPlusControl(
            zones=tuple(zones),
            actuation=actuation,
            ideal_loads=None if ideal_loads is None else tuple(ideal_loads),
            max_airflow_kg_per_s=(
                None if max_airflow_kg_per_s is None else tuple(map(float, max_airflow_kg_per_s))
            ),
            setpoints_c=None if setpoints_c is None else tuple(map(float, setpoints_c)),
            cooling_cop=float(cooling_cop),
            fan_power_w_per_kg_per_s=float(fan_power_w_per_kg_per_s),
        )
        control.check_levels(config.airflow_levels)
        if config.setpoints_c and control.actuation == "setpoint":
            raise ValueError(
                f"setpoints_c={list(config.setpoints_c)} runs the env's own deadband loop on "
                "airflow; with actuation='setpoint' EnergyPlus's thermostats act instead: give "
                "one or the other"
            )
        weather_file = epw_path(weather)
        self._scratch = Path(tempfile.mkdtemp(prefix="torchrl_hvac_energyplus_"))
        try:
            base = load_model(model, self._scratch)
            control.check_model(base)
        except BaseException:
            shutil.rmtree(self._scratch, ignore_errors=True)
            raise
        super().__init__(
            control.n_zones,
            torch.tensor(control.top_levels, dtype=torch.float32),
            weather=load_weather(str(weather_file)),
            tariff=tariff,
            period=period,
            config=config,
            batch_size=batch_size,
            seed=seed,
            step_minutes=step_minutes,
        )
        self.control, self.episodes, self.keep_output = control, episodes, keep_output
        self.zones, self.actuation = list(control.zones), control.actuation
        self._base_model = base
        self._weather_file = weather_file
        self._actuators, self._readings = control.actuators(), control.readings()
        self._temperature = torch.zeros(self._n, control.n_zones)
        self._run_minute = torch.zeros(self._n, dtype=torch.int64)  # where each run is now
        self._runs = 0
        # Busy-wait for answers only while every worker and the env have a core each.
        spin_s = SPIN_S if self._n < (os.cpu_count() or 1) else 0.0
        self._workers = [_Worker(spin_s) for _ in range(self._n)]

    # -- backend hooks ---------------------------------------------------------------------------

    def _spec(self, i: int, start_day: int, days: int, temperature_c: list[float]) -> dict:
        self._runs += 1
        folder = self._scratch / f"building{i}" / f"run{self._runs}"
        folder.mkdir(parents=True, exist_ok=True)
        model = prepare_model(self._base_model, self.period, start_day, days)
        path = folder / "model.epJSON"
        path.write_text(json.dumps(model))
        return {
            "model_path": str(path),
            "weather_path": str(self._weather_file),
            "output_dir": str(folder),
            "actuators": self._actuators,
            "readings": self._readings,
            "start_temperatures": list(zip(self.zones, temperature_c, strict=True)),
            "spin_s": self._workers[i].spin_s,
        }

    def _run_days(self, start_day: int) -> int:
        """Days a run from ``start_day`` covers: the episode, or with ``"continue"`` the rest
        of the period's window of start days."""
        if self.episodes == "restart":
            return self.period.days
        _, last_start = self.period.start_days()
        return max(self.period.days, last_start + self.period.days - start_day)

    def _physics_reset(self, index: torch.Tensor, temperature_c: torch.Tensor) -> None:
        days = (self._minute.index_select(0, index) // MINUTES_PER_DAY).tolist()
        temperatures = temperature_c.tolist()
        for row, (i, day) in enumerate(zip(index.tolist(), days, strict=True)):
            worker = self._workers[i]
            if self._continues(i, worker):
                # The episode starts where the building is: its own clock and temperatures.
                self._minute[i] = self._run_minute[i]
                continue
            previous = worker.output_dir
            run_days = self._run_days(day)
            readings = worker.start(
                self._spec(i, day, run_days, temperatures[row]), last_day=day + run_days - 1
            )
            if previous is not None and not self.keep_output:
                shutil.rmtree(previous, ignore_errors=True)
            self._temperature[i] = torch.tensor(readings[: self.n_zones])
            self._run_minute[i] = self._minute[i]

    def _continues(self, i: int, worker: _Worker) -> bool:
        """Whether building ``i``'s run can hold a whole next episode from where it is."""
        if self.episodes != "continue" or not worker.running:
            return False
        end_minute = int(self._run_minute[i]) + self.period.minutes
        return end_minute <= (worker.last_day + 1) * MINUTES_PER_DAY

    def _values(self, levels: torch.Tensor, airflow_kg_per_s: torch.Tensor) -> list[list[float]]:
        if self.actuation == "airflow":
            supply = self.config.supply_air_temperature_c
            return [[v for m in row for v in (m, supply)] for row in airflow_kg_per_s.tolist()]
        return [[self.control.setpoints_c[level] for level in row] for row in levels.tolist()]

    def _physics_block(self, levels, airflow_kg_per_s, minute):
        return self._held(levels, airflow_kg_per_s, self.step_minutes)

    def _physics_step(self, levels, airflow_kg_per_s, minute):
        # The base class's one-minute loop (setpoints_c needs it); _setpoint_block below runs
        # the same loop in the workers, a request per step instead of per minute.
        temperature, power = self._held(levels, airflow_kg_per_s, 1)
        return temperature[:, 0], power[:, 0]

    def _held(self, levels, airflow_kg_per_s, t: int):
        """``t`` minutes of every building under held actuation: ``[N, t, n]``, ``[N, t, 1]``."""
        values = self._values(levels, airflow_kg_per_s)
        rows = self._exchange(lambda i, worker: worker.request(values[i], t))
        return self._rows(rows, airflow_kg_per_s.unsqueeze(1))

    def _setpoint_block(self, choice, minute):
        """The step's setpoint loop, run by each worker inside EnergyPlus's own timestep
        callbacks: one request per step where the generic loop makes one a minute, the same
        minutes (``tests/envs/test_setpoints.py``). Airflow actuation only: the constructor
        refuses ``setpoints_c`` with EnergyPlus's own thermostats."""
        on_above, off_below = (bound.tolist() for bound in self._deadband(choice))
        top = self.airflow_levels_kg_per_s[:, -1].tolist()
        on = (self._airflow > 0).tolist()
        supply = self.config.supply_air_temperature_c
        rows = self._exchange(
            lambda i, worker: worker.request_loop(
                on_above[i], off_below[i], top, supply, on[i], self.step_minutes
            )
        )
        n = self.n_zones
        airflows = rows[..., -n:].float()  # [N, T, n]
        temperature, power = self._rows(rows[..., :-n], airflows)
        return temperature, power, airflows

    def _exchange(self, ask) -> torch.Tensor:
        """``ask(i, worker)`` of every building, then their rows in order, ``[N, T, ...]``."""
        for i, worker in enumerate(self._workers):
            if not worker.running:
                raise RuntimeError("the EnergyPlus run has ended: reset the env")
            ask(i, worker)
        # Every building simulates its block in parallel; then collect the rows in order.
        rows = torch.tensor([worker.collect() for worker in self._workers], dtype=torch.float64)
        self._run_minute = self._run_minute + rows.shape[1]
        return rows

    def _rows(self, rows: torch.Tensor, airflow_kg_per_s: torch.Tensor):
        """Zone temperatures ``[N, T, n]`` and electric power ``[N, T, 1]`` (kW) from the
        workers' rows, the airflow ``[N, T or 1, n]`` of each minute for the fans."""
        n = self.n_zones
        temperature = rows[..., :n].float()  # [N, T, n]
        if self.actuation == "airflow":
            cooling = rows[..., n:].clamp_min(0.0)
            control = self.control
            electric = (
                cooling / control.cooling_cop
                + control.fan_power_w_per_kg_per_s * airflow_kg_per_s.double()
            )
            power = electric.sum(-1, keepdim=True) / 1000.0
        else:
            power = rows[..., n : n + 1] / 1000.0
        self._temperature = temperature[:, -1].clone()
        return temperature, power.float()

    @property
    def restarts(self) -> list[int]:
        """EnergyPlus runs started so far, per building (each pays a warm-up)."""
        return [worker.starts for worker in self._workers]

    def _physics_temperature(self) -> torch.Tensor:
        return self._temperature.clone()

    # -- lifetime --------------------------------------------------------------------------------

    def _release(self) -> None:
        for worker in self._workers:
            worker.close()
        self._workers = []
        if self._scratch is not None and not getattr(self, "keep_output", False):
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    @property
    def output_dir(self) -> Path | None:
        """The folder EnergyPlus writes into (removed on close unless ``keep_output``)."""
        return self._scratch
