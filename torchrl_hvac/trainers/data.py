"""Training data: per-minute trajectories of a building, and the paper's (history, label) windows.

:func:`collect` runs a policy on a minute-level env (a building, optionally with
:class:`~torchrl_hvac.transforms.SensorFault`) and returns the trajectory ``[T + 1]``: row 0 is the
reset observation, row ``t`` the observation after minute ``t``, with the ``"action"`` (airflow
levels) that led to it (zeros for row 0).

:func:`windows` turns a trajectory into the predictor's samples: for each row ``t = s, 2s, ...``
(stride ``s``), the k minutes before ``t`` (rows ``t − k … t − 1``, built exactly as
:class:`~torchrl_hvac.transforms.SensorHistory` builds them online, back-filled before the first
row) and the true zone temperatures at ``t`` as the label. The paper's default, 8 days of ON-OFF
operation with k = 20 and s = 2, gives 11,520 / 2 = 5,760 samples.
"""

from __future__ import annotations

import datetime
from pathlib import Path

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys
from torchrl_hvac._io import atomic_write, progress_bar, read_torch
from torchrl_hvac.configs import RuleConfig
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.period import MINUTES_PER_DAY, day_of_year
from torchrl_hvac.modules import (
    OnOffController,
    PrecoolController,
    RandomAirflowController,
)
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.dqn import actor_from_qnet, qnet_env_options
from torchrl_hvac.transforms import make_env
from torchrl_hvac.transforms.faults import SensorFault
from torchrl_hvac.transforms.history import (
    FALLBACK_TEMPERATURE_C,
    backfill,
    fill_missing,
    history_row,
    max_airflow_of,
)

#: The per-minute entries :func:`collect` keeps of each trajectory.
TRAJECTORY_KEYS = (
    keys.ACTION,
    keys.SENSOR_TEMPERATURE,
    keys.SENSOR_FAULT,
    keys.TRUE_TEMPERATURE,
    keys.AIRFLOW,
    keys.POWER,  # the meter's reading, which a meter model is fitted to (MeterModel.fit)
    keys.OUTDOOR_TEMPERATURE,
    keys.SOLAR_IRRADIANCE,
    keys.HOUR_OF_DAY,
    keys.DAY_OF_WEEK,
)

#: What a window carries beside its history, the true and the sensed values at its label row.
WINDOW_LABEL_KEYS = (keys.TRUE_TEMPERATURE, keys.SENSOR_TEMPERATURE, keys.SENSOR_FAULT)


@torch.no_grad()
def collect(env, policy, minutes: int, *, progress: bool = True) -> TensorDictBase:
    """Runs ``policy`` on ``env`` for ``minutes`` simulated minutes from a reset.

    Args:
        env: a per-minute building env (``step_minutes=1``), optionally with transforms, any
            batch size.
        policy: a TensorDictModule writing ``"action"`` (airflow levels per zone).
        minutes: number of steps.

    Keyword Args:
        progress: show a progress bar. Defaults to ``True``.

    Returns:
        The trajectory ``[*B, minutes + 1]`` with :data:`TRAJECTORY_KEYS` and ``("hvac",
        "max_airflow")``.

    Examples:
        >>> from torchrl_hvac.envs import make_building
        >>> from torchrl_hvac.trainers.data import collect
        >>> from torchrl_hvac.modules import OnOffController
        >>> env = make_building("four_zone", period="august", seed=0, step_minutes=1)
        >>> collect(env, OnOffController(4), 30, progress=False).shape
        torch.Size([31])
    """
    if int(minutes) != minutes or minutes < 1:
        raise ValueError(f"minutes must be a positive integer, got {minutes}")
    step_minutes = getattr(getattr(env, "base_env", env), "step_minutes", 1)
    if step_minutes != 1:
        raise ValueError(
            f"collect runs a per-minute policy and needs a per-minute env, got one that steps "
            f"{step_minutes} minutes: build it with make_building(..., step_minutes=1)"
        )
    period = getattr(env, "period", None)
    if period is not None and minutes > period.minutes:
        raise ValueError(
            f"cannot collect {minutes} minutes from a {period.days}-day period ({period.minutes} "
            "minutes): lengthen the period"
        )
    max_airflow = max_airflow_of(env.full_observation_spec[keys.AIRFLOW])
    td = env.reset()
    td.set(keys.ACTION, torch.zeros(env.full_action_spec[keys.ACTION].shape, dtype=torch.int64))
    rows = [td.select(*TRAJECTORY_KEYS).clone()]
    for _ in progress_bar(range(int(minutes)), desc="collect", unit="min", progress=progress):
        td = policy(td)
        out = env.step(td)
        nxt = out.get("next").set(keys.ACTION, out.get(keys.ACTION))
        rows.append(nxt.select(*TRAJECTORY_KEYS).clone())
        td = nxt
    trajectory = torch.stack(rows, dim=len(env.batch_size))
    trajectory.set(keys.MAX_AIRFLOW, max_airflow.unsqueeze(-2).expand(*trajectory.shape, -1))
    return trajectory


def windows(trajectory: TensorDictBase, k: int = 20, stride: int = 2) -> TensorDictBase:
    """The (history, label) samples of a trajectory from :func:`collect`.

    Args:
        trajectory: ``[T + 1]`` (or ``[*B, T + 1]``) with :data:`TRAJECTORY_KEYS`.
        k: history length in minutes. Defaults to ``20``.
        stride: minutes between samples. Defaults to ``2``.

    Returns:
        ``[L]`` (or ``[*B, L]``) samples, ``L = T // stride``, with ``("history","states")``
        ``[k, 2 + 2n]`` of the k rows before rows ``stride, 2·stride, ...``, the label
        ``("truth","zone_temperature")`` ``[n]`` at those rows, and what the sensor said
        there: ``("sensor","zone_temperature")`` and ``("sensor","fault")`` (the selector's
        first proposal at run time).
    """
    if int(k) != k or k < 1 or int(stride) != stride or stride < 1:
        raise ValueError(f"k and stride must be positive integers, got k={k}, stride={stride}")
    batch = trajectory.shape[:-1]
    flat = trajectory.reshape(-1, trajectory.shape[-1])
    steps = flat.shape[-1] - 1
    if steps < stride:
        raise ValueError(f"a trajectory of {steps} minutes has no sample at stride {stride}")
    max_airflow = flat.get(keys.MAX_AIRFLOW)[:, 0]
    ends = torch.arange(stride, steps + 1, stride)
    histories = []
    for one, top in zip(flat.unbind(0), max_airflow.unbind(0), strict=True):
        rows = fill_history_rows(history_row(one, top))  # [T + 1, F]
        padded = torch.cat([backfill(rows[:1], k + 1)[0, :-1], rows], 0)  # row r at r + k
        index = ends[:, None] + torch.arange(k)[None, :]  # padded rows r .. r + k - 1
        histories.append(padded[index])
    labels = flat[:, ends].select(*WINDOW_LABEL_KEYS)
    labels.set(keys.HISTORY_STATES, torch.stack(histories))
    return labels.reshape(*batch, -1)


def fill_history_rows(rows: torch.Tensor) -> torch.Tensor:
    """History rows ``[T, F]`` with each NaN reading replaced by the zone's previous one.

    The offline twin of what :class:`~torchrl_hvac.transforms.SensorHistory` does online.
    """
    n = (rows.shape[-1] - 2) // 2
    if not rows[:, 1 : 1 + n].isnan().any():
        return rows
    filled = [fill_missing(rows[:1], torch.full_like(rows[:1], FALLBACK_TEMPERATURE_C), n)]
    for row in rows[1:].split(1):
        filled.append(fill_missing(row, filled[-1], n))
    return torch.cat(filled)


@torch.no_grad()
def with_faults(trajectory: TensorDictBase, *models, seed: int = 0) -> TensorDictBase:
    """A copy of a clean trajectory whose readings carry sensor faults, minute by minute.

    A :class:`~torchrl_hvac.transforms.SensorFault` runs over the trajectory in time order,
    exactly as it runs online (state carried from minute to minute, so continuous faults last
    their duration), from fresh fault state at row 0.
    The actions stay those of the clean run: this measures estimators, not controllers.

    Args:
        trajectory: ``[*B, T + 1]`` from :func:`collect`.
        *models: :class:`~torchrl_hvac.transforms.FaultModel` instances.

    Keyword Args:
        seed: seeds the faults. Defaults to ``0``.

    Examples:
        >>> from torchrl_hvac.trainers.data import collect, with_faults
        >>> from torchrl_hvac.envs import make_building
        >>> from torchrl_hvac.modules import OnOffController
        >>> from torchrl_hvac.transforms import IIDFault
        >>> env = make_building("four_zone", period="august", seed=0, step_minutes=1)
        >>> faulty = with_faults(collect(env, OnOffController(4), 600, progress=False),
        ...                      IIDFault(0.3))
        >>> round(faulty["sensor", "fault"].float().mean().item(), 1)
        0.3
    """
    batch = trajectory.shape[:-1]
    flat = trajectory.reshape(-1, trajectory.shape[-1])
    truth = flat.get(keys.TRUE_TEMPERATURE)
    sensors = SensorFault(*models, seed=seed)
    readings, faults = [], []
    for minute in range(flat.shape[-1]):
        step = TensorDict(
            {
                keys.SENSOR_TEMPERATURE: flat.get(keys.SENSOR_TEMPERATURE)[:, minute],
                keys.TRUE_TEMPERATURE: truth[:, minute],
            },
            batch_size=flat.shape[:1],
        )
        step = sensors(step)
        readings.append(step.get(keys.SENSOR_TEMPERATURE))
        faults.append(step.get(keys.SENSOR_FAULT))
    out = flat.clone()
    out.set(keys.SENSOR_TEMPERATURE, torch.stack(readings, 1))
    out.set(keys.SENSOR_FAULT, torch.stack(faults, 1))
    return out.reshape(*batch, -1)


def save_data(path: str | Path, data: dict[str, TensorDictBase], meta: dict) -> Path:
    """Writes tensordicts and JSON-able metadata atomically (never a half-written file).

    The file loads with ``torch.load(weights_only=True)``; use :func:`load_data`.
    """
    payload = {
        "meta": dict(meta),
        "data": {
            name: {"batch_size": list(td.batch_size), "tensors": td.flatten_keys(".").to_dict()}
            for name, td in data.items()
        },
    }
    return atomic_write(path, lambda tmp: torch.save(payload, tmp))


def load_data(path: str | Path) -> tuple[dict[str, TensorDictBase], dict]:
    """Reads a file written by :func:`save_data`: ``(tensordicts, meta)``."""
    path = Path(path)
    payload = read_torch(path, "data file")
    try:
        data = {
            name: TensorDict(entry["tensors"], batch_size=entry["batch_size"]).unflatten_keys(".")
            for name, entry in payload["data"].items()
        }
    except (KeyError, TypeError, AttributeError, RuntimeError) as err:
        raise ValueError(
            f"{str(path)!r} is not a torchrl-hvac data file: bad or missing entry {err}"
        ) from None
    return data, payload["meta"]


#: The per-minute entries every trajectory of a policy mix carries (what the predictor, the
#: selector and the ARX model read): the keys a control step's ``("minutes", ...)`` series
#: and a per-minute env share.
MIX_KEYS = tuple(key for key in TRAJECTORY_KEYS if key not in (keys.ACTION, keys.DAY_OF_WEEK))
#: The policies a training-data mix draws from (:func:`collect_mix`): the paper's ON-OFF
#: thermostat, the band-edge thermostat and the pre-cooling schedule (every minute), random
#: airflow held 5–60 minutes per zone (every minute), and the DQN (every control step).
POLICIES = ("onoff", "thermostat", "precool", "random", "dqn")


def parse_policy_mix(text: str) -> dict[str, float]:
    """``"onoff:4,random:2,dqn:2"`` (or ``"onoff"``) as ``{policy: weight}``.

    Examples:
        >>> from torchrl_hvac.trainers.data import parse_policy_mix
        >>> parse_policy_mix("onoff:2,random")
        {'onoff': 2.0, 'random': 1.0}
    """
    mix: dict[str, float] = {}
    for part in str(text).split(","):
        name, _, weight = part.strip().partition(":")
        if name not in POLICIES:
            raise ValueError(
                f"unknown data policy {name!r} in {text!r}; expected names of {POLICIES}, "
                "each with an optional :weight"
            )
        try:
            value = float(weight) if weight else 1.0
        except ValueError:
            value = float("nan")
        if not value > 0 or name in mix:
            raise ValueError(
                f"each policy of a data mix appears once with a weight > 0, got {part!r} in "
                f"{text!r}"
            )
        mix[name] = value
    return mix


def day_policies(mix: dict[str, float], days: int) -> list[str]:
    """Which policy drives each of ``days`` days: the weights' shares of the days (largest
    remainder), interleaved so that every part of the period — the held-out tail too — sees
    every policy.

    Examples:
        >>> from torchrl_hvac.trainers.data import day_policies
        >>> day_policies({"onoff": 2, "random": 1, "dqn": 1}, 8)
        ['onoff', 'random', 'dqn', 'onoff', 'onoff', 'random', 'dqn', 'onoff']
    """
    total = sum(mix.values())
    exact = {name: days * weight / total for name, weight in mix.items()}
    counts = {name: int(share) for name, share in exact.items()}
    by_remainder = sorted(mix, key=lambda name: counts[name] - exact[name])
    for name in by_remainder[: days - sum(counts.values())]:
        counts[name] += 1
    # Each policy's days sit at the middles of equal shares of the period.
    slots = [
        ((j + 0.5) / counts[name], i, name)
        for i, name in enumerate(mix)
        for j in range(counts[name])
    ]
    return [name for *_, name in sorted(slots)]


@torch.no_grad()
def rollout_minutes(env, policy, steps: int, *, progress: bool = True) -> TensorDictBase:
    """A control-step policy's run as a per-minute trajectory, like :func:`collect`'s.

    Args:
        env: a control-step stack that keeps its minutes
            (:func:`~torchrl_hvac.transforms.make_env` with ``keep_minutes=True``).
        policy: the controller, e.g. :func:`~torchrl_hvac.trainers.dqn.actor_from_qnet`.
        steps: control steps.

    Keyword Args:
        progress: show a progress bar. Defaults to ``True``.

    Returns:
        ``[*B, steps · T + 1]`` with :data:`MIX_KEYS` and ``("hvac","max_airflow")``: row 0
        the reset observation, then every simulated minute.
    """
    max_airflow = max_airflow_of(env.full_observation_spec[keys.AIRFLOW])
    td = env.reset()
    rows = [td.select(*MIX_KEYS).unsqueeze(-1)]
    for _ in progress_bar(range(int(steps)), desc="rollout", unit="step", progress=progress):
        out = env.step(policy(td))
        nxt = out.get("next")
        minutes = nxt.get(keys.MINUTES, None)
        if minutes is None:
            raise ValueError(
                "rollout_minutes reads each step's minutes: build the env with keep_minutes=True"
            )
        rows.append(minutes.select(*MIX_KEYS))
        td = nxt
    trajectory = torch.cat(rows, len(env.batch_size)).clone()
    trajectory.set(keys.MAX_AIRFLOW, max_airflow.unsqueeze(-2).expand(*trajectory.shape, -1))
    return trajectory


def collect_mix(
    preset,
    mix: dict[str, float] | str,
    start: str,
    days: int,
    *,
    seed: int = 0,
    backend: str = "rc",
    weather=None,
    qnet=None,
    progress: bool = True,
    every: int = 1,
) -> TensorDictBase:
    """Training data from a mix of policies: one day per trajectory, each from a reset.

    Args:
        preset: the building (a preset name or a :class:`~torchrl_hvac.envs.BuildingSpec`).
        mix: ``{policy: weight}`` or its text (:func:`parse_policy_mix`); the policies are
            :data:`POLICIES`, the days shared by :func:`day_policies`.
        start: the first day, MM-DD.
        days: days in all.

    Keyword Args:
        seed: day ``i`` runs with seed ``seed + i``. Defaults to ``0``.
        backend: the simulator. Defaults to ``"rc"``.
        weather: weather name, EPW path or Weather. Defaults to Fresno, CA TMY3.
        qnet: the DQN's Q-network (or its checkpoint), needed when the mix has ``"dqn"``.
        progress: show progress bars. Defaults to ``True``.
        every: day ``i`` is ``start + i × every``; ``1`` for consecutive days.
            Defaults to ``1``.

    Returns:
        ``[days, 1441]``: per day, its per-minute trajectory with :data:`MIX_KEYS` and
        ``("hvac","max_airflow")``, in time order.
    """
    mix = parse_policy_mix(mix) if isinstance(mix, str) else dict(mix)
    if "dqn" in mix and qnet is None:
        raise ValueError("a data mix with 'dqn' needs the Q-network (qnet=...)")
    if "dqn" in mix and not isinstance(qnet, torch.nn.Module):
        qnet, _ = load_checkpoint(qnet, kind="qnet")
    check_every(every)
    first = day_of_year(start)
    trajectories = []
    for i, policy in enumerate(day_policies(mix, int(days))):
        day = _REFERENCE_DAY + datetime.timedelta(days=first + i * every)
        where = {"period": Period(day.strftime("%m-%d"), 1), "seed": seed + i, "weather": weather}
        if policy == "dqn":
            env = make_env(
                preset, backend, keep_minutes=True, **where, **qnet_env_options(qnet, preset)
            )
            try:
                with set_exploration_type(ExplorationType.DETERMINISTIC):
                    steps = MINUTES_PER_DAY // env.base_env.step_minutes
                    actor = actor_from_qnet(qnet, env)
                    run = rollout_minutes(env, actor, steps, progress=progress)
            finally:
                env.close()
        else:
            env = make_building(preset, backend, step_minutes=1, **where)
            try:
                rule = _data_rule(policy, env.n_zones, env.config.airflow_levels, seed + i)
                run = collect(env, rule, MINUTES_PER_DAY, progress=progress)
            finally:
                env.close()
            run = run.select(*MIX_KEYS, keys.MAX_AIRFLOW)
        trajectories.append(run)
    return torch.stack(trajectories)


def check_every(every) -> None:
    """Refuses a spacing of training days (:func:`collect_mix`'s ``every``) that is not a
    positive whole number of days."""
    if not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive number of days, got {every!r}")


#: Day 0 of the calendar :func:`collect_mix` counts its days from (a non-leap year).
_REFERENCE_DAY = datetime.date(2021, 1, 1)


def _data_rule(policy: str, n_zones: int, levels: int, seed: int):
    """The per-minute policy ``policy`` of :data:`POLICIES` (all but ``"dqn"``)."""
    if policy == "onoff":
        return OnOffController(n_zones, levels=levels)
    if policy == "thermostat":
        rules = RuleConfig()
        return OnOffController(
            n_zones, on_above=rules.on_above_c, off_below=rules.off_below_c, levels=levels
        )
    if policy == "precool":
        return PrecoolController(n_zones, levels=levels)
    return RandomAirflowController(levels=levels, seed=seed)
