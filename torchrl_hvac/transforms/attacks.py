"""Plausible-value attacks: readings an attacker writes so that they look like a healthy sensor.

The paper's faults (:class:`~torchrl_hvac.transforms.IIDFault`,
:class:`~torchrl_hvac.transforms.ContinuousFault`) draw values uniformly in 10–40 °C: wild
values that an outlier test rejects. An attacker on a building network does not need wild
values. Each model here is a :class:`~torchrl_hvac.transforms.FaultModel` (so it stacks in
:class:`~torchrl_hvac.transforms.SensorFault` with the others, on any subset of zones with
``zones=``), and each attack starts with probability ``p`` per zone and minute while none is
running and lasts ``duration`` minutes, like a continuous fault:

=================================================  ============================================
model                                              reading while under attack
=================================================  ============================================
:class:`HoldAttack` ``(p, duration)``              one value drawn in ``[low, high]`` (inside
                                                   the comfort band), held for the attack
:class:`RampAttack` ``(p, duration, rate)``        the reading plus an offset that grows by
                                                   ``rate_per_hour`` K per hour from zero
:class:`ReplayAttack` ``(p, duration, lag)``       the reading of ``lag_minutes`` earlier
                                                   (yesterday's at the same time by default)
:class:`AdversarialAttack` ``(p, duration)``       moves, at most ``rate_per_minute`` K a
                                                   minute from the true reading, toward the
                                                   value a cooling controller least wants to
                                                   see: the truth mirrored about the band's
                                                   centre, clamped to the band
=================================================  ============================================

"The value the controller would least like to see" is taken model-free: the attacker knows
the comfort band and the truth, not the controller's network. Mirrored about the band's centre,
a zone at the top of the band reads at its bottom (the controller stops cooling and the zone
overheats) and a cold zone reads warm (it cools a zone that is already cold, paying for it);
the rate limit keeps the readings as smooth as a real zone's, so no jump gives it away.
"""

from __future__ import annotations

import torch

from torchrl_hvac.transforms.faults import ContinuousFault, _check_range, _EpisodicFault


class HoldAttack(ContinuousFault):
    """The reading is held at one plausible value for the attack: drawn uniformly in
    ``[low, high]`` when the attack starts.

    Args:
        p: probability per zone and minute that an attack starts (while none is running).
        duration: minutes an attack lasts.
        low: lowest held value, °C. Defaults to ``21.0``.
        high: highest held value, °C. Defaults to ``23.0`` (inside the 19–24 °C band).

    Keyword Args:
        zones: zones it may attack. Defaults to ``None`` (all).

    Examples:
        >>> from torchrl_hvac.transforms import HoldAttack
        >>> HoldAttack(1 / 480, 120, zones=(0,))
        HoldAttack(zones=(0,), p=0.0020833333333333333, duration=120, low=21.0, high=23.0)
    """

    def __init__(self, p, duration, low=21.0, high=23.0, *, zones=None):
        super().__init__(p, duration, low, high, hold=True, zones=zones)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(zones={self.zones!r}, p={self.p!r}, "
            f"duration={self.duration!r}, low={self.low!r}, high={self.high!r})"
        )


class RampAttack(_EpisodicFault):
    """The reading drifts away from the truth: ``reading + rate_per_hour × minutes / 60``, the
    minutes counted from the attack's start (its first minute is already off by one minute's
    worth), so each minute differs from a healthy one by a hundredth of a kelvin.

    Args:
        p: probability per zone and minute that an attack starts.
        duration: minutes an attack lasts.
        rate_per_hour: K per hour; negative reads cooler than the zone is (a cooling
            controller under-cools). Defaults to ``-1.0``.

    Keyword Args:
        zones: zones it may attack. Defaults to ``None`` (all).
    """

    def __init__(self, p, duration, rate_per_hour=-1.0, *, zones=None):
        super().__init__(p, duration, zones=zones)
        self.rate_per_hour = float(rate_per_hour)

    def _allocate(self, n_buildings, n_zones):
        super()._allocate(n_buildings, n_zones)
        self._state("_elapsed", torch.zeros(n_buildings, n_zones))

    def reset(self, index):
        super().reset(index)
        self._elapsed = self._elapsed.index_fill(0, index, 0.0)

    def apply(self, reading, truth, generator):
        draw = torch.rand(*reading.shape, generator=generator)
        faulty, started = self._advance(draw)
        self._elapsed = torch.where(started, 1.0, self._elapsed + 1.0)
        offset = self.rate_per_hour * self._elapsed / 60.0
        return torch.where(faulty, reading + offset, reading), faulty


class ReplayAttack(_EpisodicFault):
    """The attacker replays what the sensor said ``lag_minutes`` earlier: with the default,
    yesterday's readings at the same time of day, the most plausible lie there is.

    The model records every incoming reading (the attacker listens all the time); until it has
    ``lag_minutes`` of them after a reset there is nothing to replay and an attack that starts
    then leaves the reading alone.

    Args:
        p: probability per zone and minute that an attack starts.
        duration: minutes an attack lasts.
        lag_minutes: how far back the replayed readings are. Defaults to ``1440`` (a day).

    Keyword Args:
        zones: zones it may attack. Defaults to ``None`` (all).
    """

    def __init__(self, p, duration, lag_minutes=1440, *, zones=None):
        super().__init__(p, duration, zones=zones)
        if int(lag_minutes) != lag_minutes or lag_minutes < 1:
            raise ValueError(f"lag_minutes must be a positive integer, got {lag_minutes}")
        self.lag_minutes = int(lag_minutes)
        self._position = 0  # the tape slot of this minute, shared by every building

    def _allocate(self, n_buildings, n_zones):
        super()._allocate(n_buildings, n_zones)
        tape = torch.full((n_buildings, self.lag_minutes, n_zones), float("nan"))
        self._state("_tape", tape)

    def reset(self, index):
        super().reset(index)
        self._tape = self._tape.index_fill(0, index, float("nan"))

    def apply(self, reading, truth, generator):
        draw = torch.rand(*reading.shape, generator=generator)
        faulty, _ = self._advance(draw)
        slot = self._position % self.lag_minutes
        replayed = self._tape[:, slot].clone()
        self._tape[:, slot] = reading
        self._position += 1
        faulty = faulty & ~replayed.isnan()  # nothing recorded yet: nothing to replay
        return torch.where(faulty, replayed, reading), faulty


class AdversarialAttack(_EpisodicFault):
    """The reading walks toward the value a cooling controller least wants to see.

    When an attack starts the reported value is the reading; each minute it moves by at most
    ``rate_per_minute`` toward ``low + high − truth`` clamped to ``[low, high]`` (the truth
    mirrored about the band's centre): a warm zone reads cool, a cold one warm.

    Args:
        p: probability per zone and minute that an attack starts.
        duration: minutes an attack lasts.
        low: bottom of the band the attacker stays in, °C. Defaults to ``19.0``.
        high: top of that band, °C. Defaults to ``24.0``.
        rate_per_minute: the largest change of the reading in a minute, K. Defaults to ``0.1``.

    Keyword Args:
        zones: zones it may attack. Defaults to ``None`` (all).
    """

    def __init__(self, p, duration, low=19.0, high=24.0, rate_per_minute=0.1, *, zones=None):
        super().__init__(p, duration, zones=zones)
        self.low, self.high = _check_range(low, high)
        if not rate_per_minute > 0:
            raise ValueError(f"rate_per_minute must be > 0 K, got {rate_per_minute}")
        self.rate_per_minute = float(rate_per_minute)

    def _allocate(self, n_buildings, n_zones):
        super()._allocate(n_buildings, n_zones)
        self._state("_value", torch.zeros(n_buildings, n_zones))

    def apply(self, reading, truth, generator):
        draw = torch.rand(*reading.shape, generator=generator)
        faulty, started = self._advance(draw)
        start = torch.where(reading.isnan(), truth, reading)  # a dropped reading: the truth
        value = torch.where(started, start, self._value)
        target = (self.low + self.high - truth).clamp(self.low, self.high)
        step = (target - value).clamp(-self.rate_per_minute, self.rate_per_minute)
        value = torch.where(faulty, value + step, value)
        self._value = value
        return torch.where(faulty, value, reading), faulty
