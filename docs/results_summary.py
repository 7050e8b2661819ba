"""Writes the summary at the top of the results page from the committed reports' claims.

Each report (``results/*/report.md``, ``results/rc/mal.md``) opens with a ``## Claims`` table
(claim | holds | measured) that ``torchrl-hvac reproduce`` wrote. The summary puts the fault
tables' claims side by side, one column per building and backend, so a reader sees what holds
and what does not before the details; it is rebuilt from the reports on every docs build.
"""

from pathlib import Path

from torchrl_hvac.evaluation.report import PRESET_TITLES

FAULT_REPORTS = {"RC": "results/rc/report.md", "EnergyPlus": "results/energyplus/report.md"}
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


def fault_table(root: Path) -> list[str]:
    columns = [(backend, preset) for backend in FAULT_REPORTS for preset in PRESET_TITLES]
    marks: dict[str, dict] = {}
    for backend, report in FAULT_REPORTS.items():
        for claim, holds, measured in claims(root / report):
            preset, _, text = claim.partition(": ")
            marks.setdefault(text, {})[backend, preset] = mark(holds, measured)
    header = "| claim | " + " | ".join(f"{b}, {PRESET_TITLES[p]}" for b, p in columns) + " |"
    lines = [header, "|---" * (len(columns) + 1) + "|"]
    for text, row in marks.items():
        lines.append(f"| {text} | " + " | ".join(row.get(c, "") for c in columns) + " |")
    return lines


def write(srcdir: Path) -> None:
    """Writes ``srcdir/_generated/results_summary.md``."""
    root = srcdir.parent
    lines = fault_table(root)
    lines += ["", "Model-assisted learning (four-zone RC building):", ""]
    lines += ["| claim | holds |", "|---|---|"]
    lines += [f"| {c} | {mark(h, m)} |" for c, h, m in claims(root / "results/rc/mal.md")]
    text = "\n".join(lines) + "\n"
    path = srcdir / "_generated" / "results_summary.md"
    path.parent.mkdir(exist_ok=True)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)
