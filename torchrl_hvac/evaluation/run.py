"""Running a controller over the evaluation month under sensor faults, and the paper's sweep.

Controllers (:data:`CONTROLLERS`):

==============  ======================================================================
``bound``       the perfect-foresight bound and its plan played in the env
                (:func:`evaluate_bound`; RC backend, no faults)
``onoff``       the paper's ON-OFF thermostat (on above 23 °C, off below 21 °C) on the raw
                sensor, every simulated minute (what a building has today)
``thermostat``  the band-edge thermostat (on above 23.8, off below 23.0 °C,
                :class:`~torchrl_hvac.configs.RuleConfig`), every minute, raw sensor
``precool``     the same with a weekday 06:00–12:00 pre-cooling window (about 20 °C)
                before the tariff's peak, every minute, raw sensor
``dqn``         the DQN on the raw sensor (SensorEstimate): the paper's "DQN" column
``ftf``         the same DQN behind the predictor and the selector: the paper's "FTF"
``filter``      the same DQN behind a Hampel filter on the sensor stream (HampelEstimate):
                the classical baseline the learned parts must beat
``mpc``         receding-horizon MPC on the RC model
                (:class:`~torchrl_hvac.control.MPCController`) on the raw sensor
``mpc_filter``  the same MPC behind the Hampel filter
``mpc_ftf``     the same MPC behind the predictor and the selector
==============  ======================================================================

The rules and the MPC need nothing trained; the MPC's model is the RC preset of the same name
(on the RC backend the env's own model, on EnergyPlus and FMU an approximation).

:func:`~torchrl_hvac.evaluation.evaluate` runs one controller on one building with a list of
fault models for ``replicas`` buildings at once (one batched env: each replica has its own
initial temperatures and its own fault draws, all reproducible from ``seed``) and returns the
paper's θ per zone and cost (mean and spread over replicas) and BOPTEST's discomfort (K·h) and
energy (kWh).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys
from torchrl_hvac._io import progress_bar
from torchrl_hvac.configs import MPCConfig, RuleConfig, rule_recipe
from torchrl_hvac.envs import BuildingSpec, Period, make_building
from torchrl_hvac.envs.spec import building_name, resolve_building
from torchrl_hvac.evaluation.detection import DetectionCounter
from torchrl_hvac.evaluation.pair_rule import pair_meter, pair_rule
from torchrl_hvac.modules.setpoints import SetpointTracker
from torchrl_hvac.trainers.dqn import actor_from_qnet, qnet_env_options
from torchrl_hvac.transforms import (
    DropMinuteSeries,
    FaultModel,
    HampelEstimate,
    MeterModel,
    SensorFault,
    make_env,
)
from torchrl_hvac.transforms.closed_loop import Reanchor
from torchrl_hvac.transforms.pipeline import fault_seed

#: The default closed-loop rule of :func:`~torchrl_hvac.evaluation.evaluate`, the one chosen
#: for the pair of its selector.
PAIR_RULE = "pair"
#: Every controller :func:`~torchrl_hvac.evaluation.evaluate` runs (this module's table).
CONTROLLERS = (
    "bound",
    "onoff",
    "thermostat",
    "precool",
    "dqn",
    "ftf",
    "filter",
    "mpc",
    "mpc_filter",
    "mpc_ftf",
)
#: The controllers of the paper's fault tables (what ``reproduce`` sweeps).
PAPER_CONTROLLERS = ("onoff", "dqn", "ftf", "filter")
#: The rules that run every minute on the raw sensor, as a thermostat does.
RULES = ("onoff", "thermostat", "precool")
#: What each controller needs trained.
NEEDS = {
    "bound": (),
    "onoff": (),
    "thermostat": (),
    "precool": (),
    "mpc": (),
    "mpc_filter": (),
    "mpc_ftf": ("predictor", "selector"),
    "dqn": ("qnet",),
    "ftf": ("qnet", "predictor", "selector"),
    "filter": ("qnet",),
}


@dataclass
class LearnedParts:
    """The trained networks the controllers use, or the checkpoint files they are in.

    Keyword Args:
        qnet: a :class:`~torchrl_hvac.modules.QNet` or its checkpoint. Defaults to ``None``.
        predictor: a predictor or its checkpoint. Defaults to ``None``.
        selector: a selector or its checkpoint. Defaults to ``None``.
        meter: the building's meter model, for a closed loop with the meter check
            (``Reanchor(meter_k=...)``). Defaults to ``None``: the one kept in the report
            beside the selector's checkpoint
            (:func:`~torchrl_hvac.evaluation.pair_rule.pair_meter`), else the RC env's
            nameplate (:meth:`~torchrl_hvac.transforms.MeterModel.of`).
    """

    qnet: nn.Module | str | Path | None = None
    predictor: nn.Module | str | Path | None = None
    selector: nn.Module | str | Path | None = None
    meter: MeterModel | None = None
    # the pair's rule and meter, read from beside the selector's checkpoint before it is loaded
    _rule: str = field(default="", init=False, repr=False, compare=False)
    _meter: MeterModel | None = field(default=None, init=False, repr=False, compare=False)

    def get(self, name: str) -> nn.Module:
        """The network ``name``, loaded from its checkpoint on first use."""
        from torchrl_hvac.modules.checkpoint import load_checkpoint

        value = getattr(self, name)
        if value is None:
            raise ValueError(f"this controller needs a trained {name}; none was given")
        if name == "selector" and not isinstance(value, nn.Module):
            self._rule, self._meter = pair_rule(value), pair_meter(value)
        if not isinstance(value, nn.Module):
            value, _ = load_checkpoint(value, kind=name)
            setattr(self, name, value)
        return value

    def rule(self) -> str:
        """The closed loop's rule chosen for this pair, ``"field=value,..."``: the one kept in
        the report beside the selector's checkpoint
        (:func:`~torchrl_hvac.evaluation.pair_rule.pair_rule`); ``""``, the default rule,
        where there is none or the selector was given as a network."""
        if self.selector is None or isinstance(self.selector, nn.Module):
            return self._rule
        return pair_rule(self.selector)

    def meter_model(self) -> MeterModel | None:
        """The building's meter model for the meter check: ``meter``, else the one kept in
        the report beside the selector's checkpoint; ``None`` (the RC nameplate) where
        neither is."""
        if self.meter is not None:
            return self.meter
        if self.selector is None or isinstance(self.selector, nn.Module):
            return self._meter
        return pair_meter(self.selector)


def _policy_env(
    controller: str,
    preset: str | BuildingSpec,
    faults: Sequence[FaultModel],
    parts: LearnedParts,
    *,
    replicas: int,
    seed: int,
    period: Period,
    backend: str,
    rules: RuleConfig,
    mpc: MPCConfig,
    building: dict,
    weather,
    reanchor: Reanchor | None,
):
    """``(env, policy, steps)`` for one evaluation run; ``building`` overrides the preset's
    settings (``airflow_levels``)."""
    where = {"batch_size": (replicas,), "period": period, "seed": seed, "weather": weather}
    if isinstance(controller, nn.Module):
        env = make_env(preset, backend, faults=list(faults), **where, **building)
        return env, controller, period.minutes // env.base_env.step_minutes
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; expected one of {CONTROLLERS}")
    if controller in RULES:
        env = make_building(preset, backend, step_minutes=1, **where, **building)
        transforms = [SensorFault(*faults, seed=fault_seed(seed))] if faults else []
        # The KPIs are all this run reports: its one-minute series need not be rolled out.
        env = TransformedEnv(env, Compose(*transforms, DropMinuteSeries()))
        return env, _rule(controller, env.base_env, rules), period.minutes
    extra = {}
    if controller.endswith("ftf"):
        extra = {"predictor": parts.get("predictor"), "selector": parts.get("selector")}
        extra["reanchor"] = reanchor
        if reanchor is not None and reanchor.meter_k is not None:
            extra["meter"] = parts.meter_model()
    elif controller.endswith("filter"):
        extra = {"selector": HampelEstimate()}
    if controller.startswith("mpc") and isinstance(preset, BuildingSpec):
        raise ValueError(
            f"the MPC's model is the RC preset of the same name; building {preset.name!r} has "
            "none (evaluate the rules, dqn, ftf or filter on it)"
        )
    steps_of = {}  # the env steps as often as the MPC acts, or every minute when tracked
    tracked = False
    if not controller.startswith("mpc"):
        building = {**qnet_env_options(parts.get("qnet"), preset), **building}
        tracked = bool(building.get("setpoints_c")) and bool(faults or extra)
        if tracked:
            # The zones' loops must read what the controller reads: out of the building,
            # behind the stack, one minute at a time (SetpointTracker).
            # The tracker decodes a shared setpoint itself; the stack's airflow stays per zone.
            loop = ("setpoints_c", "shared_action")
            building = {name: v for name, v in building.items() if name not in loop}
            steps_of = {"step_minutes": 1}
    elif mpc.act_minutes is not None:
        steps_of = {"step_minutes": mpc.act_minutes}
    # The estimators' per-minute decisions feed the detection metrics (DetectionCounter).
    where["keep_minutes"] = bool(faults) and bool(extra)
    env = make_env(preset, backend, faults=list(faults), **where, **extra, **building, **steps_of)
    steps = period.minutes // env.base_env.step_minutes
    if controller.startswith("mpc"):
        from torchrl_hvac.control.mpc import mpc_for

        return env, mpc_for(env, preset, period, mpc, **building), steps
    if tracked:
        return env, SetpointTracker.for_env(parts.get("qnet"), env), steps
    return env, actor_from_qnet(parts.get("qnet"), env), steps


def _rule(controller: str, env, rules: RuleConfig):
    """The per-minute rule policy ``controller`` for ``env``."""
    from torchrl_hvac.modules import OnOffController, PrecoolController

    levels = env.config.airflow_levels
    if controller == "onoff":
        return OnOffController(env.n_zones, levels=levels)
    if controller == "thermostat":
        return OnOffController(
            env.n_zones, on_above=rules.on_above_c, off_below=rules.off_below_c, levels=levels
        )
    return PrecoolController(env.n_zones, config=rules, levels=levels)


@torch.no_grad()
def evaluate(
    controller: str | nn.Module,
    preset: str | BuildingSpec,
    faults: Sequence[FaultModel] = (),
    *,
    parts: LearnedParts | None = None,
    replicas: int = 3,
    seed: int = 0,
    period: str | Period = "august",
    backend: str = "rc",
    trajectory: bool = False,
    progress: bool = True,
    rules: RuleConfig | None = None,
    mpc: MPCConfig | None = None,
    airflow_levels: int | None = None,
    weather=None,
    reanchor: Reanchor | str | None = PAIR_RULE,
) -> dict:
    """Runs ``controller`` on ``preset`` over ``period`` with sensor ``faults``.

    Args:
        controller: one of :data:`CONTROLLERS`, or your own policy: a TensorDictModule
            writing the joint ``"action"`` of the :func:`~torchrl_hvac.transforms.make_env`
            stack (faults, history, raw-sensor estimate) from its ``"observation"``.
        preset: the building: a preset name, or your own as a
            :class:`~torchrl_hvac.envs.BuildingSpec` (or its ``.json`` path).
        faults: fault models, fresh instances. Defaults to ``()``.

    Keyword Args:
        parts: the trained networks (see :data:`NEEDS`). Defaults to ``None``.
        replicas: buildings run at once, each with its own faults. Defaults to ``3``.
        seed: seeds the buildings and (decorrelated) the faults. Defaults to ``0``.
        period: ``"august"`` or a :class:`~torchrl_hvac.envs.Period`. Defaults to ``"august"``.
        backend: the simulator. Defaults to ``"rc"``.
        trajectory: also return the rollout under ``"trajectory"``. Defaults to ``False``.
        progress: show a bar over the control steps (on a terminal only). Defaults to ``True``.
        rules: the thresholds of ``thermostat`` and ``precool``. Defaults to the backend's,
            :func:`~torchrl_hvac.configs.rule_recipe` ``(backend)`` (on EnergyPlus a band
            retuned for its plant).
        mpc: the ``mpc*`` controllers' settings. Defaults to
            :class:`~torchrl_hvac.configs.MPCConfig` ``()``.
        airflow_levels: the building's airflow levels per zone, if not its preset's (the
            rules and the MPC take any; a DQN needs the levels it was trained with).
            Defaults to ``None``.
        weather: a weather name, EPW path or :class:`~torchrl_hvac.envs.Weather`.
            Defaults to ``None``: Fresno, CA TMY3.
        reanchor: the closed loop's rules for the readings it distrusts, for ``ftf`` and
            ``mpc_ftf`` (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`, the margin
            included), or its ``"field=value,..."`` text; ``None`` never re-anchors.
            Defaults to :data:`PAIR_RULE`: the rule chosen for the pair of ``parts.selector``
            when that is a checkpoint whose report keeps one
            (:mod:`~torchrl_hvac.evaluation.pair_rule`), else ``Reanchor()``.

    Returns:
        ``theta`` (θ per zone, %), ``theta_std``, ``theta_mean`` (over zones), ``cost`` ($),
        ``cost_std``, ``energy_kwh``, ``discomfort_kh`` (per zone, K·h), all means over
        replicas, and ``per_replica`` values; for a controller on the
        :func:`~torchrl_hvac.transforms.make_env` stack also ``estimator``
        (:class:`EstimateErrors`: how far what the controller read was from the truth), and
        for one behind an estimator that rejects readings (``ftf``, ``filter``, ``mpc_ftf``,
        ``mpc_filter``) under faults ``detection``
        (:class:`~torchrl_hvac.evaluation.detection.DetectionCounter`: precision, recall,
        detection delay).

    Examples:
        >>> from torchrl_hvac.envs import Period
        >>> from torchrl_hvac.evaluation import evaluate
        >>> from torchrl_hvac.transforms import IIDFault
        >>> out = evaluate("onoff", "single_zone", [IIDFault(0.1)], replicas=2,
        ...                period=Period("08-01", 1))
        >>> len(out["theta"]), len(out["per_replica"]["cost"])
        (1, 2)
    """
    if int(replicas) != replicas or replicas < 1:
        raise ValueError(f"replicas must be a positive integer, got {replicas}")
    period = Period.parse(period) if isinstance(period, str) else period
    preset = resolve_building(preset)
    if controller == "bound":
        if faults or backend != "rc" or not isinstance(preset, str):
            raise ValueError(
                "the bound is the RC model's and is checked without faults: it needs a preset "
                f"on backend='rc' and no fault models, got {building_name(preset)!r} on "
                f"backend={backend!r} and {len(faults)} fault models"
            )
        return evaluate_bound(
            preset,
            weather=weather,
            replicas=int(replicas),
            seed=seed,
            period=period,
            progress=progress,
            airflow_levels=airflow_levels,
        )
    parts = parts if parts is not None else LearnedParts()
    if isinstance(reanchor, str) and reanchor == PAIR_RULE:  # read only behind the loop
        behind = isinstance(controller, str) and controller.endswith("ftf")
        reanchor = parts.rule() if behind else ""
    if isinstance(reanchor, str):
        reanchor = Reanchor.parse(reanchor)
    env, policy, steps = _policy_env(
        controller,
        preset,
        faults,
        parts,
        replicas=int(replicas),
        seed=seed,
        period=period,
        backend=backend,
        rules=rules if rules is not None else rule_recipe(backend),
        mpc=mpc if mpc is not None else MPCConfig(),
        building={} if airflow_levels is None else {"airflow_levels": int(airflow_levels)},
        weather=weather,
        reanchor=reanchor,
    )
    name = controller if isinstance(controller, str) else type(controller).__name__
    bar = progress_bar(
        total=steps,
        desc=f"{name} on {building_name(preset)}",
        unit="step",
        leave=False,
        progress=progress,
    )
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            errors, detection = EstimateErrors(), DetectionCounter()
            rollout, last = _run(
                env, policy, steps, keep=trajectory, advance=bar.update, watch=(errors, detection)
            )
    finally:
        bar.close()
        env.close()  # EnergyPlus and FMU buildings hold processes and libraries
    out = summarize(last)
    if errors.steps:
        out["estimator"] = errors.summary()
    if detection.counts["episodes"] or detection.counts["fp"]:
        out["detection"] = detection.summary()
    if trajectory:
        out["trajectory"] = rollout
    return out


@torch.no_grad()
def evaluate_bound(
    preset: str,
    *,
    replicas: int = 3,
    seed: int = 0,
    period: str | Period = "august",
    margin_c: float = 0.2,
    progress: bool = True,
    airflow_levels: int | None = None,
    weather=None,
) -> dict:
    """The perfect-foresight bound of each replica, and its plan played in the env.

    Each of the ``replicas`` RC buildings (the start states :func:`evaluate` gives the other
    controllers with the same ``seed``) gets two programs: the bound itself
    (:func:`~torchrl_hvac.control.perfect_foresight_bound`, decisions held a control step,
    the band checked at each step's end), and a plan with the band's top lowered by
    ``margin_c`` that a discrete controller can follow. A
    :class:`~torchrl_hvac.control.PlanTracker` then plays that plan on the simulator with
    on/off airflow, every minute and held per control step.

    Args:
        preset: the building (RC backend).

    Keyword Args:
        replicas: buildings. Defaults to ``3``.
        seed: seeds the start temperatures. Defaults to ``0``.
        period: the period, with a fixed start. Defaults to ``"august"``.
        margin_c: how far below the band's top the tracked plan stays. Defaults to ``0.2``.
        progress: bars over the tracking runs (on a terminal only). Defaults to ``True``.
        airflow_levels: the tracker's airflow levels, if not the preset's. Defaults to
            ``None``.
        weather: a weather name, EPW path or :class:`~torchrl_hvac.envs.Weather`.
            Defaults to ``None``: Fresno, CA TMY3.

    Returns:
        the per-minute tracker's KPIs as :func:`evaluate` returns them, plus ``bound`` (the
        bound's cost, mean over replicas, $), ``bound_per_replica``, ``bound_seconds`` (solve
        time of all programs) and ``held`` (the KPIs of the tracker held per control step).
    """
    from torchrl_hvac.control import PlanTracker, perfect_foresight_bound

    period = Period.parse(period) if isinstance(period, str) else period
    out, bounds, seconds = {}, [], 0.0
    building = {} if airflow_levels is None else {"airflow_levels": int(airflow_levels)}
    for step_minutes, name in ((1, "per_minute"), (None, "held")):
        env = make_env(
            preset,
            "rc",
            batch_size=(replicas,),
            period=period,
            seed=seed,
            step_minutes=step_minutes,
            weather=weather,
            **building,
        )
        env.reset()
        base = env.base_env
        start = base.state_c.clone()
        if not bounds:  # both runs start from the same states: solve once, track twice
            top = base.config.comfort_high_c - margin_c
            plans = []
            for i in range(replicas):
                result = perfect_foresight_bound(base, building=i)
                plan = perfect_foresight_bound(base, building=i, high_c=top)
                bounds.append(result.cost)
                plans.append(plan.temperature_c)
                seconds += result.seconds + plan.seconds
        tracker = PlanTracker(base, plans, step_minutes=base.step_minutes)
        env.set_seed(seed)  # the run's reset draws the same start states as the plans'
        steps = period.minutes // base.step_minutes
        bar = progress_bar(
            total=steps,
            desc=f"bound ({name}) on {preset}",
            unit="step",
            leave=False,
            progress=progress,
        )
        try:
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                _, last = _run(env, tracker, steps, keep=False, advance=bar.update, first=start)
        finally:
            bar.close()
            env.close()
        out[name] = summarize(last)
    result = out["per_minute"]
    result.update(
        bound=float(np.mean(bounds)),
        bound_per_replica=bounds,
        bound_seconds=seconds,
        held=out["held"],
    )
    return result


class EstimateErrors:
    """Accumulates, at every control step of a run, how far the controller's estimate, the
    predictor's proposal and the window's newest minute (persistence: the previous minute's
    reading, or its cleaned estimate on the closed-loop history) are from the true
    temperature: the estimator's quality on the controller's own states."""

    def __init__(self):
        self.steps, self.sums = 0, {}

    def add(self, step) -> None:
        truth = step.get(keys.TRUE_TEMPERATURE, None)
        estimate = step.get(keys.ESTIMATE_TEMPERATURE, None)
        if truth is None or estimate is None:
            return
        n = truth.shape[-1]
        values = {
            "estimate_rmse": estimate,
            "predicted_rmse": step.get(keys.PROPOSAL_PREDICTED, None),
        }
        history = step.get(keys.HISTORY_STATES, None)
        if history is not None:
            values["last_minute_rmse"] = history[..., -1, 1 : 1 + n]
        for name, value in values.items():
            if value is not None:
                error = (value.double() - truth.double()).pow(2).reshape(-1, n).mean(0)
                self.sums[name] = self.sums.get(name, 0.0) + error
        self.steps += 1

    def summary(self) -> dict:
        """RMSE per zone (K) over the run's control steps and replicas, and ``steps``."""
        out = {name: (total / self.steps).sqrt().tolist() for name, total in self.sums.items()}
        return {**out, "steps": self.steps}


def _run(env, policy, steps: int, *, keep: bool, advance=None, first=None, watch=()):
    """``steps`` steps of ``policy`` on ``env``: ``(rollout or None, the last step's "next")``.

    The rollout is what ``env.rollout(steps, policy, break_when_any_done=False)`` returns;
    without ``keep`` nothing is stored, since only the final KPIs matter (a month at T = 1 is
    GBs). ``advance(1)`` is called after each step (a progress bar's ``update``), if given;
    ``first``, if given, is the RC state the reset must land on (checked); each of ``watch``
    (an :class:`EstimateErrors`, a :class:`~torchrl_hvac.evaluation.detection.DetectionCounter`)
    is given every step's ``"next"`` (``add``).
    """
    td, kept = env.reset(), []
    if first is not None and not torch.equal(env.base_env.state_c, first):
        raise RuntimeError("the env's reset did not reproduce the start states of its plans")
    for i in range(steps):
        if i < steps - 1:
            out, td = env.step_and_maybe_reset(policy(td))
        else:
            out = env.step(policy(td))  # no reset after the last step
        for watcher in watch:
            watcher.add(out.get("next"))
        if keep:
            kept.append(out.clone(False))
        if advance is not None:
            advance(1)
    rollout = torch.stack(kept, env.batch_dims) if keep else None
    return rollout, out.get("next")


def summarize(last) -> dict:
    """θ, cost, energy and discomfort of the final KPIs of ``[replicas]`` buildings."""
    minutes = last.get(keys.KPI_MINUTES).double()
    theta = 100.0 * last.get(keys.KPI_VIOLATION_MINUTES).double() / minutes  # [R, n]
    cost = last.get(keys.KPI_COST).double().reshape(-1)
    energy = last.get(keys.KPI_ENERGY).double().reshape(-1)
    discomfort = last.get(keys.KPI_VIOLATION_DEGREE_MINUTES).double() / 60.0

    def spread(x):
        return x.std(0, unbiased=True) if x.shape[0] > 1 else torch.zeros_like(x[0])

    return {
        "theta": theta.mean(0).tolist(),
        "theta_std": spread(theta).tolist(),
        "theta_mean": theta.mean().item(),
        "cost": cost.mean().item(),
        "cost_std": spread(cost).item(),
        "energy_kwh": energy.mean().item(),
        "discomfort_kh": discomfort.mean(0).tolist(),
        "per_replica": {"theta": theta.tolist(), "cost": cost.tolist()},
    }


def fault_sensitivity(with_faults: float, without: float) -> float | None:
    """BOPTEST's (KPI under faults − KPI without) / KPI without; ``None`` if KPI without is 0."""
    if without == 0:
        return None
    return (with_faults - without) / without
