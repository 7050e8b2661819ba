"""Any co-simulation FMU as a building env, through fmpy; our RC building ships as one.

:class:`FMUBuildingEnv` runs one FMU instance per building of the batch and trades values with
it every simulated minute (the communication step): it writes the airflow of each zone (in
kg/s, or as a normalised fan signal), the supply air temperature, weather signals and any
per-minute boundary inputs, calls ``doStep``, and reads the zone temperatures and the HVAC
power. An env step of T minutes prepares the T rows of inputs at once and runs the minute
loop inside the backend, straight on the FMU's C functions over preallocated buffers, with no
TensorDict work per minute. Everything else — clock, weather and tariff lookups, forecasts,
reward, KPIs, specs, seeding, partial resets — is
:class:`~torchrl_hvac.envs.building.BuildingEnv`'s, so transforms, trainers and the evaluation
run on it unchanged.

The caller maps the env contract onto the FMU's variable names. For our RC building
(:func:`rc_fmu_env`, or ``make_building(preset, backend="fmu")``) that mapping is built in;
docs/buildings.md shows the mapping for a BOPTEST test case.
"""

from __future__ import annotations

import ctypes
import difflib
import shutil
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.fmu_export import build_rc_fmu
from torchrl_hvac.envs.period import Period
from torchrl_hvac.envs.rc import gain_tables
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import MINUTES_PER_YEAR, Weather, load_weather

#: Signals the env can feed to FMU inputs, by name, with what each is.
WEATHER_SIGNALS = {
    "outdoor_temperature": "outdoor dry-bulb temperature (°C, or K with temperature_unit='K')",
    "solar_irradiance": "global horizontal irradiance, W/m²",
}
TEMPERATURE_UNITS = {"degC": 0.0, "K": 273.15}
AIRFLOW_SIGNALS = ("kg_per_s", "fraction")
STEP_S = 60.0
FMI2_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}
FMI2_WARNING = 1


def _unknown(kind: str, names: Sequence[str], available: Sequence[str]) -> ValueError:
    lines = []
    for name in names:
        close = difflib.get_close_matches(name, available, n=5, cutoff=0.5)
        rest = [a for a in available if a not in close]
        listing = ", ".join(close + rest[: max(0, 20 - len(close))])
        more = "" if len(available) <= 20 else f", ... ({len(available)} in all)"
        lines.append(f"{name!r}: the FMU's {kind} are {listing}{more}")
    return ValueError("unknown FMU variable(s) — " + "; ".join(lines))


class _Instance:
    """One FMI 2.0 co-simulation instance, with preallocated buffers for the per-minute trade.

    :meth:`run_block` writes the inputs, steps and reads the outputs of T minutes through the
    FMU's own C functions (fmpy's ctypes bindings, status checked) on arrays allocated once,
    which keeps the per-minute cost near the FMU's own.
    """

    def __init__(self, description, unpacked: str, name: str, inputs, outputs, minutes: int):
        from fmpy.fmi2 import FMU2Slave

        self.fmu = FMU2Slave(
            guid=description.guid,
            unzipDirectory=unpacked,
            modelIdentifier=description.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self.fmu.instantiate()
        self.live = True
        self.inputs = np.zeros(len(inputs))
        self.outputs = np.zeros(len(outputs))
        self._input_vr = (ctypes.c_uint * len(inputs))(*inputs)
        self._output_vr = (ctypes.c_uint * len(outputs))(*outputs)
        self._input_buffer = (ctypes.c_double * len(inputs)).from_buffer(self.inputs)
        self._output_buffer = (ctypes.c_double * len(outputs)).from_buffer(self.outputs)
        self.block_inputs = np.zeros((minutes, len(inputs)))
        self.block_outputs = np.zeros((minutes, len(outputs)))
        self._block_rows = [
            (
                (ctypes.c_double * len(inputs)).from_buffer(self.block_inputs[t]),
                (ctypes.c_double * len(outputs)).from_buffer(self.block_outputs[t]),
            )
            for t in range(minutes)
        ]

    def start(self, start_time: float, reals: dict[int, float], booleans: dict[int, bool]):
        fmu = self.fmu
        fmu.setupExperiment(startTime=start_time)
        if reals:
            fmu.setReal(list(reals), list(reals.values()))
        if booleans:
            fmu.setBoolean(list(booleans), list(booleans.values()))
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        self.read()

    def restart(self, start_time, reals, booleans):
        self.fmu.reset()
        self.start(start_time, reals, booleans)

    def read(self) -> np.ndarray:
        """The outputs, as of now."""
        fmu = self.fmu
        fmu.fmi2GetReal(fmu.component, self._output_vr, len(self.outputs), self._output_buffer)
        return self.outputs

    def run_block(self, values: np.ndarray, time_s: float, step_s: float) -> np.ndarray:
        """T communication steps of ``step_s`` from ``time_s``, minute ``t`` under the inputs
        ``values[t]`` (``[T, inputs]``, T at most the buffers' minutes); returns the outputs
        after each, ``[T, outputs]``."""
        fmu = self.fmu
        functions = fmu._functions
        set_real, do_step = functions["fmi2SetReal"], functions["fmi2DoStep"]
        get_real = functions["fmi2GetReal"]
        component, n_in, n_out = fmu.component, len(self.inputs), len(self.outputs)
        input_vr, output_vr = self._input_vr, self._output_vr
        minutes = len(values)
        self.block_inputs[:minutes] = values
        for t, (row_in, row_out) in enumerate(self._block_rows[:minutes]):
            now = time_s + t * step_s
            status = max(
                set_real(component, input_vr, n_in, row_in),
                do_step(component, now, step_s, 1),
                get_real(component, output_vr, n_out, row_out),
            )
            if status > FMI2_WARNING:
                raise RuntimeError(
                    f"the FMU returned status {status} ({FMI2_STATUS.get(status, '?')}) in the "
                    f"communication step from t = {now:.0f} s"
                )
        self.outputs[:] = self.block_outputs[minutes - 1]
        return self.block_outputs[:minutes]

    def close(self):
        if self.live:
            self.live = False
            try:
                self.fmu.terminate()
            finally:
                self.fmu.freeInstance()


@dataclass(frozen=True)
class FMUMapping:
    """How the env contract maps onto an FMU's variables, checked on its own (lengths, signal
    names, units, boundary series) before any FMU is opened; :meth:`resolve` then checks the
    names against an FMU and gives their value references. The keyword arguments of
    :class:`FMUBuildingEnv` of the same names.
    """

    zone_temperatures: tuple[str, ...]
    airflow_inputs: tuple[str, ...]
    max_airflow_kg_per_s: tuple[float, ...]
    airflow_signal: str = "kg_per_s"
    supply_temperature_input: str | None = None
    weather_inputs: Mapping[str, str] = field(default_factory=dict)
    boundary_inputs: Mapping[str, np.ndarray | torch.Tensor] = field(default_factory=dict)
    power_outputs: tuple[str, ...] = ()
    initial_temperatures: Sequence[str | Sequence[str]] | None = None
    start_values: Mapping[str, float | bool] = field(default_factory=dict)
    temperature_unit: str = "degC"

    def __post_init__(self):
        n = len(self.zone_temperatures)
        if n < 1 or len(self.airflow_inputs) != n:
            raise ValueError(
                f"give one airflow input per zone temperature, got {n} temperatures and "
                f"{len(self.airflow_inputs)} airflow inputs"
            )
        if len(self.max_airflow_kg_per_s) != n:
            raise ValueError(
                f"max_airflow_kg_per_s needs one value per zone ({n}), got "
                f"{len(self.max_airflow_kg_per_s)}"
            )
        if self.airflow_signal not in AIRFLOW_SIGNALS:
            raise ValueError(
                f"airflow_signal must be one of {AIRFLOW_SIGNALS}, got {self.airflow_signal!r}"
            )
        if self.temperature_unit not in TEMPERATURE_UNITS:
            raise ValueError(
                f"temperature_unit must be one of {list(TEMPERATURE_UNITS)}, "
                f"got {self.temperature_unit!r}"
            )
        bad = {k: v for k, v in self.weather_inputs.items() if v not in WEATHER_SIGNALS}
        if bad:
            raise ValueError(
                f"unknown weather signal(s) {bad}: expected one of {list(WEATHER_SIGNALS)}"
            )
        if self.initial_temperatures is not None and len(self.initial_temperatures) != n:
            raise ValueError(
                f"initial_temperatures needs one entry per zone ({n}), "
                f"got {len(self.initial_temperatures)}"
            )
        for name, values in self.boundary_inputs.items():
            if np.asarray(values).size != MINUTES_PER_YEAR:
                raise ValueError(
                    f"boundary input {name!r} needs one value per minute of the year "
                    f"({MINUTES_PER_YEAR}), got {np.asarray(values).size}"
                )

    @property
    def n_zones(self) -> int:
        return len(self.zone_temperatures)

    @property
    def initial(self) -> list[list[str]]:
        """Per zone, the parameter names set to its reset temperature."""
        return [
            [names] if isinstance(names, str) else list(names)
            for names in (self.initial_temperatures or [])
        ]

    def boundary_table(self) -> torch.Tensor:
        """The boundary series as one ``[525600, inputs]`` float64 table."""
        columns = [
            torch.as_tensor(np.asarray(values), dtype=torch.float64).reshape(-1)
            for values in self.boundary_inputs.values()
        ]
        return torch.stack(columns, -1) if columns else torch.zeros(MINUTES_PER_YEAR, 0)

    def resolve(self, description) -> _ValueReferences:
        """The value references of every mapped name in the FMU ``description``.

        Raises:
            ValueError: for names the FMU does not have (close matches first).
        """
        variables = {v.name: v for v in description.modelVariables}
        by_causality: dict[str, list[str]] = {}
        for v in description.modelVariables:
            by_causality.setdefault(v.causality, []).append(v.name)
        settable = [name for name, v in variables.items() if v.causality in ("input", "parameter")]
        supply = [self.supply_temperature_input] if self.supply_temperature_input else []
        wanted = (
            (list(self.zone_temperatures) + list(self.power_outputs), "outputs", "output"),
            (
                list(self.airflow_inputs)
                + list(self.weather_inputs)
                + list(self.boundary_inputs)
                + supply,
                "inputs",
                "input",
            ),
        )
        for names, kind, causality in wanted:
            _require(names, by_causality.get(causality, []), kind)
        initial = self.initial
        _require(
            [name for names in initial for name in names] + list(self.start_values),
            settable,
            "inputs and parameters",
        )
        vr = {name: v.valueReference for name, v in variables.items()}
        refs = _ValueReferences(
            temperature=[vr[name] for name in self.zone_temperatures],
            power=[vr[name] for name in self.power_outputs],
            airflow=[vr[name] for name in self.airflow_inputs],
            weather=[vr[name] for name in self.weather_inputs],
            boundary=[vr[name] for name in self.boundary_inputs],
            supply=vr[self.supply_temperature_input] if self.supply_temperature_input else None,
            initial=[[vr[name] for name in names] for names in initial],
        )
        for name, value in self.start_values.items():
            if variables[name].type == "Boolean":
                refs.start_booleans[vr[name]] = bool(value)
            else:
                refs.start_reals[vr[name]] = float(value)
        return refs


@dataclass
class _ValueReferences:
    """An :class:`FMUMapping` resolved against one FMU: value references and start values."""

    temperature: list[int]
    power: list[int]
    airflow: list[int]
    weather: list[int]
    boundary: list[int]
    supply: int | None
    initial: list[list[int]]
    start_reals: dict[int, float] = field(default_factory=dict)
    start_booleans: dict[int, bool] = field(default_factory=dict)

    @property
    def inputs(self) -> list[int]:
        """Written every minute, in this order: airflow, weather, boundary, supply."""
        supply = [self.supply] if self.supply is not None else []
        return self.airflow + self.weather + self.boundary + supply

    @property
    def outputs(self) -> list[int]:
        """Read every minute: the zone temperatures, then the power terms."""
        return self.temperature + self.power


def _require(names: Sequence[str], available: Sequence[str], kind: str) -> None:
    missing = [name for name in names if name not in available]
    if missing:
        raise _unknown(kind, missing, list(available))


class FMUBuildingEnv(BuildingEnv):
    """A co-simulation FMU as a building: the env contract mapped onto named FMU variables.

    Observations, action, reward, KPIs, start state and episode end are those of
    :class:`~torchrl_hvac.envs.building.BuildingEnv` (its env card); the zone temperatures and
    the HVAC power come from the FMU, stepped one minute at a time. Weather observations and
    forecasts come from the env's weather file: give an FMU that carries its own weather (as
    BOPTEST FMUs do) the same file.

    Args:
        fmu: path to the ``.fmu`` (FMI 2.0, co-simulation).

    Keyword Args:
        zone_temperatures: one output per zone: its air temperature.
        airflow_inputs: one input per zone: its fan-coil airflow.
        max_airflow_kg_per_s: the airflow of the highest level, per zone.
        airflow_signal: ``"kg_per_s"`` writes the airflow itself, ``"fraction"`` a fan signal
            from 0 to 1. Defaults to ``"kg_per_s"``.
        supply_temperature_input: the input taking the supply air temperature
            (``config.supply_air_temperature_c``), or ``None``. Defaults to ``None``.
        weather_inputs: ``{FMU input: signal}`` with signals from :data:`WEATHER_SIGNALS`.
            Defaults to ``{}`` (the FMU carries its own weather).
        boundary_inputs: ``{FMU input: values}``, each ``[525600]`` per minute of the year
            (gains, schedules). Defaults to ``{}``.
        power_outputs: outputs summed into the HVAC electric power, W. Defaults to ``()``
            (power reads zero, so cost and energy KPIs are zero).
        initial_temperatures: per zone, the parameter name(s) set to the zone's reset
            temperature before initialisation; ``None`` keeps the FMU's own start. Defaults
            to ``None``.
        start_values: ``{name: value}`` set before every initialisation (parameters, and
            boolean inputs such as BOPTEST's ``..._activate`` switches). Defaults to ``{}``.
        temperature_unit: ``"degC"`` or ``"K"``, for the zone temperatures, the supply
            temperature and the outdoor temperature signal. Defaults to ``"degC"``.
        weather: weather name, EPW path or :class:`Weather`. Defaults to Fresno, CA TMY3.
        tariff: electricity price. Defaults to :class:`TimeOfUseTariff` ``()``.
        period: ``"train"``, ``"august"`` or a :class:`Period`. Defaults to ``"train"``.
        config: shared settings. Defaults to :class:`BuildingConfig` ``()``.
        batch_size: the batch of buildings (one FMU instance each). Defaults to ``()``.
        seed: seed of the env's generator. Defaults to ``None``.
        step_minutes: T, minutes per env step. Defaults to ``None`` (the control step).

    Raises:
        FileNotFoundError: when ``fmu`` does not exist.
        ValueError: for an archive that is not an FMU, a model-exchange-only or FMI 1.0/3.0
            FMU, a variable name the FMU does not have (the message lists the names it has,
            close matches first) or mismatched lengths.

    Examples:
        >>> from torchrl_hvac.envs import make_building
        >>> env = make_building("single_zone", backend="fmu", period="august", seed=0)
        >>> env.rollout(3)["next", "minutes", "truth", "zone_temperature"].shape
        torch.Size([3, 15, 1])
        >>> env.close()
    """

    def __init__(
        self,
        fmu: str | Path,
        *,
        zone_temperatures: Sequence[str],
        airflow_inputs: Sequence[str],
        max_airflow_kg_per_s: Sequence[float],
        airflow_signal: str = "kg_per_s",
        supply_temperature_input: str | None = None,
        weather_inputs: Mapping[str, str] | None = None,
        boundary_inputs: Mapping[str, np.ndarray | torch.Tensor] | None = None,
        power_outputs: Sequence[str] = (),
        initial_temperatures: Sequence[str | Sequence[str]] | None = None,
        start_values: Mapping[str, float | bool] | None = None,
        temperature_unit: str = "degC",
        weather: str | Weather | None = None,
        tariff: TimeOfUseTariff | None = None,
        period: str | Period = "train",
        config: BuildingConfig | None = None,
        batch_size: tuple[int, ...] | torch.Size = (),
        seed: int | None = None,
        step_minutes: int | None = None,
    ):
        self._instances: list[_Instance] = []
        self._unpacked: str | None = None
        mapping = FMUMapping(
            zone_temperatures=tuple(zone_temperatures),
            airflow_inputs=tuple(airflow_inputs),
            max_airflow_kg_per_s=tuple(float(v) for v in max_airflow_kg_per_s),
            airflow_signal=airflow_signal,
            supply_temperature_input=supply_temperature_input,
            weather_inputs=dict(weather_inputs or {}),
            boundary_inputs=dict(boundary_inputs or {}),
            power_outputs=tuple(power_outputs),
            initial_temperatures=initial_temperatures,
            start_values=dict(start_values or {}),
            temperature_unit=temperature_unit,
        )
        description = self._read(Path(fmu))
        try:
            resolved = mapping.resolve(description)
        except ValueError:
            self._release()
            raise
        super().__init__(
            mapping.n_zones,
            torch.as_tensor(mapping.max_airflow_kg_per_s, dtype=torch.float32),
            weather=weather,
            tariff=tariff,
            period=period,
            config=config,
            batch_size=batch_size,
            seed=seed,
            step_minutes=step_minutes,
        )
        self.mapping, self._vr = mapping, resolved
        self._offset = TEMPERATURE_UNITS[temperature_unit]
        self._airflow_scale = (
            torch.ones(mapping.n_zones)
            if airflow_signal == "kg_per_s"
            else 1.0 / self.airflow_levels_kg_per_s[:, -1]
        ).double()
        signal_columns = {"outdoor_temperature": 0, "solar_irradiance": 1}
        signals = list(mapping.weather_inputs.values())
        self._weather_columns = [signal_columns[signal] for signal in signals]
        self._weather_offsets = torch.tensor(
            [self._offset if signal == "outdoor_temperature" else 0.0 for signal in signals],
            dtype=torch.float64,
        )
        self.boundary_names = list(mapping.boundary_inputs)
        self._boundary = mapping.boundary_table()
        self._temperature = torch.zeros(self._n, mapping.n_zones)
        self._power_kw = torch.zeros(self._n, 1)
        self._instances = [
            _Instance(
                description,
                self._unpacked,
                f"building{i}",
                resolved.inputs,
                resolved.outputs,
                self.step_minutes,
            )
            for i in range(self._n)
        ]
        self._started = [False] * self._n

    # -- loading and checks --------------------------------------------------------------------

    def _read(self, path: Path):
        from fmpy import extract, read_model_description

        if not path.is_file():
            raise FileNotFoundError(f"no FMU at {path}")
        if not zipfile.is_zipfile(path):
            raise ValueError(f"{path} is not an FMU: an FMU is a zip archive")
        try:
            description = read_model_description(str(path), validate=False)
        except Exception as err:  # fmpy raises bare Exceptions for broken archives and XML
            raise ValueError(f"{path} is not a readable FMU: {err}") from err
        if description.fmiVersion != "2.0":
            raise ValueError(
                f"{path} is an FMI {description.fmiVersion} FMU; FMUBuildingEnv runs FMI 2.0 "
                "co-simulation FMUs"
            )
        if description.coSimulation is None:
            raise ValueError(f"{path} has no co-simulation interface (model exchange only)")
        try:
            self._unpacked = extract(str(path))
        except (zipfile.BadZipFile, OSError) as err:
            raise ValueError(f"{path} could not be unpacked: {err}") from err
        return description

    # -- backend hooks ---------------------------------------------------------------------------

    def _physics_reset(self, index: torch.Tensor, temperature_c: torch.Tensor) -> None:
        minute = self._minute.index_select(0, index)
        for row, (i, start_minute) in enumerate(zip(index.tolist(), minute.tolist(), strict=True)):
            reals = dict(self._vr.start_reals)
            for zone, refs in enumerate(self._vr.initial):
                for ref in refs:
                    reals[ref] = float(temperature_c[row, zone]) + self._offset
            instance = self._instances[i]
            booleans = self._vr.start_booleans
            if self._started[i]:
                instance.restart(start_minute * STEP_S, reals, booleans)
            else:
                instance.start(start_minute * STEP_S, reals, booleans)
                self._started[i] = True
            self._store(i, instance.outputs)

    def _store(self, i: int, outputs: np.ndarray) -> None:
        n = self.n_zones
        self._temperature[i] = torch.from_numpy(outputs[:n] - self._offset).float()
        self._power_kw[i, 0] = float(outputs[n:].sum()) / 1000.0

    def _physics_block(self, levels, airflow_kg_per_s, minute):
        return self._advance(airflow_kg_per_s, minute, self.step_minutes)

    def _physics_step(self, levels, airflow_kg_per_s, minute):
        # One minute at a time, for the building's own setpoint loop (``setpoints_c``).
        temperature, power = self._advance(airflow_kg_per_s, minute, 1)
        return temperature[:, 0], power[:, 0]

    def _advance(self, airflow_kg_per_s, minute, t: int):
        """``t`` minutes of every instance under held airflow: ``[N, t, n]``, ``[N, t, 1]``."""
        n = self.n_zones
        index = (minute[:, None] + torch.arange(t)).view(-1)
        shape = (self._n, t, -1)
        parts = [(airflow_kg_per_s.double() * self._airflow_scale).unsqueeze(1).expand(shape)]
        if self._weather_columns:
            weather = self._table.index_select(0, index).double()[:, self._weather_columns]
            parts.append(weather.view(shape) + self._weather_offsets)
        parts.append(self._boundary.index_select(0, index).view(shape))
        if self._vr.supply is not None:
            supply = self.config.supply_air_temperature_c + self._offset
            parts.append(torch.full((self._n, t, 1), supply, dtype=torch.float64))
        values = torch.cat(parts, -1).numpy()
        times = (minute.double() * STEP_S).tolist()
        outputs = np.stack(
            [
                instance.run_block(values[i], times[i], STEP_S)
                for i, instance in enumerate(self._instances)
            ]
        )  # [N, T, outputs]
        outputs = torch.from_numpy(outputs)
        temperature = (outputs[..., :n] - self._offset).float()
        power = (outputs[..., n:].sum(-1, keepdim=True) / 1000.0).float()
        self._temperature, self._power_kw = temperature[:, -1].clone(), power[:, -1].clone()
        return temperature, power

    def _physics_temperature(self) -> torch.Tensor:
        return self._temperature.clone()

    # -- lifetime --------------------------------------------------------------------------------

    def _release(self) -> None:
        for instance in self._instances:
            instance.close()
        self._instances = []
        if self._unpacked is not None:
            shutil.rmtree(self._unpacked, ignore_errors=True)
            self._unpacked = None


def rc_fmu_env(
    parameters, *, name: str = "rc_building", fmu: str | Path | None = None, **kwargs
) -> FMUBuildingEnv:
    """Our RC building on the FMU backend, with the built-in variable mapping.

    Args:
        parameters: the :class:`~torchrl_hvac.envs.rc.RCParameters`.

    Keyword Args:
        name: the model name of the FMU built. Defaults to ``"rc_building"``.
        fmu: a prebuilt FMU of these parameters; ``None`` builds (and caches) it with
            :func:`~torchrl_hvac.envs.fmu_export.build_rc_fmu`. Defaults to ``None``.
        **kwargs: the rest of :class:`FMUBuildingEnv`'s options (weather, period, ...).
    """
    n = parameters.n_zones
    path = Path(fmu) if fmu is not None else build_rc_fmu(parameters, name)
    weather = load_weather(kwargs.pop("weather", None))
    period = Period.parse(kwargs.get("period", "train"))
    solar, internal = gain_tables(parameters, weather, period)
    boundary = {}
    for i in range(n):
        # float32 as the RC env's input table holds them, so both backends see the same inputs
        boundary[f"zone[{i + 1}].Q_solar"] = solar[:, i].astype(np.float32)
        boundary[f"zone[{i + 1}].Q_internal"] = internal[:, i].astype(np.float32)
    return FMUBuildingEnv(
        path,
        zone_temperatures=[f"zone[{i + 1}].T_air" for i in range(n)],
        airflow_inputs=[f"zone[{i + 1}].m_flow" for i in range(n)],
        max_airflow_kg_per_s=[z.max_airflow_kg_per_s for z in parameters.zones],
        supply_temperature_input="T_supply",
        weather_inputs={"T_out": "outdoor_temperature"},
        boundary_inputs=boundary,
        power_outputs=["P_electric"],
        initial_temperatures=[
            (f"zone[{i + 1}].T_start_air", f"zone[{i + 1}].T_start_mass") for i in range(n)
        ],
        weather=weather,
        **kwargs,
    )
