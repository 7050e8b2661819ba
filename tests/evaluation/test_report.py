"""reproduce --quick writes every artifact; the report reads what results.json holds."""

import json

import pytest

from torchrl_hvac.cli import main
from torchrl_hvac.configs import TrainingData
from torchrl_hvac.evaluation.paper import PAPER_TABLES
from torchrl_hvac.evaluation.report import (
    LABELS,
    PAIR_DAYS,
    PAIR_POLICIES,
    PRESETS,
    check_claims,
    fault_share_removed,
    reduction_pct,
    table_title,
)
from torchrl_hvac.trainers.pretrain import _check_training_days


def test_reduction_pct():
    assert reduction_pct([10.0, 30.0], [1.0, 3.0]) == pytest.approx(90.0)
    assert reduction_pct([0.0], [1.0]) is None


def test_fault_share_removed_measures_from_the_baselines_own_fault_free_violations():
    # A DQN at 10 % without faults and 30 % under them; FTF back at 10 %: every violation the
    # faults caused is gone, though the plain cut is only two thirds.
    assert reduction_pct([30.0], [10.0]) == pytest.approx(200 / 3)
    assert fault_share_removed([10.0], [30.0], [10.0]) == pytest.approx(100.0)
    assert fault_share_removed([10.0], [30.0], [20.0]) == pytest.approx(50.0)
    assert fault_share_removed([10.0], [30.0], [40.0]) == pytest.approx(-50.0)
    assert fault_share_removed([10.0], [10.0], [5.0]) is None


def test_papers_own_tables_pass_the_papers_claims_where_the_paper_says_so():
    tables = {}
    for name, paper in PAPER_TABLES.items():
        controllers = {c: dict(v) for c, v in paper["controllers"].items()}
        controllers["filter"] = controllers["dqn"]
        controllers["onoff"] = {"theta": controllers["dqn"]["theta"], "cost": [1e9] * 6}
        tables[name] = {**paper, "controllers": controllers}
    claims = {claim: holds for claim, holds, _ in check_claims(tables)}
    assert claims["four_zone: FTF cuts violations vs DQN by ≥ 80 % at every IID p₁ ≥ 0.1"]
    # the paper's four-zone FTF costs 25 % more at p1 = 0.6 than without faults
    assert not claims[
        "four_zone: FTF's cost under faults stays within +15 % of its fault-free cost"
    ]
    # The "filter" row is the paper's DQN here: its FTF beats it by far in every column.
    assert claims[
        "four_zone: FTF beats the Hampel filter (θ lower by ≥ 0.2 pp, or both ≤ 0.2 %) "
        "in every faulty column"
    ]
    # The paper's own continuous-fault cuts (70–84 %) miss the ≥ 80 % target.
    assert not claims["four_zone: FTF cuts violations vs DQN by ≥ 80 % at every ϖ ≥ 2"]


def test_a_missed_hampel_column_says_how_far_apart_and_the_fault_free_theta():
    tables = {}
    for name, paper in PAPER_TABLES.items():
        controllers = {c: dict(v) for c, v in paper["controllers"].items()}
        ftf = controllers["ftf"]["theta"]
        # the filter 5 pp over FTF everywhere except at the first faulty column: 0.1 pp
        apart = [0.0, 0.1] + [5.0] * (len(ftf) - 2)
        controllers["filter"] = {
            "theta": [[t + d for t in zones] for zones, d in zip(ftf, apart, strict=True)],
            "cost": controllers["ftf"]["cost"],
        }
        controllers["onoff"] = {"theta": controllers["dqn"]["theta"], "cost": [1e9] * 6}
        tables[name] = {**paper, "controllers": controllers}
    measured = {
        claim: (holds, text) for claim, holds, text in check_claims(tables) if "Hampel" in claim
    }
    holds, text = measured[
        "single_zone: FTF beats the Hampel filter (θ lower by ≥ 0.2 pp, or both ≤ 0.2 %) "
        "in every faulty column"
    ]
    clean = tables["iid_single_zone"]["controllers"]["ftf"]["theta"][0][0]
    assert not holds and text.startswith("8 of 10 columns; not at p₁=0.1 (FTF ")
    assert "0.100 pp apart" in text and f"FTF without faults {clean:.2f} %" in text
    assert "ϖ=1 (FTF" in text  # the continuous table's first column is its own


def test_the_pair_days_are_training_days_pretrain_takes_for_each_building():
    # reproduce trains each building's pair on its own days; they must name a preset and be
    # days pretrain accepts with the pairs' policy mix (before the measured August week).
    for backend, by_preset in PAIR_DAYS.items():
        assert backend in ("rc", "energyplus", "fmu")
        for preset, days in by_preset.items():
            assert preset in PRESETS
            assert set(days) <= {"start", "days", "every"}
            _check_training_days(
                days.get("start", TrainingData.start),
                days.get("days", TrainingData.days),
                days.get("every", TrainingData.every),
                TrainingData.eval_days,
                PAIR_POLICIES,
            )


@pytest.mark.slow
def test_reproduce_quick_writes_every_artifact(tmp_path, capsys):
    """(Slow: about 6 min, most of it the closed-loop FTF cells, the 22 per-minute rule cells
    and the 46 MPC cells; `pytest -m slow` runs it.)"""
    out = tmp_path / "rc"
    assert main(["reproduce", "--quick", "--out", str(out), "--workers", "2"]) == 0
    for name in (
        "report.md",
        "results.json",
        "traces_four_zone_iid_0.4.png",
        "violation_curves.png",
        "mal.md",
        "mal.json",
        "mal_rmse.png",
        "attacks.md",
        "attacks.json",
    ):
        assert (out / name).stat().st_size > 0, name
    results = json.loads((out / "results.json").read_text())
    assert {"command", "versions", "seeds", "wall_time_s", "tables"} <= set(results)
    assert results["command"].startswith("torchrl-hvac reproduce")
    assert set(results["tables"]) == set(PAPER_TABLES)
    table = results["tables"]["iid_four_zone"]
    assert table["x_name"] == "p1" and table["x"] == [0.0, 0.1, 0.2, 0.4, 0.6, 0.8]
    assert set(table["controllers"]) == {
        "dqn",
        "ftf",
        "onoff",
        "filter",
        "precool",
        "mpc",
        "mpc_ftf",
    }
    assert len(table["controllers"]["ftf"]["theta"]) == 6
    assert len(table["controllers"]["ftf"]["theta"][0]) == 4
    report = (out / "report.md").read_text()
    assert "### IID faults, one zone" in report and "paper FTF vs DQN" in report
    assert "MPC + FTF vs MPC" in report
    assert assert_report_matches_results(report, results) == 2 * 7 * 6 * (2 + 5)
    # the bound of each preset beside its DQN, and its claim
    assert set(results["bound"]) == {"single_zone", "four_zone"}
    assert "## The perfect-foresight bound (no faults)" in report
    assert "costs ≤ 1.08× the perfect-foresight bound" in report
    # the fault-free MPC acting every minute beside the bound, and the MPC claim reads it
    assert all("mpc_cost" in bound for bound in results["bound"].values())
    assert "levels, acting every minute) without faults costs ≤ 1.03× the bound" in report
    # 11 fault cells per controller (5 and the 2 MPC rows) and preset, a bound and a
    # per-minute MPC per preset, and 4 attacks for DQN, Hampel and FTF
    assert len(list((out / "cells").glob("*.json"))) == 2 * 11 * 7 + 2 * 2 + 2 * 4 * 3
    attacks = json.loads((out / "attacks.json").read_text())
    assert set(attacks["tables"]["four_zone"]["ftf"]) == {
        "none",
        "hold",
        "ramp",
        "replay",
        "adversarial",
    }
    assert "## four_zone" in (out / "attacks.md").read_text()
    assert {p.name for p in (out / "models").iterdir()} >= {
        "four_zone_qnet.pt",
        "four_zone_predictor.pt",
        "four_zone_selector.pt",
    }
    assert "report:" in capsys.readouterr().out


@pytest.mark.energyplus
def test_the_controller_for_energyplus_is_the_tuned_dqn_trained_there(tmp_path):
    from torchrl_hvac.configs import TUNED_DQN
    from torchrl_hvac.evaluation.report import train_controller
    from torchrl_hvac.modules import load_checkpoint

    path = train_controller("four_zone", tmp_path, backend="energyplus", quick=True, progress=False)
    assert path == tmp_path / "four_zone_qnet.pt"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["four_zone_qnet.pt"]
    qnet, meta = load_checkpoint(path, kind="qnet")
    assert meta["dqn"]["backend"] == "energyplus" and meta["dqn"]["init_qnet"] is None
    assert {k: meta["dqn"][k] for k in TUNED_DQN["four_zone"]} == TUNED_DQN["four_zone"]
    # factored over the zones, five levels each: the network still scores the 5**4 joint actions
    assert qnet.config.zone_columns and qnet.config.n_actions == 5**4


LABEL_TO_CONTROLLER = {label: controller for controller, label in LABELS.items()}


def report_rows(report: str) -> dict:
    """``{(table, controller, row label): [cell texts]}`` parsed from a report's markdown."""
    rows, table = {}, None
    for line in report.splitlines():
        if line.startswith("### "):
            table = line[4:].strip()
        elif table and line.startswith("| ") and not line.startswith("| |"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if cells[0] in LABEL_TO_CONTROLLER:
                rows[table, LABEL_TO_CONTROLLER[cells[0]], cells[1]] = cells[2:]
    return rows


def assert_report_matches_results(report: str, results: dict) -> int:
    """Every θ and cost cell of every table in ``report`` is ``results.json``'s number at the
    printed precision; returns how many cells were compared."""
    rows, compared = report_rows(report), 0
    for name, table in results["tables"].items():
        for controller, values in table["controllers"].items():
            n = len(values["theta"][0])
            for zone in range(n):
                label = "θ (%)" if n == 1 else f"θ{zone + 1} (%)"
                printed = rows[table_title(name), controller, label]
                for column, text in enumerate(printed):
                    theta, spread = (float(part) for part in text.split("±"))
                    assert theta == pytest.approx(values["theta"][column][zone], abs=0.0051)
                    assert spread == pytest.approx(values["theta_std"][column][zone], abs=0.0051)
                    compared += 1
            for column, text in enumerate(rows[table_title(name), controller, "cost ($)"]):
                assert float(text) == pytest.approx(values["cost"][column], abs=0.051)
                compared += 1
    return compared


@pytest.mark.parametrize("backend", ["rc", "energyplus"])
def test_the_committed_reports_print_what_their_results_json_holds(backend):
    from pathlib import Path

    folder = Path(__file__).parents[2] / "results" / backend
    results = json.loads((folder / "results.json").read_text())
    compared = assert_report_matches_results((folder / "report.md").read_text(), results)
    # 4 tables × the controllers each holds × 6 columns × (θ per zone + cost): 1 + 1 and 4 + 1
    rows = {"rc": 7, "energyplus": 5}[backend]  # the paper's four, the rule; on RC the MPC's
    assert compared == 2 * rows * 6 * (2 + 5)


def test_the_rc_report_runs_the_mpc_rows_at_the_dqns_levels_and_energyplus_has_none():
    from torchrl_hvac.evaluation.report import MPC_AIRFLOW_LEVELS, report_cells, table_cell

    rc, energyplus = report_cells("rc"), report_cells("energyplus")
    mpc = [cell for cell in rc if cell.controller.startswith("mpc")]
    # two rows, two presets, the 11 columns of the two tables; and a benchmark per preset
    assert len(mpc) == 2 * 2 * 11 + 2
    assert {cell.airflow_levels for cell in mpc} == {MPC_AIRFLOW_LEVELS}
    assert not any(cell.controller.startswith("mpc") for cell in energyplus)
    assert table_cell("four_zone", "iid", 0.4, "mpc_ftf").name == "four_zone-iid-0.4-mpc_ftf-5lv"
    assert table_cell("four_zone", "iid", 0.4, "ftf").name == "four_zone-iid-0.4-ftf"  # as cached
    # beside the bound, the fault-free MPC acting every minute, named so no cached cell is it
    benchmark = [cell for cell in mpc if cell.act_minutes]
    assert [cell.name for cell in benchmark] == [
        "single_zone-clean-mpc-5lv-1min",
        "four_zone-clean-mpc-5lv-1min",
    ]
    assert len({cell.name for cell in rc}) == len(rc)


def _mpc_tables(cost: float, theta: float) -> tuple[dict, dict]:
    """``(iid, continuous)`` controllers of a preset whose MPC costs ``cost`` at ``theta`` %
    without faults and behind FTF leaves the band less in every faulty column."""
    raw = {"cost": [cost] * 6, "theta": [[theta]] + [[5.0]] * 5}
    behind = {"cost": [cost] * 6, "theta": [[theta]] + [[1.0]] * 5}
    return {"mpc": raw, "mpc_ftf": behind}, {"mpc": raw, "mpc_ftf": behind}


def test_the_mpc_claim_reads_the_per_minute_mpc_where_the_report_has_it():
    from torchrl_hvac.evaluation.report import _mpc_claims

    iid, cont = _mpc_tables(cost=105.0, theta=0.0)  # the tables' MPC: 1.05× the bound
    before = _mpc_claims("one", iid, cont, {"bound": 100.0})
    assert "acting once per step" in before[0][0] and before[0][1] is False
    bound = {"bound": 100.0, "mpc_cost": 102.5, "mpc_theta": [0.05]}
    claim, holds, numbers = _mpc_claims("one", iid, cont, bound)[0]
    assert "acting every minute" in claim and holds is True
    assert numbers.startswith("1.025× (102.50 $) at θ 0.05 %") and "1.050× (105.00 $)" in numbers
    bound["mpc_theta"] = [0.2]  # out of the band more than the target's 0.1 %
    assert _mpc_claims("one", iid, cont, bound)[0][1] is False


def test_the_report_says_how_its_dqn_was_trained(tmp_path):
    """``dqn_training`` reads the checkpoint's config: the shipped recipe's observation, the
    reward shaping and the kept frame are in the report's words."""
    from torchrl_hvac.evaluation.report import dqn_training
    from torchrl_hvac.modules import QNet, save_checkpoint

    dqn = {"total_frames": 400128, "num_envs": 64, "backend": "rc", "airflow_levels": 5}
    dqn |= {"features": "mass", "value_shaping": True, "shaping_scale": 1.0, "seed": 2}
    path = save_checkpoint(tmp_path / "q.pt", QNet(), {"dqn": dqn, "eval": {"frames": 384}})
    text = dqn_training(path)
    assert text.startswith("400128 frames on 64 rc buildings (5 airflow levels, the mass")
    assert "the bound's shadow prices as a reward potential, seed 2)" in text
    assert text.endswith("kept the network of frame 384")
    save_checkpoint(path, QNet(), {"dqn": {**dqn, "shaping_scale": 2.0}})
    assert "reward potential × 2, seed 2)" in dqn_training(path)
    save_checkpoint(path, QNet(), {"dqn": {**dqn, "value_shaping": False}})
    assert "shadow prices" not in dqn_training(path)
