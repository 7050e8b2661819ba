"""``torchrl-hvac reproduce``: from nothing to the paper's four fault tables on our buildings.

:func:`reproduce` trains what is missing (predictor and selector through
:func:`~torchrl_hvac.trainers.pretrain.pretrain`, the DQN through
:func:`~torchrl_hvac.trainers.dqn.train_dqn`; parts already in the models folder are reused),
runs the sweep of :mod:`torchrl_hvac.evaluation.sweep`, and writes ``results.json``,
``report.md`` (ours beside the paper's, in the paper's layout, with the violation reduction of
FTF and of the Hampel filter vs DQN per column, and each of the issue's claims checked) and two
figures: the four-zone temperature traces under IID faults p₁ = 0.4 (DQN above, FTF below) and
violation rate against fault probability / duration.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from torchrl_hvac import _io
from torchrl_hvac._io import atomic_write, versions, write_json
from torchrl_hvac.configs import ReproduceBudgets, rule_recipe
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation.paper import PAPER_TABLES
from torchrl_hvac.evaluation.plots import plot_zone_temperatures, pyplot, save_figure
from torchrl_hvac.evaluation.run import PAPER_CONTROLLERS, LearnedParts, evaluate
from torchrl_hvac.evaluation.sweep import (
    TABLES,
    Cell,
    SweepSettings,
    cell_meter,
    cell_rule,
    grid,
    sweep,
)
from torchrl_hvac.transforms import IIDFault

PRESETS = ("single_zone", "four_zone")
TABLE_NAMES = {(table, preset): f"{table}_{preset}" for table in TABLES for preset in PRESETS}
#: The controllers of the fault tables' rows, the paper's and the pre-cooling rule (the best
#: rule of docs/controllers.md) on the raw sensor, as a building has it today.
TABLE_CONTROLLERS = (*PAPER_CONTROLLERS, "precool")
#: The receding-horizon MPC on the raw sensor and behind FTF, rows of the RC reports only
#: (it plans on the RC model; on EnergyPlus that model misses by kelvins, docs/controllers.md).
MPC_CONTROLLERS = ("mpc", "mpc_ftf")
#: The MPC rows' airflow levels per zone, the shipped DQN's (both choose among the same
#: actions).
MPC_AIRFLOW_LEVELS = 5
#: The fault-free MPC of the bound section acts every minute on its plan (its program is still
#: solved once per control step): issue 17's MPC target, 1.03× the bound, is about the best
#: a model-based controller does, and the fault tables' MPC acts once per step, the DQN's
#: timing.
MPC_BENCHMARK_ACT_MINUTES = 1
LABELS = {
    "dqn": "DQN",
    "ftf": "FTF",
    "filter": "DQN + Hampel",
    "onoff": "ON-OFF",
    "precool": "pre-cooling rule",
    "mpc": "MPC",
    "mpc_ftf": "MPC + FTF",
}
PRESET_TITLES = {"single_zone": "one zone", "four_zone": "four zones"}
FAULT_TITLES = {"iid": "IID faults", "continuous": "continuous faults"}


def model_paths(models: Path, preset: str) -> dict[str, str]:
    """The checkpoint files of ``preset``'s parts in ``models``."""
    return {part: str(models / f"{preset}_{part}.pt") for part in ("qnet", "predictor", "selector")}


def bound_cell(preset: str) -> Cell:
    """The fault-free ``bound`` cell of ``preset``."""
    return Cell(preset, "iid", 0, "bound")


def mpc_benchmark_cell(preset: str) -> Cell:
    """The fault-free cell of ``preset``'s MPC acting every minute
    (:data:`MPC_BENCHMARK_ACT_MINUTES`), at the MPC rows' levels."""
    return Cell(preset, "iid", 0, "mpc", MPC_AIRFLOW_LEVELS, MPC_BENCHMARK_ACT_MINUTES)


def report_cells(backend: str) -> list[Cell]:
    """The sweep of a report: every fault table's cells for :data:`TABLE_CONTROLLERS`, and on
    RC those of :data:`MPC_CONTROLLERS` and, per preset, the fault-free ``bound`` cell and the
    MPC acting every minute (the bound and the MPC's model are the RC model's)."""
    cells = grid(PRESETS, controllers=TABLE_CONTROLLERS)
    if backend == "rc":
        cells += grid(PRESETS, controllers=MPC_CONTROLLERS, airflow_levels=_MPC_LEVELS)
        cells += [bound_cell(preset) for preset in PRESETS]
        cells += [mpc_benchmark_cell(preset) for preset in PRESETS]
    return cells


_MPC_LEVELS = dict.fromkeys(MPC_CONTROLLERS, MPC_AIRFLOW_LEVELS)


def table_cell(preset: str, table: str, x: float, controller: str) -> Cell:
    """The cell of one row and column of a report's tables (the MPC's at its own levels)."""
    return Cell(preset, table, x, controller, _MPC_LEVELS.get(controller, 0))


def build_bounds(records: dict[str, dict], presets=PRESETS) -> dict:
    """``results.json``'s ``bound``: per preset the perfect-foresight bound ($) and its plan
    tracked in the env (cost, θ per zone), from the sweep's ``bound`` cells where it has
    them (RC), and the MPC acting every minute (``mpc_cost``, ``mpc_theta``) where the sweep
    has its cell."""
    bounds = {}
    for preset in presets:
        record = records.get(bound_cell(preset).name)
        if record is not None:
            result = record["result"]
            bounds[preset] = {
                "bound": result["bound"],
                "tracked_cost": result["cost"],
                "tracked_theta": result["theta"],
            }
            mpc = records.get(mpc_benchmark_cell(preset).name)
            if mpc is not None:
                result = mpc["result"]
                bounds[preset].update(mpc_cost=result["cost"], mpc_theta=result["theta"])
    return bounds


def build_tables(records: dict[str, dict], presets=PRESETS) -> dict:
    """``results.json``'s ``tables`` from the sweep's cell records (means and spreads); a
    controller of :data:`TABLE_CONTROLLERS` without records (a report made before it was a
    row) is left out."""
    tables = {}
    for table, (x_name, xs) in TABLES.items():
        for preset in presets:
            controllers = {}
            for controller in (*TABLE_CONTROLLERS, *MPC_CONTROLLERS):
                names = [table_cell(preset, table, x, controller).name for x in xs]
                if not all(name in records for name in names):
                    continue
                rows = [records[name]["result"] for name in names]
                controllers[controller] = {
                    "theta": [r["theta"] for r in rows],
                    "theta_std": [r["theta_std"] for r in rows],
                    "cost": [r["cost"] for r in rows],
                    "cost_std": [r["cost_std"] for r in rows],
                    "energy_kwh": [r["energy_kwh"] for r in rows],
                    "discomfort_kh": [r["discomfort_kh"] for r in rows],
                }
                if all("estimator" in r for r in rows):
                    controllers[controller]["estimator"] = [r["estimator"] for r in rows]
            tables[TABLE_NAMES[table, preset]] = {
                "x_name": x_name,
                "x": list(xs),
                "controllers": controllers,
            }
    return tables


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def reduction_pct(baseline: list[float], ours: list[float]) -> float | None:
    """Violation reduction of ``ours`` vs ``baseline`` (zone means), %; None if baseline is 0."""
    base = _mean(baseline)
    return None if base == 0 else 100.0 * (base - _mean(ours)) / base


def fault_share_removed(clean: list[float], faulty: list[float], ours: list[float]) -> float | None:
    """The share of the violations faults add to the baseline that ``ours`` removes, %:
    ``(θ_faulty − θ_ours) / (θ_faulty − θ_clean)`` on zone means, with ``clean`` the
    baseline's fault-free θ. Where the baseline is already outside the band without faults,
    :func:`reduction_pct` cannot reach 100 % even for an estimator that removes every fault's
    effect; this can. None where faults add no violations to the baseline."""
    added = _mean(faulty) - _mean(clean)
    return None if added <= 0 else 100.0 * (_mean(faulty) - _mean(ours)) / added


def _fmt(value: float | None, digits: int = 2) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def table_title(name: str) -> str:
    """The heading of fault table ``name`` in a report: ``iid_single_zone`` is "IID faults,
    one zone"."""
    table, _, preset = name.partition("_")
    fault = FAULT_TITLES.get(table, table)
    return f"{fault[0].upper()}{fault[1:]}, {PRESET_TITLES.get(preset, preset)}"


def _table_markdown(name: str, ours: dict, paper: dict | None) -> list[str]:
    x_name = {"p1": "p₁", "duration": "ϖ"}[ours["x_name"]]
    header = f"| | | {x_name} = " + " | ".join(f"{x:g}" for x in ours["x"]) + " |"
    lines = [f"### {table_title(name)}", "", header, "|---|---|" + "---|" * len(ours["x"])]
    n = len(ours["controllers"]["dqn"]["theta"][0])
    for controller in ("dqn", "ftf", "filter", "onoff", "precool", *MPC_CONTROLLERS):
        values = ours["controllers"].get(controller)
        if values is None:
            continue
        for zone in range(n):
            label = "θ" if n == 1 else f"θ{zone + 1}"
            cells = " | ".join(
                f"{t[zone]:.2f} ± {s[zone]:.2f}"
                for t, s in zip(values["theta"], values["theta_std"], strict=True)
            )
            lines.append(f"| {LABELS[controller]} | {label} (%) | {cells} |")
        cells = " | ".join(f"{c:.1f}" for c in values["cost"])
        lines.append(f"| {LABELS[controller]} | cost ($) | {cells} |")
    for controller in ("dqn", "ftf", "filter"):
        errors = ours["controllers"][controller].get("estimator")
        if errors:
            cells = " | ".join(f"{_mean(e['estimate_rmse']):.2f}" for e in errors)
            lines.append(f"| {LABELS[controller]} | read − truth RMSE (K) | {cells} |")
    for controller, raw in (("ftf", "dqn"), ("filter", "dqn"), ("mpc_ftf", "mpc")):
        if controller not in ours["controllers"] or raw not in ours["controllers"]:
            continue
        cells = " | ".join(
            _fmt(reduction_pct(d, f), 1) + " %"
            for d, f in zip(
                ours["controllers"][raw]["theta"],
                ours["controllers"][controller]["theta"],
                strict=True,
            )
        )
        lines.append(f"| {LABELS[controller]} vs {LABELS[raw]} | fewer violations | {cells} |")
    dqn = ours["controllers"]["dqn"]["theta"]
    for controller in ("ftf", "filter"):
        theta = ours["controllers"][controller]["theta"]
        cells = " | ".join(
            ["–"]
            + [
                _fmt(fault_share_removed(dqn[0], d, f), 1) + " %"
                for d, f in zip(dqn[1:], theta[1:], strict=True)
            ]
        )
        lines.append(f"| {LABELS[controller]} vs DQN | fault-caused violations removed | {cells} |")
    if paper is not None:
        for controller in ("dqn", "ftf"):
            values = paper["controllers"][controller]
            cells = " | ".join(f"{_mean(t):.2f}" for t in values["theta"])
            lines.append(f"| paper {LABELS[controller]} | mean θ (%) | {cells} |")
            cells = " | ".join(f"{c:.1f}" for c in values["cost"])
            lines.append(f"| paper {LABELS[controller]} | cost ($) | {cells} |")
        cells = " | ".join(
            _fmt(reduction_pct(d, f), 1) + " %"
            for d, f in zip(
                paper["controllers"]["dqn"]["theta"],
                paper["controllers"]["ftf"]["theta"],
                strict=True,
            )
        )
        lines.append(f"| paper FTF vs DQN | fewer violations | {cells} |")
    return lines + [""]


#: The DQN's fault-free θ at which the controller issue asks it to beat the rule, per backend.
DQN_THETA_TARGET = {"rc": 0.5, "energyplus": 1.0}


def check_claims(
    tables: dict, bounds: dict | None = None, backend: str = "rc", presets=PRESETS
) -> list[tuple[str, bool | None, str]]:
    """The issues' claims, each ``(claim, holds, the numbers)``: the paper's shape (FTF cuts
    violations, costs about what the DQN costs) at the targets of the fault-tolerance issue
    (≥ 80 % fewer violations under IID and continuous faults, ≤ 1 % cost and ≤ 0.2 pp of θ
    without faults, better than a Hampel filter), and the controller issue's where the
    report has their rows (FTF + DQN within +5 % of the fault-free DQN's cost under faults;
    the DQN at most the pre-cooling rule's cost at the backend's θ target,
    :data:`DQN_THETA_TARGET`, and, on RC, 1.08× the bound ``bounds``; the MPC's), for each
    of ``presets``."""
    claims = []
    theta_target = DQN_THETA_TARGET.get(backend, 0.5)
    for preset in presets:
        iid = tables[f"iid_{preset}"]["controllers"]
        cont = tables[f"continuous_{preset}"]["controllers"]
        cuts = [
            reduction_pct(d, f)
            for d, f in zip(iid["dqn"]["theta"], iid["ftf"]["theta"], strict=True)
        ][1:]
        claims.append(
            (
                f"{preset}: FTF cuts violations vs DQN by ≥ 80 % at every IID p₁ ≥ 0.1",
                all(c is not None and c >= 80 for c in cuts),
                ", ".join(_fmt(c, 1) for c in cuts) + " %",
            )
        )
        cuts = [
            reduction_pct(d, f)
            for d, f in zip(cont["dqn"]["theta"], cont["ftf"]["theta"], strict=True)
        ][2:]
        claims.append(
            (
                f"{preset}: FTF cuts violations vs DQN by ≥ 80 % at every ϖ ≥ 2",
                all(c is not None and c >= 80 for c in cuts),
                ", ".join(_fmt(c, 1) for c in cuts) + " %",
            )
        )
        clean = iid["dqn"]["theta"][0]  # the one fault-free cell both tables share
        removed = [fault_share_removed(clean, d, f) for d, f in _paired(iid, cont, "dqn", "ftf")]
        claims.append(
            (
                f"{preset}: share of the violations faults add to the DQN that FTF removes "
                "(IID p₁ ≥ 0.1, then ϖ ≥ 2)",
                None,
                ", ".join(_fmt(c, 1) for c in removed) + " %",
            )
        )
        dqn_cost, ftf_cost = iid["dqn"]["cost"][0], iid["ftf"]["cost"][0]
        dqn_theta, ftf_theta = _mean(iid["dqn"]["theta"][0]), _mean(iid["ftf"]["theta"][0])
        claims.append(
            (
                f"{preset}: without faults FTF costs ≤ 1 % more than DQN and adds ≤ 0.2 pp of θ",
                ftf_cost <= 1.01 * dqn_cost and ftf_theta - dqn_theta <= 0.2,
                f"cost {dqn_cost:.1f} → {ftf_cost:.1f} $, θ {dqn_theta:.2f} → {ftf_theta:.2f} %",
            )
        )
        faulty = iid["ftf"]["cost"][1:] + cont["ftf"]["cost"][1:]
        worst = max(faulty) / ftf_cost - 1.0
        claims.append(
            (
                f"{preset}: FTF's cost under faults stays within +15 % of its fault-free cost",
                worst <= 0.15,
                f"worst {100 * worst:+.1f} %",
            )
        )
        x_iid, x_cont = tables[f"iid_{preset}"]["x"], tables[f"continuous_{preset}"]["x"]
        held = [c for x, c in zip(x_iid, iid["ftf"]["cost"], strict=True) if 0 < x <= 0.6]
        held += [c for x, c in zip(x_cont, cont["ftf"]["cost"], strict=True) if 0 < x <= 5]
        worst = max(held) / dqn_cost - 1.0
        claims.append(
            (
                f"{preset}: FTF + DQN's cost under faults (IID p₁ ≤ 0.6, ϖ ≤ 5) within +5 % of "
                "the fault-free DQN's",
                worst <= 0.05,
                f"worst {100 * worst:+.2f} % over {dqn_cost:.1f} $",
            )
        )
        if "precool" in iid:
            rule_cost, rule_theta = iid["precool"]["cost"][0], _mean(iid["precool"]["theta"][0])
            claims.append(
                (
                    f"{preset}: DQN without faults costs ≤ the pre-cooling rule at θ ≤ "
                    f"{theta_target:g} %",
                    dqn_cost <= rule_cost and dqn_theta <= theta_target,
                    f"DQN {dqn_cost:.2f} $ at θ {dqn_theta:.2f} %, rule {rule_cost:.2f} $ at "
                    f"θ {rule_theta:.2f} % ({100 * (dqn_cost / rule_cost - 1):+.1f} %)",
                )
            )
        if bounds and preset in bounds:
            bound = bounds[preset]["bound"]
            claims.append(
                (
                    f"{preset}: DQN without faults costs ≤ 1.08× the perfect-foresight bound",
                    dqn_cost <= 1.08 * bound,
                    f"{dqn_cost / bound:.3f}× ({dqn_cost:.2f} $ against {bound:.2f} $)",
                )
            )
        if "mpc" in iid and "mpc_ftf" in iid:
            claims += _mpc_claims(preset, iid, cont, (bounds or {}).get(preset))
        errors = iid["ftf"].get("estimator")
        if errors and "predicted_rmse" in errors[0]:
            predicted = _mean(errors[0]["predicted_rmse"])
            last = _mean(errors[0]["last_minute_rmse"])
            claims.append(
                (
                    f"{preset}: on FTF's own fault-free August, the predictor is within "
                    "0.15 K RMSE and no worse than the newest minute of its window",
                    predicted <= 0.15 and predicted <= last,
                    f"predictor {predicted:.3f} K, newest minute {last:.3f} K",
                )
            )
        onoff_cost, onoff_theta = iid["onoff"]["cost"][0], _mean(iid["onoff"]["theta"][0])
        claims.append(
            (
                f"{preset}: DQN without faults beats ON-OFF on cost at θ < 1 %",
                dqn_cost < onoff_cost and dqn_theta < 1.0,
                f"DQN {dqn_cost:.1f} $ at θ {dqn_theta:.2f} %, ON-OFF {onoff_cost:.1f} $ at "
                f"θ {onoff_theta:.2f} %",
            )
        )
        columns = [(f"p₁={x:g}", "iid") for x in TABLES["iid"][1][1:]]
        columns += [(f"ϖ={x:g}", "continuous") for x in TABLES["continuous"][1][1:]]
        ftf_mean = [_mean(t) for t in iid["ftf"]["theta"][1:] + cont["ftf"]["theta"][1:]]
        filt_mean = [_mean(t) for t in iid["filter"]["theta"][1:] + cont["filter"]["theta"][1:]]
        # FTF must beat the filter by 0.2 pp of θ, unless both are already under 0.2 %. A
        # missed column shows how far the filter is from FTF's own fault-free θ: no estimator
        # can win by more than that.
        clean = _mean(iid["ftf"]["theta"][0])
        missed = [
            f"{name} (FTF {g:.2f} %, Hampel {f:.2f} %, {f - g:.3f} pp apart; FTF without "
            f"faults {clean:.2f} %)"
            for (name, _), f, g in zip(columns, filt_mean, ftf_mean, strict=True)
            if not (g <= f - 0.2 or (f <= 0.2 and g <= 0.2))
        ]
        claims.append(
            (
                f"{preset}: FTF beats the Hampel filter (θ lower by ≥ 0.2 pp, or both ≤ 0.2 %) "
                "in every faulty column",
                not missed,
                f"{len(columns) - len(missed)} of {len(columns)} columns"
                + (f"; not at {'; '.join(missed)}" if missed else ""),
            )
        )
    return claims


def _paired(iid: dict, cont: dict, raw: str, ours: str) -> list[tuple]:
    """``(raw θ, ours θ)`` per zone list for the faulty columns the claims read: IID p₁ ≥
    0.1, then ϖ ≥ 2 (ϖ = 1 is the same fault rate as p₁ = 0.1)."""
    return [
        (d, f)
        for table, first in ((iid, 1), (cont, 2))
        for d, f in zip(table[raw]["theta"][first:], table[ours]["theta"][first:], strict=True)
    ]


def _mpc_claims(preset: str, iid: dict, cont: dict, bound: dict | None) -> list[tuple]:
    """The MPC rows' claims: near the bound without faults, and helped by FTF under them."""
    claims = []
    cost, theta = iid["mpc"]["cost"][0], _mean(iid["mpc"]["theta"][0])
    if bound is not None:

        def ratio(cost: float, theta: float) -> str:
            return f"{cost / bound['bound']:.3f}× ({cost:.2f} $) at θ {theta:.2f} %"

        # The benchmark acts every minute, the tables' MPC once a step; a report made before
        # the benchmark cell has only the latter.
        acts, numbers = "acting once per step", ratio(cost, theta)
        if "mpc_cost" in bound:
            once = numbers
            cost, theta = bound["mpc_cost"], _mean(bound["mpc_theta"])
            acts = "acting every minute"
            numbers = f"{ratio(cost, theta)}; acting once per step (the tables' MPC) {once}"
        claims.append(
            (
                f"{preset}: the MPC (perfect forecasts, {MPC_AIRFLOW_LEVELS} levels, {acts}) "
                "without faults costs ≤ 1.03× the bound at θ ≤ 0.1 %",
                cost <= 1.03 * bound["bound"] and theta <= 0.1,
                numbers,
            )
        )
    cuts = [reduction_pct(d, f) for d, f in _paired(iid, cont, "mpc", "mpc_ftf")]
    claims.append(
        (
            f"{preset}: behind FTF the MPC leaves the band less than on the raw sensor at every "
            "IID p₁ ≥ 0.1 and ϖ ≥ 2 (fewer violations)",
            all(c is not None and c > 0 for c in cuts),
            ", ".join(_fmt(c, 1) for c in cuts) + " %",
        )
    )
    return claims


#: How reports name each backend's buildings.
BACKEND_NAMES = {"rc": "RC", "energyplus": "EnergyPlus", "fmu": "FMU (RC model)"}


def write_report(out: Path, results: dict) -> Path:
    """``report.md``: ours beside the paper's, the claims, the figures, how it was made."""
    tables = results["tables"]
    bounds = results.get("bound") or {}
    backend = BACKEND_NAMES.get(results["backend"], results["backend"])
    rules = rule_recipe(results["backend"])
    lines = [
        f"# The paper's fault tables on the {backend} buildings",
        "",
        f"Command: `{results['command']}`  ",
        rule_line(results),
        f"Seeds: {results['seeds']} × {results['replicas']} replicas (buildings with their own "
        f"initial temperatures and fault draws); period {results['period']}; wall time "
        f"{results['wall_time_s'] / 60:.1f} min ({results['cells']} cells, "
        f"{results['cell_seconds'] / 60:.1f} CPU-min of evaluation on {results['workers']} "
        f"workers, {results.get('engine', 'local')} engine; cells already in `cells/` are "
        "reused, not rerun); versions "
        + ", ".join(f"{k} {v}" for k, v in results["versions"].items())
        + ".",
        "",
        "θ: share of minutes the *true* zone temperature is outside 19–24 °C (mean ± std over "
        "replicas); cost: August electricity cost. DQN reads the raw sensor; FTF is the same "
        "DQN behind the predictor and the selector (on the closed-loop history when the "
        "selector was trained for it: both every minute, on a window of their own estimates); "
        "DQN + Hampel is the same DQN behind a "
        "Hampel outlier filter; ON-OFF is the per-minute thermostat on the raw sensor, the "
        "pre-cooling rule (weekdays 06–12 about 20 °C before the peak, otherwise a "
        f"{rules.off_below_c:.1f}–{rules.on_above_c:.1f} °C band; `rule_recipe`) too, where "
        "the report has its rows; MPC is the receding-horizon controller on the RC model "
        f"(perfect forecasts, {MPC_AIRFLOW_LEVELS} airflow levels, re-planned every control "
        "step) on the raw sensor and MPC + FTF the same behind the predictor and the selector, "
        "on RC. "
        "Read − truth RMSE: the temperature the controller acted on at each control step "
        "against the true one, mean over zones (for DQN, the raw reading). The "
        "paper's rows come from its EnergyPlus buildings in Riverside, CA (Tables 3–6); ours "
        f"are our {backend} buildings in Fresno, CA, so compare shapes, not absolute values.",
        "",
    ]
    if "dqn_training" in results:
        training = results["dqn_training"].items()
        lines += ["DQN weights: " + "; ".join(f"{p}: {how}" for p, how in training) + ".", ""]
    lines += ["## Claims", "", "| claim | holds | measured |", "|---|---|---|"]
    for claim, holds, numbers in check_claims(tables, bounds, results["backend"]):
        verdict = "—" if holds is None else ("yes" if holds else "**no**")
        lines.append(f"| {claim} | {verdict} | {numbers} |")
    if bounds:
        lines += [
            "",
            "## The perfect-foresight bound (no faults)",
            "",
            "The least cost any controller could reach on the RC model with every zone in "
            "19–24 °C every minute, knowing August's weather and its own plant "
            "(`torchrl_hvac.control.perfect_foresight_bound`, mean over the replicas), and its "
            "plan played in the env by the plan tracker (`evaluate --controller bound`).",
        ]
        benchmark = all("mpc_cost" in bound for bound in bounds.values())
        header = (
            "| building | bound ($) | tracked plan ($) | tracked θ (%) | DQN ($) | DQN / bound |"
        )
        if benchmark:
            lines[-1] += (
                " The MPC columns are the MPC with perfect forecasts acting every minute on its "
                "plan, re-planned every control step (`evaluate --controller mpc "
                f"--airflow-levels {MPC_AIRFLOW_LEVELS} --mpc-act-minutes "
                f"{MPC_BENCHMARK_ACT_MINUTES}`); the tables' MPC acts once per step."
            )
            header += " MPC ($) | MPC θ (%) | MPC / bound |"
        lines += ["", header, "|---" * (header.count("|") - 1) + "|"]
        for preset, bound in bounds.items():
            dqn_cost = tables[f"iid_{preset}"]["controllers"]["dqn"]["cost"][0]
            row = (
                f"| {PRESET_TITLES.get(preset, preset)} | {bound['bound']:.2f} | "
                f"{bound['tracked_cost']:.2f} | {_mean(bound['tracked_theta']):.2f} | "
                f"{dqn_cost:.2f} | {dqn_cost / bound['bound']:.3f} |"
            )
            if benchmark:
                row += (
                    f" {bound['mpc_cost']:.2f} | {_mean(bound['mpc_theta']):.2f} | "
                    f"{bound['mpc_cost'] / bound['bound']:.3f} |"
                )
            lines.append(row)
    lines += ["", "## Tables", ""]
    for name, ours in tables.items():
        lines += _table_markdown(name, ours, PAPER_TABLES.get(name))
    lines += [
        "## Figures",
        "",
        "![The four zones' true temperatures over the first days of August under IID faults "
        "p₁ = 0.4, with the DQN on the raw sensor (above) and behind FTF (below)]"
        "(traces_four_zone_iid_0.4.png)",
        "",
        "![Mean θ against the fault rate: ours solid, the paper's dashed in the same colour; "
        "symlog axis, linear below 0.1 %](violation_curves.png)",
        "",
    ]
    text = "\n".join(lines)
    return atomic_write(out / "report.md", lambda tmp: Path(tmp).write_text(text))


def dqn_training(path: str | Path) -> str:
    """How the Q-network in ``path`` was trained, from its checkpoint, in words."""
    from torchrl_hvac.modules.checkpoint import load_checkpoint

    _, meta = load_checkpoint(path, kind="qnet")
    dqn = meta.get("dqn", {})
    text = (
        f"{dqn.get('total_frames', '?')} frames on {dqn.get('num_envs', '?')} "
        f"{dqn.get('backend', '?')} buildings"
    )
    if dqn.get("init_qnet"):
        text += f" from {Path(dqn['init_qnet']).name}"
    tuned = [
        f"{dqn['airflow_levels']} airflow levels" if dqn.get("airflow_levels", 2) != 2 else "",
        f"the {dqn['features']} observation" if dqn.get("features", "paper") != "paper" else "",
        "factored over the zones" if dqn.get("factored") else "",
        f"α = {dqn['cost_weight']:g}" if dqn.get("cost_weight") is not None else "",
        f"reward offset {dqn['reward_offset']:g}" if dqn.get("reward_offset") else "",
        "the bound's shadow prices as a reward potential"
        + (f" × {dqn['shaping_scale']:g}" if dqn.get("shaping_scale", 1.0) != 1.0 else "")
        if dqn.get("value_shaping")
        else "",
        f"seed {dqn['seed']}" if "seed" in dqn else "",
    ]
    if any(tuned):
        text += " (" + ", ".join(t for t in tuned if t) + ")"
    if "frames" in meta.get("eval", {}):
        text += f", kept the network of frame {meta['eval']['frames']}"
    return text


def plot_curves(tables: dict, path: Path, *, backend: str = "rc") -> Path:
    """Mean θ against p₁ and ϖ, per preset and controller: ours solid, the paper's dashed in
    the same colour. The θ axis is symlog (linear below 0.1 %), so that FTF's near-zero θ stays
    apart from the others' instead of collapsing onto the axis."""
    fig, axes = pyplot().subplots(2, 2, figsize=(10, 7.8), squeeze=False)
    for col, table in enumerate(TABLES):
        for row, preset in enumerate(PRESETS):
            ax = axes[row, col]
            name = TABLE_NAMES[table, preset]
            ours = tables[name]
            for i, controller in enumerate(PAPER_CONTROLLERS):
                theta = [_mean(t) for t in ours["controllers"][controller]["theta"]]
                color = f"C{i}"
                label = f"ours: {LABELS[controller]}"
                ax.plot(ours["x"], theta, marker="o", color=color, label=label)
                if controller in ("dqn", "ftf"):
                    paper = PAPER_TABLES[name]["controllers"][controller]["theta"]
                    ax.plot(
                        ours["x"],
                        [_mean(t) for t in paper],
                        ls="--",
                        color=color,
                        alpha=0.6,
                        label=f"paper: {LABELS[controller]}",
                    )
            ax.set_yscale("symlog", linthresh=0.1)
            ax.set_ylim(bottom=0)
            ax.set_title(f"{PRESET_TITLES[preset]}, {FAULT_TITLES[table]}", fontsize=10)
            ax.set_xlabel("p₁ (share of faulty minutes)" if table == "iid" else "ϖ (minutes)")
            ax.set_ylabel("mean θ (%), symlog")
    backend_name = BACKEND_NAMES.get(backend, backend)
    fig.suptitle(f"Comfort violations under sensor faults, {backend_name} buildings")
    return save_figure(fig, path, legend_from=axes[0, 0])


def train_controller(
    preset: str,
    models: Path,
    *,
    backend: str = "rc",
    dqn_frames: int = ReproduceBudgets.dqn_frames,
    quick: bool = False,
    progress: bool = True,
) -> Path:
    """Trains ``models/<preset>_qnet.pt``, the DQN of ``preset`` on ``backend``, from scratch.

    The recipe is :data:`~torchrl_hvac.configs.TUNED_DQN` (five levels, the tariff observation,
    α = 3e-3, reward centering, four zones factored). On RC it trains on the 64 buildings with
    :data:`~torchrl_hvac.configs.RC_DQN` on top (its frames, exploration and seed, the walls'
    temperature in the observation and the bound's shadow prices as a reward potential), the
    shipped weights' recipe (``make pretrained-dqn``); on another backend on 2 buildings of
    that backend, with its own seed, validated on 3 July days: on EnergyPlus that holds August
    at θ 0.56 % / 0.03 % where the RC weights fine-tuned there left 11.6 % / 6.1 %
    (``docs/controllers.md``).
    ``dqn_frames`` replaces the recipe's frames unless it is ``0``; epsilon anneals over the
    recipe's ``eps_frames`` (at most the frames), else over half the frames; the seed is the
    recipe's.
    """
    from torchrl_hvac.configs import dqn_recipe, exploration_frames
    from torchrl_hvac.trainers.dqn import DQNConfig, train_dqn

    target = Path(model_paths(models, preset)["qnet"])
    recipe = dqn_recipe(preset, backend)
    frames = 2 * 384 if quick else dqn_frames or recipe.get("total_frames", DQNConfig.total_frames)
    budget = {
        "total_frames": frames,
        "init_random_frames": 0 if quick else DQNConfig.init_random_frames,
        "eps_frames": 384
        if quick
        else min(exploration_frames(frames, recipe.get("eps_frames", 0)), frames),
        "eval_interval": 384 if quick else DQNConfig.eval_interval,
    }
    if backend == "rc":
        sites = {"eval_days": 1 if quick else DQNConfig.eval_days}
    else:
        sites = {"backend": backend, "num_envs": 2, "eval_days": 1 if quick else 3}
    config = DQNConfig(preset=preset, **sites, **{**recipe, **budget})
    with tempfile.TemporaryDirectory() as scratch:
        config.log_dir, config.logger, config.progress = Path(scratch), "none", progress
        train_dqn(config)
        trained = Path(scratch) / "qnet.pt"
        atomic_write(target, lambda tmp: shutil.copyfile(trained, tmp))
    return target


def reproduce(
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
    dqn_frames: int = ReproduceBudgets.dqn_frames,
    reanchor: str = "",
    command: str = "",
    progress: bool = True,
) -> dict:
    """Trains what is missing, runs the sweep and writes the report; returns ``results.json``.

    Three stages, each its own function: :func:`train_missing`, the sweep
    (:func:`~torchrl_hvac.evaluation.sweep.sweep`), then :func:`build_tables`,
    :func:`plot_results` and :func:`write_report`.

    Args:
        out: the results folder.

    Keyword Args:
        backend: the simulator. Defaults to ``"rc"``.
        models: folder of ``<preset>_{qnet,predictor,selector}.pt``; missing parts are trained
            into it. Defaults to ``None``: ``out/models``.
        quick: tiny budgets everywhere (one-day periods, one replica, minutes of training),
            for tests. Defaults to ``False``.
        replicas: buildings per cell. Defaults to ``3``.
        seed: seed of the sweep and of the predictor and selector's training (the DQN takes
            its recipe's). Defaults to ``0``.
        workers: sweep processes (or local Ray CPUs); ``None`` uses every core. Defaults to
            ``None``.
        engine: where the sweep's cells run, ``"local"`` or ``"ray"``
            (:func:`~torchrl_hvac.evaluation.sweep.run_cached`). Defaults to ``"local"``.
        address: the Ray cluster; ``None`` starts a local instance. Defaults to ``None``.
        dqn_frames: DQN training budget per preset, control steps (:func:`train_controller`,
            the tuned DQN from scratch); ``0`` is the recipe's. Defaults to ``0``.
        reanchor: the closed loop's rule for the cells behind it, ``"field=value,..."``
            (:meth:`~torchrl_hvac.transforms.closed_loop.Reanchor.parse`); ``""``, each pair's
            own (:mod:`~torchrl_hvac.evaluation.pair_rule`), else the default rule.
            Defaults to ``""``.
        command: the command line to record. Defaults to ``""``.
        progress: show progress bars. Defaults to ``True``.
    """
    out = Path(out)
    models = Path(models) if models is not None else out / "models"
    started = time.perf_counter()
    replicas = 1 if quick else replicas
    settings = SweepSettings(  # (a bad rule fails here, before anything is trained or run)
        replicas=replicas,
        seed=seed,
        period_days=1 if quick else 31,
        backend=backend,
        reanchor=reanchor,
    )
    _io.stage(progress, f"1/3 trained parts in {models} (the missing ones are trained now)")
    train_missing(
        models,
        backend=backend,
        seed=seed,
        dqn_frames=dqn_frames,
        quick=quick,
        command=command,
        progress=progress,
    )
    cells = report_cells(backend)
    _io.stage(progress, f"2/3 the fault sweep: {len(cells)} cells into {out / 'cells'}")
    sweep_started = time.perf_counter()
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
    sweep_seconds = time.perf_counter() - sweep_started
    _io.stage(progress, f"3/3 tables, figures and the report in {out}")
    tables = build_tables(records)
    bounds = build_bounds(records)
    plot_results(out, tables, models, backend=backend, seed=seed, quick=quick, reanchor=reanchor)
    results = {
        **run_record(command, settings, models),
        "dqn_training": {
            preset: dqn_training(model_paths(models, preset)["qnet"]) for preset in PRESETS
        },
        "wall_time_s": time.perf_counter() - started,
        "sweep_wall_time_s": sweep_seconds,
        "cells": len(records),
        "cell_seconds": sum(r.get("seconds", 0.0) for r in records.values()),
        "workers": workers or os.cpu_count(),
        "engine": engine,
        "tables": tables,
        "bound": bounds,
        "claims": [
            {"claim": c, "holds": h, "measured": m}
            for c, h, m in check_claims(tables, bounds, backend)
        ],
    }
    write_json(out / "results.json", results)
    write_report(out, results)
    return results


def run_record(command: str, settings: SweepSettings, models: Path) -> dict:
    """How a sweep's report was made: the command, versions, seeds, period, backend, the
    sweep's settings and the checkpoints of each preset (the head of ``results.json`` and
    ``attacks.json``)."""
    return {
        "command": command,
        "versions": versions(),
        "seeds": [settings.seed],
        "replicas": settings.replicas,
        "period": f"{settings.period_start} + {settings.period_days} days",
        "backend": settings.backend,
        "sweep": settings.key(),
        "models": {preset: model_paths(models, preset) for preset in PRESETS},
        "reanchor": {
            preset: cell_rule(settings, model_paths(models, preset)) for preset in PRESETS
        },
        "meter": {preset: cell_meter(settings, model_paths(models, preset)) for preset in PRESETS},
    }


def rule_line(results: dict) -> str:
    """The reports' line on the closed loop's rule of each preset's cells behind it."""
    rules = results.get("reanchor")
    if rules is None:  # (a report from before the rule was recorded)
        return "The closed loop's rule: not recorded.  "
    told = "; ".join(
        f"{preset} `{rule}`" if rule else f"{preset} the default" for preset, rule in rules.items()
    )
    fitted = [preset for preset, model in results.get("meter", {}).items() if model]
    meters = ""
    if fitted:  # (the meter check on the RC nameplate says nothing more than its rule)
        meters = (
            "The meter check's model is the one fitted to the building's meter and kept in "
            f"the pair's report (`pair_meter`) for {', '.join(fitted)}.  "
        )
    return (
        f"The closed loop's rule (`Reanchor`, for FTF; each pair's own unless `--reanchor` is "
        f"given, `torchrl_hvac.evaluation.pair_rule`): {told}.  " + meters
    )


#: What drives the building on the predictor and selector's training days (:func:`train_missing`,
#: every backend): ON-OFF, random airflow and the DQN's own days. Trained on ON-OFF days only,
#: the EnergyPlus predictor was 0.65-0.82 K off in the states the DQN visits (persistence
#: 0.25 K), and a five-level DQN drives airflows ON-OFF never runs (docs/predictor.md).
PAIR_POLICIES = "onoff:4,random:2,dqn:2"
#: The pair's training days by backend, then preset (:func:`train_missing`; the others: 8 days
#: from 07-01). On EnergyPlus the days are spread over June and July, before the test month:
#: eight consecutive days from 07-01 have no night under 17.8 °C, and the
#: one-zone predictor's free run, which a rejected sensor leaves the zone to, ended 2.0 K off
#: after two hours on the DQN's August week and 3.0 K on a September week; on one day every 6
#: from 06-01, 0.62 and 0.67 K. The four-zone pair trains on three times as many days (one
#: every 2 from 06-01 to 07-17): on eight its predictor was behind repeating the last reading
#: on the DQN's clean week in two zones of four (0.067-0.078 K against 0.052-0.071 K) and its
#: two-hour free run 0.82 K off; on 24, 0.039-0.051 K, ahead in every zone, and 0.42 K (two
#: of the 24 days fall in the pair rule's July week, 07-15 + 7). On one zone 24 days ran
#: better offline and worse in the tables (IID p₁ 0.8: 1.40 -> 1.79 %), so it keeps 8. On RC
#: the spread days made the one-zone free run worse (0.37 -> 0.48 K in August), so RC keeps
#: 07-01 (docs/predictor.md, "The training days" and "Three times the days").
PAIR_DAYS = {
    "energyplus": {
        "single_zone": {"start": "06-01", "every": 6},
        "four_zone": {"start": "06-01", "days": 24, "every": 2},
    }
}
#: The selector's epochs when :func:`train_missing` trains the pair, as ``make pretrained`` and
#: the EnergyPlus pair's command do (its held-out accuracy levels off by then, docs/predictor.md).
PAIR_SELECTOR_EPOCHS = 15


def train_missing(
    models: Path,
    *,
    backend: str,
    seed: int,
    dqn_frames: int,
    quick: bool,
    command: str,
    progress: bool,
) -> None:
    """Stage 1 of :func:`reproduce`: trains each preset's DQN (:func:`train_controller`) and
    then its predictor and selector (:func:`~torchrl_hvac.trainers.pretrain.pretrain`, on the
    :data:`PAIR_POLICIES` with that DQN, the building's :data:`PAIR_DAYS` and
    :data:`PAIR_SELECTOR_EPOCHS`) into ``models``, where they are missing."""
    from torchrl_hvac.trainers.pretrain import pretrain

    for preset in PRESETS:
        paths = model_paths(models, preset)
        if not Path(paths["qnet"]).is_file():
            train_controller(
                preset,
                models,
                backend=backend,
                dqn_frames=dqn_frames,
                quick=quick,
                progress=progress,
            )
        if not (Path(paths["predictor"]).is_file() and Path(paths["selector"]).is_file()):
            days = PAIR_DAYS.get(backend, {}).get(preset, {})
            budget = {"selector_epochs": PAIR_SELECTOR_EPOCHS, **days}
            if quick:
                budget.update(days=1, eval_days=1, selector_epochs=1, predictor_epochs=2)
            pretrain(
                preset,
                models,
                seed=seed,
                backend=backend,
                command=command,
                progress=progress,
                policies=PAIR_POLICIES,
                qnet=paths["qnet"],
                **budget,
            )


def plot_results(
    out: Path,
    tables: dict,
    models: Path,
    *,
    backend: str,
    seed: int,
    quick: bool,
    reanchor: str = "",
) -> None:
    """Stage 3 of :func:`reproduce`: the violation curves, and the four-zone traces of DQN and
    FTF under IID faults p₁ = 0.4 over the first days of August (FTF under ``reanchor``, as
    :func:`~torchrl_hvac.evaluation.sweep.cell_rule` resolves it)."""
    paths = model_paths(models, "four_zone")
    parts = LearnedParts(**paths)
    trace_period = Period("08-01", 1 if quick else 3)
    traces = {
        f"{LABELS[c]}, IID faults p₁ = 0.4": evaluate(
            c,
            "four_zone",
            [IIDFault(0.4)],
            parts=parts,
            replicas=1,
            seed=seed,
            period=trace_period,
            backend=backend,
            trajectory=True,
            reanchor=cell_rule(SweepSettings(reanchor=reanchor), paths),
        )["trajectory"][0]
        for c in ("dqn", "ftf")
    }
    plot_zone_temperatures(
        traces,
        out / "traces_four_zone_iid_0.4.png",
        title=f"Four zones, {BACKEND_NAMES.get(backend, backend)}, first days of August under IID "
        "faults p₁ = 0.4: the DQN on the raw sensor (above) and behind FTF (below)",
    )
    plot_curves(tables, out / "violation_curves.png", backend=backend)
