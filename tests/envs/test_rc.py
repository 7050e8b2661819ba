"""Physics of the RC network: analytic steady state, exact step, energy balance, monotonicity."""

import dataclasses

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, Weather, make_building
from torchrl_hvac.envs.presets import preset_parameters
from torchrl_hvac.envs.rc import AIR_HEAT_CAPACITY_J_PER_KG_K, RCNetwork, ZoneParameters
from torchrl_hvac.modules import OnOffController


def network(preset="four_zone", levels=2):
    parameters = preset_parameters(preset)
    top = torch.tensor([z.max_airflow_kg_per_s for z in parameters.zones])
    return RCNetwork(parameters, top[:, None] * torch.linspace(0, 1, levels)[None, :])


def test_steady_state_matches_the_hand_solved_two_node_balance():
    net = network("single_zone")
    zone = net.parameters.zones[0]
    t_out, t_supply, q_air, q_mass = 32.0, 10.0, 800.0, 1200.0
    fan = zone.max_airflow_kg_per_s * AIR_HEAT_CAPACITY_J_PER_KG_K
    hw, he, ham = (
        zone.window_conductance_w_per_k,
        zone.envelope_conductance_w_per_k,
        zone.air_mass_conductance_w_per_k,
    )
    # air:  (hw + ham + fan) Ta - ham Tm = hw To + fan Ts + qa
    # mass: -ham Ta + (ham + he) Tm      = he To + qm
    a11, a12, b1 = hw + ham + fan, -ham, hw * t_out + fan * t_supply + q_air
    a21, a22, b2 = -ham, ham + he, he * t_out + q_mass
    det = a11 * a22 - a12 * a21
    expected = torch.tensor(
        [(b1 * a22 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det], dtype=torch.float64
    )

    w = torch.tensor([[t_out, t_supply, q_air, q_mass]])
    x = torch.tensor([[25.0, 25.0]])
    on = torch.ones(1, 1, dtype=torch.int64)
    for _ in range(40_000):  # ~28 days: many times the slowest time constant
        x, _ = net.step(x, w, on)
    assert torch.allclose(x[0].double(), expected, atol=2e-3)
    analytic = net.steady_state(torch.tensor([zone.max_airflow_kg_per_s]), w[0])
    assert torch.allclose(analytic, expected, atol=1e-9)


def _rk4_step(k, b, capacitance, x, w, dt=60.0, substeps=600):
    """Fine RK4 integration of C ẋ = K x + L w; returns the end and mean states."""
    h = dt / substeps
    f = lambda s: (k @ s + b @ w) / capacitance  # noqa: E731
    integral = torch.zeros_like(x)
    for _ in range(substeps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        new = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        integral = integral + h / 2 * (x + new)
        x = new
    return x, integral / dt


def test_exact_step_matches_fine_integration_and_energy_balances():
    net = network("four_zone")
    n = 4
    generator = torch.Generator().manual_seed(0)
    x0 = 20 + 10 * torch.rand(2 * n, generator=generator, dtype=torch.float64)
    w = torch.cat(
        [
            torch.tensor([35.0, 10.0], dtype=torch.float64),
            500 * torch.rand(2 * n, generator=generator, dtype=torch.float64),
        ]
    )
    levels = torch.tensor([[1, 0, 1, 1]])
    airflow = net.airflow_levels_kg_per_s[torch.arange(n), levels[0]].double()
    k, b = net.heat_flow_matrices(airflow)
    end_rk4, mean_rk4 = _rk4_step(k, b, net.capacitances(), x0, w)

    end, cooling = net.step(x0.float()[None], w.float()[None], levels)
    cooling_rk4 = airflow * AIR_HEAT_CAPACITY_J_PER_KG_K * (mean_rk4[:n] - 10.0)
    assert torch.allclose(end[0].double(), end_rk4, atol=1e-4)
    assert torch.allclose(cooling[0].double(), cooling_rk4, rtol=1e-4, atol=0.05)

    # Stored energy change = envelope exchange + gains − heat the fan coils removed.
    stored = (net.capacitances() * (end[0].double() - x0)).sum()
    par = net.parameters
    envelope = sum(
        z.window_conductance_w_per_k * (w[0] - mean_rk4[i])
        + z.envelope_conductance_w_per_k * (w[0] - mean_rk4[n + i])
        for i, z in enumerate(par.zones)
    )
    balance = 60.0 * (envelope + w[2:].sum() - cooling[0].double().sum())
    assert abs(stored - balance) / abs(stored) < 1e-4


def test_all_action_gemm_equals_per_building_matrices():
    net = network("four_zone")
    generator = torch.Generator().manual_seed(1)
    x = 20 + 10 * torch.rand(64, 8, generator=generator)
    w = torch.cat([torch.full((64, 2), 30.0), 300 * torch.rand(64, 8, generator=generator)], 1)
    levels = torch.randint(0, 2, (64, 4), generator=generator)
    end, cooling = net.step(x, w, levels)
    reference = torch.einsum(
        "nij,nj->ni", net.transition[net.joint_action(levels)], torch.cat([x, w], 1)
    )
    assert torch.allclose(torch.cat([end, cooling], 1), reference, atol=1e-3)


@pytest.mark.parametrize("levels", [2, 3])
def test_more_airflow_never_warms_a_zone(levels):
    net = network("four_zone", levels)
    generator = torch.Generator().manual_seed(2)
    combos = levels**4
    x = 15 + 20 * torch.rand(combos, 8, generator=generator)
    w = torch.cat(
        [
            torch.full((combos, 1), 38.0),
            torch.full((combos, 1), 10.0),
            800 * torch.rand(combos, 8, generator=generator),
        ],
        1,
    )
    digits = (torch.arange(combos)[:, None] // net.radix) % levels
    base, _ = net.step(x, w, digits)
    for zone in range(4):
        more = digits.clone()
        can_raise = more[:, zone] < levels - 1
        more[can_raise, zone] += 1
        raised, _ = net.step(x, w, more)
        assert (raised[can_raise] <= base[can_raise] + 1e-4).all()
        assert (raised[can_raise, zone] < base[can_raise, zone]).all()


def test_more_airflow_never_warms_a_zone_over_a_day():
    env = make_building(
        "four_zone",
        batch_size=(2,),
        period=Period(start="08-01", days=1),
        initial_temperature_range_c=(23.0, 23.0),
        seed=0,
    )
    td = env.reset()
    policy = torch.tensor([[0, 0, 0, 0], [0, 1, 0, 1]])
    temps = []
    for _ in range(96):
        td = env.step(td.set("action", policy))["next"]
        temps.append(td[keys.minute_series(keys.TRUE_TEMPERATURE)])
    temps = torch.cat(temps, 1).transpose(0, 1)  # [minutes, 2, 4]
    assert (temps[:, 1] <= temps[:, 0] + 1e-4).all()
    assert (temps[:, 1, 1] < temps[:, 0, 1] - 5).any()


def test_negative_capacitance_is_a_clear_error():
    zone = preset_parameters("single_zone").zones[0]
    with pytest.raises(ValueError, match=r"air_capacitance_j_per_k must be > 0, got -1"):
        dataclasses.replace(zone, air_capacitance_j_per_k=-1.0)
    with pytest.raises(ValueError, match="window_conductance_w_per_k must be >= 0"):
        ZoneParameters(1.0, 1.0, 1.0, 1.0, 1.0, -3.0, (), 1.0)


def test_too_many_joint_actions_is_a_clear_error():
    with pytest.raises(ValueError, match=r"9 airflow levels on 4 zones give 6561.*at most 4096"):
        network("four_zone", levels=9)


class _ThreeControllers(torch.nn.Module):
    """Building 0 free-floats, building 1 runs at full airflow, building 2 under ON-OFF."""

    def __init__(self, n):
        super().__init__()
        self.onoff = OnOffController(n)

    def forward(self, temperature, airflow):
        td = TensorDict({keys.SENSOR_TEMPERATURE: temperature[2:], keys.AIRFLOW: airflow[2:]}, [1])
        onoff = self.onoff(td)[keys.ACTION]
        return torch.cat([torch.zeros_like(onoff), torch.ones_like(onoff), onoff])


@pytest.mark.parametrize(
    "preset", [pytest.param("single_zone", marks=pytest.mark.slow), "four_zone"]
)
def test_presets_meet_their_design_targets(preset):
    """Free-floating zones overheat, full airflow holds the hottest hour, ON-OFF (every minute)
    keeps θ < 1 % at the weekly share of the August cost docs/buildings.md reports."""
    env = make_building(
        preset, batch_size=(3,), period=Period(start="08-01", days=7), seed=0, step_minutes=1
    )
    policy = TensorDictModule(
        _ThreeControllers(env.n_zones),
        in_keys=[keys.SENSOR_TEMPERATURE, keys.AIRFLOW],
        out_keys=[keys.ACTION],
    )
    with torch.no_grad():
        td = env.rollout(7 * 1440, policy, break_when_any_done=False)
    truth = td["next", keys.TRUE_TEMPERATURE]  # [3, T, n]
    hottest = td["next", keys.OUTDOOR_TEMPERATURE][0, :, 0].argmax()
    assert truth[0].max() > 35.0
    assert ((truth[1, hottest] >= 19.0) & (truth[1, hottest] <= 24.0)).all()
    last = td[2, -1]["next"]
    theta = 100 * last[keys.KPI_VIOLATION_MINUTES] / last[keys.KPI_MINUTES]
    assert (theta < 1.0).all()
    # The week's energy is the sum of its minutes' power; its cost is within 25 % of 7/31 of
    # the August ON-OFF cost of docs/buildings.md (213.1 $ and 211.7 $; 51.3 $ and 50.7 $ here).
    power_kw = td[2]["next", keys.POWER].double()
    assert last[keys.KPI_ENERGY].item() == pytest.approx(power_kw.sum().item() / 60.0, rel=1e-6)
    august = {"single_zone": 213.1, "four_zone": 211.7}[preset]
    assert last[keys.KPI_COST].item() == pytest.approx(august * 7 / 31, rel=0.25)


def test_constant_weather_without_sun_has_no_solar_gain():
    env = make_building("single_zone", weather=Weather.constant(25.0), period="august", seed=0)
    assert torch.all(env._inputs[:, 2:] >= 0)
    internal = 0.5 * 100.0 * torch.tensor([2.0, 15.0])  # unoccupied, occupied: air share
    assert set(env._inputs[:, 2].unique().tolist()) == set(internal.tolist())
