"""MassEstimate: the walls' temperature from an RC model, driven by what the controller reads;
ValueShaping: the bound's shadow prices of that state as a potential on the reward."""

import dataclasses

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.configs import DQNConfig
from torchrl_hvac.control import state_values
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import MassEstimate, ValueShaping, make_env
from torchrl_hvac.transforms.pipeline import zone_columns

TWO_DAYS = Period("08-03", 2)


def _mass_error(preset: str, buildings: int, steps: int, seed: int = 1) -> float:
    """The largest |estimate − the simulator's mass node| over random actions, in K."""
    base = make_building(preset, period=TWO_DAYS, seed=seed, batch_size=(buildings,))
    env = make_env(base, features="mass")
    n = base.n_zones
    generator = torch.Generator().manual_seed(seed)
    td = env.reset()
    worst = 0.0
    for _ in range(steps):
        td["action"] = torch.randint(0, env.action_spec.space.n, (buildings,), generator=generator)
        td = env.step(td)
        truth = base.state_c[:, n : 2 * n]
        estimate = td["next", keys.MASS_ESTIMATE]
        worst = max(worst, float((estimate - truth).abs().max()))
        td = env.step_mdp(td)
    return worst


@pytest.mark.parametrize("preset", ["single_zone", "four_zone"])
def test_the_mass_estimate_follows_the_simulators_mass_nodes(preset):
    """On its own building and without faults the only error is the air's path inside a step
    (taken as linear between readings): within 0.05 K over two days of random airflow, while
    the mass moves by kelvins."""
    assert _mass_error(preset, buildings=3, steps=192) < 0.05


def test_the_mass_observation_and_its_zone_columns():
    env = make_env("four_zone", period=TWO_DAYS, features="mass", seed=0, batch_size=(2,))
    check_env_specs(env, seed=0)
    td = env.rollout(8)
    # the tariff's 9 + n + 2 + n entries, then one mass column per zone
    assert td["observation"].shape == (2, 8, 9 + 4 + 2 + 4 + 4)
    mass = td["next", keys.MASS_ESTIMATE]
    assert torch.allclose(td["next", "observation"][..., -4:], (mass - 22.0) / 5.0)
    # a zone-factored network reads its estimate, its airflow and its mass
    columns = zone_columns(env, "mass")
    assert [len(zone) for zone in columns] == [3, 3, 3, 3]
    assert columns[0][-1] == 9 + 4 + 2 + 4


def test_a_reset_restarts_only_the_reset_buildings_mass():
    """A building's reset puts its mass at its reading; the others keep theirs."""
    env = make_env("single_zone", seed=0, features="mass", batch_size=(2,))
    td = env.reset()
    for _ in range(40):
        td["action"] = torch.tensor([4 % env.action_spec.space.n, 0])
        td = env.step_mdp(env.step(td))
    before = td[keys.MASS_ESTIMATE].clone()
    td.set(keys.RESET, torch.tensor([[True], [False]]))
    after = env.reset(td)
    assert torch.equal(after[keys.MASS_ESTIMATE][1], before[1])
    assert torch.equal(after[keys.MASS_ESTIMATE][0], after[keys.ESTIMATE_TEMPERATURE][0])


def test_the_mass_estimate_runs_on_energyplus_with_the_rc_preset_as_its_model():
    """On another backend the model is the RC preset of the same name (an approximation):
    a day runs, and the walls stay between the coldest and warmest air the day saw."""
    env = make_env("single_zone", "energyplus", period=Period("08-01", 1), features="mass")
    td = env.rollout(96)
    mass = td["next", keys.MASS_ESTIMATE]
    air = td["next", keys.ESTIMATE_TEMPERATURE]
    assert torch.isfinite(mass).all()
    assert (mass >= air.min() - 1.0).all() and (mass <= air.max() + 1.0).all()
    env.close()


def test_bad_uses_are_named():
    with pytest.raises(TypeError, match="expected an RCBuildingEnv"):
        MassEstimate(make_env("single_zone"))
    model = make_building("single_zone")
    with pytest.raises(RuntimeError, match="no offline use"):
        MassEstimate(model)(make_env("single_zone").reset())
    with pytest.raises(ValueError, match="features must be one of"):
        make_env("single_zone", features="walls")


@pytest.fixture(scope="module")
def two_week_values():
    env = make_building("single_zone", period=Period("07-05", 14), seed=0)
    env.reset()
    return state_values(env)


def test_the_shaping_adds_gamma_phi_next_minus_phi_across_a_reset(two_week_values):
    """Two envs on the same seed and actions: the shaped reward is the raw one plus
    γ Φ(s') − Φ(s), Φ from the raw rollout's own estimates at the building's clock, over two
    one-day episodes (the second starts from a reset)."""
    shaping = dict(cost_weight=3e-3, gamma=0.99, reference_c=23.8)
    potential = ValueShaping(two_week_values, **shaping).potential
    envs = [make_env("single_zone", period=Period("08-02", 1), features="mass", seed=3)]
    envs.append(make_env("single_zone", period=Period("08-02", 1), features="mass", seed=3))
    envs[1].append_transform(ValueShaping(two_week_values, **shaping))
    tds = [env.reset() for env in envs]
    for step in range(120):
        expected = None
        for i, env in enumerate(envs):
            tds[i]["action"] = torch.tensor(int(step % 5 == 4) * 4)  # full airflow 1 in 5
            before = potential(tds[i], env.base_env.minute_of_year) if i == 0 else None
            tds[i] = env.step(tds[i])
            if i == 0:
                after = potential(tds[i]["next"], env.base_env.minute_of_year)
                expected = tds[i]["next", "reward"].double() + 0.99 * after - before
        shaped = tds[1]["next", "reward"].double()
        assert shaped.item() == pytest.approx(expected.item(), abs=1e-7)
        for i, env in enumerate(envs):
            tds[i] = env.step_mdp(tds[i])
            if tds[i]["done"].all():
                tds[i] = env.reset()
    assert step > 96  # the second episode ran


def test_the_shaping_checks_its_table_and_discount(two_week_values):
    with pytest.raises(ValueError, match=r"\[7, 96, 2 \* zones\]"):
        bad = dataclasses.replace(two_week_values, table=two_week_values.table[:, :48])
        ValueShaping(bad, cost_weight=1e-3, gamma=0.99)
    with pytest.raises(ValueError, match="gamma must be in"):
        ValueShaping(two_week_values, cost_weight=1e-3, gamma=1.5)
    with pytest.raises(ValueError, match="scale must be > 0, got 0.0"):
        ValueShaping(two_week_values, cost_weight=1e-3, gamma=0.99, scale=0.0)
    with pytest.raises(ValueError, match="value_shaping needs features='mass'"):
        DQNConfig(preset="single_zone", features="tariff", value_shaping=True)
    with pytest.raises(ValueError, match="shaping_scale must be > 0, got -1"):
        DQNConfig(preset="single_zone", features="mass", value_shaping=True, shaping_scale=-1)


def test_the_shaping_scale_multiplies_the_potential(two_week_values):
    env = make_env("single_zone", period=Period("08-03", 1), features="mass", seed=1)
    td, clock = env.reset(), env.base_env.minute_of_year
    one, three = (
        ValueShaping(two_week_values, cost_weight=3e-3, gamma=0.99, scale=scale).potential(
            td, clock
        )
        for scale in (1.0, 3.0)
    )
    assert one.abs().item() > 0
    assert three.item() == pytest.approx(3 * one.item(), rel=1e-12)
