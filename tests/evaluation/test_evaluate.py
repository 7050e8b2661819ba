"""evaluate() against hand-computed numbers, and the sweep grid and cache."""

import json
from pathlib import Path

import pytest
import torch
from tensordict.nn import TensorDictModule

import torchrl_hvac
from torchrl_hvac import keys
from torchrl_hvac.configs import RuleConfig, rule_recipe
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.evaluation import LearnedParts, evaluate, fault_sensitivity
from torchrl_hvac.evaluation.report import model_paths
from torchrl_hvac.evaluation.sweep import (
    Cell,
    SweepSettings,
    cell_jobs,
    file_digest,
    grid,
    sweep,
)
from torchrl_hvac.modules import QNet, QNetConfig, save_checkpoint
from torchrl_hvac.transforms import IIDFault
from torchrl_hvac.transforms.closed_loop import DEFAULT_REANCHOR, Reanchor

DAY = Period(start="08-01", days=1)


def _always_off():
    return TensorDictModule(
        lambda obs: torch.zeros(obs.shape[:-1], dtype=torch.int64),
        in_keys=["observation"],
        out_keys=["action"],
    )


def test_theta_and_cost_of_a_hand_made_controller_match_a_hand_computation():
    out = evaluate(_always_off(), "single_zone", replicas=2, seed=3, period=DAY)
    # The same buildings, stepped minute by minute with the airflow off, by hand:
    building = make_building("single_zone", batch_size=(2,), period=DAY, seed=3, step_minutes=1)
    td = building.reset()
    outside = torch.zeros(2, 1)
    for _ in range(DAY.minutes):
        td["action"] = torch.zeros(2, 1, dtype=torch.int64)
        td = building.step(td)["next"]
        t = td[keys.TRUE_TEMPERATURE]
        outside += ((t < 19.0) | (t > 24.0)).double()
    theta = 100.0 * outside / DAY.minutes
    assert out["theta"] == pytest.approx(theta.mean(0).tolist())
    assert torch.tensor(out["per_replica"]["theta"], dtype=torch.float64).allclose(theta.double())
    assert out["cost"] == 0.0 and out["energy_kwh"] == 0.0 and out["theta_mean"] > 10


def test_onoff_under_faults_and_replicas_differ():
    out = evaluate("onoff", "four_zone", [IIDFault(0.4)], replicas=3, period=DAY)
    assert len(out["theta"]) == 4 and len(out["per_replica"]["cost"]) == 3
    assert len(set(out["per_replica"]["cost"])) == 3 and out["cost_std"] > 0


def test_learned_controllers_need_their_parts():
    with pytest.raises(ValueError, match="needs a trained qnet"):
        evaluate("dqn", "single_zone", period=DAY)
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        evaluate("pid", "single_zone", period=DAY)


def test_fault_sensitivity():
    assert fault_sensitivity(1.5, 1.0) == pytest.approx(0.5)
    assert fault_sensitivity(1.0, 0.0) is None


def test_grid_lists_the_fault_free_cell_once():
    cells = grid(["single_zone"], controllers=["onoff", "dqn"])
    names = [c.name for c in cells]
    assert len(names) == len(set(names)) == (1 + 5 + 5) * 2
    assert "single_zone-clean-onoff" in names and "single_zone-continuous-5-dqn" in names


def test_sweep_runs_in_parallel_saves_cells_and_resumes(tmp_path):
    qnet = tmp_path / "qnet.pt"
    save_checkpoint(qnet, QNet(QNetConfig(n_observations=10, n_actions=2)), {"n_zones": 1})
    cells = [
        Cell("single_zone", "iid", 0.0, "onoff"),
        Cell("single_zone", "iid", 0.4, "dqn"),
        Cell("single_zone", "iid", 0.4, "filter"),
    ]
    settings = SweepSettings(replicas=2, period_days=1)
    records = sweep(
        cells, lambda preset: {"qnet": str(qnet)}, tmp_path, settings, workers=2, progress=False
    )
    assert set(records) == {c.name for c in cells}
    saved = json.loads((tmp_path / "cells" / "single_zone-iid-0.4-dqn.json").read_text())
    assert saved["result"]["theta"] == records["single_zone-iid-0.4-dqn"]["result"]["theta"]
    # the same run in this process gives the same numbers
    again = evaluate(
        "dqn",
        "single_zone",
        [IIDFault(0.4)],
        parts=LearnedParts(qnet=qnet),
        replicas=2,
        period=Period("08-01", 1),
    )
    assert again["theta"] == saved["result"]["theta"]
    # a rerun finds every cell done and starts no worker
    parts = {"qnet": str(qnet)}
    assert sweep(cells, lambda preset: parts, tmp_path, settings, progress=False) == records
    assert saved["key"] == {"checkpoints": {"qnet": file_digest(qnet)}}
    # new weights in the same file: the cells that use them run again, the ON-OFF cell does not
    torch.manual_seed(1)
    save_checkpoint(qnet, QNet(QNetConfig(n_observations=10, n_actions=2)), {"n_zones": 1})
    rerun = sweep(cells, lambda preset: parts, tmp_path, settings, workers=2, progress=False)
    assert rerun["single_zone-clean-onoff"] == records["single_zone-clean-onoff"]
    for name in ("single_zone-iid-0.4-dqn", "single_zone-iid-0.4-filter"):
        assert rerun[name]["key"]["checkpoints"]["qnet"] == file_digest(qnet)
        assert rerun[name]["key"] != records[name]["key"]


@pytest.mark.slow
def test_a_cell_saved_by_another_package_version_is_not_reused(tmp_path, monkeypatch):
    import torchrl_hvac

    cells = [Cell("single_zone", "iid", 0.0, "onoff")]
    settings = SweepSettings(replicas=1, period_days=1)
    first = sweep(cells, lambda preset: {}, tmp_path, settings, workers=1, progress=False)
    record = first["single_zone-clean-onoff"]
    assert record["version"] == torchrl_hvac.__version__
    assert sweep(cells, lambda preset: {}, tmp_path, settings, progress=False) == first
    monkeypatch.setattr(torchrl_hvac, "__version__", "99.0")
    again = sweep(cells, lambda preset: {}, tmp_path, settings, workers=1, progress=False)
    assert again["single_zone-clean-onoff"]["version"] == "99.0"


def test_cells_behind_the_closed_loop_are_keyed_on_its_reanchoring_rule():
    shipped = Path(torchrl_hvac.__file__).parent / "pretrained"
    cells = [Cell("single_zone", "hold", 120, "ftf"), Cell("single_zone", "hold", 120, "dqn")]
    jobs = cell_jobs(cells, lambda preset: model_paths(shipped, preset), SweepSettings())
    ftf_key, dqn_key = (jobs[cell.name][2] for cell in cells)
    assert ftf_key["reanchor"]["flat_minutes"] == DEFAULT_REANCHOR.flat_minutes
    assert "reanchor" not in dqn_key
    # Another rule (evaluate / reproduce --reanchor) rekeys the FTF cells, and only them.
    margin = SweepSettings(reanchor="margin_k=0.1")
    assert margin.key() == SweepSettings().key()
    jobs = cell_jobs(cells, lambda preset: model_paths(shipped, preset), margin)
    ftf_margin, dqn_margin = (jobs[cell.name][2] for cell in cells)
    assert ftf_margin["reanchor"] == Reanchor(margin_k=0.1).key()  # that rule, not the pair's
    assert ftf_margin != ftf_key and dqn_margin == dqn_key


def test_rule_cells_on_energyplus_are_keyed_on_its_retuned_band_and_rc_cells_are_not():
    cells = [Cell("single_zone", "iid", 0.4, "precool"), Cell("single_zone", "iid", 0.4, "onoff")]
    keys_of = {}
    for backend in ("rc", "energyplus"):
        jobs = cell_jobs(cells, lambda preset: {}, SweepSettings(backend=backend))
        keys_of[backend] = [job[2] for job in jobs.values()]
    assert keys_of["rc"] == [{"checkpoints": {}}, {"checkpoints": {}}]  # cached cells stay current
    precool, onoff = keys_of["energyplus"]
    assert (precool["rules"]["off_below_c"], precool["rules"]["on_above_c"]) == (22.4, 23.2)
    assert "rules" not in onoff  # ON-OFF's 21–23 °C band is the paper's, on every backend


def test_the_rules_default_to_their_backends_band():
    week = Period(start="08-01", days=2)
    rc = evaluate("thermostat", "single_zone", replicas=1, period=week, progress=False)
    tighter = evaluate(
        "thermostat",
        "single_zone",
        replicas=1,
        period=week,
        progress=False,
        rules=rule_recipe("energyplus"),
    )
    assert rc == evaluate(
        "thermostat", "single_zone", replicas=1, period=week, progress=False, rules=RuleConfig()
    )
    assert tighter["energy_kwh"] > rc["energy_kwh"]  # a band 0.6 K lower costs more cooling
