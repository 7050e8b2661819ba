"""reproduce --table mal: the data-efficiency table's artifacts, claims and resume."""

import json

from torchrl_hvac.cli import main
from torchrl_hvac.evaluation.mal import VARIANTS, build_table, check_mal_claims
from torchrl_hvac.evaluation.paper import PAPER_MAL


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
