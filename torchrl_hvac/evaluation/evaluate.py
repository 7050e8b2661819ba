"""Running a controller over the evaluation month under sensor faults, and the paper's sweep.

Controllers (:data:`CONTROLLERS`):

==========  ==========================================================================
``onoff``   the ON-OFF thermostat on the raw sensor, every simulated minute (what a
            building has today); needs nothing trained
``dqn``     the DQN on the raw sensor (SensorEstimate): the paper's "DQN" column
``ftf``     the same DQN behind the predictor and the selector: the paper's "FTF"
``filter``  the same DQN behind a Hampel filter on the sensor stream (HampelEstimate):
            the classical baseline the learned parts must beat
==========  ==========================================================================

:func:`evaluate` runs one controller on one building with a list of fault models for
``replicas`` buildings at once (one batched env: each replica has its own initial temperatures
and its own fault draws, all reproducible from ``seed``) and returns the paper's θ per zone and
cost (mean and spread over replicas) and BOPTEST's discomfort (K·h) and energy (kWh).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys
from torchrl_hvac._io import progress_bar
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import (
    DropMinuteSeries,
    FaultModel,
    HampelEstimate,
    SensorFault,
    make_env,
)
from torchrl_hvac.transforms.pipeline import fault_seed

CONTROLLERS = ("onoff", "dqn", "ftf", "filter")
#: What each controller needs trained.
NEEDS = {
    "onoff": (),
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
    """

    qnet: nn.Module | str | Path | None = None
    predictor: nn.Module | str | Path | None = None
    selector: nn.Module | str | Path | None = None

    def get(self, name: str) -> nn.Module:
        """The network ``name``, loaded from its checkpoint on first use."""
        from torchrl_hvac.modules.checkpoint import load_checkpoint

        value = getattr(self, name)
        if value is None:
            raise ValueError(f"this controller needs a trained {name}; none was given")
        if not isinstance(value, nn.Module):
            value, _ = load_checkpoint(value, kind=name)
            setattr(self, name, value)
        return value


def _policy_env(
    controller: str,
    preset: str,
    faults: Sequence[FaultModel],
    parts: LearnedParts,
    *,
    replicas: int,
    seed: int,
    period: Period,
    backend: str,
):
    """``(env, policy, steps)`` for one evaluation run."""
    if isinstance(controller, nn.Module):
        env = make_env(
            preset, backend, faults=list(faults), batch_size=(replicas,), period=period, seed=seed
        )
        return env, controller, period.minutes // env.base_env.step_minutes
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; expected one of {CONTROLLERS}")
    if controller == "onoff":
        from torchrl_hvac.modules import OnOffController

        env = make_building(
            preset, backend, batch_size=(replicas,), period=period, seed=seed, step_minutes=1
        )
        transforms = [SensorFault(*faults, seed=fault_seed(seed))] if faults else []
        # The KPIs are all this run reports: its one-minute series need not be rolled out.
        env = TransformedEnv(env, Compose(*transforms, DropMinuteSeries()))
        return env, OnOffController(env.base_env.n_zones), period.minutes
    from torchrl_hvac.trainers.dqn import actor_from_qnet

    extra = {}
    if controller == "ftf":
        extra = {"predictor": parts.get("predictor"), "selector": parts.get("selector")}
    elif controller == "filter":
        extra = {"selector": HampelEstimate()}
    env = make_env(
        preset,
        backend,
        faults=list(faults),
        batch_size=(replicas,),
        period=period,
        seed=seed,
        **extra,
    )
    steps = period.minutes // env.base_env.step_minutes
    return env, actor_from_qnet(parts.get("qnet"), env), steps


@torch.no_grad()
def evaluate(
    controller: str | nn.Module,
    preset: str,
    faults: Sequence[FaultModel] = (),
    *,
    parts: LearnedParts | None = None,
    replicas: int = 3,
    seed: int = 0,
    period: str | Period = "august",
    backend: str = "rc",
    trajectory: bool = False,
    progress: bool = True,
) -> dict:
    """Runs ``controller`` on ``preset`` over ``period`` with sensor ``faults``.

    Args:
        controller: one of :data:`CONTROLLERS`, or your own policy: a TensorDictModule
            writing the joint ``"action"`` of the :func:`~torchrl_hvac.transforms.make_env`
            stack (faults, history, raw-sensor estimate) from its ``"observation"``.
        preset: the building.
        faults: fault models, fresh instances. Defaults to ``()``.

    Keyword Args:
        parts: the trained networks (see :data:`NEEDS`). Defaults to ``None``.
        replicas: buildings run at once, each with its own faults. Defaults to ``3``.
        seed: seeds the buildings and (decorrelated) the faults. Defaults to ``0``.
        period: ``"august"`` or a :class:`~torchrl_hvac.envs.Period`. Defaults to ``"august"``.
        backend: the simulator. Defaults to ``"rc"``.
        trajectory: also return the rollout under ``"trajectory"``. Defaults to ``False``.
        progress: show a bar over the control steps (on a terminal only). Defaults to ``True``.

    Returns:
        ``theta`` (θ per zone, %), ``theta_std``, ``theta_mean`` (over zones), ``cost`` ($),
        ``cost_std``, ``energy_kwh``, ``discomfort_kh`` (per zone, K·h), all means over
        replicas, and ``per_replica`` values.

    Examples:
        >>> from torchrl_hvac.transforms import IIDFault
        >>> out = evaluate("onoff", "single_zone", [IIDFault(0.1)], replicas=2,
        ...                period=Period("08-01", 1))
        >>> len(out["theta"]), len(out["per_replica"]["cost"])
        (1, 2)
    """
    if int(replicas) != replicas or replicas < 1:
        raise ValueError(f"replicas must be a positive integer, got {replicas}")
    period = Period.parse(period) if isinstance(period, str) else period
    env, policy, steps = _policy_env(
        controller,
        preset,
        faults,
        parts if parts is not None else LearnedParts(),
        replicas=int(replicas),
        seed=seed,
        period=period,
        backend=backend,
    )
    name = controller if isinstance(controller, str) else type(controller).__name__
    bar = progress_bar(
        total=steps, desc=f"{name} on {preset}", unit="step", leave=False, progress=progress
    )
    try:
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            rollout, last = _run(env, policy, steps, keep=trajectory, advance=bar.update)
    finally:
        bar.close()
        env.close()  # EnergyPlus and FMU buildings hold processes and libraries
    out = summarize(last)
    if trajectory:
        out["trajectory"] = rollout
    return out


def _run(env, policy, steps: int, *, keep: bool, advance=None):
    """``steps`` steps of ``policy`` on ``env``: ``(rollout or None, the last step's "next")``.

    The rollout is what ``env.rollout(steps, policy, break_when_any_done=False)`` returns;
    without ``keep`` nothing is stored, since only the final KPIs matter (a month at T = 1 is
    GBs). ``advance(1)`` is called after each step (a progress bar's ``update``), if given.
    """
    td, kept = env.reset(), []
    for i in range(steps):
        if i < steps - 1:
            out, td = env.step_and_maybe_reset(policy(td))
        else:
            out = env.step(policy(td))  # no reset after the last step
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
