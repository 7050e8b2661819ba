"""MassEstimate: the walls' temperature from an RC model, driven by what the controller reads."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import MassEstimate, make_env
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
