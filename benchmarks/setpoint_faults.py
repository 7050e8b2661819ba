"""The paper's fault tables for another Q-network on one building: a setpoint DQN behind faults.

``reproduce --table faults`` runs the tables for the shipped networks of both presets. This
runs the DQN, FTF and DQN + Hampel rows of one preset's two tables (IID p₁ and continuous ϖ)
for the Q-network ``--qnet`` with the predictor and selector of ``--models``, and checks the
report's claims on them. A setpoint Q-network (``train-dqn --setpoints``) runs its zones' loops
on what the controller reads (:class:`~torchrl_hvac.modules.SetpointTracker`, one minute at a
time), so under faults and behind FTF or the filter each cell is a one-minute rollout.

The rows that do not depend on the network, ON-OFF, the pre-cooling rule and (on RC) the
bound, are read from the committed report's cells (``--reference``, ``results/<backend>``), so
the claims that compare with them hold against the same runs that report shows; a missing or
outdated one is an error, not a rerun.

Writes ``OUT/cells/`` (a rerun skips the cells saved there), ``OUT/faults.json`` and
``OUT/faults.md``; with ``--attacks`` also the attack table's, ``OUT/attacks.md`` and
``OUT/attacks.json`` (the plausible-value attacks on zone 1 of ``reproduce --table attacks``).
About 34 CPU-min for the RC single zone's 33 fault cells and about 12 more for its 12 attack
cells (on 2 workers about half the wall time); the EnergyPlus four zones' 33 fault cells took
110 CPU-min with another run beside them.

    python benchmarks/setpoint_faults.py --preset single_zone \\
        --qnet results/rc/setpoint_dqn/single_zone_qnet.pt --out results/rc/setpoint_dqn
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from torchrl_hvac._io import atomic_write, versions, write_json
from torchrl_hvac.evaluation.attacks import (
    ATTACK_CONTROLLERS,
    build_attack_table,
    check_attack_claims,
    write_attack_report,
)
from torchrl_hvac.evaluation.report import (
    _table_markdown,
    bound_cell,
    build_bounds,
    build_tables,
    check_claims,
    model_paths,
)
from torchrl_hvac.evaluation.sweep import (
    ATTACK_TABLES,
    SweepSettings,
    cell_jobs,
    cell_rule,
    grid,
    load_cached,
    sweep,
)

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "rc": ROOT / "torchrl_hvac" / "pretrained",
    "energyplus": ROOT / "results" / "energyplus" / "models",
}
ROWS = ("dqn", "ftf", "filter")
RULES = ("onoff", "precool")


def reference_records(cells, parts, settings: SweepSettings, reference: Path) -> dict:
    """The committed report's records of ``cells``, checked against this run's settings."""
    records = {}
    for name, (_, _, key) in cell_jobs(cells, parts, settings).items():
        record = load_cached(reference / "cells" / f"{name}.json", settings.key(), key)
        if record is None:
            raise SystemExit(
                f"{reference / 'cells' / name}.json is missing or was made with other "
                "settings: run `torchrl-hvac reproduce --table faults` for that report first"
            )
        records[name] = record
    return records


def markdown(args, results: dict, tables: dict, claims) -> str:
    lines = [
        f"# Fault tables of `{args.qnet}` ({args.preset}, {args.backend})",
        "",
        f"Command: `{results['command']}`  ",
        f"Predictor and selector: `{args.models}`; ON-OFF, the pre-cooling rule"
        + (" and the bound" if args.backend == "rc" else "")
        + f" are the cells of `{args.reference}` (they do not depend on the network).  ",
        f"Seeds: [{args.seed}] × {args.replicas} replicas; period 08-01 + 31 days; "
        f"{results['cells']} cells run or reused, {results['cell_seconds'] / 60:.1f} CPU-min "
        f"of evaluation, wall time {results['wall_time_s'] / 60:.1f} min; versions "
        + ", ".join(f"{k} {v}" for k, v in results["versions"].items())
        + ".",
        "",
        "The rows are those of the report beside it: DQN on the raw sensor, FTF behind the "
        "predictor and the selector, DQN + Hampel behind the filter; a setpoint DQN's zone "
        "loops read what its row reads, every minute.",
        "",
        "## Claims",
        "",
        "| claim | holds | measured |",
        "|---|---|---|",
    ]
    for claim, holds, numbers in claims:
        verdict = "—" if holds is None else ("yes" if holds else "**no**")
        lines.append(f"| {claim} | {verdict} | {numbers} |")
    lines += ["", "## Tables", ""]
    for name, ours in tables.items():
        lines += _table_markdown(name, ours, None)
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--qnet", required=True, help="the Q-network's checkpoint")
    parser.add_argument("--models", default="", help="folder of <preset>_{predictor,selector}.pt")
    parser.add_argument("--reference", default="", help="the committed report (results/<backend>)")
    parser.add_argument("--out", required=True, help="folder for cells/, faults.json, faults.md")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--replicas", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--attacks", action="store_true", help="also the attack table (OUT/attacks.md, .json)"
    )
    args = parser.parse_args()
    if args.backend not in MODELS:
        parser.error(f"--backend must be one of {sorted(MODELS)}, got {args.backend!r}")
    args.models = args.models or str(MODELS[args.backend].relative_to(ROOT))
    args.reference = args.reference or f"results/{args.backend}"
    for path in (args.qnet, args.models, args.reference):
        if not Path(path).exists():
            parser.error(f"{path} does not exist")
    started = time.perf_counter()
    settings = SweepSettings(replicas=args.replicas, seed=args.seed, backend=args.backend)

    def parts(preset: str) -> dict[str, str]:
        return {**model_paths(Path(args.models), preset), "qnet": args.qnet}

    cells = grid((args.preset,), controllers=ROWS)
    print(f"{len(cells)} cells of {args.qnet} into {args.out}/cells", flush=True)
    records = sweep(cells, parts, args.out, settings, workers=args.workers)
    fixed = grid((args.preset,), controllers=RULES)
    if args.backend == "rc":
        fixed.append(bound_cell(args.preset))
    records.update(reference_records(fixed, parts, settings, Path(args.reference)))
    presets = (args.preset,)
    tables = build_tables(records, presets=presets)
    bounds = build_bounds(records, presets=presets)
    claims = check_claims(tables, bounds, args.backend, presets=presets)
    ours = [record for name, record in records.items() if name in {c.name for c in cells}]
    results = {
        "command": "python benchmarks/setpoint_faults.py " + shlex.join(sys.argv[1:]),
        "versions": versions(),
        "settings": settings.key(),
        "cells": len(ours),
        "cell_seconds": sum(record.get("seconds", 0.0) for record in ours),
        "wall_time_s": time.perf_counter() - started,
        "tables": tables,
        "bound": bounds,
        "claims": [{"claim": c, "holds": h, "measured": m} for c, h, m in claims],
    }
    out = Path(args.out)
    write_json(out / "faults.json", results)
    text = markdown(args, results, tables, claims)
    atomic_write(out / "faults.md", lambda tmp: Path(tmp).write_text(text))
    print(json.dumps(results["claims"], indent=1, ensure_ascii=False))
    print(f"wrote {out / 'faults.md'}")
    if args.attacks:
        attacks(args, settings, parts, started)


def attacks(args, settings: SweepSettings, parts, started: float) -> None:
    """The attack table's cells (shared with the fault tables' where fault-free) and report."""
    cells = grid((args.preset,), tables=tuple(ATTACK_TABLES), controllers=ATTACK_CONTROLLERS)
    print(f"{len(cells)} attack cells of {args.qnet} into {args.out}/cells", flush=True)
    records = sweep(cells, parts, args.out, settings, workers=args.workers)
    tables = build_attack_table(records, presets=(args.preset,))
    results = {
        "command": "python benchmarks/setpoint_faults.py " + shlex.join(sys.argv[1:]),
        "versions": versions(),
        "seeds": [settings.seed],
        "replicas": settings.replicas,
        "period": f"{settings.period_start} + {settings.period_days} days",
        "backend": settings.backend,
        "reanchor": {args.preset: cell_rule(settings, parts(args.preset))},
        "wall_time_s": time.perf_counter() - started,
        "cells": len(cells),
        "tables": tables,
        "claims": [
            {"claim": c, "holds": h, "measured": m} for c, h, m in check_attack_claims(tables)
        ],
    }
    out = Path(args.out)
    write_json(out / "attacks.json", results)
    write_attack_report(out, results)
    print(json.dumps(results["claims"], indent=1, ensure_ascii=False))
    print(f"wrote {out / 'attacks.md'}")


if __name__ == "__main__":
    main()
