"""The closed loop's rule chosen per pair: the adoption rule, the report it is kept in, and
the sweep and CLI running the pair's cells under it; and the building's meter model, kept in
the same report for a rule with the meter check."""

import json
import shutil
from pathlib import Path

import pytest

import torchrl_hvac
from torchrl_hvac import pretrained
from torchrl_hvac.configs import SweepSettings
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.evaluation.pair_rule import (
    adopt,
    pair_meter,
    pair_report,
    pair_rule,
    write_pair_meter,
    write_pair_rule,
)
from torchrl_hvac.evaluation.report import model_paths
from torchrl_hvac.evaluation.run import PAIR_RULE
from torchrl_hvac.evaluation.sweep import Cell, cell_jobs, cell_meter, cell_rule
from torchrl_hvac.transforms import IIDFault, MeterModel
from torchrl_hvac.transforms.closed_loop import Reanchor

SHIPPED = Path(torchrl_hvac.__file__).parent / "pretrained"
MARGIN = "margin_k=0.1,margin_k_per_hour=0.4,margin_max_k=0.8"


def _table(**rows):
    names = ("clean", "iid0.8", "hold")
    return {rule: dict(zip(names, row, strict=True)) for rule, row in rows.items()}


def test_adopt_takes_the_lowest_held_value_among_the_rules_that_cost_nothing_elsewhere():
    table = _table(
        base=(0.90, 2.00, 2.70),
        a=(0.90, 2.05, 1.50),  # faulty θ up 0.05 pp: allowed
        b=(0.90, 2.20, 1.00),  # IID up 0.2 pp: not allowed, however good its hold
        c=(0.96, 1.00, 0.50),  # clean up 0.06 pp: not allowed
    )
    assert adopt(table, "base") == "a"
    # The held value need not improve: a rule that helps elsewhere and costs nothing is taken.
    assert adopt(_table(base=(0.2, 0.46, 0.70), m=(0.2, 0.12, 0.72)), "base") == "m"
    assert adopt(_table(base=(0.9, 2.0, 2.7), b=(0.9, 2.2, 1.0)), "base") == "base"


def test_adopt_rejects_tables_it_cannot_compare():
    with pytest.raises(ValueError, match="baseline 'x' is not among"):
        adopt(_table(base=(0, 0, 0)), "x")
    with pytest.raises(ValueError, match="'clean' and 'hold'"):
        adopt({"base": {"iid0.8": 1.0}}, "base")
    uneven = {"base": {"clean": 0, "hold": 1}, "m": {"clean": 0}}
    with pytest.raises(ValueError, match="rule 'm' was measured in"):
        adopt(uneven, "base")


def _pair(tmp_path: Path, preset: str = "single_zone", report: dict | None = None) -> Path:
    """A copy of the shipped pair of ``preset`` in ``tmp_path``, with ``report`` as its report."""
    for path in model_paths(SHIPPED, preset).values():
        shutil.copy(path, tmp_path)
    base = json.loads((SHIPPED / f"{preset}.json").read_text())
    base.pop("reanchor", None)
    (tmp_path / f"{preset}.json").write_text(json.dumps({**base, **(report or {})}))
    return tmp_path


def test_the_rule_is_kept_in_the_report_beside_the_selector_and_read_back(tmp_path):
    selector = _pair(tmp_path)
    selector = model_paths(selector, "single_zone")["selector"]
    assert pair_report(selector) == tmp_path / "single_zone.json"
    assert pair_rule(selector) == ""  # none chosen: the default rule
    assert pair_rule(tmp_path / "other_selector.pt") == ""  # no report at all
    write_pair_rule(selector, MARGIN, {"period": "07-15 + 7 days"})
    report = json.loads(pair_report(selector).read_text())
    assert report["reanchor"] == {"rule": MARGIN, "period": "07-15 + 7 days"}
    assert report["preset"] == "single_zone"  # the rest of the report is kept
    assert pair_rule(selector) == MARGIN
    write_pair_rule(selector, "margin_k=0.2", {"period": "07-22 + 7 days"})
    entry = json.loads(pair_report(selector).read_text())["reanchor"]
    assert entry["rule"] == "margin_k=0.2" and entry["period"] == "07-22 + 7 days"
    assert entry["earlier"] == {"rule": MARGIN, "period": "07-15 + 7 days"}  # kept
    assert pair_rule(selector) == "margin_k=0.2"
    with pytest.raises(ValueError, match="re-anchoring rule is 'field=value"):
        write_pair_rule(selector, "margin=1", {})
    with pytest.raises(ValueError, match="no report .* beside the selector"):
        write_pair_rule(tmp_path / "other_selector.pt", MARGIN, {})
    pair_report(selector).write_text(json.dumps({"reanchor": {"rule": 0.1}}))
    with pytest.raises(ValueError, match="'reanchor' must be"):
        pair_rule(selector)
    pair_report(selector).write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        pair_rule(selector)


def test_the_sweep_runs_a_pairs_cells_under_its_own_rule_unless_told_otherwise(tmp_path):
    folder = _pair(tmp_path, report={"reanchor": {"rule": MARGIN}})
    cells = [Cell("single_zone", "hold", 120, "ftf"), Cell("single_zone", "hold", 120, "dqn")]
    parts = lambda preset: model_paths(folder, preset)  # noqa: E731
    jobs = cell_jobs(cells, parts, SweepSettings())
    (ftf_args, ftf_key), (dqn_args, dqn_key) = (jobs[c.name][1:3] for c in cells)
    assert ftf_key["reanchor"] == Reanchor.parse(MARGIN).key()
    assert ftf_args()[2].reanchor == MARGIN  # what the cell runs under travels with it
    assert "reanchor" not in dqn_key and dqn_args()[2].reanchor == ""
    # An explicit rule wins; 'margin_k=None' is the default rule.
    told = cell_jobs(cells, parts, SweepSettings(reanchor="margin_k=None"))
    assert told[cells[0].name][2]["reanchor"] == Reanchor().key()
    assert cell_rule(SweepSettings(reanchor="margin_k=0.3"), parts("single_zone")) == "margin_k=0.3"


def test_a_bad_rule_fails_when_the_sweep_settings_are_made():
    with pytest.raises(ValueError, match="got 'margin=1'"):
        SweepSettings(reanchor="margin=1")


def test_the_shipped_pairs_rules_parse():
    for preset in pretrained.available():
        assert isinstance(pretrained.reanchor(preset), Reanchor)


def test_learned_parts_remember_the_rule_of_their_selectors_pair(tmp_path):
    folder = _pair(tmp_path, report={"reanchor": {"rule": MARGIN}})
    parts = LearnedParts(**model_paths(folder, "single_zone"))
    assert parts.rule() == MARGIN
    selector = parts.get("selector")  # loaded: the checkpoint's path is gone, its rule is not
    assert parts.rule() == MARGIN
    assert LearnedParts(selector=selector).rule() == ""


def test_evaluate_runs_ftf_under_the_pairs_rule_by_default(tmp_path):
    folder = _pair(tmp_path, report={"reanchor": {"rule": "margin_k=0.6,margin_max_k=0.6"}})
    run = dict(replicas=1, period=Period("08-01", 1), progress=False)
    rmse = {
        rule: evaluate(
            "ftf",
            "single_zone",
            [IIDFault(0.3)],
            parts=LearnedParts(**model_paths(folder, "single_zone")),
            reanchor=rule,
            **run,
        )["estimator"]["estimate_rmse"][0]
        for rule in (PAIR_RULE, "margin_k=None")
    }
    assert rmse[PAIR_RULE] > rmse["margin_k=None"] + 0.05


NAMEPLATE_1Z = MeterModel((0.335,), (-2.85,))


def test_the_meter_model_is_kept_in_the_report_beside_the_selector_and_read_back(tmp_path):
    selector = model_paths(_pair(tmp_path), "single_zone")["selector"]
    assert pair_meter(selector) is None  # none fitted: the nameplate, on RC
    fitted = MeterModel((0.34,), (-2.9,), 0.01, end_weight=(0.02,))
    write_pair_meter(selector, fitted, {"error_w": {"train": 3.4}})
    entry = json.loads(pair_report(selector).read_text())["meter"]
    assert entry["error_w"] == {"train": 3.4} and pair_meter(selector) == fitted
    write_pair_meter(selector, NAMEPLATE_1Z, {})
    assert pair_meter(selector) == NAMEPLATE_1Z
    assert MeterModel.from_dict(json.loads(pair_report(selector).read_text())["meter"]["earlier"])
    with pytest.raises(ValueError, match="no report .* the meter model is kept"):
        write_pair_meter(tmp_path / "other_selector.pt", fitted, {})
    pair_report(selector).write_text(json.dumps({"meter": {"gain_kw": "x"}}))
    with pytest.raises(ValueError, match=r"single_zone\.json: 'meter'"):
        pair_meter(selector)


def test_a_pairs_meter_travels_with_its_metered_cells_and_keys_them(tmp_path):
    fitted = MeterModel((0.34,), (-2.9,), 0.01, end_weight=(0.02,))
    report = {"reanchor": {"rule": "meter_k=0.2"}, "meter": fitted.as_dict()}
    folder = _pair(tmp_path, report=report)
    parts = lambda preset: model_paths(folder, preset)  # noqa: E731
    cell = Cell("single_zone", "hold", 120, "ftf")
    args, key = cell_jobs([cell], parts, SweepSettings())[cell.name][1:3]
    assert MeterModel.from_dict(json.loads(args()[2].meter)) == fitted
    assert key["meter"] == fitted.as_dict() and "meter" not in SweepSettings().key()
    # A rule without the meter check neither carries it nor is keyed on it.
    args, key = cell_jobs([cell], parts, SweepSettings(reanchor=MARGIN))[cell.name][1:3]
    assert args()[2].meter == "" and "meter" not in key
    assert cell_meter(SweepSettings(), parts("single_zone")) == json.dumps(fitted.as_dict())
    # LearnedParts read it beside the selector, before and after loading it; one given wins.
    learned = LearnedParts(**parts("single_zone"))
    assert learned.meter_model() == fitted
    learned.get("selector")
    assert learned.meter_model() == fitted
    assert LearnedParts(**parts("single_zone"), meter=NAMEPLATE_1Z).meter_model() == NAMEPLATE_1Z


def test_evaluate_runs_the_meter_check_on_the_pairs_meter(tmp_path):
    # A meter model a tenth off the RC building's: the check, trusting it, moves the estimate.
    wrong = MeterModel((0.335 * 1.1,), (-2.85 * 1.1,))
    run = dict(replicas=1, period=Period("08-01", 1), progress=False, reanchor="meter_k=0.2")
    rmse = {}
    for name, report in (("nameplate", {}), ("wrong", {"meter": wrong.as_dict()})):
        (tmp_path / name).mkdir()
        folder = _pair(tmp_path / name, report=report)
        parts = LearnedParts(**model_paths(folder, "single_zone"))
        out = evaluate("ftf", "single_zone", parts=parts, **run)
        rmse[name] = out["estimator"]["estimate_rmse"][0]
    assert rmse["nameplate"] < 0.05 < rmse["wrong"]
