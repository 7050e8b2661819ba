"""The canonical fault-tolerant env stack, and :func:`make_env` that builds it.

::

    building env (1 step = 1 control step of T = 15 minutes, ("minutes", ...) [*B, T, ...])
      └─ SensorFault(*faults)        per minute, over the step's minutes    (only with faults)
      └─ SensorHistory(k)            the last k minutes, from the blocks  ("history","states")
      └─ DropMinuteSeries()          per-minute series never reach the replay buffer
      └─ predictor                   ("proposal","predicted")        (when given)
      └─ selector | SensorEstimate   ("estimate","zone_temperature")
      └─ CatFrames                   the last hour's estimates and airflows  (features="trend")
      └─ MassEstimate                the walls' temperatures, an RC model's  (features="mass")
      └─ CatTensors                  "observation": hour, estimates, T_out, solar, forecasts
                                     (+ price, day of week, airflow: features="tariff")
      └─ ObservationNorm             fixed physical scales (OBSERVATION_SCALES)
      └─ JointAction                 one action in [0, mⁿ) <-> n airflow levels
                                     (or one in [0, m) every zone takes: shared_action)
      └─ RewardSum, StepCounter

Every part is an ordinary TorchRL transform: build any sub-stack by hand with
``TransformedEnv(make_building(...), Compose(...))``. The DQN observation has
``1 + n + 1 + 1 + 2h`` entries (9 + n for the paper's h = 3). The reward of a step is the sum of
its minutes' rewards (the building env's own).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torchrl.envs import (
    CatFrames,
    CatTensors,
    Compose,
    ObservationNorm,
    RewardSum,
    StepCounter,
    Transform,
    TransformedEnv,
)

from torchrl_hvac import keys
from torchrl_hvac.envs import BuildingEnv, BuildingSpec, Period, make_building
from torchrl_hvac.envs.rc import RCBuildingEnv
from torchrl_hvac.transforms.actions import JointAction
from torchrl_hvac.transforms.closed_loop import DEFAULT_REANCHOR, ClosedLoopEstimate, Reanchor
from torchrl_hvac.transforms.faults import FaultModel, SensorFault
from torchrl_hvac.transforms.history import (
    DEFAULT_WINDOW_MINUTES,
    DropMinuteSeries,
    SensorHistory,
)
from torchrl_hvac.transforms.meter import MeterCheck, MeterModel
from torchrl_hvac.transforms.predictor import TemperaturePredictor
from torchrl_hvac.transforms.selector import ProposalSelector, SensorEstimate
from torchrl_hvac.transforms.thermal import MassEstimate

#: The ``(loc, scale)`` of each observation part; the Q-network sees ``(x - loc) / scale``.
OBSERVATION_SCALES = {
    keys.HOUR_OF_DAY: (12.0, 12.0),
    keys.ESTIMATE_TEMPERATURE: (22.0, 5.0),
    keys.OUTDOOR_TEMPERATURE: (25.0, 10.0),
    keys.SOLAR_IRRADIANCE: (400.0, 400.0),
    keys.FORECAST_OUTDOOR_TEMPERATURE: (25.0, 10.0),
    keys.FORECAST_SOLAR_IRRADIANCE: (400.0, 400.0),
}


#: (loc, scale) of what the ``"tariff"`` observation adds; the airflow's scale is each zone's
#: maximum airflow (the building's), so it reads as the fraction in use.
TARIFF_SCALES = {
    keys.PRICE: (0.25, 0.15),
    keys.DAY_OF_WEEK: (3.0, 3.0),
    keys.AIRFLOW: (0.0, None),
}
#: Control steps the ``"trend"`` observation looks back over (the current one included): one
#: hour of estimates and airflows, from which a policy can tell how far the building's mass
#: has cooled (a zone's air follows its airflow within minutes; its walls take hours).
TREND_STEPS = 4
#: (loc, scale) of what the ``"trend"`` observation adds.
TREND_SCALES = {
    keys.RECENT_ESTIMATES: OBSERVATION_SCALES[keys.ESTIMATE_TEMPERATURE],
    keys.RECENT_AIRFLOW: TARIFF_SCALES[keys.AIRFLOW],
}
#: (loc, scale) of what the ``"mass"`` observation adds: each zone's mass temperature.
MASS_SCALES = {keys.MASS_ESTIMATE: OBSERVATION_SCALES[keys.ESTIMATE_TEMPERATURE]}
#: The DQN's observation, by name (:data:`~torchrl_hvac.configs.OBSERVATIONS`): the paper's
#: state; the paper's plus the price of the next minute, the day of week (the tariff has no
#: weekend peak) and the airflow held now; that plus each zone's estimate and airflow over
#: the last :data:`TREND_STEPS` control steps (stock ``CatFrames``, oldest first); or the
#: tariff's plus each zone's mass temperature as an RC model estimates it
#: (:class:`~torchrl_hvac.transforms.MassEstimate`).
FEATURES = {
    "paper": tuple(OBSERVATION_SCALES),
    "tariff": (*OBSERVATION_SCALES, *TARIFF_SCALES),
    "trend": (*OBSERVATION_SCALES, *TARIFF_SCALES, *TREND_SCALES),
    "mass": (*OBSERVATION_SCALES, *TARIFF_SCALES, *MASS_SCALES),
}


def fault_seed(seed: int) -> int:
    """The fault generator's seed derived from an env seed (decorrelated from it)."""
    return (int(seed) * 6364136223846793005 + 1442695040888963407) % 2**63


class HVACEnv(TransformedEnv):
    """A ``TransformedEnv`` whose ``set_seed`` also reseeds its :class:`SensorFault` transforms.

    TorchRL's ``TransformedEnv.set_seed`` seeds only the base env; fault generators are the
    transforms' own, so this keeps "same seed, same faults" true through ``set_seed``,
    including inside ``ParallelEnv``, whose workers get different seeds.
    """

    def set_seed(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        if seed is not None:
            for transform in self.transform:
                if isinstance(transform, SensorFault):
                    transform.set_seed(fault_seed(seed))
        return super().set_seed(seed, static_seed=static_seed)

    @property
    def shared_action(self) -> bool:
        """Whether its :class:`JointAction` gives every zone the agent's one action."""
        return any(isinstance(t, JointAction) and t.shared for t in self.transform)


def make_env(
    preset: str | BuildingSpec | BuildingEnv = "four_zone",
    backend: str = "rc",
    *,
    faults: Sequence[FaultModel] = (),
    predictor: Transform | torch.nn.Module | None = None,
    selector: Transform | torch.nn.Module | None = None,
    batch_size: tuple[int, ...] | torch.Size = (),
    period: str | Period = "train",
    weather=None,
    seed: int | None = None,
    history: int = DEFAULT_WINDOW_MINUTES,
    features: str = "paper",
    closed_loop: bool | None = None,
    reanchor: Reanchor | None = DEFAULT_REANCHOR,
    meter: MeterModel | None = None,
    keep_minutes: bool = False,
    shared_action: bool = False,
    **overrides,
) -> HVACEnv:
    """Builds the fault-tolerant stack (faults, history, estimate, joint action; see
    :mod:`torchrl_hvac.transforms.pipeline`) on a named building, your own, or an env.

    Args:
        preset: the building: a preset name, a :class:`~torchrl_hvac.envs.BuildingSpec` (or
            its ``.json`` path), or a building env you made (then ``backend``, ``batch_size``,
            ``period``, ``weather`` and ``overrides`` are its own and must not be given).
            Defaults to ``"four_zone"``.
        backend: the simulator of a preset. Defaults to ``"rc"``.

    Keyword Args:
        faults: fault models applied every minute. Defaults to ``()`` (no faults).
        predictor: a transform writing ``("proposal","predicted")``, or a network (such as a
            :class:`~torchrl_hvac.modules.PredictorNet`) to wrap in
            :class:`~torchrl_hvac.transforms.TemperaturePredictor`. Defaults to ``None``.
        selector: a transform writing ``("estimate","zone_temperature")``, or a network (such
            as a :class:`~torchrl_hvac.modules.SelectorNet`) to wrap in
            :class:`~torchrl_hvac.transforms.ProposalSelector`, which needs ``predictor``.
            Defaults to ``None``: the raw reading (:class:`SensorEstimate`).
        batch_size: buildings simulated together. Defaults to ``()``.
        period: ``"train"``, ``"august"`` or a :class:`~torchrl_hvac.envs.Period`.
            Defaults to ``"train"``.
        weather: weather name, EPW path or Weather. Defaults to Fresno, CA TMY3.
        seed: seeds the building and (through :func:`fault_seed`) the faults.
            Defaults to ``None``.
        history: k, the history window in minutes. Defaults to ``20``.
        features: what ``"observation"`` holds, a name of :data:`FEATURES`: ``"paper"``
            (1 + n + 1 + 1 + 2h entries), ``"tariff"`` (2 + n more: price, day of week and
            each zone's airflow), ``"trend"`` (the tariff's and 2 · 4 · n more: each zone's
            estimate and airflow over the last four control steps) or ``"mass"`` (the
            tariff's and n more: each zone's mass temperature,
            :class:`~torchrl_hvac.transforms.MassEstimate`, from the building's RC model or,
            on another backend, the RC preset of the same name).
            Defaults to ``"paper"``.
        closed_loop: run the predictor and the selector every minute on a history of their
            own estimates (:class:`~torchrl_hvac.transforms.ClosedLoopEstimate`) instead of
            once per step on the raw readings (the paper's stack); needs both networks.
            Defaults to ``None``: as the selector was trained (``closed_loop`` of its
            :class:`~torchrl_hvac.configs.SelectorConfig`).
        reanchor: the closed loop's rules for the readings it distrusts
            (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`: when it takes them again,
            and the controller's margin meanwhile); ``None`` never re-anchors. Defaults to
            ``Reanchor()``; the rule chosen for a shipped pair, which ``evaluate`` and the
            reports run, is :func:`torchrl_hvac.pretrained.reanchor` ``(preset)``.
        meter: the building meter's equation for a rule with a meter check (``meter_k``;
            :class:`~torchrl_hvac.transforms.MeterCheck`). Defaults to ``None``: the RC env's
            nameplate (:meth:`~torchrl_hvac.transforms.MeterModel.of`); any other building
            needs one fitted to its meter (:meth:`~torchrl_hvac.transforms.MeterModel.fit`).
        keep_minutes: keep the step's per-minute series (``"minutes"``) in the outputs, for
            a rollout read minute by minute (:func:`~torchrl_hvac.trainers.data.rollout_minutes`);
            a replay buffer should not get them. Defaults to ``False``.
        shared_action: one action for every zone (:class:`~torchrl_hvac.transforms.JointAction`
            ``shared``): the agent picks one setpoint (or airflow level) from m, and every
            zone takes it, a building-wide schedule. Defaults to ``False``: one action per
            joint setting, mⁿ.
        **overrides: passed to :func:`~torchrl_hvac.envs.make_building` (``step_minutes``
            included: the default is the control step).

    Examples:
        >>> from torchrl_hvac.transforms import make_env
        >>> from torchrl_hvac.transforms import IIDFault
        >>> env = make_env("four_zone", faults=[IIDFault(0.2)], seed=0)
        >>> td = env.rollout(3)
        >>> td["observation"].shape, env.action_spec.space.n
        (torch.Size([3, 13]), 16)
    """
    if features not in FEATURES:
        raise ValueError(f"features must be one of {tuple(FEATURES)}, got {features!r}")
    if not isinstance(shared_action, bool):
        raise ValueError(f"shared_action must be True or False, got {shared_action!r}")
    if selector is not None and not isinstance(selector, Transform) and predictor is None:
        raise ValueError(
            "a selector network chooses between the reading and a prediction: pass predictor= too"
        )
    if isinstance(preset, BuildingEnv):
        given = {
            "backend": backend != "rc",
            "batch_size": tuple(batch_size) != (),
            "period": period != "train",
            "weather": weather is not None,
            **dict.fromkeys(overrides, True),
        }
        given = sorted(name for name, differs in given.items() if differs)
        if given:
            raise ValueError(
                f"the env given to make_env already has its {given}; set them when you build it"
            )
        base = preset
        if seed is not None:
            base.set_seed(seed)
    else:
        base = make_building(
            preset,
            backend,
            batch_size=batch_size,
            period=period,
            weather=weather,
            seed=seed,
            **overrides,
        )
    config = base.config
    transforms: list[Transform] = []
    if faults:
        transforms.append(SensorFault(*faults, seed=None if seed is None else fault_seed(seed)))
    if closed_loop is None:
        net = selector.module if isinstance(selector, ProposalSelector) else selector
        closed_loop = bool(getattr(getattr(net, "config", None), "closed_loop", False))
    drop = [] if keep_minutes else [DropMinuteSeries()]
    metered = reanchor is not None and reanchor.meter_k is not None
    if metered and not closed_loop:
        raise ValueError(
            "the rule's meter check (meter_k) corrects the closed loop's estimates minute by "
            "minute: it needs closed_loop=True and a pair trained for it"
        )
    if closed_loop:
        transforms.append(_closed_loop(predictor, selector, history, reanchor))
        if metered:
            transforms.append(_meter_check(base, reanchor, meter))
        transforms += drop
    else:
        transforms += [SensorHistory(history), *drop]
        transforms += _estimate_transforms(predictor, selector)
    loc, scale = _observation_scales(base, features)
    if keys.RECENT_ESTIMATES in FEATURES[features]:
        transforms.append(
            CatFrames(
                TREND_STEPS,
                dim=-1,
                in_keys=[keys.ESTIMATE_TEMPERATURE, keys.AIRFLOW],
                out_keys=[keys.RECENT_ESTIMATES, keys.RECENT_AIRFLOW],
            )
        )
    if keys.MASS_ESTIMATE in FEATURES[features]:
        transforms.append(MassEstimate(_mass_model(preset, base)))
    transforms += [
        CatTensors(list(FEATURES[features]), out_key=keys.OBSERVATION, del_keys=False, sort=False),
        ObservationNorm(loc=loc, scale=scale, in_keys=[keys.OBSERVATION], standard_normal=True),
        JointAction(base.n_zones, config.action_levels, shared=shared_action),
        RewardSum(),
        StepCounter(),
    ]
    return HVACEnv(base, Compose(*transforms))


def _meter_check(base: BuildingEnv, rule: Reanchor, meter: MeterModel | None) -> MeterCheck:
    """The meter check of ``rule`` on ``meter`` (``None``: ``base``'s nameplate); the rule's
    margin, which the loop shows on a zone it runs free, is taken off before the heat balance
    and put back."""
    if meter is not None and meter.n_zones != base.n_zones:
        raise ValueError(
            f"the meter model has {meter.n_zones} zones and the building {base.n_zones}: fit "
            "it on this building (MeterModel.fit)"
        )
    margin = None
    if rule.margin_k is not None:
        margin = (rule.margin_k, rule.margin_k_per_hour, rule.margin_max_k)
    return MeterCheck(
        MeterModel.of(base) if meter is None else meter,
        threshold_k=rule.meter_k,
        noise_kw=rule.meter_noise_kw,
        margin=margin,
        band_c=rule.margin_band_c,
    )


def _mass_model(preset, base: BuildingEnv) -> RCBuildingEnv:
    """The RC model :class:`~torchrl_hvac.transforms.MassEstimate` runs: the building itself
    on RC, else the RC preset of the same name over the same period and weather."""
    if isinstance(base, RCBuildingEnv):
        return base
    if not isinstance(preset, str):
        raise ValueError(
            f"features='mass' estimates the walls with an RC model: a {type(base).__name__} "
            "given as a spec or an env has none; use a preset name, or append "
            "MassEstimate(model) with an RC model of your building yourself"
        )
    return make_building(preset, "rc", period=base.period, weather=base.weather)


def _estimate_transforms(predictor, selector) -> list[Transform]:
    """The open-loop predictor (if any) and the estimate transform, networks wrapped."""
    transforms = []
    if predictor is not None:
        if not isinstance(predictor, Transform):
            predictor = TemperaturePredictor(predictor)
        transforms.append(predictor)
    if selector is None:
        selector = SensorEstimate()
    elif not isinstance(selector, Transform):
        selector = ProposalSelector(selector)
    return [*transforms, selector]


def _closed_loop(predictor, selector, k: int, reanchor: Reanchor | None) -> ClosedLoopEstimate:
    """The closed-loop transform from the networks (or the transforms that wrap them)."""
    nets = []
    for name, part, wrapper in (
        ("predictor", predictor, TemperaturePredictor),
        ("selector", selector, ProposalSelector),
    ):
        if isinstance(part, wrapper):
            part = part.module
        if not isinstance(part, torch.nn.Module):
            raise ValueError(
                f"closed_loop=True runs the predictor and the selector networks itself: pass "
                f"both as networks, got {name}={type(part).__name__}"
            )
        nets.append(part)
    return ClosedLoopEstimate(*nets, k=k, reanchor=reanchor)


#: The observation parts with one column per zone (per zone and frame for the trend's),
#: zone-major within each frame.
PER_ZONE = {
    keys.ESTIMATE_TEMPERATURE: 1,
    keys.AIRFLOW: 1,
    keys.RECENT_ESTIMATES: TREND_STEPS,
    keys.RECENT_AIRFLOW: TREND_STEPS,
    keys.MASS_ESTIMATE: 1,
}


def _observation_columns(base, features: str) -> list[tuple[tuple, int]]:
    """Each observation column's part and zone (``-1``: shared by the zones), in order."""
    columns = []
    for key in FEATURES[features]:
        if key in PER_ZONE:
            columns += [(key, zone) for _ in range(PER_ZONE[key]) for zone in range(base.n_zones)]
        elif key in (keys.FORECAST_OUTDOOR_TEMPERATURE, keys.FORECAST_SOLAR_IRRADIANCE):
            columns += [(key, -1)] * base.config.forecast_steps
        else:
            columns.append((key, -1))
    return columns


def zone_columns(env, features: str) -> tuple[tuple[int, ...], ...]:
    """Which columns of ``env``'s ``"observation"`` (built with ``features``) belong to each
    zone: its estimate, and with the tariff's and the trend's its airflow and their recent
    frames (what a zone-factored :class:`~torchrl_hvac.modules.QNet` reads per zone).

    Examples:
        >>> from torchrl_hvac.transforms import make_env
        >>> from torchrl_hvac.transforms.pipeline import zone_columns
        >>> zone_columns(make_env("four_zone"), "paper")
        ((1,), (2,), (3,), (4,))
    """
    base = env.base_env if hasattr(env, "base_env") else env
    columns = _observation_columns(base, features)
    return tuple(
        tuple(i for i, (_, owner) in enumerate(columns) if owner == zone)
        for zone in range(base.n_zones)
    )


def _observation_scales(base, features: str) -> tuple[torch.Tensor, torch.Tensor]:
    scales = {**OBSERVATION_SCALES, **TARIFF_SCALES, **TREND_SCALES, **MASS_SCALES}
    max_airflow = base.airflow_levels_kg_per_s[:, -1].tolist()
    loc, scale = [], []
    for key, zone in _observation_columns(base, features):
        mean, spread = scales[key]
        loc.append(mean)
        # an airflow reads as the fraction of its zone's maximum
        scale.append(max_airflow[zone] if key in (keys.AIRFLOW, keys.RECENT_AIRFLOW) else spread)
    return torch.tensor(loc), torch.tensor(scale)
