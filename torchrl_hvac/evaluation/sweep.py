"""The paper's fault grid, evaluated cell by cell in parallel, each cell saved as it finishes.

A cell is (preset, table, x, controller): table ``"iid"`` sweeps p₁ over
{0, 0.1, 0.2, 0.4, 0.6, 0.8}, table ``"continuous"`` sweeps the duration ϖ over {0, …, 5}
at p₂ = 0.1 (ϖ = 0 and p₁ = 0 are the same fault-free run, evaluated once); the attack
tables (:data:`ATTACK_TABLES`) run 2-hour plausible-value attacks on one zone. Each finished
cell is written atomically to ``out/cells/<name>.json`` with what it ran under: the sweep
settings, the package version and the content hash (SHA-256) of every checkpoint it used (and
the closed loop's re-anchoring rule for the cells behind it). A rerun skips the cells already
done under all of them, so an interrupted sweep resumes, and a cell whose models, settings,
rule or package version changed runs again.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from tqdm.auto import tqdm

from torchrl_hvac import _io
from torchrl_hvac._io import atomic_write, progress_bar
from torchrl_hvac.configs import MPCConfig, RuleConfig, SweepSettings, rule_recipe
from torchrl_hvac.distributed import FileArg, make_engine, short_error
from torchrl_hvac.envs import Period
from torchrl_hvac.envs.spec import building_name
from torchrl_hvac.evaluation.pair_rule import pair_meter, pair_rule
from torchrl_hvac.evaluation.run import (
    CONTROLLERS,
    NEEDS,
    PAPER_CONTROLLERS,
    LearnedParts,
    evaluate,
)
from torchrl_hvac.transforms import (
    AdversarialAttack,
    ContinuousFault,
    FaultModel,
    HoldAttack,
    IIDFault,
    MeterModel,
    RampAttack,
    ReplayAttack,
)
from torchrl_hvac.transforms.closed_loop import PLAUSIBLE_C, Reanchor

#: The paper's continuous-fault start probability p₂.
CONTINUOUS_P = 0.1
#: table -> (x name, x values)
TABLES = {
    "iid": ("p1", (0.0, 0.1, 0.2, 0.4, 0.6, 0.8)),
    "continuous": ("duration", (0, 1, 2, 3, 4, 5)),
}
#: The plausible-value attacks (:mod:`torchrl_hvac.transforms.attacks`), each a table whose x
#: is the attack's length in minutes; their settings are the models' defaults.
ATTACKS = {
    "hold": HoldAttack,
    "ramp": RampAttack,
    "replay": ReplayAttack,
    "adversarial": AdversarialAttack,
}
#: The probability per minute that an attack starts while none runs (one every 8 hours on
#: average, so 2-hour attacks cover a fifth of the month).
ATTACK_P = 1 / 480
#: The attacked zones (one, the first).
ATTACK_ZONES = (0,)
#: How long an attack lasts in the attack tables, minutes.
ATTACK_MINUTES = 120
#: The attack tables, each with the fault-free run and 2-hour attacks.
ATTACK_TABLES = {name: ("duration", (0, ATTACK_MINUTES)) for name in ATTACKS}
#: Every table a cell can come from.
FAULT_TABLES = {**TABLES, **ATTACK_TABLES}


def fault_models(table: str, x: float) -> list[FaultModel]:
    """Fresh fault models for one grid point: none for ``x == 0``, else the table's model,
    which checks ``x`` (a probability in [0, 1] for ``"iid"``, a whole number of minutes for
    the others).

    Raises:
        ValueError: for an unknown table, or an ``x`` its model does not take (a negative
            probability is not read as "no faults", nor 2.5 minutes as 2).
    """
    if table not in FAULT_TABLES:
        raise ValueError(f"unknown fault table {table!r}; expected one of {list(FAULT_TABLES)}")
    if x == 0:
        return []
    try:
        if table == "iid":
            return [IIDFault(float(x))]
        if table == "continuous":
            return [ContinuousFault(CONTINUOUS_P, x)]
        return [ATTACKS[table](ATTACK_P, x, zones=ATTACK_ZONES)]
    except ValueError as err:
        raise ValueError(f"x={x:g} of the {table!r} faults: {err}") from None


@dataclass(frozen=True)
class Cell:
    """One evaluation of the grid.

    Args:
        preset: the building.
        table: the fault table (:data:`FAULT_TABLES`).
        x: the table's x (``0``: no faults).
        controller: what controls it (:data:`~torchrl_hvac.evaluation.run.CONTROLLERS`).
        airflow_levels: the building's airflow levels for this cell, ``0`` for the sweep's
            (:class:`~torchrl_hvac.configs.SweepSettings`); a cell with its own says so in
            its name (``...-mpc-5lv``). Defaults to ``0``.
        act_minutes: the MPC's ``act_minutes`` for this cell
            (:class:`~torchrl_hvac.configs.MPCConfig`), ``0`` for the sweep's; a cell with its
            own says so in its name (``...-mpc-5lv-1min``). Defaults to ``0``.
    """

    preset: str
    table: str
    x: float
    controller: str
    airflow_levels: int = 0
    act_minutes: int = 0

    @property
    def clean(self) -> bool:
        return self.x == 0

    @property
    def name(self) -> str:
        building = building_name(self.preset)
        row = self.controller + (f"-{self.airflow_levels}lv" if self.airflow_levels else "")
        row += f"-{self.act_minutes}min" if self.act_minutes else ""
        if self.clean:
            return f"{building}-clean-{row}"
        return f"{building}-{self.table}-{self.x:g}-{row}"


def grid(
    presets: Sequence[str],
    tables: Sequence[str] = tuple(TABLES),
    controllers: Sequence[str] = PAPER_CONTROLLERS,
    airflow_levels: dict[str, int] | None = None,
) -> list[Cell]:
    """Every cell of the grid, the fault-free cell listed once per (preset, controller);
    ``airflow_levels`` ``{controller: levels}`` gives those controllers' cells their own."""
    airflow_levels = airflow_levels or {}
    for controller in controllers:
        if controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r}; expected one of {CONTROLLERS}")
    cells, seen = [], set()
    for preset in presets:
        for table in tables:
            if table not in FAULT_TABLES:
                raise ValueError(
                    f"unknown fault table {table!r}; expected one of {list(FAULT_TABLES)}"
                )
            for x in FAULT_TABLES[table][1]:
                for controller in controllers:
                    cell = Cell(preset, table, x, controller, airflow_levels.get(controller, 0))
                    if cell.name not in seen:
                        seen.add(cell.name)
                        cells.append(cell)
    return cells


def run_cell(
    cell: Cell, parts: dict[str, str], settings: SweepSettings, *, progress: bool = False
) -> dict:
    """Evaluates one cell; ``parts`` maps ``qnet``/``predictor``/``selector`` to checkpoints.

    No progress bar by default: cells run in worker processes, and the sweep's own bar counts
    them; a cell run alone (``torchrl-hvac evaluate``) asks for one.
    """
    import time

    import torch

    torch.set_num_threads(1)
    started = time.perf_counter()
    result = evaluate(
        cell.controller,
        cell.preset,
        fault_models(cell.table, cell.x),
        parts=LearnedParts(**parts, meter=_meter_of(settings)),
        replicas=settings.replicas,
        seed=settings.seed,
        period=Period(settings.period_start, settings.period_days),
        backend=settings.backend,
        progress=progress,
        mpc=MPCConfig(
            forecast=settings.mpc_forecast,
            horizon_hours=settings.mpc_horizon_hours,
            act_minutes=cell.act_minutes or settings.mpc_act_minutes or None,
        ),
        airflow_levels=cell.airflow_levels or settings.airflow_levels or None,
        weather=settings.weather or None,
        reanchor=Reanchor.parse(settings.reanchor),
    )
    seconds = time.perf_counter() - started
    return {
        "cell": asdict(cell),
        "settings": settings.key(),
        "seconds": seconds,
        "result": result,
    }


def _meter_of(settings: SweepSettings) -> MeterModel | None:
    """The meter model a cell's settings carry (:func:`cell_meter`), or ``None``."""
    if not settings.meter:
        return None
    return MeterModel.from_dict(json.loads(settings.meter), "the sweep's meter model")


def file_digest(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, hex: what a cached record says it was made from."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _version() -> str:
    import torchrl_hvac

    return torchrl_hvac.__version__


def load_cached(path: Path, settings: dict, key: dict | None = None) -> dict | None:
    """The record saved at ``path`` if it was made under ``settings``, with this package
    version and the same job ``key`` (e.g. checkpoint hashes); else ``None``."""
    try:
        saved = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = (
        saved.get("settings") == json.loads(json.dumps(settings))
        and saved.get("version") == _version()
        and saved.get("key") == json.loads(json.dumps(key or {}))
    )
    return saved if same else None


class SweepError(RuntimeError):
    """Some jobs of a sweep failed after every retry; the others' records are saved."""


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep: the workers are stopped, the ``finished`` of ``total`` records
    are saved in ``folder``, and the message says so and that the same call resumes."""

    def __init__(self, finished: int, total: int, folder: str | Path):
        super().__init__(finished, total, str(folder))
        self.finished, self.total, self.folder = finished, total, str(folder)

    def __str__(self) -> str:
        return (
            f"interrupted: {self.finished} of {self.total} finished, kept in {self.folder!r}; "
            "the same command resumes from there"
        )


def run_cached(
    jobs: dict[str, tuple],
    folder: str | Path,
    settings: dict,
    *,
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    retries: int = 2,
    progress: bool = True,
    desc: str = "sweep",
) -> dict[str, dict]:
    """Runs ``{name: (function, args)}`` on an engine, each record saved as it comes back.

    A job whose ``folder/<name>.json`` was written under the same ``settings``, by the same
    package version and with the same job key is not rerun; every function must return a record
    carrying ``"settings": settings``. Records are written atomically by this process
    (``"attempts"``, ``"version"`` and ``"key"`` added), so an interrupted run resumes where it
    stopped. A job that raises, or whose worker dies, is resubmitted up to ``retries`` times,
    each retry reported on stderr; jobs still failing after that raise a :class:`SweepError`
    once every other job has ended and been saved.

    Args:
        jobs: what to run, by record name: ``(function, args)`` or ``(function, args, key)``;
            ``args`` a tuple or a function returning it (called only for the jobs that run);
            ``key`` a JSON-able dict of what else the record depends on (the checkpoints'
            :func:`file_digest`). Files the function reads should be given as
            :class:`~torchrl_hvac.distributed.FileArg`.
        folder: where the records live.
        settings: what a saved record must have been made under to be reused.

    Keyword Args:
        workers: local processes, or the CPUs of a fresh local Ray instance; ``None`` uses
            every core. Defaults to ``None``.
        engine: ``"local"`` (process pool) or ``"ray"`` (:mod:`torchrl_hvac.distributed`).
            Defaults to ``"local"``.
        address: the Ray cluster for ``engine="ray"``; ``None`` starts a local instance.
            Defaults to ``None``.
        retries: resubmissions of a failed job. Defaults to ``2``.
        progress: show a progress bar. Defaults to ``True``.
        desc: the progress bar's label. Defaults to ``"sweep"``.
    """
    if int(retries) != retries or retries < 0:
        raise ValueError(f"retries must be a non-negative integer, got {retries}")
    folder = Path(folder)
    records, todo, keys = {}, {}, {}
    for name, (fn, args, *key) in jobs.items():
        keys[name] = key[0] if key else {}
        saved = load_cached(folder / f"{name}.json", settings, keys[name])
        if saved is not None:
            records[name] = saved
        else:
            todo[name] = (fn, args)
    if not todo:
        return records
    runner = make_engine(
        engine, workers=max(1, min(workers or os.cpu_count() or 1, len(todo))), address=address
    )
    bar = progress_bar(
        total=len(jobs), initial=len(records), desc=desc, unit="cell", progress=progress
    )
    t0 = time.perf_counter()
    calls = {name: (fn, args() if callable(args) else args) for name, (fn, args) in todo.items()}
    attempts = dict.fromkeys(calls, 0)
    failed: dict[str, str] = {}
    running: dict = {}
    interrupted = False
    try:
        running.update({runner.submit(*call): name for name, call in calls.items()})
        while running:
            for handle, record, error in runner.wait(list(running)):
                name = running.pop(handle)
                attempts[name] += 1
                if error is None:
                    record = {
                        **record,
                        "attempts": attempts[name],
                        "version": _version(),
                        "key": keys[name],
                    }
                    text = json.dumps(record, indent=1)
                    atomic_write(
                        folder / f"{name}.json", lambda tmp, t=text: Path(tmp).write_text(t)
                    )
                    records[name] = record
                    bar.update(1)
                    if bar.disable and progress:  # no bar (a log, not a terminal): a line
                        line = _progress_line(len(records), len(jobs), len(todo), t0)
                        _io.stage(True, line, desc)
                elif attempts[name] <= retries:
                    tqdm.write(
                        f"{desc}: {name} failed ({short_error(error)}); "
                        f"retry {attempts[name]} of {retries}",
                        file=sys.stderr,
                    )
                    running[runner.submit(*calls[name])] = name
                else:
                    failed[name] = short_error(error)
    except KeyboardInterrupt:
        interrupted = True
        raise SweepInterrupted(len(records), len(jobs), folder) from None
    finally:
        bar.close()
        if interrupted:
            runner.abort(list(running))  # end the jobs in flight now, not when they finish
        else:
            runner.close()
    if failed:
        lines = "\n".join(f"  {name}: {error}" for name, error in sorted(failed.items()))
        raise SweepError(
            f"{len(failed)} of {len(jobs)} jobs failed after {retries} retries:\n{lines}\n"
            f"the {len(records)} finished ones are saved in {str(folder)!r}; "
            "rerun the same command to run only the missing ones"
        )
    return records


def _progress_line(done: int, total: int, todo: int, started: float) -> str:
    """``"5/15 cells, 12.0 min so far, ~24 min left at this pace"``: the time left from this
    run's mean cell so far (the cells reused from disk cost nothing)."""
    elapsed = time.perf_counter() - started
    ran = todo - (total - done)
    left = elapsed / ran * (total - done) if ran else 0.0
    return (
        f"{done}/{total} cells, {elapsed / 60:.1f} min so far, ~{left / 60:.0f} min left at "
        "this pace"
    )


def cell_rule(settings: SweepSettings, paths: dict[str, str]) -> str:
    """The closed loop's rule a cell behind the selector ``paths["selector"]`` runs under:
    ``settings.reanchor``, or where that is ``""`` the rule chosen for the pair and kept in
    its report (:func:`~torchrl_hvac.evaluation.pair_rule.pair_rule`; ``""``, the default
    :class:`~torchrl_hvac.transforms.closed_loop.Reanchor`, where it has none)."""
    return settings.reanchor or pair_rule(paths["selector"])


def cell_meter(settings: SweepSettings, paths: dict[str, str]) -> str:
    """The meter model a cell behind the selector ``paths["selector"]`` runs its meter check
    on, as JSON: where its rule (:func:`cell_rule`) has one, the model kept in the pair's
    report (:func:`~torchrl_hvac.evaluation.pair_rule.pair_meter`); else ``""`` (none, or the
    RC nameplate)."""
    if Reanchor.parse(cell_rule(settings, paths)).meter_k is None:
        return ""
    model = pair_meter(paths["selector"])
    return "" if model is None else json.dumps(model.as_dict())


def cell_jobs(
    cells: Sequence[Cell], parts: Callable[[str], dict[str, str]], settings: SweepSettings
) -> dict[str, tuple]:
    """:func:`run_cached` jobs for ``cells``: each gets the checkpoints its controller needs,
    as :class:`~torchrl_hvac.distributed.FileArg`, and is keyed on their content hashes (and,
    behind the predictor and selector, on the closed loop's re-anchoring rule,
    :func:`cell_rule`: a new rule reruns those cells)."""
    digests: dict[str, str] = {}

    def digest(path: str) -> str:
        if path not in digests:
            if not Path(path).is_file():
                raise ValueError(f"checkpoint {path!r} does not exist")
            digests[path] = file_digest(path)
        return digests[path]

    def args(cell: Cell) -> tuple:
        paths = parts(cell.preset)
        files = {name: FileArg(str(paths[name])) for name in NEEDS[cell.controller]}
        if "selector" in NEEDS[cell.controller]:  # the rule is read here, beside the files
            told = {"reanchor": cell_rule(settings, paths), "meter": cell_meter(settings, paths)}
            return cell, files, replace(settings, **told)
        return cell, files, settings

    def key(cell: Cell) -> dict:
        paths = parts(cell.preset)
        key = {"checkpoints": {name: digest(str(paths[name])) for name in NEEDS[cell.controller]}}
        if "selector" in NEEDS[cell.controller]:  # the closed loop's rule is code, not weights
            key["reanchor"] = Reanchor.parse(cell_rule(settings, paths)).key()
            key["plausible_c"] = list(PLAUSIBLE_C)
            meter = cell_meter(settings, paths)
            if meter:  # (left out for the nameplate: older cells stay current)
                key["meter"] = json.loads(meter)
        rules = rule_recipe(settings.backend)
        if cell.controller in ("thermostat", "precool") and rules != RuleConfig():
            key["rules"] = asdict(rules)  # (left out at the defaults: older cells stay current)
        if cell.preset.endswith(".json"):  # a building spec: keyed on what it says
            key["building"] = file_digest(cell.preset)
        return key

    return {cell.name: (run_cell, lambda c=cell: args(c), key(cell)) for cell in cells}


def sweep(
    cells: Sequence[Cell],
    parts: Callable[[str], dict[str, str]],
    out: str | Path,
    settings: SweepSettings | None = None,
    *,
    workers: int | None = None,
    engine: str = "local",
    address: str | None = None,
    retries: int = 2,
    progress: bool = True,
) -> dict[str, dict]:
    """Runs every cell not already saved under ``out/cells``; returns ``{cell name: record}``.

    Args:
        cells: from :func:`grid`.
        parts: ``preset -> {"qnet": path, "predictor": path, "selector": path}``.
        out: the results folder.
        settings: how each cell runs. Defaults to :class:`SweepSettings` ``()``.

    Keyword Args:
        workers: processes (or local Ray CPUs); ``None`` uses every core. Defaults to ``None``.
        engine: ``"local"`` or ``"ray"``, see :func:`run_cached`. Defaults to ``"local"``.
        address: the Ray cluster; ``None`` starts a local instance. Defaults to ``None``.
        retries: resubmissions of a failed cell. Defaults to ``2``.
        progress: show a progress bar. Defaults to ``True``.
    """
    settings = settings if settings is not None else SweepSettings()
    return run_cached(
        cell_jobs(cells, parts, settings),
        Path(out) / "cells",
        settings.key(),
        workers=workers,
        engine=engine,
        address=address,
        retries=retries,
        progress=progress,
    )
