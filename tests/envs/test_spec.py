"""Bring-your-own buildings: BuildingSpec through make_building, make_env, evaluate, pretrain and
the CLI, on an EnergyPlus reference building (pyenergyplus.dataset) with thermostat actuation."""

import json

import pytest
import torch

from torchrl_hvac import keys
from torchrl_hvac.cli import main
from torchrl_hvac.configs import QNetConfig
from torchrl_hvac.envs import BuildingSpec, Period, make_building
from torchrl_hvac.envs.spec import building_name, building_zones, resolve_building
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.modules import QNet, save_checkpoint
from torchrl_hvac.transforms import IIDFault, make_env

DAY = Period("08-01", 1)
OPTIONS = {"zones": ["Core_ZN"], "actuation": "setpoint", "setpoints_c": [26.0, 22.0]}


def office(**changes) -> BuildingSpec:
    fields = {"name": "small_office", "backend": "energyplus", "model": "small_office"}
    return BuildingSpec(**{**fields, "options": OPTIONS, **changes})


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"name": "my office"}, r"letters, digits.*got 'my office'"),
        ({"name": "four_zone"}, r"'four_zone' is a preset's name"),
        ({"backend": "rc"}, r"backend must be one of \('energyplus', 'fmu'\), got 'rc'"),
        ({"model": "no_such_office"}, r"model 'no_such_office' is neither a file nor a name"),
        ({"options": {"zone": ["Core_ZN"]}}, r"unknown option\(s\) \['zone'\]; expected some of"),
        ({"options": {"actuation": "setpoint"}}, r"needs option\(s\) \['zones'\]"),
        ({"backend": "fmu", "model": "x.fmu"}, r"unknown option\(s\) \['actuation'"),
    ],
)
def test_a_bad_spec_names_the_value_and_what_was_expected(changes, message):
    with pytest.raises(ValueError, match=message):
        office(**changes)


def test_a_spec_round_trips_through_json_with_paths_relative_to_the_file(tmp_path):
    spec = office()
    path = spec.to_json(tmp_path / "office.json")
    assert BuildingSpec.from_json(path) == spec
    model = tmp_path / "models" / "office.idf"
    model.parent.mkdir()
    model.write_text(spec.model_path.read_text())
    (tmp_path / "local.json").write_text(
        json.dumps(
            {
                "name": "local",
                "backend": "energyplus",
                "model": "models/office.idf",
                "options": OPTIONS,
            }
        )
    )
    local = resolve_building(str(tmp_path / "local.json"))
    assert local.model_path == model and building_name(local) == "local"
    assert building_zones(local) == 1 and building_zones("four_zone") == 4
    (tmp_path / "bad.json").write_text('{"name": "x", "backend": "energyplus", "weather": 1}')
    with pytest.raises(ValueError, match=r"must be a JSON object with 'name', 'backend', 'model'"):
        BuildingSpec.from_json(tmp_path / "bad.json")
    with pytest.raises(ValueError, match=r"cannot read building spec .*missing.json"):
        BuildingSpec.from_json(tmp_path / "missing.json")
    with pytest.raises(ValueError, match=r"unknown building preset 'five_zone'"):
        resolve_building("five_zone")


def test_make_building_refuses_what_a_spec_does_not_take():
    with pytest.raises(
        ValueError, match=r"'small_office' is a energyplus building; got backend='fmu'"
    ):
        make_building(office(), "fmu", period=DAY)
    with pytest.raises(ValueError, match=r"unknown building option\(s\) \['cooling_cop'\]"):
        make_building(office(), period=DAY, cooling_cop=4.0)


def test_make_env_takes_an_env_you_built_and_refuses_to_rebuild_it():
    base = make_building("single_zone", period=DAY, seed=0)
    env = make_env(base, faults=[IIDFault(0.3)], seed=1)
    assert env.base_env is base and env.rollout(2)[keys.OBSERVATION].shape == (2, 10)
    with pytest.raises(ValueError, match=r"already has its \['batch_size', 'period'\]"):
        make_env(base, period="august", batch_size=(2,))


def _shipped_parts_for(spec: BuildingSpec, folder) -> LearnedParts:
    """The shipped one-zone predictor and selector (any one-zone building's inputs) and an
    untrained Q-network, as ``folder/<name>_<part>.pt``."""
    import shutil

    from torchrl_hvac.trainers.pretrain import SHIPPED

    folder.mkdir()
    for part in ("predictor", "selector"):
        shutil.copy(SHIPPED / f"single_zone_{part}.pt", folder / f"{spec.name}_{part}.pt")
    torch.manual_seed(0)
    save_checkpoint(folder / f"{spec.name}_qnet.pt", QNet(QNetConfig(10, 2)), {})
    return LearnedParts(
        **{p: folder / f"{spec.name}_{p}.pt" for p in ("qnet", "predictor", "selector")}
    )


@pytest.mark.slow
@pytest.mark.energyplus
def test_make_env_evaluate_and_the_cli_run_on_a_reference_building(tmp_path, capsys):
    spec_path = office().to_json(tmp_path / "office.json")
    env = make_env(str(spec_path), faults=[IIDFault(0.5)], period=DAY, seed=0)
    try:
        td = env.rollout(4)
    finally:
        env.close()
    assert td[keys.OBSERVATION].shape == (4, 10) and env.action_spec.space.n == 2
    assert (td["next", keys.TRUE_TEMPERATURE] != td["next", keys.SENSOR_TEMPERATURE]).any()

    models = tmp_path / "models"
    parts = _shipped_parts_for(office(), models)
    ftf = evaluate(
        "ftf", office(), [IIDFault(0.3)], parts=parts, replicas=1, period=DAY, progress=False
    )
    assert len(ftf["theta"]) == 1 and ftf["energy_kwh"] > 0
    with pytest.raises(ValueError, match=r"the MPC's model is the RC preset.*'small_office'"):
        evaluate("mpc", office(), parts=parts, replicas=1, period=DAY, progress=False)
    with pytest.raises(ValueError, match=r"needs a preset on backend='rc'.*'small_office'"):
        evaluate("bound", office(), replicas=1, period=DAY, progress=False)

    argv = [
        "evaluate",
        "--controller",
        "onoff,ftf",
        "--preset",
        str(spec_path),
        "--days",
        "1",
        "--replicas",
        "1",
        "--x",
        "0.3",
        "--models",
        str(models),
        "--workers",
        "1",
        "--cells",
        str(tmp_path / "cells"),
        "--weather",
        "usa_az_phoenix",
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "onoff on small_office" in printed and "ftf on small_office" in printed
    names = {p.name for p in (tmp_path / "cells").iterdir()}
    assert names == {"small_office-iid-0.3-onoff.json", "small_office-iid-0.3-ftf.json"}


@pytest.mark.slow
@pytest.mark.energyplus
def test_pretrain_trains_and_measures_a_reference_buildings_parts(tmp_path):
    """(Slow: two EnergyPlus days per minute; tutorial 5 runs the same path in the docs.)"""
    from torchrl_hvac.trainers.pretrain import pretrain

    models = tmp_path / "models"
    report = pretrain(
        office(), models, days=1, eval_days=1, selector_epochs=1, predictor_epochs=2, progress=False
    )
    assert report["preset"] == "small_office" and report["backend"] == "energyplus"
    assert report["building"]["options"] == OPTIONS
    assert {p.name for p in models.iterdir()} == {
        "small_office.json",
        "small_office_predictor.pt",
        "small_office_selector.pt",
    }
