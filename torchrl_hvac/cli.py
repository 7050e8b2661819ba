"""The ``torchrl-hvac`` command line.

Each subcommand's settings are one documented dataclass; its fields are the flags (``--days``),
their ``help`` metadata the help text, and their defaults the defaults. A flag that sets a
library setting is declared with ``_flag``, which takes its default from the config
dataclass in :mod:`torchrl_hvac.configs` (the one home of every default), and the command
builds that config from those flags with ``_options``.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torchrl_hvac
from torchrl_hvac import keys
from torchrl_hvac._io import versions, write_json
from torchrl_hvac.configs import (
    REFERENCES,
    DQNConfig,
    FreeRunConfig,
    ModelAssistedConfig,
    PredictorConfig,
    PredictorTrainingConfig,
    ReproduceBudgets,
    SelectorTrainingConfig,
    SweepSettings,
    TrainingData,
    exploration_frames,
)


def _flag(config: type, name: str, help: str):
    """A settings field whose default is field ``name`` of the ``config`` dataclass; the
    command passes it on to that config under that name (``_options``)."""
    f = config.__dataclass_fields__[name]
    default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
    return field(default=default, metadata={"help": help, "config": config, "name": name})


def _options(settings, config: type) -> dict:
    """The values of ``settings``' flags that belong to ``config``, under its field names."""
    return {
        f.metadata["name"]: getattr(settings, f.name)
        for f in dataclasses.fields(settings)
        if f.metadata.get("config") is config
    }


def _ray_address():
    """The ``--ray-address`` flag every Ray-capable command shares (``DQNConfig.ray_address``
    and the ``address`` of the sweeps; '' is None)."""
    return field(
        default="", metadata={"help": "Ray cluster address ('' = start a local Ray instance)"}
    )


#: ``--preset`` of the commands that take your own building too.
BUILDING_HELP = "building: a preset (single_zone, four_zone) or a building spec .json"
WEATHER_HELP = "weather name or EPW path ('' = Fresno, CA TMY3)"
REANCHOR_HELP = (
    "the closed loop's rule for the readings it distrusts, 'field=value,...' of "
    "torchrl_hvac.transforms.closed_loop.Reanchor, e.g. 'margin_k=0.1,margin_k_per_hour=0.4,"
    "margin_max_k=0.8' for the controller's margin ('' = the rule chosen for the pair and kept "
    "in its report, else the default; 'margin_k=None' = the default rule)"
)
POLICIES_HELP = (
    "what drives the building: onoff (the paper), or a mix of onoff, thermostat, precool, "
    "random, dqn with day weights, e.g. onoff:4,random:2,dqn:2 (one day per trajectory)"
)


@dataclass
class DemoSettings:
    """One August week on the four-zone RC building with IID sensor faults: the pretrained DQN
    on the raw sensor against the same DQN behind the pretrained predictor and selector (FTF),
    with the ON-OFF thermostat on clean sensors for reference."""

    preset: str = field(default="four_zone", metadata={"help": "building preset"})
    start: str = field(default="08-01", metadata={"help": "first day, MM-DD"})
    days: int = field(default=7, metadata={"help": "number of simulated days"})
    fault_p: float = field(default=0.2, metadata={"help": "IID fault probability per minute"})
    seed: int = field(default=0, metadata={"help": "seed of the env and the faults"})
    out: Path = field(default=Path("demo-output"), metadata={"help": "folder for the figure"})


def demo(settings: DemoSettings) -> int:
    from torchrl_hvac import pretrained
    from torchrl_hvac.envs import Period, make_building
    from torchrl_hvac.evaluation import (
        KPIs,
        LearnedParts,
        evaluate,
        kpi_table,
        plot_zone_temperatures,
    )
    from torchrl_hvac.transforms import IIDFault

    make_building(settings.preset)  # an unknown preset fails here, with the list of presets
    period = Period(start=settings.start, days=settings.days)
    parts = LearnedParts(
        **{part: pretrained.load(settings.preset, part) for part in pretrained.PARTS}
    )
    runs = {
        "onoff, no faults": ("onoff", []),
        f"dqn, IID faults p={settings.fault_p:g}": ("dqn", [IIDFault(settings.fault_p)]),
        f"ftf, IID faults p={settings.fault_p:g}": ("ftf", [IIDFault(settings.fault_p)]),
    }
    kpis, trajectories = {}, {}
    started = time.perf_counter()
    for label, (controller, faults) in runs.items():
        out = evaluate(
            controller,
            settings.preset,
            faults,
            parts=parts,
            replicas=1,
            seed=settings.seed,
            period=period,
            trajectory=True,
        )
        trajectories[label] = out["trajectory"][0]
        kpis[label] = KPIs.from_tensordict(out["trajectory"][0, -1]["next"])
    elapsed = time.perf_counter() - started
    print(
        f"{settings.preset}, {settings.days} days from {settings.start}, {len(runs)} runs in "
        f"{elapsed:.1f} s; θ = share of minutes the TRUE temperature is outside [19, 24] °C; "
        "dqn reads the raw sensor, ftf the same DQN behind the predictor and selector"
    )
    print(kpi_table(kpis))
    names = {
        "onoff": "ON-OFF thermostat on the raw sensor",
        "dqn": "DQN on the raw sensor",
        "ftf": "DQN behind the predictor and selector (FTF)",
    }
    panels = {}
    for label, (controller, faults) in runs.items():
        k = kpis[label]
        condition = f"IID faults p = {settings.fault_p:g}" if faults else "no faults"
        title = f"{names[controller]}, {condition}: θ {k.mean_violation_rate_pct:.2f} %"
        panels[f"{title}, {k.cost_usd:.2f} $"] = trajectories[label]
    figure = plot_zone_temperatures(
        panels,
        settings.out / f"{settings.preset}_dqn_vs_ftf.png",
        title=f"{settings.preset}, {settings.days} days from {settings.start}: true zone "
        "temperatures (θ: mean share of minutes outside the band)",
    )
    print(f"figure: {figure}")
    return 0


@dataclass
class CollectSettings:
    """Collect ON-OFF training data (the paper's 8 days) and its (history, label) windows."""

    preset: str = field(default="four_zone", metadata={"help": BUILDING_HELP})
    backend: str = field(default="rc", metadata={"help": "simulator of a preset"})
    weather: str = field(default="", metadata={"help": WEATHER_HELP})
    start: str = _flag(TrainingData, "start", "first day, MM-DD (before August)")
    days: int = _flag(TrainingData, "days", "number of simulated days")
    k: int = _flag(TrainingData, "k", "history window, minutes")
    stride: int = _flag(TrainingData, "stride", "minutes between samples")
    seed: int = field(default=0, metadata={"help": "seed of the env"})
    policies: str = _flag(TrainingData, "policies", POLICIES_HELP)
    qnet: str = field(default="", metadata={"help": "Q-network checkpoint for 'dqn' days"})
    out: Path = field(default=Path("data.pt"), metadata={"help": "output file"})


def collect(settings: CollectSettings) -> int:
    from torchrl_hvac.envs import Period, make_building
    from torchrl_hvac.envs.spec import building_name, building_zones
    from torchrl_hvac.modules import OnOffController
    from torchrl_hvac.trainers.data import collect as collect_trajectory
    from torchrl_hvac.trainers.data import collect_mix, save_data, windows

    period = Period(start=settings.start, days=settings.days)
    where = {"weather": settings.weather or None, "seed": settings.seed}
    if settings.policies != "onoff":
        trajectory = collect_mix(
            settings.preset,
            settings.policies,
            settings.start,
            settings.days,
            backend=settings.backend,
            qnet=settings.qnet or None,
            **where,
        )
    else:
        env = make_building(
            settings.preset, settings.backend, period=period, step_minutes=1, **where
        )
        try:
            trajectory = collect_trajectory(env, OnOffController(env.n_zones), period.minutes)
        finally:
            env.close()
    samples = windows(trajectory, k=settings.k, stride=settings.stride).reshape(-1)
    meta = {
        **dataclasses.asdict(settings),
        "preset": building_name(settings.preset),
        "out": str(settings.out),
        "n_zones": building_zones(settings.preset),
        "version": torchrl_hvac.__version__,
        "policy": settings.policies,
    }
    save_data(settings.out, {"trajectory": trajectory, "windows": samples}, meta)
    minutes = trajectory.shape.numel() - (trajectory.shape[0] if trajectory.batch_dims > 1 else 1)
    print(f"{minutes} minutes, {samples.shape[-1]} windows -> {settings.out}")
    return 0


@dataclass
class TrainPredictorSettings:
    """Train the temperature predictor on the windows `collect` wrote (labelled data only)."""

    data: Path = field(default=Path("data.pt"), metadata={"help": "file written by collect"})
    out: Path = field(default=Path("predictor.pt"), metadata={"help": "checkpoint to write"})
    metrics: Path = field(default=Path("predictor.json"), metadata={"help": "metrics JSON"})
    eval_data: str = field(
        default="", metadata={"help": "optional second collect file to report RMSE on"}
    )
    epochs: int = _flag(PredictorTrainingConfig, "epochs", "maximum epochs")
    fault_p: float = _flag(PredictorTrainingConfig, "fault_p", "P_pre, IID faults in training")
    reference: str = _flag(
        PredictorConfig,
        "reference",
        "predict the deviation from the window 'median', the 'fixed' T_ofs or the newest row "
        "held near the median ('last', for closed-loop windows)",
    )
    lr: float = _flag(PredictorTrainingConfig, "lr", "Adam learning rate")
    batch_size: int = _flag(PredictorTrainingConfig, "batch_size", "windows per step")
    patience: int = _flag(PredictorTrainingConfig, "patience", "early-stopping patience, epochs")
    seed: int = _flag(PredictorTrainingConfig, "seed", "seed")


#: IID fault probabilities in the evaluation histories that train-predictor reports RMSE for.
EVAL_FAULT_PROBABILITIES = (0.1, 0.3, 0.6)
EVAL_FAULT_KEYS = tuple(f"eval/rmse_iid_p{p:g}" for p in EVAL_FAULT_PROBABILITIES)


def train_predictor(settings: TrainPredictorSettings) -> int:
    from torchrl_hvac.modules import save_checkpoint
    from torchrl_hvac.trainers.data import load_data
    from torchrl_hvac.trainers.predictor import predictor_rmse
    from torchrl_hvac.trainers.predictor import train_predictor as train

    data, meta = load_data(settings.data)
    samples = data["windows"]
    n_zones, k = _window_shape(samples)
    config = PredictorTrainingConfig(
        network=PredictorConfig(n_zones=n_zones, k=k, **_options(settings, PredictorConfig)),
        **_options(settings, PredictorTrainingConfig),
        log_dir=_log_dir(settings.out),
    )
    started = time.perf_counter()
    result = train(samples, config)
    metrics = {
        **result.metrics,
        "wall_time_s": time.perf_counter() - started,
        "data": str(settings.data),
        "settings": {k: str(v) for k, v in dataclasses.asdict(settings).items()},
    }
    if settings.eval_data:
        evaluation, eval_meta = load_data(settings.eval_data)
        metrics["eval/data"] = settings.eval_data
        metrics["eval/rmse_clean"] = predictor_rmse(result.net, evaluation["windows"]).tolist()
        for p in EVAL_FAULT_PROBABILITIES:
            metrics[f"eval/rmse_iid_p{p:g}"] = predictor_rmse(
                result.net, evaluation["windows"], fault_p=p, seed=settings.seed
            ).tolist()
    save_checkpoint(settings.out, result.net, {"preset": meta.get("preset"), "data": meta})
    write_json(settings.metrics, metrics)
    for key in ("val/rmse_clean", "eval/rmse_clean", *EVAL_FAULT_KEYS):
        if key in metrics:
            print(f"{key} per zone (K): " + ", ".join(f"{v:.3f}" for v in metrics[key]))
    print(f"checkpoint: {settings.out}, metrics: {settings.metrics}")
    return 0


@dataclass
class TrainSelectorSettings:
    """Train the proposal selector on the windows `collect` wrote (self-supervised pairs)."""

    data: Path = field(default=Path("data.pt"), metadata={"help": "file written by collect"})
    predictor: str = field(
        default="",
        metadata={"help": "predictor checkpoint for the run-time pairs ('' = paper pairs only)"},
    )
    out: Path = field(default=Path("selector.pt"), metadata={"help": "checkpoint to write"})
    metrics: Path = field(default=Path("selector.json"), metadata={"help": "metrics JSON"})
    eval_data: str = field(
        default="",
        metadata={"help": "optional collect file to measure the choices on (needs --predictor)"},
    )
    epochs: int = _flag(SelectorTrainingConfig, "epochs", "epochs")
    fault_p: float = _flag(SelectorTrainingConfig, "fault_p", "P_sel, IID faults in the histories")
    predicted_pairs: int = _flag(
        SelectorTrainingConfig, "predicted_pairs", "run-time (raw, predicted) pairs per window"
    )
    lr: float = _flag(SelectorTrainingConfig, "lr", "Adam learning rate")
    batch_size: int = _flag(SelectorTrainingConfig, "batch_size", "pairs per step")
    seed: int = _flag(SelectorTrainingConfig, "seed", "seed")


def train_selector(settings: TrainSelectorSettings) -> int:
    from torchrl_hvac.modules import SelectorConfig, load_checkpoint, save_checkpoint
    from torchrl_hvac.trainers.data import load_data
    from torchrl_hvac.trainers.selector import selection_report
    from torchrl_hvac.trainers.selector import train_selector as train

    data, meta = load_data(settings.data)
    samples = data["windows"]
    n_zones, k = _window_shape(samples)
    predictor = None
    if settings.predictor:
        predictor, _ = load_checkpoint(settings.predictor, n_zones=n_zones, k=k, kind="predictor")
    elif settings.eval_data:
        raise ValueError("--eval-data measures predictor + selector: give --predictor too")
    config = SelectorTrainingConfig(
        network=SelectorConfig(n_zones=n_zones, k=k),
        **_options(settings, SelectorTrainingConfig),
        log_dir=_log_dir(settings.out),
    )
    started = time.perf_counter()
    result = train(samples, config, predictor=predictor)
    metrics = {
        **result.metrics,
        "wall_time_s": time.perf_counter() - started,
        "data": str(settings.data),
        "settings": {k: str(v) for k, v in dataclasses.asdict(settings).items()},
    }
    if settings.eval_data:
        evaluation, _ = load_data(settings.eval_data)
        metrics["eval"] = selection_report(
            result.net, predictor, evaluation["trajectory"], k, seed=settings.seed + 1
        )
    save_checkpoint(settings.out, result.net, {"preset": meta.get("preset"), "data": meta})
    write_json(settings.metrics, metrics)
    print(f"val/accuracy {metrics['val/accuracy'][result.metrics['best_epoch']]:.4f}")
    for faults, quality in metrics.get("eval", {}).items():
        print(
            f"{faults}: closer pick "
            + ", ".join(f"{v:.4f}" for v in quality["closer_pick"])
            + "; let through "
            + ", ".join(f"{v:.4f}" for v in quality["let_through"])
        )
    print(f"checkpoint: {settings.out}, metrics: {settings.metrics}")
    return 0


@dataclass
class TrainDQNSettings:
    """Train the DQN controller with TorchRL's stock DQNTrainer on fault-free buildings (one
    random June-September day per episode); writes OUT/qnet.pt and OUT/metrics.json."""

    preset: str = _flag(DQNConfig, "preset", BUILDING_HELP)
    backend: str = _flag(DQNConfig, "backend", "simulator: rc, energyplus or fmu")
    recipe: str = field(
        default="paper",
        metadata={
            "help": "paper (the paper's DQN: these defaults) or tuned (torchrl_hvac.configs."
            "TUNED_DQN, with RC_DQN's frames and seed on rc: the shipped weights); the flags "
            "not given take the recipe's values",
            "choices": ("paper", "tuned"),
        },
    )
    init_qnet: str = field(
        default="",
        metadata={"help": "start from this Q-network checkpoint (fine-tuning; no random frames)"},
    )
    eps_init: float = _flag(DQNConfig, "eps_init", "initial exploration rate")
    eval_days: int = _flag(DQNConfig, "eval_days", "days of the July validation period")
    frames: int = _flag(DQNConfig, "total_frames", "control steps to train for")
    eps_frames: int = field(
        default=0,
        metadata={"help": "frames over which epsilon anneals to its end (0 = half of --frames)"},
    )
    num_envs: int = _flag(DQNConfig, "num_envs", "buildings simulated together")
    collector: str = _flag(
        DQNConfig,
        "collector",
        "single (this process), multi (MultiSyncCollector, local processes) or ray (RayCollector)",
    )
    num_collectors: int = _flag(
        DQNConfig, "num_collectors", "workers of the multi and ray collectors"
    )
    ray_address: str = _ray_address()
    lr: float = _flag(DQNConfig, "lr", "Adam learning rate")
    batch_size: int = _flag(DQNConfig, "batch_size", "transitions per gradient step")
    eval_interval: int = _flag(
        DQNConfig, "eval_interval", "frames between greedy validation-week evaluations"
    )
    logger: str = _flag(DQNConfig, "logger", "csv, tensorboard or none")
    seed: int = _flag(DQNConfig, "seed", "seed")
    features: str = _flag(
        DQNConfig,
        "features",
        "observation: paper, tariff (+ price, day of week, airflow), trend (+ the last hour's "
        "estimates and airflows) or mass (tariff + each zone's wall temperature, from an RC "
        "model)",
    )
    airflow_levels: int = _flag(DQNConfig, "airflow_levels", "airflow levels per zone")
    setpoints: str = field(
        default="",
        metadata={
            "help": "comma-separated zone setpoints in °C the DQN picks from every step, tracked "
            "every minute by an on/off deadband loop in the building ('' = it picks the airflow)"
        },
    )
    setpoint_deadband: float = field(
        default=0.0,
        metadata={
            "help": "half the width of the setpoint loop's deadband in K: full airflow above "
            "setpoint + it, off below setpoint - it (0 = the building's, 0.4; with --setpoints)"
        },
    )
    control_step_minutes: int = field(
        default=0,
        metadata={
            "help": "minutes between the DQN's decisions, the building's control step (0 = "
            "the building's, 15); --frames, --eps-frames and --eval-interval count these steps"
        },
    )
    n_steps: int = _flag(
        DQNConfig, "n_steps", "rewards summed into one target (TorchRL's MultiStep); 1 = one-step"
    )
    prioritized: bool = _flag(DQNConfig, "prioritized", "prioritized replay instead of uniform")
    dueling: bool = _flag(DQNConfig, "dueling", "a dueling Q-network head (Q = V + A - mean A)")
    factored: bool = _flag(
        DQNConfig, "factored", "a Q-network factored over the zones (joint Q = sum of zone Qs)"
    )
    shared_action: bool = _flag(
        DQNConfig,
        "shared_action",
        "one action for every zone: the setpoint (or airflow level) all zones take, a "
        "building-wide schedule",
    )
    reward_offset: float = _flag(
        DQNConfig, "reward_offset", "added to every training reward (reward centering)"
    )
    demo_days: int = _flag(
        DQNConfig,
        "demo_days",
        "days of the MPC's transitions (from June 1) put in the replay buffer before training",
    )
    demo_envs: int = _flag(DQNConfig, "demo_envs", "buildings the demonstrations run on")
    demo_epsilon: float = _flag(
        DQNConfig, "demo_epsilon", "fraction of the demonstrations' steps acted at random"
    )
    value_shaping: bool = _flag(
        DQNConfig,
        "value_shaping",
        "add the bound's shadow prices of the air and walls as a potential to the training "
        "reward (needs --features mass)",
    )
    frames_per_batch: int = _flag(
        DQNConfig, "frames_per_batch", "control steps per collection, a multiple of --num-envs"
    )
    optim_steps_per_batch: int = _flag(
        DQNConfig, "optim_steps_per_batch", "gradient steps per collection"
    )
    cost_weight: float = field(
        default=0.0, metadata={"help": "reward weight α on cost in $ (0 = the building's, 1e-3)"}
    )
    violation_weight: float = field(
        default=0.0,
        metadata={"help": "reward weight β on degree-minutes (0 = the building's, 6.25e-4)"},
    )
    out: Path = _flag(DQNConfig, "log_dir", "folder for logs + weights")
    given: frozenset = field(default=frozenset(), metadata={"cli": False})


def with_recipe(settings: TrainDQNSettings) -> TrainDQNSettings:
    """``settings`` with ``--recipe``'s values (:func:`~torchrl_hvac.configs.dqn_recipe`) in
    every flag not given on the command line (``settings.given``; built in code, with no
    ``given``: every flag still at its default); ``--recipe paper`` changes nothing. So
    ``--recipe tuned --seed 0`` trains seed 0, though 0 is also the flag's default."""
    if settings.recipe == "paper":
        return settings
    from torchrl_hvac.configs import dqn_recipe

    defaults = {f.name: f.default for f in dataclasses.fields(TrainDQNSettings)}
    changes = {}
    for key, value in dqn_recipe(settings.preset, settings.backend).items():
        name = "frames" if key == "total_frames" else key
        given = name in settings.given
        if not given and getattr(settings, name) == defaults[name]:
            changes[name] = value
    return dataclasses.replace(settings, **changes)


def _temperatures(text: str, flag: str) -> tuple[float, ...]:
    """A comma list of temperatures (°C), or a clear error naming ``flag``."""
    try:
        return tuple(float(part) for part in text.split(",") if part.strip())
    except ValueError as err:
        raise ValueError(
            f"{flag} must be comma-separated temperatures in °C, got {text!r}"
        ) from err


def train_dqn(settings: TrainDQNSettings) -> int:
    from torchrl_hvac.trainers.dqn import train_dqn as train

    settings = with_recipe(settings)
    config = DQNConfig(
        **_options(settings, DQNConfig),
        init_qnet=Path(settings.init_qnet) if settings.init_qnet else None,
        init_random_frames=0 if settings.init_qnet else DQNConfig.init_random_frames,
        ray_address=settings.ray_address or None,
        eps_frames=exploration_frames(settings.frames, settings.eps_frames),
        cost_weight=settings.cost_weight or None,
        violation_weight=settings.violation_weight or None,
        setpoints=_temperatures(settings.setpoints, "--setpoints"),
        setpoint_deadband_c=settings.setpoint_deadband or None,
        control_step_minutes=settings.control_step_minutes or None,
    )
    result = train(config)
    metrics = {
        **result.metrics,
        "settings": {k: str(v) for k, v in dataclasses.asdict(settings).items()},
        "versions": versions(),
    }
    write_json(settings.out / "metrics.json", metrics)
    final = result.metrics["final"]
    print(
        f"{settings.preset}: kept greedy policy on the validation week, θ per zone (%) "
        + ", ".join(f"{v:.2f}" for v in final["theta"])
        + f", cost ${final['cost']:.2f}, {final['energy_kwh']:.1f} kWh"
    )
    print(f"weights: {settings.out / 'qnet.pt'}, metrics: {settings.out / 'metrics.json'}")
    return 0


@dataclass
class EvaluateSettings:
    """Run controllers over August under fault settings and print θ, cost and energy. Lists
    (--controller dqn,ftf --x 0,0.2,0.4) make a grid whose cells run in parallel, locally or
    on Ray (--engine ray)."""

    controller: str = field(
        default="ftf",
        metadata={
            "help": "bound, onoff, thermostat, precool, dqn, ftf, filter, mpc, mpc_filter or "
            "mpc_ftf; a comma list for several"
        },
    )
    preset: str = field(default="four_zone", metadata={"help": BUILDING_HELP})
    backend: str = _flag(SweepSettings, "backend", "simulator: rc, energyplus or fmu")
    weather: str = _flag(SweepSettings, "weather", WEATHER_HELP)
    faults: str = field(
        default="iid",
        metadata={
            "help": "iid, continuous, or an attack on zone 0: hold, ramp, replay, adversarial"
        },
    )
    x: str = field(
        default="0.2",
        metadata={
            "help": "p1 (iid) or duration in minutes (continuous, attacks); a comma list for "
            "several"
        },
    )
    replicas: int = _flag(SweepSettings, "replicas", "buildings run at once")
    days: int = _flag(SweepSettings, "period_days", "days from 08-01")
    seed: int = _flag(SweepSettings, "seed", "seed")
    mpc_forecast: str = _flag(
        SweepSettings, "mpc_forecast", "the MPC's weather: perfect or persistence (yesterday's)"
    )
    mpc_horizon_hours: float = _flag(SweepSettings, "mpc_horizon_hours", "the MPC's horizon")
    reanchor: str = _flag(SweepSettings, "reanchor", REANCHOR_HELP)
    mpc_act_minutes: int = _flag(
        SweepSettings,
        "mpc_act_minutes",
        "how often the MPC acts inside its control step, minutes (1: every minute, tracking "
        "the step's plan; 0 = once per step)",
    )
    airflow_levels: int = _flag(
        SweepSettings,
        "airflow_levels",
        "airflow levels per zone (0 = the preset's, or the DQN's own; the rules and the MPC "
        "take any)",
    )
    models: str = field(
        default="",
        metadata={
            "help": "folder with <preset>_{qnet,predictor,selector}.pt ('' = the shipped weights)"
        },
    )
    qnet: str = field(
        default="",
        metadata={
            "help": "a Q-network checkpoint instead of the folder's (train-dqn's OUT/qnet.pt)"
        },
    )
    engine: str = field(
        default="",
        metadata={"help": "where cells run: local (process pool) or ray; '' = in this process"},
    )
    ray_address: str = _ray_address()
    workers: int = field(default=0, metadata={"help": "processes / local Ray CPUs (0 = all)"})
    cells: str = field(
        default="",
        metadata={"help": "folder for per-cell records; a rerun skips cells saved there"},
    )
    out: str = field(default="", metadata={"help": "optional JSON file for the results"})


def _parse_list(text: str, name: str, parse: Callable[[str], typing.Any]) -> list:
    items = [item.strip() for item in str(text).split(",") if item.strip()]
    if not items:
        raise ValueError(f"--{name} needs at least one value, got {text!r}")
    try:
        return [parse(item) for item in items]
    except ValueError as err:
        raise ValueError(f"--{name}: cannot read {text!r} ({err})") from err


def evaluate(settings: EvaluateSettings) -> int:
    cells = _evaluation_cells(settings)
    records = _run_evaluation(cells, settings)
    results = {cell.name: records[cell.name]["result"] for cell in cells}
    for cell in cells:
        print(_cell_line(cell, results[cell.name]))
    if settings.out:
        payload = {"settings": {k: str(v) for k, v in vars(settings).items()}, "cells": results}
        if len(cells) == 1:
            payload["result"] = results[cells[0].name]
        write_json(settings.out, payload)
    return 0


def _evaluation_cells(settings: EvaluateSettings) -> list:
    """The grid ``evaluate`` runs: controllers × x, each checked."""
    from torchrl_hvac.distributed import ENGINES
    from torchrl_hvac.evaluation.run import CONTROLLERS
    from torchrl_hvac.evaluation.sweep import FAULT_TABLES, Cell, fault_models

    if settings.faults not in FAULT_TABLES:
        raise ValueError(f"--faults must be one of {list(FAULT_TABLES)}, got {settings.faults!r}")
    if settings.engine not in ("", *ENGINES):
        raise ValueError(f"--engine must be one of {ENGINES} (or ''), got {settings.engine!r}")
    from torchrl_hvac.configs import FORECASTS

    if settings.mpc_forecast not in FORECASTS:
        raise ValueError(
            f"--mpc-forecast must be one of {FORECASTS}, got {settings.mpc_forecast!r}"
        )
    if settings.mpc_act_minutes < 0:
        raise ValueError(
            f"--mpc-act-minutes must be 0 (once per step) or a divisor of the control step, "
            f"got {settings.mpc_act_minutes}"
        )
    controllers = _parse_list(settings.controller, "controller", str)
    for controller in controllers:
        if controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {controller!r}; expected one of {CONTROLLERS}")
    SweepSettings(**_options(settings, SweepSettings))  # a bad --reanchor fails here
    xs = _parse_list(settings.x, "x", float)
    for x in xs:
        fault_models(settings.faults, x)  # a bad --x fails here, not in a worker
    return [Cell(settings.preset, settings.faults, x, c) for x in xs for c in controllers]


def _run_evaluation(cells: list, settings: EvaluateSettings) -> dict[str, dict]:
    """Each cell's record: one cell in this process (with a bar over its control steps), a
    grid on the engine, its records in ``--cells`` (or a scratch folder, then lost)."""
    import tempfile

    from torchrl_hvac.envs.spec import building_name
    from torchrl_hvac.evaluation.report import model_paths
    from torchrl_hvac.evaluation.sweep import (
        SweepError,
        SweepInterrupted,
        cell_jobs,
        cell_rule,
        run_cached,
        run_cell,
    )

    sweep_settings = SweepSettings(**_options(settings, SweepSettings))
    folder = Path(settings.models) if settings.models else Path(__file__).parent / "pretrained"
    models = model_paths(folder, building_name(settings.preset))
    if settings.qnet:
        models["qnet"] = settings.qnet
    if len(cells) == 1 and not settings.engine and not settings.cells:
        # (cell_jobs reads the pair's rule for a grid; one cell run here reads it here)
        one = dataclasses.replace(sweep_settings, reanchor=cell_rule(sweep_settings, models))
        return {cells[0].name: run_cell(cells[0], models, one, progress=True)}
    with tempfile.TemporaryDirectory() as scratch:
        try:
            return run_cached(
                cell_jobs(cells, lambda preset: models, sweep_settings),
                settings.cells or scratch,
                sweep_settings.key(),
                workers=settings.workers or None,
                engine=settings.engine or "local",
                address=settings.ray_address or None,
                desc="evaluate",
            )
        except SweepError as err:
            if settings.cells:
                raise
            raise SweepError(
                f"{err}\n(without --cells the finished cells are not kept: give --cells DIR "
                "so that a rerun skips them)"
            ) from err
        except SweepInterrupted as err:
            if settings.cells:
                raise
            raise KeyboardInterrupt(
                f"interrupted: {err.finished} of {err.total} cells finished; without --cells "
                "nothing is kept: give --cells DIR so that a rerun resumes"
            ) from None


def _cell_line(cell, result: dict) -> str:
    """One printed line per cell: θ per zone ± spread, cost ± spread, energy."""
    from torchrl_hvac.envs.spec import building_name

    theta = ", ".join(
        f"{t:.2f} ± {s:.2f}" for t, s in zip(result["theta"], result["theta_std"], strict=True)
    )
    line = (
        f"{cell.controller} on {building_name(cell.preset)}, {cell.table} x={cell.x:g}: θ per "
        f"zone (%) {theta}"
        f"; cost ${result['cost']:.2f} ± {result['cost_std']:.2f}; {result['energy_kwh']:.1f} kWh"
    )
    if "bound" in result:  # the row above is the plan tracked every minute
        held = result["held"]
        line += (
            f" (the bound's plan tracked every minute)\n  bound ${result['bound']:.2f}; the plan "
            f"held per control step: cost ${held['cost']:.2f}, θ mean {held['theta_mean']:.2f} %"
        )
    if "detection" in result:
        from torchrl_hvac.evaluation.detection import detection_text

        line += "\n  " + detection_text(result["detection"])
    return line


@dataclass
class ReproduceSettings:
    """From nothing to the paper's tables: the four fault tables (train what is missing --
    predictor, selector, DQN -- run the fault sweep in parallel, write report.md, results.json,
    figures), the attack table (plausible-value attacks on one zone with detection metrics:
    attacks.md, attacks.json) and the model-assisted learning table (mal.md, mal.json,
    mal_rmse.png)."""

    table: str = field(
        default="all", metadata={"help": "which tables: 'faults', 'attacks', 'mal' or 'all'"}
    )
    backend: str = field(default="rc", metadata={"help": "simulator backend"})
    out: Path = field(default=Path("results/rc"), metadata={"help": "results folder"})
    models: str = field(
        default="", metadata={"help": "folder of trained parts, reused or filled ('' = OUT/models)"}
    )
    quick: bool = field(default=False, metadata={"help": "tiny budgets, for tests"})
    replicas: int = _flag(ReproduceBudgets, "replicas", "buildings per cell")
    seed: int = field(default=0, metadata={"help": "seed"})
    workers: int = field(
        default=0, metadata={"help": "sweep processes / local Ray CPUs (0 = every core)"}
    )
    engine: str = field(
        default="local", metadata={"help": "where sweep cells run: local (process pool) or ray"}
    )
    ray_address: str = _ray_address()
    reanchor: str = field(default="", metadata={"help": REANCHOR_HELP})
    dqn_frames: int = _flag(
        ReproduceBudgets,
        "dqn_frames",
        "frames of the tuned DQN per missing preset (0: the recipe's, 400,128 on RC, "
        "200,000 on another backend)",
    )
    mal_seeds: int = _flag(
        ReproduceBudgets, "mal_seeds", "seeds of the model-assisted table (SEED, SEED + 1, ...)"
    )
    mal_presets: str = field(
        default="four_zone",
        metadata={
            "help": "buildings of the model-assisted table, comma-separated presets or building "
            "spec .json files (four_zone writes mal.md, another building mal_NAME.md)"
        },
    )
    mal_variants: str = field(
        default="all",
        metadata={
            "help": "rows of the model-assisted table: 'all', or 'strategies' (the five "
            "strategies without the printed-sign and paper-rate rows)"
        },
    )


REPRODUCE_TABLES = ("faults", "attacks", "mal", "all")


def reproduce(settings: ReproduceSettings) -> int:
    from torchrl_hvac.distributed import ENGINES
    from torchrl_hvac.envs import PRESETS
    from torchrl_hvac.evaluation.mal import VARIANT_SETS, mal_stem, reproduce_mal
    from torchrl_hvac.evaluation.report import reproduce as run

    if settings.table not in REPRODUCE_TABLES:
        raise ValueError(f"--table must be one of {REPRODUCE_TABLES}, got {settings.table!r}")
    if settings.engine not in ENGINES:
        raise ValueError(f"--engine must be one of {ENGINES}, got {settings.engine!r}")
    if settings.mal_seeds < 1:
        raise ValueError(f"--mal-seeds must be >= 1, got {settings.mal_seeds}")
    mal_presets = [p.strip() for p in settings.mal_presets.split(",") if p.strip()]
    if not mal_presets or any(p not in PRESETS and not p.endswith(".json") for p in mal_presets):
        raise ValueError(
            f"--mal-presets must be a comma-separated list of {tuple(PRESETS)} or building spec "
            f".json files, got {settings.mal_presets!r}"
        )
    if settings.mal_variants not in VARIANT_SETS:
        raise ValueError(
            f"--mal-variants must be one of {tuple(VARIANT_SETS)}, got {settings.mal_variants!r}"
        )
    command = _command_line("reproduce", settings, always=("table", "backend", "out"))
    reports = []
    sweep = {  # what the fault and the attack tables are run with
        "backend": settings.backend,
        "models": settings.models or None,
        "quick": settings.quick,
        "replicas": settings.replicas,
        "seed": settings.seed,
        "workers": settings.workers or None,
        "engine": settings.engine,
        "address": settings.ray_address or None,
        "reanchor": settings.reanchor,
        "command": command,
    }
    if settings.table in ("faults", "all"):
        results = run(
            settings.out,
            dqn_frames=settings.dqn_frames,
            **sweep,
        )
        reports.append(("report.md", results))
    if settings.table in ("attacks", "all"):
        from torchrl_hvac.evaluation.attacks import reproduce_attacks

        reports.append(("attacks.md", reproduce_attacks(settings.out, **sweep)))
    for preset in mal_presets if settings.table in ("mal", "all") else ():
        results = reproduce_mal(
            settings.out,
            backend=settings.backend,
            preset=preset,
            variants=settings.mal_variants,
            seeds=range(settings.seed, settings.seed + settings.mal_seeds),
            workers=settings.workers or None,
            engine=settings.engine,
            address=settings.ray_address or None,
            quick=settings.quick,
            command=command,
        )
        reports.append((f"{mal_stem(preset)}.md", results))
    for name, results in reports:
        for claim in results["claims"]:
            verdict = {None: "info", True: "holds", False: "FAILS"}[claim["holds"]]
            print(f"{verdict}: {claim['claim']} ({claim['measured']})")
        print(f"report: {settings.out / name} ({results['wall_time_s'] / 60:.1f} min)")
    return 0


@dataclass
class TrainMALSettings:
    """Train the temperature predictor with model-assisted learning on the windows `collect`
    wrote: fit the ARX model, pre-train (self-supervised tasks and/or redirected updating on
    its synthetic histories), fine-tune on the labelled windows. Other strategies of the
    paper's table are baselines."""

    data: Path = field(default=Path("data.pt"), metadata={"help": "file written by collect"})
    out: Path = field(default=Path("predictor.pt"), metadata={"help": "checkpoint to write"})
    metrics: Path = field(default=Path("predictor.json"), metadata={"help": "metrics JSON"})
    eval_data: str = field(
        default="", metadata={"help": "optional second collect file to report RMSE on"}
    )
    strategy: str = field(
        default="mal",
        metadata={"help": "mal, ssl, ru, distillation or labelled_only"},
    )
    samples: int = field(default=0, metadata={"help": "use only the first N windows (0 = all)"})
    fault_p: float = _flag(ModelAssistedConfig, "fault_p", "IID faults in training histories")
    ssl_rounds: int = _flag(
        ModelAssistedConfig, "ssl_rounds", "stage 1: passes over the k masked-reading tasks"
    )
    ssl_task_epochs: int = _flag(
        ModelAssistedConfig, "ssl_task_epochs", "stage 1: epochs per task and pass"
    )
    iterations: int = _flag(ModelAssistedConfig, "iterations", "redirected-updating iterations")
    outer_lr: float = _flag(ModelAssistedConfig, "outer_lr", "eta_1, step of Phi toward Theta'")
    inner_lr: float = _flag(ModelAssistedConfig, "inner_lr", "eta_2, synthetic gradient step")
    sign: int = _flag(ModelAssistedConfig, "sign", "+1 corrected, -1 the paper's printed sign")
    paper_rates: bool = field(
        default=False,
        metadata={"help": "the paper's stage-2 settings (eta_1 1e-4, eta_2 1e-6, l_ft 3 epochs)"},
    )
    final_epochs: int = _flag(ModelAssistedConfig, "final_epochs", "most fine-tuning epochs")
    seed: int = _flag(ModelAssistedConfig, "seed", "seed")


def train_mal(settings: TrainMALSettings) -> int:
    from torchrl_hvac.modules import save_checkpoint
    from torchrl_hvac.trainers.data import load_data
    from torchrl_hvac.trainers.model_assisted import ModelAssistedTrainer
    from torchrl_hvac.trainers.predictor import predictor_rmse

    data, meta = load_data(settings.data)
    samples = data["windows"]
    if settings.samples < 0 or settings.samples > len(samples):
        raise ValueError(
            f"--samples must be in [0, {len(samples)}] for {settings.data}, got {settings.samples}"
        )
    if settings.samples:
        samples = samples[: settings.samples]
    n_zones, k = _window_shape(samples)
    options = {
        **_options(settings, ModelAssistedConfig),
        "network": PredictorConfig(n_zones=n_zones, k=k),
    }
    if settings.paper_rates:  # the paper's stage-2 rates replace the flags' (their defaults)
        stage_2 = ("iterations", "outer_lr", "inner_lr")
        config = ModelAssistedConfig.paper(
            **{name: value for name, value in options.items() if name not in stage_2}
        )
    else:
        config = ModelAssistedConfig(**options)
    started = time.perf_counter()
    result = ModelAssistedTrainer(samples, config).train(settings.strategy)
    metrics = {
        **{k: v for k, v in result.metrics.items() if not k.endswith("loss")},
        "strategy": result.strategy,
        "windows": len(samples),
        "wall_time_s": time.perf_counter() - started,
        "settings": {k: str(v) for k, v in dataclasses.asdict(settings).items()},
        "config": dataclasses.asdict(config),
    }
    if settings.eval_data:
        evaluation, _ = load_data(settings.eval_data)
        metrics["eval/data"] = settings.eval_data
        metrics["eval/rmse_clean"] = predictor_rmse(result.net, evaluation["windows"]).tolist()
        print(
            "eval/rmse_clean per zone (K): "
            + ", ".join(f"{v:.3f}" for v in metrics["eval/rmse_clean"])
        )
    save_checkpoint(
        settings.out,
        result.net,
        {"preset": meta.get("preset"), "data": meta, "strategy": result.strategy},
    )
    write_json(settings.metrics, metrics)
    print(
        f"{result.strategy}: checkpoint {settings.out}, metrics {settings.metrics} "
        f"({metrics['wall_time_s']:.0f} s)"
    )
    return 0


def _command_line(name: str, settings, always: Sequence[str] = ()) -> str:
    """The command that reruns ``settings``: the flags in ``always`` and those not at their
    default (a ``store_true`` flag only when set), recorded in reports."""
    words = [f"torchrl-hvac {name}"]
    for f in _cli_fields(settings):
        value = getattr(settings, f.name)
        if isinstance(value, bool):
            if value:
                words.append(f"--{f.name.replace('_', '-')}")
        elif f.name in always or value != f.default:
            words.append(f"--{f.name.replace('_', '-')} {value if value != '' else repr('')}")
    return " ".join(words)


def _log_dir(out: Path) -> Path:
    """Where a trainer writing checkpoint ``out`` logs: ``<out's folder>/<out's stem>_logs``."""
    return out.parent / f"{out.stem}_logs"


def _window_shape(samples) -> tuple[int, int]:
    """``(n_zones, k)`` of collected windows."""
    k, features = samples.get(keys.HISTORY_STATES).shape[-2:]
    return (features - 2) // 2, k


@dataclass
class PretrainSettings:
    """Produce the pretrained predictor and selector of a preset: collect 8 ON-OFF days, train
    both, measure them on an unseen August week, write weights and a report (with the
    building's meter model, fitted on the training days, for the meter check)."""

    preset: str = field(default="four_zone", metadata={"help": BUILDING_HELP})
    backend: str = field(default="rc", metadata={"help": "simulator the ON-OFF data come from"})
    out: Path = field(
        default=Path("runs/pretrained"), metadata={"help": "folder for weights + report"}
    )
    overwrite_shipped: bool = field(
        default=False,
        metadata={
            "help": "allow --out to be the package's own pretrained folder (make pretrained)"
        },
    )
    start: str = _flag(TrainingData, "start", "first training day, MM-DD")
    days: int = _flag(TrainingData, "days", "training days")
    every: int = _flag(
        TrainingData, "every", "days from one training day to the next (1: consecutive)"
    )
    eval_days: int = _flag(TrainingData, "eval_days", "evaluation days from 08-01")
    selector_epochs: int = _flag(SelectorTrainingConfig, "epochs", "selector epochs")
    weather: str = field(default="", metadata={"help": WEATHER_HELP})
    seed: int = field(default=0, metadata={"help": "seed of training (evaluation: seed + 1)"})
    policies: str = _flag(TrainingData, "policies", POLICIES_HELP)
    qnet: str = field(
        default="",
        metadata={
            "help": "Q-network checkpoint for 'dqn' days and the DQN-driven measurement week "
            "('' = the shipped one of an RC preset)"
        },
    )
    open_loop: bool = field(
        default=False,
        metadata={
            "help": "train the paper's pair, which reads the raw sensor window once per "
            "control step, instead of the closed-loop pair (docs/predictor.md)"
        },
    )
    attacks: bool = field(
        default=False,
        metadata={
            "help": "the closed-loop selector also trains on the plausible-value attacks "
            "(hold, ramp, replay, adversarial; docs/predictor.md)"
        },
    )
    reference: str = field(
        default=PredictorConfig.reference,
        metadata={
            "help": "what the predictor predicts the deviation from: the window's median, the "
            "fixed T_ofs, or its newest row held within 0.5 K of the median (last; closed-loop "
            "pair only)",
            "choices": REFERENCES,
        },
    )
    free_run_steps: int = _flag(
        FreeRunConfig,
        "steps",
        "steps fine-tuning the closed-loop predictor on its own free runs, 0 for none "
        "(docs/predictor.md)",
    )


def pretrain(settings: PretrainSettings) -> int:
    from torchrl_hvac.trainers.pretrain import pretrain as run

    command = _command_line(
        "pretrain", settings, always=[f.name for f in dataclasses.fields(settings)]
    )
    report = run(
        settings.preset,
        settings.out,
        start=settings.start,
        days=settings.days,
        every=settings.every,
        eval_days=settings.eval_days,
        selector_epochs=settings.selector_epochs,
        seed=settings.seed,
        backend=settings.backend,
        weather=settings.weather or None,
        command=command,
        overwrite_shipped=settings.overwrite_shipped,
        closed_loop=not settings.open_loop,
        policies=settings.policies,
        qnet=settings.qnet or None,
        attacks=settings.attacks,
        reference=settings.reference,
        free_run_steps=settings.free_run_steps,
    )
    print(
        f"{report['preset']}: predictor RMSE clean (K) "
        + ", ".join(f"{v:.3f}" for v in report["predictor"]["rmse_clean"])
    )
    drift = report["predictor"]["free_run"]["one_zone"]["rmse"]
    longest = max(drift, key=int)
    print(
        f"a zone's free run after {longest} min (one zone at a time), RMSE (K) "
        + ", ".join(f"{v:.3f}" for v in drift[longest])
    )
    for faults, quality in report["selector"].items():
        if not isinstance(quality, dict) or "let_through" not in quality:
            continue
        print(
            f"{faults}: estimate RMSE (K) "
            + ", ".join(f"{v:.3f}" for v in quality["estimate_rmse"])
            + "; let through "
            + ", ".join(f"{v:.4f}" for v in quality["let_through"])
        )
    print(f"weights and report in {settings.out} ({report['wall_time_s']:.0f} s)")
    return 0


@dataclass
class FitMeterSettings:
    """Fit the building's meter model (the meter check's, a rule with meter_k) on a trained
    pair's own training days and keep it in the pair's report: for a pair trained before
    pretrain fitted one, on any backend; the RC env's nameplate needs none."""

    preset: str = field(default="four_zone", metadata={"help": BUILDING_HELP})
    models: Path = field(
        default=Path("runs/pretrained"),
        metadata={"help": "the pair's folder (<name>_selector.pt and its report <name>.json)"},
    )
    qnet: str = field(
        default="",
        metadata={
            "help": "Q-network for the 'dqn' training days ('' = the folder's own, else the "
            "shipped one of an RC preset)"
        },
    )
    weather: str = field(default="", metadata={"help": WEATHER_HELP})


def fit_meter(settings: FitMeterSettings) -> int:
    from torchrl_hvac.trainers.pretrain import fit_pair_meter

    entry = fit_pair_meter(
        settings.preset,
        settings.models,
        qnet=settings.qnet or None,
        weather=settings.weather or None,
        command=_command_line("fit-meter", settings, always=["preset", "models"]),
    )
    errors = ", ".join(f"{k} {v:.1f} W" for k, v in entry["error_w"].items())
    print(
        "meter model: gain "
        + ", ".join(f"{g:.4f}" for g in entry["gain_kw"])
        + " kW/(kg/s K), offset "
        + ", ".join(f"{o:.3f}" for o in entry["offset_kw"])
        + f" kW/(kg/s), base {entry['base_kw']:.3f} kW; RMS error {errors}; kept in the "
        f"report in {settings.models}"
    )
    return 0


@dataclass
class BoundSettings:
    """The perfect-foresight bound of an RC building's period: the least cost with every zone
    in the comfort band every minute (a linear program on the env's own model, HiGHS); what
    every controller is measured against."""

    preset: str = field(default="four_zone", metadata={"help": "building preset"})
    start: str = field(default="08-01", metadata={"help": "first day, MM-DD"})
    days: int = field(default=31, metadata={"help": "number of days"})
    weather: str = field(default="", metadata={"help": "weather name or EPW path ('' = Fresno)"})
    seed: int = field(default=0, metadata={"help": "seed of the start temperatures"})
    hold_minutes: int = field(
        default=0,
        metadata={"help": "minutes each decision is held (1 = per minute, 0 = the control step)"},
    )
    band: str = field(
        default="step",
        metadata={
            "help": "where the band is enforced: step (each held block's end; fast, 0.05 %% "
            "lower) or minute (every minute)",
            "choices": ("step", "minute"),
        },
    )
    out: str = field(default="", metadata={"help": "optional JSON file for the bound"})


def bound(settings: BoundSettings) -> int:
    from torchrl_hvac.control import perfect_foresight_bound
    from torchrl_hvac.envs import Period, make_building

    period = Period(start=settings.start, days=settings.days)
    env = make_building(
        settings.preset,
        period=period,
        weather=settings.weather or None,
        seed=settings.seed,
        step_minutes=1,
    )
    env.reset()
    took = "2 s for one zone and 35 s for four" if settings.band == "step" else "15 s and 15 min"
    print(
        f"solving {settings.days} days of {settings.preset}: an August takes about {took} on "
        "an idle 2-core machine, twice that on a busy one (HiGHS prints nothing meanwhile)...",
        file=sys.stderr,
        flush=True,
    )
    result = perfect_foresight_bound(
        env, hold_minutes=settings.hold_minutes or None, band=settings.band
    )
    print(
        f"{settings.preset}, {settings.days} days from {settings.start}, seed {settings.seed}: "
        f"bound {result.cost:.2f} $ ({result.energy_kwh:.1f} kWh), every zone in "
        f"[{env.config.comfort_low_c}, {env.config.comfort_high_c}] °C at every "
        f"{settings.band}'s end, decisions held {result.hold_minutes} min; solved in "
        f"{result.seconds:.0f} s"
    )
    if settings.out:
        payload = {
            "settings": dataclasses.asdict(settings),
            "cost": result.cost,
            "energy_kwh": result.energy_kwh,
            "seconds": result.seconds,
            "versions": versions(),
        }
        write_json(settings.out, payload)
    return 0


COMMANDS: dict[str, tuple[type, Callable[[object], int]]] = {
    "demo": (DemoSettings, demo),
    "collect": (CollectSettings, collect),
    "train-predictor": (TrainPredictorSettings, train_predictor),
    "train-selector": (TrainSelectorSettings, train_selector),
    "pretrain": (PretrainSettings, pretrain),
    "train-mal": (TrainMALSettings, train_mal),
    "train-dqn": (TrainDQNSettings, train_dqn),
    "evaluate": (EvaluateSettings, evaluate),
    "reproduce": (ReproduceSettings, reproduce),
    "bound": (BoundSettings, bound),
    "fit-meter": (FitMeterSettings, fit_meter),
}


#: The namespace attribute the parser lists the flags given on the command line in.
GIVEN = "_given_flags"


class _Given(argparse.Action):
    """Stores a flag's value (``True`` for a switch) and notes in :data:`GIVEN` that it was
    given, so a recipe fills only the flags a user left out, whatever values they gave."""

    def __call__(self, parser, namespace, values, option_string=None):
        if self.nargs == 0:  # a switch: --x sets it, --no-x clears what a recipe would set
            values = not option_string.startswith("--no-")
        setattr(namespace, self.dest, values)
        setattr(namespace, GIVEN, getattr(namespace, GIVEN, frozenset()) | {self.dest})


def _cli_fields(settings) -> list[dataclasses.Field]:
    """The fields of a settings dataclass that are command-line flags."""
    return [f for f in dataclasses.fields(settings) if f.metadata.get("cli", True)]


def settings_from_args(settings_type: type, args: argparse.Namespace):
    """The ``settings_type`` of parsed ``args``, with the flags given (``given``) where it
    keeps them."""
    values = {f.name: getattr(args, f.name) for f in _cli_fields(settings_type)}
    if "given" in settings_type.__dataclass_fields__:
        values["given"] = frozenset(getattr(args, GIVEN, ()))
    return settings_type(**values)


def _add_settings(parser: argparse.ArgumentParser, settings_type: type) -> None:
    hints = typing.get_type_hints(settings_type)
    for f in _cli_fields(settings_type):
        if hints[f.name] is bool:
            flag = f.name.replace("_", "-")
            parser.add_argument(
                f"--{flag}",
                f"--no-{flag}",
                dest=f.name,
                action=_Given,
                nargs=0,
                default=False,
                help=f.metadata.get("help"),
            )
            continue
        text = f.metadata.get("help", "")
        shown = f.default
        if shown == "":  # an empty default either has its meaning in the help, or is "none"
            shown = "''" if "''" in text else "none"
        parser.add_argument(
            "--" + f.name.replace("_", "-"),
            action=_Given,
            type=hints[f.name],
            default=f.default,
            choices=f.metadata.get("choices"),
            help=f"{text} (default: {shown})",
        )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="torchrl-hvac",
        description="Sensor fault-tolerant HVAC control with TorchRL.",
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {torchrl_hvac.__version__}"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (settings_type, _) in COMMANDS.items():
        command = sub.add_parser(
            name, help=settings_type.__doc__, description=settings_type.__doc__
        )
        _add_settings(command, settings_type)
        command.add_argument(
            "--quiet", action="store_true", help="no progress bars (they show on a terminal only)"
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    settings_type, run = COMMANDS[args.command]
    from torchrl_hvac import _io

    shown = _io.SHOW_PROGRESS
    _io.SHOW_PROGRESS = shown and not args.quiet
    try:  # Ctrl-C at any point, torch's import included, is one line
        from torchrl_hvac.distributed import ClusterError, MissingExtraError
        from torchrl_hvac.evaluation.sweep import SweepError

        try:
            return run(settings_from_args(settings_type, args))
        except (ValueError, MissingExtraError, ClusterError, SweepError) as err:
            print(f"torchrl-hvac {args.command}: error: {err}", file=sys.stderr)
            return 2
    except KeyboardInterrupt as err:
        detail = str(err) if err.args else "interrupted"
        print(f"torchrl-hvac {args.command}: {detail}", file=sys.stderr)
        return 130
    finally:  # --quiet is this call's, not the rest of the process's (main called from code)
        _io.SHOW_PROGRESS = shown


if __name__ == "__main__":
    sys.exit(main())
