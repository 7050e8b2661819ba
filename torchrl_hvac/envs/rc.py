"""A batched resistance-capacitance (RC) thermal network of a multi-zone building, in torch.

Each zone has two thermal nodes: the zone air (with furnishings) and the envelope/structure
mass. Heat flows (W):

* air ↔ outdoors through windows and infiltration, ``window_conductance_w_per_k``;
* mass ↔ outdoors through opaque walls and roof, ``envelope_conductance_w_per_k``;
* air ↔ mass over interior surfaces, ``air_mass_conductance_w_per_k``;
* air ↔ air of adjacent zones through partitions and doors, ``RCParameters.adjacency``;
* solar gains ``SHGC · Σ window area · facade irradiance`` and internal gains (people, lights,
  equipment on an office schedule), split between air and mass;
* the fan coil: ``ṁ · c_p · (T_supply − T_air)``, with ``ṁ`` the chosen airflow level.

With inputs held over each minute, the network is linear, ``ẋ = A(ṁ) x + B(ṁ) w``. A minute is
solved exactly (zero-order hold): one augmented matrix exponential per joint action, precomputed
at construction, maps ``[x₀; w]`` to both the end state and the exact mean state over the minute
(used for the cooling power). A block of T minutes under one action is the same map unrolled:
:meth:`RCNetwork.block_transition` composes it into one matrix per joint action from
``[x₀; w₁ … w_T]`` to every minute's zone air temperature and cooling, so the env advances a
whole control step with one matrix product per joint action in use.

Electric power is ``Σᵢ ṁᵢ c_p (T̄_airᵢ − T_supply) / COP + fan power``, the fan drawing
``fan_power_w_per_kg_per_s · ṁ``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import torch

from torchrl_hvac.envs.building import BuildingConfig, BuildingEnv
from torchrl_hvac.envs.period import Period
from torchrl_hvac.envs.tariff import TimeOfUseTariff
from torchrl_hvac.envs.weather import Weather

AIR_HEAT_CAPACITY_J_PER_KG_K = 1005.0
MAX_JOINT_ACTIONS = 4096


@dataclass(frozen=True)
class Window:
    """A window on a facade.

    Args:
        azimuth_deg: the direction the facade faces, compass degrees (0 N, 90 E, 180 S, 270 W).
        area_m2: glazed area.
    """

    azimuth_deg: float
    area_m2: float


@dataclass(frozen=True)
class ZoneParameters:
    """Lumped thermal parameters of one zone, in SI units.

    Args:
        floor_area_m2: floor area (scales the internal gains).
        air_capacitance_j_per_k: heat capacity of the zone air and furnishings.
        mass_capacitance_j_per_k: heat capacity of the envelope and structure.
        air_mass_conductance_w_per_k: air ↔ mass, over interior surfaces.
        envelope_conductance_w_per_k: mass ↔ outdoors, through opaque walls and roof.
        window_conductance_w_per_k: air ↔ outdoors, through glazing and infiltration.
        windows: the zone's windows.
        max_airflow_kg_per_s: the fan coil's airflow at the highest level.
    """

    floor_area_m2: float
    air_capacitance_j_per_k: float
    mass_capacitance_j_per_k: float
    air_mass_conductance_w_per_k: float
    envelope_conductance_w_per_k: float
    window_conductance_w_per_k: float
    windows: tuple[Window, ...]
    max_airflow_kg_per_s: float

    def __post_init__(self):
        for name in (
            "floor_area_m2",
            "air_capacitance_j_per_k",
            "mass_capacitance_j_per_k",
            "max_airflow_kg_per_s",
        ):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"zone {name} must be > 0, got {value}")
        for name in (
            "air_mass_conductance_w_per_k",
            "envelope_conductance_w_per_k",
            "window_conductance_w_per_k",
        ):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"zone {name} must be >= 0, got {value}")
        for window in self.windows:
            if window.area_m2 < 0:
                raise ValueError(f"window area must be >= 0, got {window.area_m2}")


@dataclass(frozen=True)
class RCParameters:
    """A building: its zones and what couples them.

    Args:
        zones: one :class:`ZoneParameters` per zone.

    Keyword Args:
        adjacency: ``(i, j, conductance_w_per_k)`` between the air nodes of zones ``i`` and
            ``j``. Defaults to ``()``.
        solar_heat_gain_coefficient: share of facade irradiance that enters through windows.
            Defaults to ``0.4``.
        solar_to_air_fraction: share of solar gains that heats the air directly (the rest
            heats the mass). Defaults to ``0.3``.
        internal_gain_occupied_w_per_m2: people, lights and equipment when occupied.
            Defaults to ``15.0``.
        internal_gain_unoccupied_w_per_m2: standby loads otherwise. Defaults to ``2.0``.
        occupied_hours: ``(start, end)`` of occupancy on weekdays, end excluded.
            Defaults to ``(8, 18)``.
        internal_to_air_fraction: convective share of internal gains. Defaults to ``0.5``.
        cooling_cop: coefficient of performance of the chiller feeding the fan coils.
            Defaults to ``3.0``.
        fan_power_w_per_kg_per_s: fan electric power per unit airflow. Defaults to ``500.0``.
    """

    zones: tuple[ZoneParameters, ...]
    adjacency: tuple[tuple[int, int, float], ...] = ()
    solar_heat_gain_coefficient: float = 0.4
    solar_to_air_fraction: float = 0.3
    internal_gain_occupied_w_per_m2: float = 15.0
    internal_gain_unoccupied_w_per_m2: float = 2.0
    occupied_hours: tuple[float, float] = (8.0, 18.0)
    internal_to_air_fraction: float = 0.5
    cooling_cop: float = 3.0
    fan_power_w_per_kg_per_s: float = 500.0

    def __post_init__(self):
        if not self.zones:
            raise ValueError("a building needs at least one zone, got zones=()")
        n = len(self.zones)
        for i, j, conductance in self.adjacency:
            if not (0 <= i < n and 0 <= j < n and i != j):
                raise ValueError(f"adjacency ({i}, {j}) must name two different zones in [0, {n})")
            if conductance < 0:
                raise ValueError(
                    f"adjacency ({i}, {j}) conductance must be >= 0, got {conductance}"
                )
        for name in (
            "solar_heat_gain_coefficient",
            "solar_to_air_fraction",
            "internal_to_air_fraction",
        ):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if not self.cooling_cop > 0:
            raise ValueError(f"cooling_cop must be > 0, got {self.cooling_cop}")
        for name in (
            "internal_gain_occupied_w_per_m2",
            "internal_gain_unoccupied_w_per_m2",
            "fan_power_w_per_kg_per_s",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    @property
    def n_zones(self) -> int:
        return len(self.zones)


def gain_tables(
    parameters: RCParameters, weather: Weather, period: Period
) -> tuple[np.ndarray, np.ndarray]:
    """Solar gains through the windows and internal gains of each zone of ``parameters``, every
    minute of the year.

    Returns:
        ``(solar, internal)``, each ``[525600, n]`` in W (float64).
    """
    par = parameters
    hour, day_of_week = period.calendar()
    start, end = par.occupied_hours
    occupied = (day_of_week < 5) & (hour >= start) & (hour < end)
    gain_w_per_m2 = np.where(
        occupied, par.internal_gain_occupied_w_per_m2, par.internal_gain_unoccupied_w_per_m2
    )
    facade_cache: dict[float, np.ndarray] = {}
    solar_columns, internal_columns = [], []
    for zone in par.zones:
        solar = np.zeros_like(hour)
        for window in zone.windows:
            if window.azimuth_deg not in facade_cache:
                facade_cache[window.azimuth_deg] = weather.minutely_facade_irradiance(
                    window.azimuth_deg
                )
            solar = solar + window.area_m2 * facade_cache[window.azimuth_deg]
        solar_columns.append(par.solar_heat_gain_coefficient * solar)
        internal_columns.append(zone.floor_area_m2 * gain_w_per_m2)
    return np.stack(solar_columns, -1), np.stack(internal_columns, -1)


@dataclass
class RCNetwork:
    """The continuous and exactly discretised linear system of an :class:`RCParameters`.

    The state is ``x = [T_air(1..n), T_mass(1..n)]`` and the inputs are
    ``w = [T_out, T_supply, q_air(1..n), q_mass(1..n)]`` (°C and W).

    Args:
        parameters: the building.
        airflow_levels_kg_per_s: ``[n, m]`` airflow of each level of each zone.

    Keyword Args:
        step_s: the discretisation step. Defaults to ``60.0``.
        dtype: precision of the stored transition and of :meth:`step` (the discretisation
            itself is always computed in float64). Defaults to ``torch.float32``.

    Examples:
        >>> import torch
        >>> from torchrl_hvac.envs.rc import RCNetwork
        >>> from torchrl_hvac.envs.presets import preset_parameters
        >>> net = RCNetwork(preset_parameters("four_zone"), torch.tensor([[0.0, 0.3]] * 4))
        >>> tuple(net.transition.shape)  # 2**4 joint actions: [x_end; cooling] from [x; w]
        (16, 12, 18)
    """

    parameters: RCParameters
    airflow_levels_kg_per_s: torch.Tensor
    step_s: float = 60.0
    dtype: torch.dtype = torch.float32
    transition: torch.Tensor = field(init=False)
    radix: torch.Tensor = field(init=False)

    def __post_init__(self):
        n, m = self.airflow_levels_kg_per_s.shape
        combos = m**n
        if combos > MAX_JOINT_ACTIONS:
            raise ValueError(
                f"{m} airflow levels on {n} zones give {combos} joint actions; the exact "
                f"discretisation precomputes one matrix per joint action and supports at most "
                f"{MAX_JOINT_ACTIONS}"
            )
        self.radix = m ** torch.arange(n)
        airflows = self._joint_airflows()
        self.transition = torch.stack([self._discretise(a) for a in airflows]).to(self.dtype)
        rows = self.transition.shape[1]
        # All joint actions in one GEMM, then each building picks its row block: much faster
        # than gathering per-building matrices for a batched product while combos are few.
        self._all_actions = self.transition.reshape(combos * rows, -1).T.contiguous()
        self._buffer = torch.empty(0, dtype=self.dtype)

    @property
    def n_states(self) -> int:
        return 2 * self.parameters.n_zones

    @property
    def n_inputs(self) -> int:
        return 2 + 2 * self.parameters.n_zones

    def capacitances(self) -> torch.Tensor:
        """Heat capacities of ``x``'s nodes, ``[2n]`` in J/K."""
        zones = self.parameters.zones
        return torch.tensor(
            [z.air_capacitance_j_per_k for z in zones]
            + [z.mass_capacitance_j_per_k for z in zones],
            dtype=torch.float64,
        )

    def heat_flow_matrices(
        self, airflow_kg_per_s: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(K, L)`` such that the heat flow into each node is ``K x + L w`` (W)."""
        zones, n = self.parameters.zones, self.parameters.n_zones
        k = torch.zeros(2 * n, 2 * n, dtype=torch.float64)
        b = torch.zeros(2 * n, self.n_inputs, dtype=torch.float64)

        def couple(i: int, j: int, conductance: float) -> None:
            k[i, i] -= conductance
            k[j, j] -= conductance
            k[i, j] += conductance
            k[j, i] += conductance

        for i, zone in enumerate(zones):
            air, mass = i, n + i
            couple(air, mass, zone.air_mass_conductance_w_per_k)
            fan = float(airflow_kg_per_s[i]) * AIR_HEAT_CAPACITY_J_PER_KG_K
            k[air, air] -= zone.window_conductance_w_per_k + fan
            b[air, 0] += zone.window_conductance_w_per_k
            b[air, 1] += fan
            b[air, 2 + i] = 1.0
            k[mass, mass] -= zone.envelope_conductance_w_per_k
            b[mass, 0] += zone.envelope_conductance_w_per_k
            b[mass, 2 + n + i] = 1.0
        for i, j, conductance in self.parameters.adjacency:
            couple(i, j, conductance)
        return k, b

    def _discretise(self, airflow_kg_per_s: torch.Tensor) -> torch.Tensor:
        """Rows mapping ``[x₀; w]`` to ``[x_end (2n); cooling power per zone (n), W]``."""
        k, b = self.heat_flow_matrices(airflow_kg_per_s)
        inverse_c = 1.0 / self.capacitances()
        a, bw = inverse_c[:, None] * k, inverse_c[:, None] * b
        s, p, n = self.n_states, self.n_inputs, self.parameters.n_zones
        # Augmented state [x; w; ∫x]: d/dt = [[A, B, 0], [0, 0, 0], [I, 0, 0]].
        augmented = torch.zeros(2 * s + p, 2 * s + p, dtype=torch.float64)
        augmented[:s, :s] = a
        augmented[:s, s : s + p] = bw
        augmented[s + p :, :s] = torch.eye(s, dtype=torch.float64)
        exp = torch.linalg.matrix_exp(augmented * self.step_s)
        end = exp[:s, : s + p]
        mean_air = exp[s + p : s + p + n, : s + p] / self.step_s
        # Cooling of zone i: ṁᵢ c_p (T̄_airᵢ − T_supply), linear in [x₀; w] too.
        fan = (airflow_kg_per_s * AIR_HEAT_CAPACITY_J_PER_KG_K)[:, None]
        supply = torch.zeros(n, s + p, dtype=torch.float64)
        supply[:, s + 1] = 1.0
        return torch.cat([end, fan * (mean_air - supply)], 0)

    def steady_state(self, airflow_kg_per_s: torch.Tensor, inputs: torch.Tensor) -> torch.Tensor:
        """The equilibrium ``x*`` with ``K x* + L w = 0`` under constant airflow and inputs."""
        k, b = self.heat_flow_matrices(airflow_kg_per_s)
        return torch.linalg.solve(k, -b @ inputs.double())

    def joint_action(self, levels: torch.Tensor) -> torch.Tensor:
        """Index of the joint action of per-zone ``levels`` ``[N, n]``."""
        return (levels * self.radix).sum(-1)

    def step(self, x: torch.Tensor, w: torch.Tensor, levels: torch.Tensor):
        """One exact step for states ``[N, 2n]``, inputs ``[N, p]`` and levels ``[N, n]``.

        Returns:
            ``(x_end [N, 2n], cooling_w [N, n])``, the end state and each zone's mean
            cooling power over the step.
        """
        z = torch.cat((x, w), 1)
        combos, rows, _ = self.transition.shape
        combo = self.joint_action(levels)
        if combos <= 64:
            count = z.shape[0]
            if self._buffer.shape != (count, combos * rows):
                self._buffer = torch.empty(count, combos * rows, dtype=self.dtype)
            torch.mm(z, self._all_actions, out=self._buffer)
            picked = torch.arange(count) * combos + combo
            out = self._buffer.view(count * combos, rows).index_select(0, picked)
        else:
            out = torch.bmm(self.transition[combo], z.unsqueeze(-1)).squeeze(-1)
        return out[:, : self.n_states], out[:, self.n_states :]

    def block_transition(self, minutes: int) -> torch.Tensor:
        """The exact map of ``minutes`` minutes under one joint action, per joint action.

        Row blocks: the zone air temperature after each minute (``T·n``), the mass
        temperatures after the last (``n``) and each minute's mean cooling power (``T·n``, W);
        columns: ``[x₀ (2n); w of minute 1 (p); …; w of minute T (p)]``. Composed in float64
        from the one-minute transition, stored in the network's ``dtype``.

        Returns:
            ``[m**n, (2T + 1)·n, 2n + T·p]``.
        """
        one = torch.stack(
            [self._discretise(a) for a in self._joint_airflows()]
        )  # float64 [C, 3n, s + p]
        s, p, n = self.n_states, self.n_inputs, self.parameters.n_zones
        a, b = one[:, :s, :s], one[:, :s, s:]
        cx, cw = one[:, s:, :s], one[:, s:, s:]
        combos, columns = one.shape[0], s + minutes * p
        state = torch.zeros(combos, s, columns, dtype=torch.float64)
        state[:, :, :s] = torch.eye(s, dtype=torch.float64)
        air, cooling = [], []
        for t in range(minutes):
            inputs = slice(s + t * p, s + (t + 1) * p)
            cool = cx @ state
            cool[:, :, inputs] += cw
            cooling.append(cool)
            state = a @ state
            state[:, :, inputs] += b
            air.append(state[:, :n])
        rows = torch.cat([*air, state[:, n:], *cooling], 1)
        return rows.to(self.dtype)

    def _joint_airflows(self) -> torch.Tensor:
        """Per-zone airflow of every joint action, ``[m**n, n]`` (float64)."""
        n, m = self.airflow_levels_kg_per_s.shape
        digits = (torch.arange(m**n)[:, None] // self.radix) % m
        return self.airflow_levels_kg_per_s.double()[torch.arange(n), digits]

    def advance(
        self, block: torch.Tensor, x: torch.Tensor, w: torch.Tensor, levels: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """T exact minutes under held ``levels`` ``[N, n]`` with a :meth:`block_transition`.

        Args:
            block: ``block_transition(T)`` transposed, ``[m**n, 2n + T·p, (2T + 1)·n]``.
            x: start states ``[N, 2n]``.
            w: the inputs of the T minutes ``[N, T, p]``.
            levels: per-zone airflow levels ``[N, n]``.

        Returns:
            ``(air [N, T, n], x_end [N, 2n], cooling_w [N, T, n])``.
        """
        count, minutes = w.shape[0], w.shape[1]
        n = self.parameters.n_zones
        z = torch.cat((x, w.reshape(count, -1)), 1)
        combo = self.joint_action(levels)
        if count <= 16:
            out = torch.bmm(z.unsqueeze(1), block.index_select(0, combo)).squeeze(1)
        else:  # one GEMM per joint action in use, not one matrix copy per building
            out = torch.empty(count, block.shape[-1], dtype=z.dtype)
            for action in torch.unique(combo).tolist():
                index = (combo == action).nonzero().squeeze(-1)
                out.index_copy_(0, index, z.index_select(0, index) @ block[action])
        air = out[:, : minutes * n].view(count, minutes, n)
        x_end = torch.cat((air[:, -1], out[:, minutes * n : (minutes + 1) * n]), 1)
        cooling = out[:, (minutes + 1) * n :].view(count, minutes, n)
        return air, x_end, cooling

    def input_table(
        self, weather: Weather, period: Period, supply_air_c: float, *, weather_delay: int = 0
    ) -> torch.Tensor:
        """Inputs ``w`` for every minute of the year, ``[525600, p]`` (float32, as stored).

        ``weather_delay`` minutes shift the weather (outdoor temperature and the sun's gains)
        later, so row t holds the weather of minute ``t − weather_delay`` and the scheduled
        internal gains of minute t: with a day's delay, the persistence forecast a
        controller without a weather service would make.
        """
        par = self.parameters
        solar, internal = gain_tables(par, weather, period)
        outdoor = weather.minutely_outdoor_temperature()
        if weather_delay:
            solar = np.roll(solar, weather_delay, axis=0)
            outdoor = np.roll(outdoor, weather_delay, axis=0)
        air = par.solar_to_air_fraction * solar + par.internal_to_air_fraction * internal
        mass = (1 - par.solar_to_air_fraction) * solar + (
            1 - par.internal_to_air_fraction
        ) * internal
        columns = [outdoor[:, None], np.full_like(outdoor, supply_air_c)[:, None], air, mass]
        return torch.from_numpy(np.concatenate(columns, axis=-1)).float()

    def electric_power_kw(
        self, airflow_kg_per_s: torch.Tensor, cooling_w: torch.Tensor
    ) -> torch.Tensor:
        """Mean electric power ``[..., 1]`` in kW of chiller and fans over a step, from
        ``airflow_kg_per_s`` and ``cooling_w`` ``[..., n]`` (broadcast)."""
        electric_w = (
            cooling_w.clamp_min(0.0) / self.parameters.cooling_cop
            + self.parameters.fan_power_w_per_kg_per_s * airflow_kg_per_s
        )
        return electric_w.sum(-1, keepdim=True) / 1000.0


class RCBuildingEnv(BuildingEnv):
    """The RC-network building as a batched TorchRL env: the embedded default backend.

    Observations, action, reward, KPIs, start state and episode end are those of
    :class:`~torchrl_hvac.envs.building.BuildingEnv` (its env card). The physics is the exact
    one-minute discretisation of the two-node-per-zone RC network described in this module,
    unrolled over the step's T minutes into one matrix per joint action
    (:meth:`RCNetwork.block_transition`); the thermal parameters are an
    :class:`RCParameters` in SI units. Presets:
    :func:`~torchrl_hvac.envs.make_building` ``("single_zone")`` and ``("four_zone")``.

    Args:
        parameters: the building.

    Keyword Args:
        weather: weather name, EPW path or :class:`Weather`. Defaults to Fresno, CA TMY3.
        tariff: electricity price. Defaults to :class:`TimeOfUseTariff` ``()``.
        period: ``"train"``, ``"august"`` or a :class:`Period`. Defaults to ``"train"``.
        config: shared settings. Defaults to :class:`BuildingConfig` ``()``.
        batch_size: the batch of buildings. Defaults to ``()``.
        seed: seed of the env's generator. Defaults to ``None``.
        dtype: precision of the thermal state and the step. ``torch.float32`` (fast) drifts
            from the exact solution by a few 1e-4 K per simulated day through rounding;
            ``torch.float64`` is the reference the FMU backend is checked against.
            Observations are float32 either way. Defaults to ``torch.float32``.
        step_minutes: T, minutes per step. Defaults to ``None`` (the control step).
        fused: advance a step with the composed block matrix (one product per joint action);
            ``False`` loops over T one-minute products instead (same physics, the reference
            ``benchmarks/env_throughput.py`` compares against). Defaults to ``True``.

    Examples:
        >>> from torchrl_hvac.envs import make_building
        >>> env = make_building("four_zone", batch_size=(2,), period="august", seed=0)
        >>> td = env.rollout(3)  # three 15-minute control steps
        >>> td["next", "truth", "zone_temperature"].shape
        torch.Size([2, 3, 4])
        >>> td["next", "minutes", "truth", "zone_temperature"].shape
        torch.Size([2, 3, 15, 4])
    """

    def __init__(
        self,
        parameters: RCParameters,
        *,
        weather: str | Weather | None = None,
        tariff: TimeOfUseTariff | None = None,
        period: str | Period = "train",
        config: BuildingConfig | None = None,
        batch_size: tuple[int, ...] | torch.Size = (),
        seed: int | None = None,
        dtype: torch.dtype = torch.float32,
        step_minutes: int | None = None,
        fused: bool = True,
    ):
        self.parameters = parameters
        super().__init__(
            parameters.n_zones,
            torch.tensor([z.max_airflow_kg_per_s for z in parameters.zones]),
            weather=weather,
            tariff=tariff,
            period=period,
            config=config,
            batch_size=batch_size,
            seed=seed,
            step_minutes=step_minutes,
        )
        self.network = RCNetwork(parameters, self.airflow_levels_kg_per_s, dtype=dtype)
        # At T = 1 the block is the one-minute step itself (RCNetwork.step).
        self.fused = bool(fused) and self.step_minutes > 1
        self._block = (
            self.network.block_transition(self.step_minutes).transpose(1, 2).contiguous()
            if self.fused
            else None
        )
        self._supply_air_c = self.config.supply_air_temperature_c
        self._inputs = self.network.input_table(self.weather, self.period, self._supply_air_c)
        self._inputs = self._inputs.to(dtype)
        low, high = self.config.initial_temperature_range_c
        self._x = torch.full((self._n, self.network.n_states), 0.5 * (low + high), dtype=dtype)
        self._cooling_w = torch.zeros(self._n, self.n_zones, dtype=dtype)

    @property
    def state_c(self) -> torch.Tensor:
        """Current node temperatures ``[N, 2n]`` (air nodes first), flat over the batch."""
        return self._x

    @property
    def inputs(self) -> torch.Tensor:
        """The network inputs ``w`` of every minute of the year, ``[525600, p]``: the table
        the env steps with (:meth:`~torchrl_hvac.envs.rc.RCNetwork.input_table`; the env's
        own, not a copy)."""
        return self._inputs

    @property
    def cooling_w(self) -> torch.Tensor:
        """Mean cooling power per zone over the last step ``[N, n]``, in W."""
        return self._cooling_w

    def _physics_reset(self, index: torch.Tensor, temperature_c: torch.Tensor) -> None:
        nodes = torch.cat([temperature_c, temperature_c], -1).to(self._x.dtype)
        self._x = self._x.index_copy(0, index, nodes)

    def _physics_block(self, levels, airflow_kg_per_s, minute):
        if self._block is None:
            return super()._physics_block(levels, airflow_kg_per_s, minute)
        t = self.step_minutes
        index = (minute[:, None] + torch.arange(t)).view(-1)
        w = self._inputs.index_select(0, index).view(self._n, t, -1)
        air, self._x, cooling = self.network.advance(self._block, self._x, w, levels)
        self._cooling_w = cooling[:, -1]
        power = self.network.electric_power_kw(airflow_kg_per_s.unsqueeze(1), cooling)
        return air.float(), power.float()

    def _physics_step(self, levels, airflow_kg_per_s, minute):
        w = self._inputs.index_select(0, minute)
        self._x, self._cooling_w = self.network.step(self._x, w, levels)
        power = self.network.electric_power_kw(airflow_kg_per_s, self._cooling_w)
        return self._x[:, : self.n_zones].float(), power.float()

    def _physics_temperature(self) -> torch.Tensor:
        return self._x[:, : self.n_zones].float()


def parameter_names() -> list[str]:
    """Fields of :class:`RCParameters` that :func:`~torchrl_hvac.envs.make_building` overrides."""
    return [f.name for f in fields(RCParameters)]
