"""The paper's data-efficiency table: predictor RMSE against labelled samples, per strategy.

The labelled data are the paper's: 8 ON-OFF days of the four-zone building from July 1
(seed 0), windows every 2 minutes; a size of N samples is the first N windows in time order
(a new building's first days, so small sizes see only part of a day's weather). The test set is
an unseen August week (seed 1). As in the paper, training and test histories are fault-free.
Each (size, seed) cell fits its ARX model on its own labelled windows, trains every variant of
:data:`VARIANTS` (the five strategies with the tuned rates, MAL with the paper's printed sign,
and the rate-sensitive strategies with the paper's rates) and is saved as it finishes, so an
interrupted run resumes. :func:`reproduce_mal` writes ``mal.json``, ``mal.md`` and
``mal_rmse.png`` (the paper's four-zone building; another preset's or a building spec's files
are ``mal_<name>.*``, see :func:`mal_stem`).
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from torchrl_hvac import _io, keys
from torchrl_hvac._io import atomic_write, versions, write_json
from torchrl_hvac.configs import ReproduceBudgets
from torchrl_hvac.distributed import FileArg
from torchrl_hvac.envs.spec import building_name, resolve_building
from torchrl_hvac.evaluation.paper import PAPER_MAL
from torchrl_hvac.evaluation.plots import pyplot, save_figure
from torchrl_hvac.evaluation.sweep import run_cached
from torchrl_hvac.trainers.model_assisted import STRATEGIES, ModelAssistedConfig

#: The paper's labelled-data sizes.
SIZES = (360, 720, 1440, 2880, 5760)
#: The table's rows, each variant's ``(strategy, rates, sign)``.
VARIANTS = {
    **{strategy: (strategy, "tuned", 1) for strategy in STRATEGIES},
    "mal_printed_sign": ("mal", "tuned", -1),
    **{f"paper_rates/{s}": (s, "paper", 1) for s in ("distillation", "ru", "mal")},
}
#: ``--mal-variants``: every row, or only the paper's five strategies (the printed-sign and
#: paper-rate rows are properties of the update rule, not of the building).
VARIANT_SETS = {"all": tuple(VARIANTS), "strategies": tuple(STRATEGIES)}
LABELS = {
    "labelled_only": "labelled data only",
    "distillation": "distillation + fine-tuning",
    "ssl": "model-assisted SSL",
    "ru": "model-assisted RU",
    "mal": "model-assisted learning",
    "mal_printed_sign": "MAL, paper's printed sign",
}
#: Tiny budgets for ``quick`` runs (tests): every stage runs, for a few steps.
QUICK_BUDGET = dict(
    ssl_samples=64, ssl_rounds=1, ssl_task_epochs=1, iterations=4, distill_steps=8, final_epochs=2
)


@dataclass(frozen=True)
class MALSettings:
    """How every cell of the table runs (stored with each cell)."""

    preset: str = "four_zone"
    backend: str = "rc"
    train_start: str = "07-01"
    days: int = 8
    eval_start: str = "08-01"
    eval_days: int = 7
    fault_p: float = 0.0
    quick: bool = False
    variants: tuple[str, ...] = tuple(VARIANTS)


def mal_stem(preset: str) -> str:
    """The table's file stem: ``"mal"`` for the paper's four-zone building, ``"mal_<name>"``
    for another preset or a building spec (``mal_single_zone.md``, ``mal_single_zone_cells/``)."""
    name = building_name(preset)
    return "mal" if name == "four_zone" else f"mal_{name}"


def variant_config(variant: str, seed: int, settings: MALSettings, network) -> tuple[str, object]:
    """``(strategy, ModelAssistedConfig)`` of one row of the table."""
    strategy, rates, sign = VARIANTS[variant]
    budget = QUICK_BUDGET if settings.quick else {}
    common = dict(network=network, fault_p=settings.fault_p, seed=seed, progress=False, **budget)
    if rates == "paper":
        config = ModelAssistedConfig.paper(**common)
        if settings.quick:
            config = replace(config, distill_steps=QUICK_BUDGET["distill_steps"])
    else:
        config = ModelAssistedConfig(**common)
    return strategy, replace(config, sign=sign)


def record_settings(settings: MALSettings, network) -> dict:
    """What a saved cell must have been made under to be reused: the data and every variant's
    config (the configs' names are the variants; a cell of every variant keeps the record
    it had before variants could be chosen)."""
    configs = {v: asdict(variant_config(v, 0, settings, network)[1]) for v in settings.variants}
    for config in configs.values():
        config.pop("seed")
    data = {k: v for k, v in asdict(settings).items() if k != "variants"}
    return {**data, "configs": configs}


def _runs(settings: MALSettings, progress: bool) -> dict:
    from torchrl_hvac.envs import Period, make_building
    from torchrl_hvac.modules import OnOffController
    from torchrl_hvac.trainers.data import collect

    runs = {}
    for name, start, days, seed in (
        ("train", settings.train_start, settings.days, 0),
        ("eval", settings.eval_start, settings.eval_days, 1),
    ):
        period = Period(start, days)
        env = make_building(
            settings.preset, period=period, seed=seed, backend=settings.backend, step_minutes=1
        )
        runs[name] = collect(env, OnOffController(env.n_zones), period.minutes, progress=progress)
    return runs


def run_mal_cell(size: int, seed: int, data: str, settings: MALSettings) -> dict:
    """Trains every variant on the first ``size`` labelled windows; returns the cell's record."""
    import torch

    from torchrl_hvac.modules import PredictorConfig
    from torchrl_hvac.trainers.data import load_data, windows
    from torchrl_hvac.trainers.model_assisted import ModelAssistedTrainer
    from torchrl_hvac.trainers.predictor import predictor_rmse

    torch.set_num_threads(1)
    started = time.perf_counter()
    runs, _ = load_data(data)
    labelled, test = windows(runs["train"])[:size], windows(runs["eval"])
    k, features = labelled.get(keys.HISTORY_STATES).shape[-2:]
    network = PredictorConfig(n_zones=(features - 2) // 2, k=k)
    trainer = ModelAssistedTrainer(labelled, variant_config("mal", seed, settings, network)[1])
    variants = {}
    for variant in settings.variants:
        strategy, config = variant_config(variant, seed, settings, network)
        variant_started = time.perf_counter()
        result = trainer.train(strategy, config=config)
        rmse = predictor_rmse(result.net, test)
        variants[variant] = {
            "rmse": rmse.mean().item(),
            "rmse_per_zone": rmse.tolist(),
            "best_epoch": result.metrics["finetune/best_epoch"],
            "epochs": result.metrics["finetune/epochs"],
            "seconds": time.perf_counter() - variant_started,
        }
    return {
        "size": size,
        "seed": seed,
        "settings": record_settings(settings, network),
        "arx": trainer.arx.evaluate(runs["eval"], horizon=k),
        "variants": variants,
        "seconds": time.perf_counter() - started,
    }


def _stats(values: list[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    return mean, (sum((v - mean) ** 2 for v in values) / len(values)) ** 0.5


def build_table(records: dict[str, dict], sizes, seeds, variants=tuple(VARIANTS)) -> dict:
    """``{variant: {"rmse_mean": [per size], "rmse_std": [...], "rmse": [[per seed]]}}``."""
    table = {}
    for variant in variants:
        per_size = [
            [records[f"{size}-{seed}"]["variants"][variant]["rmse"] for seed in seeds]
            for size in sizes
        ]
        stats = [_stats(values) for values in per_size]
        table[variant] = {
            "rmse_mean": [m for m, _ in stats],
            "rmse_std": [s for _, s in stats],
            "rmse": per_size,
        }
    return table


#: An RMSE above this (K) is reported as a diverged run, not a number to compare.
DIVERGED_K = 100.0


def _rmse(value: float) -> str:
    return f"diverged ({value:.0e} K)" if value > DIVERGED_K else f"{value:.3f}"


def check_mal_claims(table: dict, sizes) -> list[dict]:
    """The paper's claims about its table, checked on ours (the sign and paper-rate claims
    only where the table has those rows)."""
    mean = {variant: row["rmse_mean"] for variant, row in table.items()}
    small = [i for i, s in enumerate(sizes) if s <= 1440]
    large = [i for i, s in enumerate(sizes) if s > 1440]
    full = mean["labelled_only"][-1]

    def listing(variant):
        return ", ".join(f"{s}: {_rmse(v)}" for s, v in zip(sizes, mean[variant], strict=True))

    claims = []

    def claim(text, holds, measured):
        claims.append({"claim": text, "holds": holds, "measured": measured})

    claim(
        "model-assisted learning beats labelled-only at every size",
        all(m < b for m, b in zip(mean["mal"], mean["labelled_only"], strict=True)),
        f"MAL {listing('mal')}; labelled-only {listing('labelled_only')}",
    )
    enough = [s for s, m in zip(sizes, mean["mal"], strict=True) if m <= full]
    claim(
        f"MAL with <= 1,440 samples matches labelled-only with {sizes[-1]} ({full:.3f} K)",
        bool(enough) and enough[0] <= 1440,
        f"smallest size where MAL <= {full:.3f}: {enough[0] if enough else 'none'}",
    )
    for variant in ("ssl", "ru"):
        claim(
            f"{LABELS[variant]} alone beats labelled-only at <= 1,440 samples",
            all(mean[variant][i] < mean["labelled_only"][i] for i in small),
            f"{listing(variant)}",
        )
    helps_small = all(mean["distillation"][i] < mean["labelled_only"][i] for i in small)
    helps_large = any(mean["distillation"][i] < mean["labelled_only"][i] for i in large)
    claim(
        "distillation helps at <= 1,440 samples and stops helping above",
        helps_small and not helps_large,
        f"distillation {listing('distillation')}",
    )
    if "mal_printed_sign" in mean:
        claim(
            "the corrected sign beats the printed sign at every size",
            all(a < b for a, b in zip(mean["mal"], mean["mal_printed_sign"], strict=True)),
            f"printed sign {listing('mal_printed_sign')}",
        )
    # With the paper's rates stage 2 barely moves: compare with the same run without it.
    for strategy, without in (
        ("distillation", "labelled_only"),
        ("ru", "labelled_only"),
        ("mal", "ssl"),
    ):
        if f"paper_rates/{strategy}" not in mean:
            continue
        paper = mean[f"paper_rates/{strategy}"]
        change = max(abs(p - b) for p, b in zip(paper, mean[without], strict=True))
        claim(
            f"{LABELS[strategy]} with the paper's rates (η₁ = 1e-4, η₂ = 1e-6)",
            None,
            f"{listing(f'paper_rates/{strategy}')}; differs from {LABELS[without]} by at most "
            f"{change:.3f} K",
        )
    return claims


def plot_mal(table: dict, sizes, path: Path) -> Path:
    """RMSE against labelled samples (log x): ours with seed spread, the paper's dashed."""
    fig, ax = pyplot().subplots(figsize=(7.5, 6))
    for i, strategy in enumerate(STRATEGIES):
        color = f"C{i}"
        row = table[strategy]
        ax.errorbar(
            sizes,
            row["rmse_mean"],
            yerr=row["rmse_std"],
            marker="o",
            color=color,
            capsize=3,
            label=f"ours: {LABELS[strategy]}",
        )
        ax.plot(
            PAPER_MAL["sizes"],
            PAPER_MAL["strategies"][strategy],
            ls="--",
            color=color,
            alpha=0.5,
            label=f"paper: {LABELS[strategy]}",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.xaxis.set_minor_locator(pyplot().NullLocator())
    ax.set_xticks(list(sizes), [str(s) for s in sizes])
    # Plain kelvin on the log axis, no minor labels (mathtext 6×10⁻¹ labels read poorly).
    low, high = ax.get_ylim()
    ticks = [t for t in (0.03, 0.05, 0.1, 0.2, 0.4, 0.8) if low <= t <= high]
    ax.yaxis.set_minor_formatter(pyplot().NullFormatter())
    ax.set_yticks(ticks, [f"{t:g}" for t in ticks])
    ax.set_xlabel("labelled samples")
    ax.set_ylabel("predictor RMSE on the August week (K)")
    # Below the axes: inside, it covered the curves between 720 and 1,440 samples.
    ax.legend(fontsize=7, ncol=2, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    return save_figure(fig, path)


def _row(label: str, values, spreads=None) -> str:
    cells = [
        _rmse(v) if spreads is None or v > DIVERGED_K else f"{v:.3f} ± {s:.3f}"
        for v, s in zip(values, spreads or values, strict=True)
    ]
    return f"| {label} | " + " | ".join(cells) + " |"


def _building_line(preset: str) -> list[str]:
    """For a building spec, what the building is (a preset is described in the docs)."""
    building = resolve_building(preset)
    if isinstance(building, str):
        return []
    options = ", ".join(f"{k} {v}" for k, v in building.options.items())
    return ["", f"Building: `{preset}`, {building.backend} model `{building.model}` ({options})."]


def write_mal_report(out: Path, results: dict) -> Path:
    """``mal.md`` (:func:`mal_stem`): our table beside the paper's, the claims, the figure,
    how it was made."""
    from torchrl_hvac.evaluation.report import BACKEND_NAMES, PRESET_TITLES

    stem = mal_stem(results["preset"])
    sizes = results["sizes"]
    header = "| strategy | " + " | ".join(str(s) for s in sizes) + " |"
    rule = "|---" * (len(sizes) + 1) + "|"
    name = building_name(results["preset"])
    building = (
        f"{PRESET_TITLES.get(name, name)}, "
        f"{BACKEND_NAMES.get(results['backend'], results['backend'])}"
    )
    lines = [
        f"# Model-assisted learning: predictor RMSE against labelled data ({building})",
        "",
        f"Command: `{results['command']}`  ",
        f"Seeds: {results['seeds']} (network initialisation, synthetic batches, shuffling; the "
        f"data are fixed: training July 1 + 8 days seed 0, test August 1 + 7 days seed 1); "
        f"fault-free training and test as in the paper; the cells took "
        f"{results['cell_seconds'] / 60:.0f} CPU-min on {results['workers']} workers, "
        f"{results.get('engine', 'local')} engine (cells "
        f"already in `{stem}_cells/` are reused, not rerun; this invocation took "
        f"{results['wall_time_s'] / 60:.1f} min); versions "
        + ", ".join(f"{k} {v}" for k, v in results["versions"].items())
        + ".",
        *_building_line(results["preset"]),
        "",
        "RMSE in K, mean over zones, mean ± std over seeds. A size of N is the first N windows "
        "in time order (N = 360 is the first 12 hours of July 1). Every strategy ends with the "
        "same fine-tuning (Adam 1e-3, at most 100 epochs, early stopping on the held-out last "
        "20 % of its windows), so the rows differ only in what happens before it. The ARX "
        f"model's own RMSE is {results['arx_rmse']:.3f} K over a "
        f"{results['arx']['horizon_minutes']}-minute open-loop rollout (how it makes "
        f"synthetic histories; paper "
        f"{PAPER_MAL['arx_rmse']} K); one minute ahead with its correction term it is "
        f"{results['arx']['one_step']:.3f} K, run open loop over the whole week "
        f"{results['arx']['free_run']:.3f} K. The last reading alone predicts the current "
        f"temperature with RMSE {results['last_reading_rmse']:.3f} K.",
        "",
        "## Claims",
        "",
        "| claim | holds | measured |",
        "|---|---|---|",
    ]
    for c in results["claims"]:
        verdict = "—" if c["holds"] is None else ("yes" if c["holds"] else "**no**")
        lines.append(f"| {c['claim']} | {verdict} | {c['measured']} |")
    lines += ["", "## Ours (tuned rates: η₁ = 0.5, η₂ = 0.3)", "", header, rule]
    table = results["table"]
    for variant in (*STRATEGIES, "mal_printed_sign"):
        if variant in table:
            row = table[variant]
            lines.append(_row(LABELS[variant], row["rmse_mean"], row["rmse_std"]))
    paper_rates = [s for s in ("distillation", "ru", "mal") if f"paper_rates/{s}" in table]
    if paper_rates:
        lines += ["", "## Ours with the paper's rates (η₁ = 1e-4, η₂ = 1e-6)", "", header, rule]
    for strategy in paper_rates:
        row = table[f"paper_rates/{strategy}"]
        lines.append(_row(LABELS[strategy], row["rmse_mean"], row["rmse_std"]))
    if len(table) < len(VARIANTS):
        lines += [
            "",
            "Run with the five strategies only (`--mal-variants strategies`): the printed-sign "
            "and paper-rate rows test the update rule, not the building, and are measured in "
            "the RC table.",
        ]
    lines += ["", "## The paper (its four-zone EnergyPlus building)", "", header, rule]
    for strategy in STRATEGIES:
        lines.append(_row(LABELS[strategy], PAPER_MAL["strategies"][strategy]))
    lines += [
        "",
        "## Figure",
        "",
        "![Predictor RMSE against labelled samples: ours with the "
        f"spread over seeds, the paper's dashed in the same colour]({stem}_rmse.png)",
        "",
    ]
    text = "\n".join(lines)
    return atomic_write(out / f"{stem}.md", lambda tmp: Path(tmp).write_text(text))


def reproduce_mal(
    out: str | Path,
    *,
    backend: str = "rc",
    preset: str = "four_zone",
    variants: str = "all",
    seeds=tuple(range(ReproduceBudgets.mal_seeds)),
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    quick: bool = False,
    command: str = "",
    progress: bool = True,
) -> dict:
    """Runs the table (reusing finished cells in ``out/mal_cells``) and writes its report.

    Args:
        out: the results folder.

    Keyword Args:
        backend: the simulator the data come from. Defaults to ``"rc"``.
        preset: the building: a preset, or a building spec ``.json``
            (:class:`~torchrl_hvac.envs.BuildingSpec`). Defaults to the paper's
            ``"four_zone"``.
        variants: the rows, a key of :data:`VARIANT_SETS`: ``"all"``, or ``"strategies"``
            for the five strategies only. Defaults to ``"all"``.
        seeds: training seeds. Defaults to ``(0, 1, 2)``.
        workers: processes (or local Ray CPUs); ``None`` uses every core. Defaults to ``None``.
        engine: where the cells run, ``"local"`` or ``"ray"``
            (:func:`~torchrl_hvac.evaluation.sweep.run_cached`). Defaults to ``"local"``.
        address: the Ray cluster; ``None`` starts a local instance. Defaults to ``None``.
        quick: one day of data, two small sizes, tiny budgets (for tests). Defaults to
            ``False``.
        command: the command line to record. Defaults to ``""``.
        progress: show progress bars. Defaults to ``True``.

    Returns:
        What ``mal.json`` holds.
    """
    from torchrl_hvac.modules import PredictorConfig
    from torchrl_hvac.trainers.data import windows

    out = Path(out)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("give at least one seed")
    if variants not in VARIANT_SETS:
        raise ValueError(f"variants must be one of {tuple(VARIANT_SETS)}, got {variants!r}")
    resolve_building(preset)  # an unknown preset or a bad spec fails here
    started = time.perf_counter()
    settings = MALSettings(
        preset=preset,
        backend=backend,
        days=1 if quick else 8,
        eval_days=1 if quick else 7,
        quick=quick,
        variants=VARIANT_SETS[variants],
    )
    stem = mal_stem(preset)
    sizes = (90, 180) if quick else SIZES
    _io.stage(
        progress,
        f"1/3 ON-OFF data of the {preset} {backend} building: {settings.days} days from "
        f"{settings.train_start} (labelled), {settings.eval_days} from {settings.eval_start} "
        "(test)",
    )
    runs = _runs(settings, progress)
    labelled, test = windows(runs["train"]), windows(runs["eval"])
    if sizes[-1] > len(labelled):
        raise ValueError(f"size {sizes[-1]} needs more than the {len(labelled)} labelled windows")
    n = test.get(keys.TRUE_TEMPERATURE).shape[-1]
    network = PredictorConfig(n, test.get(keys.HISTORY_STATES).shape[-2])
    _io.stage(
        progress,
        f"2/3 the model-assisted table: {len(sizes) * len(seeds)} cells (size x seed, "
        f"{len(settings.variants)} rows each) into {out / f'{stem}_cells'}",
    )
    records = run_mal_cells(
        runs,
        sizes,
        seeds,
        settings,
        network,
        out / f"{stem}_cells",
        workers=workers,
        engine=engine,
        address=address,
        progress=progress,
    )
    results = {
        "command": command,
        "versions": versions(),
        **mal_results(records, runs, sizes, seeds, settings, network),
        "workers": workers or os.cpu_count(),
        "engine": engine,
        "wall_time_s": time.perf_counter() - started,
    }
    _io.stage(progress, f"3/3 table, figure and report: {out / f'{stem}.md'}")
    plot_mal(results["table"], sizes, out / f"{stem}_rmse.png")
    write_json(out / f"{stem}.json", results)
    write_mal_report(out, results)
    return results


def run_mal_cells(
    runs: dict,
    sizes: Sequence[int],
    seeds: Sequence[int],
    settings: MALSettings,
    network,
    folder: Path,
    **engine_options,
) -> dict[str, dict]:
    """The run stage of :func:`reproduce_mal`: one :func:`run_mal_cell` per (size, seed), on
    the engine of ``engine_options`` (:func:`~torchrl_hvac.evaluation.sweep.run_cached`'s),
    each record kept in ``folder``."""
    from torchrl_hvac.trainers.data import save_data

    with tempfile.TemporaryDirectory() as scratch:
        data = str(save_data(Path(scratch) / "runs.pt", runs, {"settings": asdict(settings)}))
        # Largest first: two workers finish together, and the time left is not a guess
        # from the quick small cells.
        jobs = {
            f"{size}-{seed}": (run_mal_cell, (size, seed, FileArg(data), settings))
            for size in sorted(sizes, reverse=True)
            for seed in seeds
        }
        return run_cached(
            jobs,
            folder,
            record_settings(settings, network),
            desc="model-assisted table",
            **engine_options,
        )


def mal_results(
    records: dict, runs: dict, sizes: Sequence[int], seeds: Sequence[int], settings, network
) -> dict:
    """The summary stage of :func:`reproduce_mal`: the table, the ARX and last-reading
    references, the claims and the configs, as ``mal.json`` holds them."""
    from torchrl_hvac.trainers.abstract_model import ARXModel
    from torchrl_hvac.trainers.data import windows

    labelled, test = windows(runs["train"]), windows(runs["eval"])
    n, k = network.n_zones, network.k
    table = build_table(records, sizes, seeds, settings.variants)
    last = test.get(keys.HISTORY_STATES)[:, -1, 1 : 1 + n] - test.get(keys.TRUE_TEMPERATURE)
    full_arx = ARXModel(n).fit(labelled[: sizes[-1]]).evaluate(runs["eval"], k)
    return {
        "preset": settings.preset,
        "backend": settings.backend,
        "seeds": list(seeds),
        "sizes": list(sizes),
        "arx_rmse": full_arx["horizon"],
        "arx": full_arx,
        "arx_per_size": {str(s): records[f"{s}-{seeds[0]}"]["arx"] for s in sizes},
        "last_reading_rmse": last.pow(2).mean(0).sqrt().mean().item(),
        "strategies": {s: table[s] for s in STRATEGIES},
        **({"mal_printed_sign": table["mal_printed_sign"]} if "mal_printed_sign" in table else {}),
        "paper_rates": {
            s: table[f"paper_rates/{s}"]
            for s in ("distillation", "ru", "mal")
            if f"paper_rates/{s}" in table
        },
        "table": table,
        "claims": check_mal_claims(table, sizes),
        "paper": PAPER_MAL,
        "configs": {
            rates: asdict(variant_config(v, 0, settings, network)[1])
            for v, rates in (("mal", "tuned"), ("paper_rates/mal", "paper"))
        },
        "settings": asdict(settings),
        "cell_seconds": sum(r["seconds"] for r in records.values()),
    }
