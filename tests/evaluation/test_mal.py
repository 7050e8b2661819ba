"""reproduce --table mal: the data-efficiency table's artifacts, claims and resume."""

import json

import pytest

from torchrl_hvac.cli import main
from torchrl_hvac.evaluation.mal import VARIANTS, build_table, check_mal_claims
from torchrl_hvac.evaluation.paper import PAPER_MAL
from torchrl_hvac.trainers.model_assisted import STRATEGIES


def test_reproduce_mal_quick_writes_the_table_in_the_issues_shape(tmp_path, capsys):
    out = tmp_path / "rc"
    argv = ["reproduce", "--table", "mal", "--quick", "--out", str(out), "--mal-seeds", "2"]
    assert main(argv) == 0
    results = json.loads((out / "mal.json").read_text())
    assert {"command", "seeds", "sizes", "arx_rmse", "strategies", "mal_printed_sign"} <= set(
        results
    )
    assert results["seeds"] == [0, 1] and results["sizes"] == [90, 180]
    assert set(results["strategies"]) == set(PAPER_MAL["strategies"])
    for row in (*results["strategies"].values(), results["mal_printed_sign"]):
        assert len(row["rmse_mean"]) == len(row["rmse_std"]) == 2
        assert all(0 < v < 5 for v in row["rmse_mean"])
    assert results["arx_rmse"] > results["arx"]["one_step"] > 0
    assert (out / "mal_rmse.png").stat().st_size > 0
    report = (out / "mal.md").read_text()
    assert "model-assisted learning" in report and "0.650" in report  # the paper's row
    assert len(list((out / "mal_cells").glob("*.json"))) == 4
    printed = capsys.readouterr().out
    assert "report:" in printed and "mal.md" in printed
    # A rerun reuses every cell: same numbers.
    assert main(argv) == 0
    again = json.loads((out / "mal.json").read_text())
    assert again["strategies"] == results["strategies"]
    assert again["cell_seconds"] == results["cell_seconds"]


def test_claims_read_the_papers_own_table_as_the_paper_does():
    sizes = PAPER_MAL["sizes"]
    records = {}
    rows = {**PAPER_MAL["strategies"], "mal_printed_sign": [1.0] * 5}
    rows.update(
        {f"paper_rates/{s}": PAPER_MAL["strategies"][s] for s in ("distillation", "ru", "mal")}
    )
    for i, size in enumerate(sizes):
        records[f"{size}-0"] = {"variants": {v: {"rmse": rows[v][i]} for v in VARIANTS}}
    claims = {
        c["claim"]: c["holds"] for c in check_mal_claims(build_table(records, sizes, [0]), sizes)
    }
    assert claims["model-assisted learning beats labelled-only at every size"] is True
    assert claims["MAL with <= 1,440 samples matches labelled-only with 5760 (0.137 K)"] is True
    assert claims["model-assisted SSL alone beats labelled-only at <= 1,440 samples"] is True
    assert claims["distillation helps at <= 1,440 samples and stops helping above"] is True
    assert claims["the corrected sign beats the printed sign at every size"] is True


def test_bad_table_is_a_clear_error(capsys):
    assert main(["reproduce", "--table", "mall"]) == 2
    assert "--table must be one of" in capsys.readouterr().err


@pytest.mark.slow
def test_another_preset_and_the_five_strategies_only_get_their_own_files(tmp_path, capsys):
    out = tmp_path / "rc"
    argv = ["reproduce", "--table", "mal", "--quick", "--out", str(out), "--mal-seeds", "1"]
    argv += ["--mal-presets", "single_zone", "--mal-variants", "strategies", "--workers", "1"]
    assert main(argv) == 0
    results = json.loads((out / "mal_single_zone.json").read_text())
    assert results["preset"] == "single_zone" and set(results["table"]) == set(STRATEGIES)
    assert "mal_printed_sign" not in results and results["paper_rates"] == {}
    assert not any("sign" in c["claim"] or "paper's rates" in c["claim"] for c in results["claims"])
    report = (out / "mal_single_zone.md").read_text()
    assert report.startswith(
        "# Model-assisted learning: predictor RMSE against labelled data (one zone, RC)"
    )
    assert "printed sign |" not in report and "--mal-variants strategies" in report
    assert "](mal_single_zone_rmse.png)" in report
    assert (out / "mal_single_zone_rmse.png").stat().st_size > 0
    assert len(list((out / "mal_single_zone_cells").glob("*.json"))) == 2
    assert not (out / "mal.md").exists()
    assert "report:" in capsys.readouterr().out


def test_a_cell_of_fewer_rows_is_not_reused_for_the_whole_table():
    from torchrl_hvac.evaluation.mal import VARIANT_SETS, MALSettings, record_settings
    from torchrl_hvac.modules import PredictorConfig

    network = PredictorConfig(4, 20)
    every = record_settings(MALSettings(), network)
    five = record_settings(MALSettings(variants=VARIANT_SETS["strategies"]), network)
    assert set(every["configs"]) == set(VARIANTS) and set(five["configs"]) == set(STRATEGIES)
    assert every != five and "variants" not in every


def test_bad_mal_presets_and_variants_are_clear_errors(capsys):
    assert main(["reproduce", "--table", "mal", "--mal-presets", "four_zone,five_zone"]) == 2
    assert "--mal-presets must be a comma-separated list of" in capsys.readouterr().err
    assert main(["reproduce", "--table", "mal", "--mal-variants", "some"]) == 2
    assert "--mal-variants must be one of ('all', 'strategies'), got 'some'" in (
        capsys.readouterr().err
    )


def test_each_building_gets_its_own_file_stem(tmp_path):
    from torchrl_hvac.envs import BuildingSpec
    from torchrl_hvac.evaluation.mal import _building_line, mal_stem

    spec = BuildingSpec(
        name="office", backend="energyplus", model="small_office", options={"zones": ["Core_ZN"]}
    )
    path = str(spec.to_json(tmp_path / "office.json"))
    assert [mal_stem(b) for b in ("four_zone", "single_zone", path)] == [
        "mal",
        "mal_single_zone",
        "mal_office",
    ]
    assert _building_line("four_zone") == []
    assert "energyplus model `small_office` (zones ['Core_ZN'])" in _building_line(path)[1]
