"""From nothing to a measured predictor and selector for one building preset.

:func:`pretrain` collects the paper's 8 ON-OFF days, trains the predictor (labelled data
only) and the selector on them, writes both as float16 checkpoints, and measures the weights
as written on an August week that training never sees: predictor RMSE and selector quality
under IID (p = 0.3) and continuous (p₂ = 0.1, ϖ = 5) faults. ``make pretrained`` and
``torchrl-hvac reproduce`` both go through it. The training days also fit the building's
meter model for the meter check (:func:`meter_entry`; :func:`fit_pair_meter` fits it for a
pair trained before).
"""

from __future__ import annotations

import time
from pathlib import Path

from torchrl_hvac import _io, keys
from torchrl_hvac import pretrained as shipped
from torchrl_hvac._io import versions, write_json
from torchrl_hvac.configs import FreeRunConfig, TrainingData, _check_reference
from torchrl_hvac.envs import BuildingSpec, Period, make_building
from torchrl_hvac.envs.period import day_of_year
from torchrl_hvac.envs.spec import building_name, resolve_building
from torchrl_hvac.evaluation.pair_rule import METER_KEY, read_pair_report, write_pair_meter
from torchrl_hvac.modules import (
    OnOffController,
    PredictorConfig,
    SelectorConfig,
    load_checkpoint,
    save_checkpoint,
)
from torchrl_hvac.trainers.closed_loop import (
    closed_loop_report,
    closed_loop_windows,
    training_faults,
)
from torchrl_hvac.trainers.data import check_every, collect, collect_mix, windows
from torchrl_hvac.trainers.free_run import free_run_error, tune_free_run
from torchrl_hvac.trainers.predictor import (
    PredictorTrainingConfig,
    predictor_rmse,
    train_predictor,
)
from torchrl_hvac.trainers.selector import (
    SelectorTrainingConfig,
    selection_report,
    train_selector,
)
from torchrl_hvac.transforms.meter import MeterModel

EVAL_START = TrainingData.eval_start
#: The shipped weights' folder (``torchrl_hvac/pretrained``); :func:`pretrain` writes there
#: only when told to.
#:
#: :meta hide-value:
SHIPPED = Path(__file__).resolve().parent.parent / "pretrained"
#: How :func:`pretrain` departs from the paper's training when ``closed_loop``: the predictor
#: sees clean windows (its history is cleaned at run time, so it may lean on the last minute),
#: then it is fine-tuned on its own free runs
#: (:func:`~torchrl_hvac.trainers.free_run.tune_free_run`, ``free_run_steps``), the runs a
#: zone's estimate makes while its readings are rejected; the selector trains on closed-loop
#: windows every fourth minute (17,280 for the paper's 8 days: six fault settings from clean
#: to p = 0.9), its extra readings faulty with p = 0.5. docs/predictor.md has the
#: measurements.
CLOSED_LOOP_TRAINING = {
    "predictor": {"fault_p": 0.0},
    "windows": {"stride": 4},
    "selector": {"fault_p": 0.5},
}


def _check_training_days(start: str, days: int, every: int, eval_days: int, policies: str):
    """Refuses training days spread over the season for the paper's ON-OFF run (one run over
    consecutive days), and training days that fall in the measurement week."""
    check_every(every)
    if every != 1 and policies == "onoff":
        raise ValueError(
            f"every={every} spreads the training days, one trajectory each, which needs a policy "
            "mix (e.g. policies='onoff:8'); the paper's 'onoff' is one run over consecutive days"
        )
    first, measured = day_of_year(start), day_of_year(EVAL_START)
    train = {first + i * every for i in range(days)}
    overlap = sorted(train & set(range(measured, measured + eval_days)))
    if overlap:
        raise ValueError(
            f"training days from {start} ({days} days, every {every}) run into the measurement "
            f"week {EVAL_START} + {eval_days} days (day {overlap[0] - measured + 1} of it); "
            "train before it or after it"
        )


def pretrain(
    preset: str | BuildingSpec,
    out: str | Path,
    *,
    start: str = TrainingData.start,
    days: int = TrainingData.days,
    every: int = TrainingData.every,
    eval_days: int = TrainingData.eval_days,
    selector_epochs: int = SelectorTrainingConfig.epochs,
    predictor_epochs: int = PredictorTrainingConfig.epochs,
    seed: int = 0,
    backend: str = "rc",
    weather=None,
    command: str = "",
    progress: bool = True,
    overwrite_shipped: bool = False,
    closed_loop: bool = True,
    policies: str = TrainingData.policies,
    qnet=None,
    attacks: bool = False,
    reference: str = PredictorConfig.reference,
    free_run_steps: int = FreeRunConfig.steps,
) -> dict:
    """Trains and measures ``preset``'s predictor and selector; writes them under ``out``.

    Writes ``out/<preset>_predictor.pt``, ``out/<preset>_selector.pt`` and the report
    ``out/<preset>.json``, which it also returns (``<preset>`` a spec's ``name``). The report
    keeps the building's meter model (``"meter"``), fitted on the training days, for a rule
    with the meter check (:func:`~torchrl_hvac.evaluation.pair_rule.pair_meter`).

    Args:
        preset: the building: a preset name, or your own as a
            :class:`~torchrl_hvac.envs.BuildingSpec` (or its ``.json`` path).
        out: the folder.

    Keyword Args:
        start: first training day, MM-DD. Defaults to ``"07-01"``.
        days: training days. Defaults to ``8``.
        every: days from one training day to the next (``1``: consecutive), with a policy
            mix. Defaults to ``1``.
        eval_days: evaluation days from 08-01. Defaults to ``7``.
        selector_epochs: selector epochs. Defaults to ``50``.
        predictor_epochs: most predictor epochs. Defaults to ``100``.
        seed: training seed; the evaluation week uses ``seed + 1``. Defaults to ``0``.
        backend: the simulator the ON-OFF data come from (a spec's is its own).
            Defaults to ``"rc"``.
        weather: a weather name, EPW path or :class:`~torchrl_hvac.envs.Weather`, for the
            training and the evaluation data. Defaults to ``None``: Fresno, CA TMY3.
        command: the command line to record. Defaults to ``""``.
        progress: show progress bars. Defaults to ``True``.
        overwrite_shipped: allow ``out`` to be the package's own ``pretrained`` folder
            (``make pretrained`` does). Defaults to ``False``.
        closed_loop: train the pair for the closed-loop history
            (:mod:`torchrl_hvac.transforms.closed_loop`): the predictor on clean windows, the
            selector on the windows the closed loop visits (:data:`CLOSED_LOOP_TRAINING`),
            both measured in closed loop; ``False``: the paper's pair for the raw sensor
            window (predictor under P_pre = 0.1 faults, the paper's selector pairs).
            Defaults to ``True``.
        policies: what drives the building on the training days, a mix as
            ``"onoff:4,random:2,dqn:2"`` (:func:`~torchrl_hvac.trainers.data.collect_mix`,
            one day per trajectory); ``"onoff"`` is the paper's ON-OFF run over the whole
            period. Defaults to ``"onoff"``.
        qnet: the DQN (a Q-network or its checkpoint) for ``"dqn"`` in ``policies``, and to
            measure the pair on an August week the DQN drives; ``None``: the shipped one of
            a preset on the RC backend, if there is one. Defaults to ``None``.
        attacks: the closed-loop selector also trains on the plausible-value attacks
            (:func:`~torchrl_hvac.trainers.closed_loop.training_faults`). Defaults to
            ``False`` (docs/predictor.md measures both).
        reference: what the predictor predicts the deviation from
            (:class:`~torchrl_hvac.configs.PredictorConfig` ``reference``); ``"last"`` only
            for the closed-loop pair. Defaults to ``"median"``.
        free_run_steps: steps of the closed-loop predictor's fine-tuning on its own free runs
            (:class:`~torchrl_hvac.configs.FreeRunConfig`), ``0`` for none; the paper's pair
            (``closed_loop=False``) reads raw windows, never its own outputs, and is not
            tuned. Defaults to ``300``.

    Raises:
        ValueError: if ``out`` is the shipped weights' folder and ``overwrite_shipped`` is not
            set, if ``attacks`` is asked of the paper's (open-loop) pair, ``free_run_steps`` is
            negative, or ``reference`` is not one of :data:`~torchrl_hvac.configs.REFERENCES`
            (``"last"`` for the open-loop pair: its window holds raw readings, whose newest may
            be a fault), if ``every`` is not a positive integer or is asked of the paper's
            ON-OFF run (``policies="onoff"``), or if a training day falls in the measurement
            week.
    """
    _check_reference(reference)
    if reference == "last" and not closed_loop:
        raise ValueError(
            "reference='last' is for the closed-loop pair: the paper's predictor reads the raw "
            "sensor window, whose newest reading may be the fault; use 'median' or 'fixed'"
        )
    tuning = FreeRunConfig(steps=free_run_steps, seed=seed, progress=progress)  # checked now
    if attacks and not closed_loop:
        raise ValueError(
            "attacks=True trains the closed-loop selector on attacks; the paper's open-loop "
            "pair (closed_loop=False, --open-loop) trains on its own pairs"
        )
    _check_training_days(start, days, every, eval_days, policies)
    out = Path(out)
    if out.resolve() == SHIPPED and not overwrite_shipped:
        raise ValueError(
            f"{str(out)!r} holds the package's shipped weights; write elsewhere, or pass "
            "overwrite_shipped=True (--overwrite-shipped) to replace them"
        )
    preset = resolve_building(preset)
    name = building_name(preset)
    if isinstance(preset, BuildingSpec):
        backend = preset.backend
    started = time.perf_counter()
    qnet = qnet if qnet is not None else _shipped_qnet(preset, backend)
    where = {"backend": backend, "weather": weather, "qnet": qnet, "progress": progress}
    runs = {
        "train": training_days(preset, policies, Period(start, days), seed, every=every, **where),
        "eval": training_days(preset, "onoff", Period(EVAL_START, eval_days), seed + 1, **where),
    }
    if qnet is not None:
        _io.stage(progress, "an August week the DQN drives, to measure the pair on", "pretrain")
        runs["eval_dqn"] = collect_mix(
            preset,
            "dqn",
            EVAL_START,
            eval_days,
            seed=seed + 1,
            backend=backend,
            weather=weather,
            qnet=qnet,
            progress=progress,
        )
    train = windows(runs["train"]).reshape(-1)
    k, features = train.get(keys.HISTORY_STATES).shape[-2:]
    n_zones = (features - 2) // 2
    predictor = train_predictor(
        train,
        PredictorTrainingConfig(
            network=PredictorConfig(n_zones, k, reference=reference),
            epochs=predictor_epochs,
            seed=seed,
            progress=progress,
            **(CLOSED_LOOP_TRAINING["predictor"] if closed_loop else {}),
        ),
    )
    free_run = None
    if closed_loop and free_run_steps:
        stage = "the predictor fine-tuned on its own free runs over the training days"
        _io.stage(progress, stage, "pretrain")
        free_run = tune_free_run(predictor.net, runs["train"], tuning)
        predictor.net = free_run.net
    if closed_loop:
        stage = "selector data: the closed loop played over the training days"
        _io.stage(progress, stage, "pretrain")
        selector_data = closed_loop_windows(
            predictor.net,
            runs["train"],
            training_faults(attacks),
            k=k,
            seed=seed,
            **CLOSED_LOOP_TRAINING["windows"],
        )
    selector = train_selector(
        selector_data if closed_loop else train,
        SelectorTrainingConfig(
            network=SelectorConfig(n_zones, k, closed_loop=closed_loop),
            epochs=selector_epochs,
            seed=seed,
            progress=progress,
            **(CLOSED_LOOP_TRAINING["selector"] if closed_loop else {}),
        ),
        predictor=None if closed_loop else predictor.net,
    )
    meta = {
        "preset": name,
        "backend": backend,
        "closed_loop": closed_loop,
        "command": command,
        "versions": versions(),
    }
    if isinstance(preset, BuildingSpec):
        meta["building"] = {"model": preset.model, "options": preset.options}
    paths = {
        part: save_checkpoint(out / f"{name}_{part}.pt", result.net, meta, half=True)
        for part, result in (("predictor", predictor), ("selector", selector))
    }
    # Measure what was written (float16 weights), not the in-memory float32 nets.
    loaded = {part: load_checkpoint(path, kind=part)[0] for part, path in paths.items()}
    quality = closed_loop_report if closed_loop else selection_report
    report = {
        **meta,
        "train": {
            "start": start,
            "days": days,
            **({"every": every} if every != 1 else {}),
            "seed": seed,
            "windows": len(train),
            "policies": policies,
            "attacks": attacks,
        },
        "eval": {"start": EVAL_START, "days": eval_days, "seed": seed + 1},
        "predictor": {
            **_predictor_numbers(loaded["predictor"], runs["eval"], seed + 1),
            "training": {k: v for k, v in predictor.metrics.items() if k != "train/loss"},
            "free_run_tuning": None if free_run is None else free_run.metrics,
        },
        "selector": {
            **quality(loaded["selector"], loaded["predictor"], runs["eval"], k, seed + 1),
            "training": {
                k: v for k, v in selector.metrics.items() if k not in ("train/loss", "val/loss")
            },
        },
    }
    meter = meter_entry(runs["train"], runs["eval"], progress=progress)
    if meter is not None:
        report[METER_KEY] = {**meter, "fitted_on": _days_of(report["train"])}
    if "eval_dqn" in runs:
        # The same week, driven by the DQN: the states the pair meets under control.
        report["dqn_week"] = {
            "predictor": _predictor_numbers(loaded["predictor"], runs["eval_dqn"], seed + 1),
            "selector": quality(
                loaded["selector"], loaded["predictor"], runs["eval_dqn"], k, seed + 1
            ),
        }
    report["wall_time_s"] = time.perf_counter() - started
    write_json(out / f"{name}.json", report)
    return report


def _shipped_qnet(preset, backend: str):
    """The shipped DQN of an RC preset, for the ``"dqn"`` days; ``None`` for anything else."""
    if isinstance(preset, str) and backend == "rc" and preset in shipped.available():
        return shipped.load(preset, "qnet")
    return None


def training_days(
    preset,
    policies: str,
    period: Period,
    seed: int,
    *,
    every: int = 1,
    backend: str = "rc",
    weather=None,
    qnet=None,
    progress: bool = True,
):
    """The per-minute trajectory of ``period``'s days as :func:`pretrain` collects them:
    ``"onoff"``, the paper's ON-OFF run over the whole period (``[T + 1]``); any other mix of
    ``policies``, one day per trajectory (``[days, 1441]``,
    :func:`~torchrl_hvac.trainers.data.collect_mix`)."""
    if policies != "onoff":
        return collect_mix(
            preset,
            policies,
            period.start,
            period.days,
            seed=seed,
            backend=backend,
            weather=weather,
            qnet=qnet,
            progress=progress,
            every=every,
        )
    env = make_building(preset, backend, period=period, weather=weather, seed=seed, step_minutes=1)
    try:
        return collect(env, OnOffController(env.n_zones), period.minutes, progress=progress)
    finally:
        env.close()


def meter_entry(train, held_out=None, *, progress: bool = True) -> dict | None:
    """The building's meter model fitted on the healthy trajectory ``train``
    (:meth:`~torchrl_hvac.transforms.MeterModel.fit`) as a pair's report keeps it
    (:func:`~torchrl_hvac.evaluation.pair_rule.pair_meter`); ``None`` (said, with why) where
    ``train`` cannot tell the zones apart."""
    try:
        model = MeterModel.fit(train)
    except ValueError as err:
        _io.stage(progress, f"no meter model: {err}", "pretrain")
        return None
    return {**model.as_dict(), **_meter_errors(model, train, held_out)}


def _days_of(train: dict) -> dict:
    """The training days of a report's ``"train"`` entry, as a meter entry records them."""
    return {
        key: train[key] for key in ("start", "days", "every", "policies", "seed") if key in train
    }


def _meter_errors(model, train, held_out) -> dict:
    """``{"error_w": {"train": W, "held_out": W}}``: the model's RMS error on the days it was
    fitted on and on a week it was not."""
    error = {"train": model.error_w(train)}
    if held_out is not None:
        error["held_out"] = model.error_w(held_out)
    return {"error_w": error}


def fit_pair_meter(
    preset: str | BuildingSpec,
    models: str | Path,
    *,
    qnet=None,
    weather=None,
    command: str = "",
    progress: bool = True,
) -> dict:
    """Fits the building's meter model on a trained pair's own training days and keeps it in
    the pair's report, for a pair trained before :func:`pretrain` fitted one.

    The days are those the report records (``"train"``: start, days, every, policies,
    seed), collected again as :func:`pretrain` collected them; the model's error is also
    measured on the report's ON-OFF evaluation week.

    Args:
        preset: the building, as :func:`pretrain` took it.
        models: the pair's folder (``<name>_selector.pt`` and ``<name>.json``).

    Keyword Args:
        qnet: the DQN for the ``"dqn"`` days; ``None``: the folder's ``<name>_qnet.pt``,
            else the shipped one of an RC preset.
        weather: the weather the pair trained on. Defaults to Fresno, CA TMY3.
        command: the command line to record. Defaults to ``""``.
        progress: show progress. Defaults to ``True``.

    Returns:
        The entry kept (:func:`~torchrl_hvac.evaluation.pair_rule.write_pair_meter`).

    Raises:
        ValueError: for a folder without the pair's report, a report without its training
            days, or days that cannot tell the zones apart.
    """
    preset = resolve_building(preset)
    name = building_name(preset)
    selector = Path(models) / f"{name}_selector.pt"
    path, report = read_pair_report(selector, "the meter model")
    train, held = report.get("train"), report.get("eval")
    if not isinstance(train, dict) or not {"start", "days", "seed"} <= set(train):
        raise ValueError(f"{path} records no training days ('train': start, days, seed)")
    backend = preset.backend if isinstance(preset, BuildingSpec) else report.get("backend", "rc")
    if qnet is None and (Path(models) / f"{name}_qnet.pt").is_file():
        qnet = Path(models) / f"{name}_qnet.pt"
    qnet = qnet if qnet is not None else _shipped_qnet(preset, backend)
    policies = train.get("policies", "onoff")
    where = {"backend": backend, "weather": weather, "qnet": qnet, "progress": progress}
    _io.stage(progress, f"the pair's training days, {policies} from {train['start']}", "fit-meter")
    days = training_days(
        preset,
        policies,
        Period(train["start"], int(train["days"])),
        int(train["seed"]),
        every=int(train.get("every", 1)),
        **where,
    )
    week = None
    if isinstance(held, dict) and {"start", "days", "seed"} <= set(held):
        _io.stage(progress, "the ON-OFF evaluation week, to measure the model on", "fit-meter")
        period = Period(held["start"], int(held["days"]))
        week = training_days(preset, "onoff", period, int(held["seed"]), **where)
    model = MeterModel.fit(days)
    evidence = {
        **_meter_errors(model, days, week),
        "fitted_on": _days_of(train),
        "command": command,
        "versions": versions(),
    }
    write_pair_meter(selector, model, evidence)
    return {**model.as_dict(), **evidence}


def _predictor_numbers(predictor, trajectory, seed: int) -> dict[str, list[float]]:
    """Predictor RMSE per zone on a clean trajectory's windows (one or a day's batch): clean,
    with IID faults p = 0.1 in the window, and the last reading's (persistence); and how far
    its free run drifts (:func:`~torchrl_hvac.trainers.free_run.free_run_error`)."""
    evaluation = windows(trajectory).reshape(-1)
    n = evaluation.get(keys.TRUE_TEMPERATURE).shape[-1]
    last_reading = evaluation.get(keys.HISTORY_STATES)[:, -1, 1 : 1 + n]
    return {
        "rmse_clean": predictor_rmse(predictor, evaluation).tolist(),
        "rmse_iid_p0.1": predictor_rmse(predictor, evaluation, fault_p=0.1, seed=seed).tolist(),
        "rmse_last_reading": (last_reading - evaluation.get(keys.TRUE_TEMPERATURE))
        .pow(2)
        .mean(0)
        .sqrt()
        .tolist(),
        "free_run": free_run_error(predictor, trajectory, k=predictor.config.k),
    }
