"""The attack table: each plausible-value attack on one zone, the controllers' KPIs and how well
their estimators detect it.

``torchrl-hvac reproduce --table attacks --backend rc --out results/rc`` runs, for both presets,
the DQN on the raw sensor, behind the Hampel filter and behind FTF, fault-free and under each
attack of :data:`~torchrl_hvac.evaluation.sweep.ATTACKS` (2-hour attacks on zone 0 that start
on average every 8 hours, so a fifth of August is under attack), and writes ``attacks.md`` and
``attacks.json``. The cells are the sweep's (:func:`~torchrl_hvac.evaluation.sweep.sweep`),
saved in ``OUT/cells`` beside the fault tables' and shared with them where they are the same
(the fault-free runs). The judgement is on the attacked zone: its θ under attack against the
same controller's fault-free θ.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from torchrl_hvac import _io
from torchrl_hvac._io import atomic_write, write_json
from torchrl_hvac.configs import ReproduceBudgets
from torchrl_hvac.evaluation.report import BACKEND_NAMES, model_paths, rule_line, run_record
from torchrl_hvac.evaluation.sweep import (
    ATTACK_MINUTES,
    ATTACK_P,
    ATTACK_TABLES,
    ATTACK_ZONES,
    ATTACKS,
    Cell,
    SweepSettings,
    grid,
    sweep,
)

#: The controllers of the attack table (the DQN on the raw sensor, behind the Hampel filter and
#: behind FTF).
ATTACK_CONTROLLERS = ("dqn", "filter", "ftf")
#: How many points FTF's θ in the attacked zone may exceed its fault-free θ (the target).
TOLERANCE_PP = 1.0
_LABELS = {"dqn": "DQN", "filter": "DQN + Hampel", "ftf": "FTF"}
_PRESETS = ("single_zone", "four_zone")


def build_attack_table(records: dict[str, dict], presets=_PRESETS) -> dict:
    """``attacks.json``'s ``tables``: per preset, controller and attack (``"none"`` for the
    fault-free run) the attacked zone's θ, the mean θ, cost and the detection metrics."""
    tables = {}
    zone = ATTACK_ZONES[0]
    for preset in presets:
        rows = {}
        for controller in ATTACK_CONTROLLERS:
            row = {}
            for attack in ("none", *ATTACKS):
                x = ATTACK_MINUTES if attack != "none" else 0
                table = attack if attack != "none" else next(iter(ATTACKS))
                result = records[Cell(preset, table, x, controller).name]["result"]
                row[attack] = {
                    "theta_attacked": result["theta"][zone],
                    "theta_attacked_std": result["theta_std"][zone],
                    "theta_mean": result["theta_mean"],
                    "cost": result["cost"],
                    "detection": result.get("detection"),
                }
            rows[controller] = row
        tables[preset] = rows
    return tables


def check_attack_claims(tables: dict) -> list[tuple[str, bool, str]]:
    """The issue's target per preset and attack: FTF's θ in the attacked zone within
    :data:`TOLERANCE_PP` of its fault-free θ."""
    claims = []
    for preset, rows in tables.items():
        ftf = rows["ftf"]
        clean = ftf["none"]["theta_attacked"]
        for attack in ATTACKS:
            theta = ftf[attack]["theta_attacked"]
            detection = ftf[attack]["detection"] or {}
            recall = detection.get("recall")
            claims.append(
                (
                    f"{preset}, {attack} attack: FTF's θ (attacked zone) within "
                    f"{TOLERANCE_PP:g} pp of its fault-free θ",
                    theta - clean <= TOLERANCE_PP,
                    f"{theta:.2f} % vs {clean:.2f} % fault-free; recall "
                    + ("n/a" if recall is None else f"{100 * recall:.1f} %"),
                )
            )
    return claims


def _pct(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.1f}"


def write_attack_report(out: Path, results: dict) -> Path:
    """``attacks.md``: per preset, θ of the attacked zone, cost and detection per attack."""
    backend = BACKEND_NAMES.get(results["backend"], results["backend"])
    attacks = ("none", *ATTACKS)
    lines = [
        f"# Plausible-value attacks on the {backend} buildings",
        "",
        f"Command: `{results['command']}`  ",
        rule_line(results),
        f"Seeds: {results['seeds']} × {results['replicas']} replicas; period {results['period']}; "
        f"wall time {results['wall_time_s'] / 60:.1f} min ({results['cells']} cells, cells "
        "already in `cells/` reused); versions "
        + ", ".join(f"{k} {v}" for k, v in results["versions"].items())
        + ".",
        "",
        f"Each attack hits zone {ATTACK_ZONES[0] + 1} only: it starts with probability "
        f"{ATTACK_P:.5f} per minute while none runs (every 8 hours on average) and lasts "
        f"{ATTACK_MINUTES} minutes, so about a fifth of the month is under attack. hold: one "
        "value in 21–23 °C held for the attack; ramp: the reading drifts −1 K per hour away "
        "from the truth; replay: the readings of 24 hours earlier; adversarial: the reading "
        "walks at most 0.1 K a minute toward the truth mirrored about the band's centre "
        "(19–24 °C). θ: share of minutes the attacked zone's *true* temperature is outside "
        "19–24 °C (mean over replicas). Detection (`torchrl_hvac.evaluation.detection`): "
        "precision and recall of the estimator's rejections over its decisions (every minute "
        "for FTF's closed loop, each control step's reading for the Hampel filter), recall of "
        "the readings more than 0.5 K off, the share of attacks caught at least once and the "
        "mean minutes to the first rejection.",
        "",
        "## Claims",
        "",
        "| claim | holds | measured |",
        "|---|---|---|",
    ]
    for claim, holds, numbers in check_attack_claims(results["tables"]):
        lines.append(f"| {claim} | {'yes' if holds else '**no**'} | {numbers} |")
    for preset, rows in results["tables"].items():
        lines += [
            "",
            f"## {preset}",
            "",
            "| controller | | " + " | ".join(attacks) + " |",
            "|---|---|" + "---|" * len(attacks),
        ]
        for controller, row in rows.items():
            label = _LABELS[controller]
            lines.append(
                f"| {label} | θ attacked zone (%) | "
                + " | ".join(
                    f"{row[a]['theta_attacked']:.2f} ± {row[a]['theta_attacked_std']:.2f}"
                    for a in attacks
                )
                + " |"
            )
            lines.append(
                f"| {label} | cost ($) | "
                + " | ".join(f"{row[a]['cost']:.1f}" for a in attacks)
                + " |"
            )
            if controller == "dqn":
                continue
            for name, key in (
                ("precision (%)", "precision"),
                ("recall (%)", "recall"),
                ("recall, > 0.5 K off (%)", "recall_material"),
                ("attacks caught (%)", "detected"),
            ):
                cells = ["–"] + [_pct((row[a]["detection"] or {}).get(key)) for a in attacks[1:]]
                lines.append(f"| {label} | {name} | " + " | ".join(cells) + " |")
            delays = ["–"] + [
                "–"
                if (row[a]["detection"] or {}).get("delay_minutes") is None
                else f"{row[a]['detection']['delay_minutes']:.1f}"
                for a in attacks[1:]
            ]
            lines.append(f"| {label} | minutes to first rejection | " + " | ".join(delays) + " |")
    text = "\n".join(lines) + "\n"
    return atomic_write(out / "attacks.md", lambda tmp: Path(tmp).write_text(text))


def reproduce_attacks(
    out: str | Path,
    *,
    backend: str = "rc",
    models: str | Path | None = None,
    quick: bool = False,
    replicas: int = ReproduceBudgets.replicas,
    seed: int = 0,
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    reanchor: str = "",
    command: str = "",
    progress: bool = True,
) -> dict:
    """Runs the attack cells not yet in ``out/cells`` and writes ``attacks.md`` and
    ``attacks.json``; returns what ``attacks.json`` holds.

    Args:
        out: the results folder.

    Keyword Args:
        backend: the simulator. Defaults to ``"rc"``.
        models: folder of ``<preset>_{qnet,predictor,selector}.pt`` (as
            :func:`~torchrl_hvac.evaluation.report.reproduce` fills it). Defaults to ``None``:
            ``out/models``.
        quick: one replica, one day, for tests. Defaults to ``False``.
        replicas: buildings per cell. Defaults to ``3``.
        seed: seed of the buildings and the attacks. Defaults to ``0``.
        workers: sweep processes; ``None`` uses every core. Defaults to ``None``.
        engine: ``"local"`` or ``"ray"``. Defaults to ``"local"``.
        address: the Ray cluster. Defaults to ``None``.
        reanchor: the closed loop's rule for the cells behind it, ``"field=value,..."``
            (:meth:`~torchrl_hvac.transforms.closed_loop.Reanchor.parse`); ``""``, each pair's
            own (:mod:`~torchrl_hvac.evaluation.pair_rule`), else the default rule.
            Defaults to ``""``.
        command: the command line to record. Defaults to ``""``.
        progress: show progress. Defaults to ``True``.
    """
    out = Path(out)
    models = Path(models) if models is not None else out / "models"
    for preset in _PRESETS:
        for name, path in model_paths(models, preset).items():
            if not Path(path).is_file():
                raise ValueError(
                    f"the attack table needs the trained {name} of {preset} at {path!r}: run "
                    f"`torchrl-hvac reproduce --table faults --out {out}` first (it trains the "
                    "missing parts), or give --models"
                )
    started = time.perf_counter()
    replicas = 1 if quick else replicas
    settings = SweepSettings(
        replicas=replicas,
        seed=seed,
        period_days=1 if quick else 31,
        backend=backend,
        reanchor=reanchor,
    )
    cells = grid(_PRESETS, tuple(ATTACK_TABLES), ATTACK_CONTROLLERS)
    _io.stage(progress, f"the attack sweep: {len(cells)} cells into {out / 'cells'}")
    records = sweep(
        cells,
        lambda preset: model_paths(models, preset),
        out,
        settings,
        workers=workers,
        engine=engine,
        address=address,
        progress=progress,
    )
    tables = build_attack_table(records)
    results = {
        **run_record(command, settings, models),
        "wall_time_s": time.perf_counter() - started,
        "cells": len(records),
        "workers": workers or os.cpu_count(),
        "tables": tables,
        "claims": [
            {"claim": c, "holds": h, "measured": m} for c, h, m in check_attack_claims(tables)
        ],
    }
    write_json(out / "attacks.json", results)
    write_attack_report(out, results)
    return results
