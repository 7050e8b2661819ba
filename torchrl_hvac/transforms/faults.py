"""Sensor faults: a transform that corrupts the zone-temperature readings every simulated minute.

:class:`SensorFault` holds one or more fault models and applies them in order to
``("sensor","zone_temperature")``, writing ``("sensor","fault")`` (which readings a fault
corrupted this minute). It never touches ``("truth", ...)``. On a block-stepped building (one
step = T minutes) it corrupts the step's per-minute series ``("minutes","sensor",...)`` minute
by minute, in time order, and writes the last minute to the top-level keys, so faults happen
per minute as in the paper and run across step boundaries (a 5-minute fault starting at minute
13 of a 15-minute step covers minutes 13–15 and 1–2 of the next).

Fault models, each independent per zone and per batch element, optionally restricted to some
zones (``zones=(0, 2)``):

============================================  ====================================================
model                                         reading while faulty
============================================  ====================================================
:class:`IIDFault` ``(p)``                     uniform in ``[low, high]`` with probability ``p``
                                              each minute (the paper's IID faults)
:class:`ContinuousFault` ``(p, duration)``    a fault starts with probability ``p`` and lasts
                                              ``duration`` minutes; a new uniform value each
                                              minute, or one held value with ``hold=True``
:class:`BiasFault` ``(offset)``               truth + ``offset``, always
:class:`DriftFault` ``(rate_per_hour)``       truth + ``rate_per_hour`` × hours since reset
:class:`StuckFault` ``(p, duration)``         the last good reading, repeated
:class:`DropoutFault` ``(p)``                 NaN (no reading)
:class:`SpoofFault` ``(p, duration, value)``  ``value``, written by an attacker
============================================  ====================================================

Randomness comes from the transform's own ``torch.Generator`` (``seed=``); each model after the
first draws from its own generator, seeded from the first. Every minute each model draws the
same number of random numbers whatever the readings, so the same seed gives the same faults
whatever the env, its step length T or the controller does.

NaN readings (:class:`DropoutFault`) are handled downstream: :class:`SensorHistory` and
:class:`SensorEstimate` hold the last finite reading, so a NaN never reaches a network or the
Q-network's observation; :class:`~torchrl_hvac.modules.OnOffController` keeps each zone's
state while its reading is NaN.
"""

from __future__ import annotations

import abc

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Binary, Composite
from torchrl.envs import Transform
from torchrl.envs.transforms.utils import _get_reset

from torchrl_hvac import keys


def _check_probability(p: float) -> float:
    if not 0.0 <= float(p) <= 1.0:
        raise ValueError(f"fault probability must be in [0, 1], got {p}")
    return float(p)


def _check_duration(duration: int) -> int:
    if int(duration) != duration or duration < 0:
        raise ValueError(
            f"fault duration must be a non-negative integer of minutes, got {duration}"
        )
    return int(duration)


def _check_range(low: float, high: float) -> tuple[float, float]:
    if low > high:
        raise ValueError(f"fault value range needs low <= high, got low={low}, high={high}")
    return float(low), float(high)


class FaultModel(nn.Module, abc.ABC):
    """Base of the fault models: per-(building, zone) state and one ``apply`` per minute.

    Subclasses implement :meth:`apply`. A model is an ``nn.Module`` whose state tensors are
    registered buffers (``[N, ...]``, first dimension the buildings, made in
    ``_allocate`` with ``_state``), so ``state_dict()``, ``.to()`` and copies into
    ``ParallelEnv`` workers carry them; :meth:`reset` clears them per building.

    Keyword Args:
        zones: zone indices this model may corrupt, or ``None`` for all. Defaults to ``None``.
    """

    def __init__(self, *, zones: tuple[int, ...] | None = None):
        super().__init__()
        self.zones = None if zones is None else tuple(int(z) for z in zones)
        self.register_buffer("_mask", None, persistent=False)
        self._state_names: list[str] = []

    def bind(self, n_buildings: int, n_zones: int) -> None:
        """Allocates state for ``n_buildings × n_zones`` sensors."""
        if self.zones is not None and any(not 0 <= z < n_zones for z in self.zones):
            raise ValueError(f"fault zones {self.zones} must lie in [0, {n_zones})")
        mask = torch.zeros(n_zones, dtype=torch.bool)
        mask[list(range(n_zones)) if self.zones is None else list(self.zones)] = True
        self._mask = mask
        self._allocate(n_buildings, n_zones)

    def _allocate(self, n_buildings: int, n_zones: int) -> None:
        """Creates the state buffers with ``_state`` (stateless models have none)."""

    def _state(self, name: str, value: torch.Tensor) -> None:
        """Registers (or replaces) the state buffer ``name``."""
        if name not in self._state_names:
            self._state_names.append(name)
        self.register_buffer(name, value)

    def reset(self, index: torch.Tensor) -> None:
        """Clears the state of the buildings at flat positions ``index``."""

    def state(self) -> dict[str, torch.Tensor]:
        """The per-building state tensors (first dimension: buildings)."""
        return {name: getattr(self, name) for name in self._state_names}

    def restore(self, state: dict[str, torch.Tensor], keep: torch.Tensor) -> None:
        """Puts back ``state`` for the buildings where ``keep`` ``[N]`` is True."""
        for name, old in state.items():
            new = getattr(self, name)
            setattr(self, name, torch.where(keep.view(-1, *[1] * (old.dim() - 1)), old, new))

    @abc.abstractmethod
    def apply(
        self, reading: torch.Tensor, truth: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One minute: ``(reading, faulty)``, both ``[N, n]``.

        ``reading`` is what the sensors say so far this minute (other models may already have
        corrupted it), ``truth`` the true temperatures; draws come from ``generator``.
        """

    def forward(self, reading, truth, generator):
        return self.apply(reading, truth, generator)

    def apply_block(self, reading, truth, generator):
        """``apply`` over a block of minutes: ``reading``, ``truth`` ``[N, T, n]``, in time
        order. Models whose minutes are independent override it with one vectorised draw."""
        rows = [self.apply(reading[:, t], truth[:, t], generator) for t in range(reading.shape[1])]
        return torch.stack([r for r, _ in rows], 1), torch.stack([f for _, f in rows], 1)

    def _restrict(self, faulty: torch.Tensor) -> torch.Tensor:
        return faulty & self._mask

    def __repr__(self) -> str:
        settings = ", ".join(
            f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_") and k != "training"
        )
        return f"{type(self).__name__}({settings})"


class IIDFault(FaultModel):
    """Each minute, with probability ``p``, the reading is replaced by a uniform value.

    Args:
        p: probability per zone and minute.
        low: lowest faulty value, °C. Defaults to ``10.0``.
        high: highest faulty value, °C. Defaults to ``40.0``.

    Keyword Args:
        zones: zones it may corrupt. Defaults to ``None`` (all).

    Examples:
        >>> from torchrl_hvac.transforms import IIDFault
        >>> IIDFault(0.2)
        IIDFault(zones=None, p=0.2, low=10.0, high=40.0)
    """

    def __init__(self, p: float, low: float = 10.0, high: float = 40.0, *, zones=None):
        super().__init__(zones=zones)
        self.p = _check_probability(p)
        self.low, self.high = _check_range(low, high)

    def apply(self, reading, truth, generator):
        draw = torch.rand(2, *reading.shape, generator=generator)
        faulty = self._restrict(draw[0] < self.p)
        value = self.low + (self.high - self.low) * draw[1]
        return torch.where(faulty, value, reading), faulty

    def apply_block(self, reading, truth, generator):
        # The same numbers as T calls of apply: minute-major, two draws per sensor.
        count, minutes, n = reading.shape
        draw = torch.rand(minutes, 2, count, n, generator=generator).permute(1, 2, 0, 3)
        faulty = self._restrict(draw[0] < self.p)
        value = self.low + (self.high - self.low) * draw[1]
        return torch.where(faulty, value, reading), faulty


class _EpisodicFault(FaultModel):
    """A fault that starts with probability ``p`` per minute and lasts ``duration`` minutes."""

    def __init__(self, p: float, duration: int, *, zones=None):
        super().__init__(zones=zones)
        self.p = _check_probability(p)
        self.duration = _check_duration(duration)

    def _allocate(self, n_buildings, n_zones):
        self._state("_remaining", torch.zeros(n_buildings, n_zones, dtype=torch.int64))

    def reset(self, index):
        self._remaining = self._remaining.index_fill(0, index, 0)

    def _advance(self, draw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns ``(faulty, started)`` this minute and counts the remaining minutes down."""
        idle = self._remaining == 0
        started = self._restrict(idle & (draw < self.p)) & (self.duration > 0)
        remaining = torch.where(started, self.duration, self._remaining)
        faulty = remaining > 0
        self._remaining = (remaining - 1).clamp_min(0)
        return faulty, started


class ContinuousFault(_EpisodicFault):
    """The paper's continuous faults: once started, a fault lasts ``duration`` minutes.

    With ``duration = 1`` this is :class:`IIDFault` ``(p)``; with ``duration = 0`` it never fires.

    Args:
        p: probability per zone and minute that a fault starts (while none is running).
        duration: ϖ, minutes a fault lasts.
        low: lowest faulty value, °C. Defaults to ``10.0``.
        high: highest faulty value, °C. Defaults to ``40.0``.
        hold: keep the first faulty value for the whole fault (a stuck or attack value)
            instead of drawing a new one each minute. Defaults to ``False``.

    Keyword Args:
        zones: zones it may corrupt. Defaults to ``None`` (all).
    """

    def __init__(self, p, duration, low=10.0, high=40.0, hold=False, *, zones=None):
        super().__init__(p, duration, zones=zones)
        self.low, self.high = _check_range(low, high)
        self.hold = bool(hold)

    def _allocate(self, n_buildings, n_zones):
        super()._allocate(n_buildings, n_zones)
        self._state("_value", torch.zeros(n_buildings, n_zones))

    def apply(self, reading, truth, generator):
        draw = torch.rand(2, *reading.shape, generator=generator)
        faulty, started = self._advance(draw[0])
        fresh = self.low + (self.high - self.low) * draw[1]
        if self.hold:
            self._value = torch.where(started, fresh, self._value)
            fresh = self._value
        return torch.where(faulty, fresh, reading), faulty


class StuckFault(_EpisodicFault):
    """The sensor freezes: it repeats its last good reading for ``duration`` minutes.

    Args:
        p: probability per zone and minute that the sensor gets stuck.
        duration: minutes it stays stuck.

    Keyword Args:
        zones: zones it may corrupt. Defaults to ``None`` (all).
    """

    def _allocate(self, n_buildings, n_zones):
        super()._allocate(n_buildings, n_zones)
        self._state("_last_good", torch.full((n_buildings, n_zones), float("nan")))

    def reset(self, index):
        super().reset(index)
        self._last_good = self._last_good.index_fill(0, index, float("nan"))

    def apply(self, reading, truth, generator):
        draw = torch.rand(*reading.shape, generator=generator)
        faulty, _ = self._advance(draw)
        # A sensor with no good reading yet cannot be stuck on one.
        faulty = faulty & ~self._last_good.isnan()
        out = torch.where(faulty, self._last_good, reading)
        self._last_good = torch.where(faulty, self._last_good, reading)
        return out, faulty


class SpoofFault(_EpisodicFault):
    """An attacker overwrites the reading with ``value`` for ``duration`` minutes.

    Args:
        p: probability per zone and minute that an attack starts.
        duration: minutes an attack lasts.
        value: the temperature the attacker writes, °C.

    Keyword Args:
        zones: zones it may corrupt. Defaults to ``None`` (all).
    """

    def __init__(self, p, duration, value, *, zones=None):
        super().__init__(p, duration, zones=zones)
        self.value = float(value)

    def apply(self, reading, truth, generator):
        draw = torch.rand(*reading.shape, generator=generator)
        faulty, _ = self._advance(draw)
        return torch.where(faulty, torch.full_like(reading, self.value), reading), faulty


class DropoutFault(FaultModel):
    """Each minute, with probability ``p``, the sensor reports nothing (NaN).

    Args:
        p: probability per zone and minute.

    Keyword Args:
        zones: zones it may corrupt. Defaults to ``None`` (all).
    """

    def __init__(self, p: float, *, zones=None):
        super().__init__(zones=zones)
        self.p = _check_probability(p)

    def apply(self, reading, truth, generator):
        faulty = self._restrict(torch.rand(*reading.shape, generator=generator) < self.p)
        return reading.masked_fill(faulty, float("nan")), faulty

    def apply_block(self, reading, truth, generator):
        count, minutes, n = reading.shape
        draw = torch.rand(minutes, count, n, generator=generator).transpose(0, 1)
        faulty = self._restrict(draw < self.p)
        return reading.masked_fill(faulty, float("nan")), faulty


class BiasFault(FaultModel):
    """A miscalibrated sensor: it always reads ``offset`` K off.

    Args:
        offset: the bias, K.

    Keyword Args:
        zones: zones it affects. Defaults to ``None`` (all).
    """

    def __init__(self, offset: float, *, zones=None):
        super().__init__(zones=zones)
        self.offset = float(offset)

    def apply(self, reading, truth, generator):
        faulty = self._restrict(torch.full(reading.shape, self.offset != 0.0))
        return torch.where(faulty, reading + self.offset, reading), faulty

    apply_block = apply


class DriftFault(FaultModel):
    """A sensor whose error grows linearly: ``rate_per_hour`` K per hour since reset.

    Args:
        rate_per_hour: drift rate, K/h.

    Keyword Args:
        zones: zones it affects. Defaults to ``None`` (all).
    """

    def __init__(self, rate_per_hour: float, *, zones=None):
        super().__init__(zones=zones)
        self.rate_per_hour = float(rate_per_hour)

    def _allocate(self, n_buildings, n_zones):
        self._state("_minutes", torch.zeros(n_buildings, 1))

    def reset(self, index):
        self._minutes = self._minutes.index_fill(0, index, 0.0)

    def apply(self, reading, truth, generator):
        offset = self.rate_per_hour * self._minutes / 60.0
        self._minutes = self._minutes + 1.0
        faulty = self._restrict((offset != 0).expand_as(reading))
        return torch.where(faulty, reading + offset, reading), faulty

    def apply_block(self, reading, truth, generator):
        minutes = self._minutes + torch.arange(reading.shape[1], dtype=self._minutes.dtype)
        offset = (self.rate_per_hour * minutes / 60.0).unsqueeze(-1)  # [N, T, 1]
        self._minutes = self._minutes + float(reading.shape[1])
        faulty = self._restrict((offset != 0).expand_as(reading))
        return torch.where(faulty, reading + offset, reading), faulty


class SensorFault(Transform):
    """Corrupts ``("sensor","zone_temperature")`` with fault models; writes ``("sensor","fault")``.

    Put it directly on the building env. On each step it corrupts the step's minutes
    (``("minutes","sensor",...)``, ``[*B, T, n]``) in time order and writes the last minute to
    the top-level keys; on a reset it corrupts the reset reading (one minute) and repeats it
    over the reset's ``"minutes"`` rows. On a tensordict without ``"minutes"`` (one minute, e.g.
    offline in :func:`~torchrl_hvac.trainers.data.with_faults`) it corrupts the top-level keys.
    It keeps the models' state itself and honours partial resets (``"_reset"``).

    Args:
        *models: the :class:`FaultModel` instances, applied in order.

    Keyword Args:
        seed: seed of the transform's own generator. Defaults to ``None`` (non-deterministic).

    Examples:
        >>> from torchrl_hvac.transforms import IIDFault, SensorFault
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_hvac.envs import make_building
        >>> building = make_building("four_zone", seed=0)
        >>> env = TransformedEnv(building, SensorFault(IIDFault(0.5), seed=0))
        >>> td = env.rollout(8)  # 8 control steps of 15 minutes
        >>> faults = td["next", "minutes", "sensor", "fault"]
        >>> tuple(faults.shape), 0.4 < faults.float().mean().item() < 0.6
        ((8, 15, 4), True)
        >>> bool((td["next", "minutes", "truth", "zone_temperature"] < 30).all())
        True
    """

    def __init__(self, *models: FaultModel, seed: int | None = None):
        super().__init__(in_keys=[keys.SENSOR_TEMPERATURE], out_keys=[keys.SENSOR_TEMPERATURE])
        for model in models:
            if not isinstance(model, FaultModel):
                raise TypeError(f"SensorFault takes FaultModel instances, got {model!r}")
        self.models = nn.ModuleList(models)  # their state buffers travel with the transform
        self.generator = torch.Generator()
        # One stream per model, so that the order in which a block is corrupted (model by
        # model over T minutes) cannot change what each model draws.
        self._generators = [self.generator] + [torch.Generator() for _ in self.models[1:]]
        self.set_seed(seed)
        self._bound_to = None

    def set_seed(self, seed: int | None) -> None:
        """Reseeds the fault generators (state is not cleared: reset the env for that)."""
        if seed is None:
            for generator in self._generators:
                generator.seed()
            return
        for i, generator in enumerate(self._generators):
            generator.manual_seed(int(seed) if i == 0 else _model_seed(int(seed), i))

    def _ensure_bound(self, reading: torch.Tensor, series: bool) -> tuple[int, int]:
        shape = (reading.shape[: -2 if series else -1].numel(), reading.shape[-1])
        if self._bound_to != shape:
            for model in self.models:
                model.bind(*shape)
            self._bound_to = shape
        return shape

    def _corrupt_block(
        self, reading: torch.Tensor, truth: torch.Tensor, fault: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Applies every model to ``[N, T, n]`` blocks; returns ``(reading, fault)``."""
        fault = torch.zeros_like(reading, dtype=torch.bool) if fault is None else fault
        for model, generator in zip(self.models, self._generators, strict=False):
            reading, faulty = model.apply_block(reading, truth, generator)
            fault = fault | faulty
        return reading, fault

    def _corrupt(self, tensordict: TensorDictBase) -> TensorDictBase:
        series = tensordict.get(keys.MINUTES, None) is not None
        source = keys.minute_series if series else (lambda key: key)
        reading = keys.require(tensordict, source(keys.SENSOR_TEMPERATURE), self)
        truth = keys.require(tensordict, source(keys.TRUE_TEMPERATURE), self)
        fault = tensordict.get(source(keys.SENSOR_FAULT), None)
        count, n = self._ensure_bound(reading, series)
        block = (count, -1, n)
        reading_out, fault_out = self._corrupt_block(
            reading.reshape(block),
            truth.reshape(block),
            None if fault is None else fault.reshape(block),
        )
        if series:
            tensordict.set(source(keys.SENSOR_TEMPERATURE), reading_out.reshape(reading.shape))
            tensordict.set(source(keys.SENSOR_FAULT), fault_out.reshape(reading.shape))
            last = reading.shape[:-2] + reading.shape[-1:]
            reading_out, fault_out = reading_out[:, -1], fault_out[:, -1]
        else:
            last = reading.shape
        tensordict.set(keys.SENSOR_TEMPERATURE, reading_out.reshape(last))
        return tensordict.set(keys.SENSOR_FAULT, fault_out.reshape(last))

    def _corrupt_reset(self, tensordict_reset: TensorDictBase) -> TensorDictBase:
        """One minute of faults on the reset reading, repeated over its ``"minutes"`` rows."""
        minutes = tensordict_reset.get(keys.MINUTES, None)
        if minutes is None:
            return self._corrupt(tensordict_reset)
        top = tensordict_reset.exclude(keys.MINUTES)
        self._corrupt(top)
        for key in (keys.SENSOR_TEMPERATURE, keys.SENSOR_FAULT):
            value = top.get(key)
            tensordict_reset.set(key, value)
            minutes.set(key, value.unsqueeze(-2).expand(minutes.get(key).shape).clone())
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._corrupt(next_tensordict)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        reading = keys.require(tensordict_reset, keys.SENSOR_TEMPERATURE, self)
        count, _ = self._ensure_bound(reading, series=False)
        mask = None
        if tensordict is not None and tensordict.get(keys.RESET, None) is not None:
            mask = _get_reset(keys.RESET, tensordict).reshape(count)
        if mask is None:
            for model in self.models:
                model.reset(torch.arange(count))
            return self._corrupt_reset(tensordict_reset)
        states = [model.state() for model in self.models]
        for model in self.models:
            model.reset(mask.nonzero().squeeze(-1))
        self._corrupt_reset(tensordict_reset)
        # Buildings that were not reset keep their fault state: their reset outputs are unused.
        for model, state in zip(self.models, states, strict=True):
            model.restore(state, ~mask)
        return tensordict_reset

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._corrupt(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for prefix in ((), (keys.MINUTES,)):
            key = (*prefix, *keys.SENSOR_TEMPERATURE)
            if prefix and key not in observation_spec.keys(True, True):
                continue
            shape = observation_spec[key].shape
            observation_spec[(*prefix, *keys.SENSOR_FAULT)] = Binary(
                n=shape[-1], shape=shape, dtype=torch.bool
            )
        return observation_spec

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(map(repr, self.models))})"


def _model_seed(seed: int, index: int) -> int:
    """The seed of model ``index``'s generator (decorrelated from the transform's seed)."""
    return (seed * 2862933555777941757 + 3037000493 * index) % 2**63
