"""Writes the summary at the top of the results page from the committed reports' claims.

Each report (``results/*/report.md``, ``results/*/mal*.md``) opens with a ``## Claims`` table
(claim | holds | measured) that ``torchrl-hvac reproduce`` wrote. The summary puts the fault
tables' claims side by side, one column per building and backend, so a reader sees what holds
and what does not before the details; it is rebuilt from the reports on every docs build.
"""

import re
from pathlib import Path

from torchrl_hvac.evaluation.report import PRESET_TITLES

FAULT_REPORTS = {"RC": "results/rc/report.md", "EnergyPlus": "results/energyplus/report.md"}
ATTACK_REPORTS = {"RC": "results/rc/attacks.md", "EnergyPlus": "results/energyplus/attacks.md"}
MAL_REPORTS = {
    "RC, four zones": "results/rc/mal.md",
    "EnergyPlus, four zones": "results/energyplus/mal.md",
    "EnergyPlus, one zone": "results/energyplus/mal_single_zone.md",
    "EnergyPlus, DOE small office": "results/energyplus/mal_small_office.md",
}
MARKS = {"yes": "yes", "**no**": "**no**"}


def mark(holds: str, measured: str) -> str:
    """A cell: yes or **no**; for an informational claim (no target), the gist of what was
    measured (its conclusion after the last ``;``, else what precedes the list)."""
    if holds in MARKS:
        return MARKS[holds]
    return measured.rpartition(";")[2].strip() if ";" in measured else measured.partition(":")[0]


def claims(path: Path) -> list[tuple[str, str, str]]:
    """The ``(claim, holds, measured)`` rows of a report's ``## Claims`` table."""
    lines = path.read_text().splitlines()
    start = lines.index("## Claims")
    rows = []
    for line in lines[start + 1 :]:
        if line.startswith("## "):
            break
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] not in ("claim", "---"):
            rows.append((cells[0], cells[1], cells[2]))
    return rows


def claims_table(reports: dict[str, str], root: Path, row_key) -> list[str]:
    """A Markdown table of the claims of ``reports`` (``{column title: report path}``), one
    column per report that is there; ``row_key(column, claim)`` names a claim's row, or is
    ``None`` for a claim that is not that column's."""
    columns = [title for title, report in reports.items() if (root / report).is_file()]
    marks: dict[str, dict] = {}
    for column in columns:
        for claim, holds, measured in claims(root / reports[column]):
            row = row_key(column, claim)
            if row is not None:
                marks.setdefault(row, {})[column] = mark(holds, measured)
    lines = ["| claim | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for text, row in marks.items():
        lines.append(f"| {text} | " + " | ".join(row.get(c, "not run") for c in columns) + " |")
    return lines


def preset_table(backend_reports: dict[str, str], root: Path, sep: str) -> list[str]:
    """The claims of one report per backend whose claims name their building first:
    ``"four_zone" + sep + "FTF cuts ..."`` is the row ``FTF cuts ...`` in the column of its
    backend and building (``sep`` is ``": "`` in the fault reports, ``", "`` in the attack
    reports)."""
    reports, presets = {}, {}
    for backend, report in backend_reports.items():
        for preset, title in PRESET_TITLES.items():
            reports[f"{backend}, {title}"] = report
            presets[f"{backend}, {title}"] = preset

    def row(column, claim):
        preset, _, text = claim.partition(sep)
        return text if preset == presets[column] else None

    return claims_table(reports, root, row)


def mal_table(root: Path) -> list[str]:
    """The model-assisted tables' claims, without the number that differs between reports
    ("... with 5760 (0.046 K)")."""
    return claims_table(MAL_REPORTS, root, lambda _, claim: re.sub(r" \([0-9.]+ K\)", "", claim))


def write(srcdir: Path) -> None:
    """Writes ``srcdir/_generated/results_summary.md``."""
    root = srcdir.parent
    lines = preset_table(FAULT_REPORTS, root, ": ")
    lines += ["", "Plausible-value attacks on zone 1:", ""]
    lines += preset_table(ATTACK_REPORTS, root, ", ")
    lines += ["", "Model-assisted learning (predictor RMSE against labelled data):", ""]
    lines += mal_table(root)
    text = "\n".join(lines) + "\n"
    path = srcdir / "_generated" / "results_summary.md"
    path.parent.mkdir(exist_ok=True)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
