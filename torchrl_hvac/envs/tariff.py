"""Time-of-use electricity tariff.

The default is a generic three-tier summer business tariff with an afternoon peak, shaped like
the time-of-use plans of Californian utilities (it is not any utility's actual rate sheet):

============  ==========================  ==========
tier          when                        $/kWh
============  ==========================  ==========
peak          weekdays 12:00-18:00        0.40
mid-peak      weekdays 08:00-12:00 and
              18:00-22:00                 0.25
off-peak      nights and weekends         0.15
============  ==========================  ==========
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TimeOfUseTariff:
    """A weekday time-of-use price; weekends are off-peak all day.

    Keyword Args:
        peak_usd_per_kwh: price in the peak hours. Defaults to ``0.40``.
        mid_peak_usd_per_kwh: price in the shoulder hours. Defaults to ``0.25``.
        off_peak_usd_per_kwh: price otherwise. Defaults to ``0.15``.
        peak_hours: ``(start, end)`` hours of the peak, end excluded. Defaults to ``(12, 18)``.
        mid_peak_hours: ``(start, end)`` hours of the shoulder around the peak. Defaults to
            ``(8, 22)``.

    Examples:
        >>> import numpy as np
        >>> from torchrl_hvac.envs import TimeOfUseTariff
        >>> tariff = TimeOfUseTariff()
        >>> tariff.price(hour_of_day=np.array([3.0, 9.0, 13.5]), day_of_week=np.array([0, 0, 0]))
        array([0.15, 0.25, 0.4 ])
    """

    peak_usd_per_kwh: float = 0.40
    mid_peak_usd_per_kwh: float = 0.25
    off_peak_usd_per_kwh: float = 0.15
    peak_hours: tuple[float, float] = (12.0, 18.0)
    mid_peak_hours: tuple[float, float] = (8.0, 22.0)

    def __post_init__(self):
        for name in ("peak_usd_per_kwh", "mid_peak_usd_per_kwh", "off_peak_usd_per_kwh"):
            if getattr(self, name) < 0:
                raise ValueError(f"tariff {name} must be >= 0, got {getattr(self, name)}")
        for name in ("peak_hours", "mid_peak_hours"):
            start, end = getattr(self, name)
            if not 0 <= start <= end <= 24:
                raise ValueError(
                    f"tariff {name} must satisfy 0 <= start <= end <= 24, got {start, end}"
                )

    def price(self, hour_of_day: np.ndarray, day_of_week: np.ndarray) -> np.ndarray:
        """Price in $/kWh at the given fractional hours and days of week (0 = Monday)."""
        weekday = np.asarray(day_of_week) < 5
        hour = np.asarray(hour_of_day)
        in_peak = weekday & (hour >= self.peak_hours[0]) & (hour < self.peak_hours[1])
        in_mid = weekday & (hour >= self.mid_peak_hours[0]) & (hour < self.mid_peak_hours[1])
        return np.where(
            in_peak,
            self.peak_usd_per_kwh,
            np.where(in_mid, self.mid_peak_usd_per_kwh, self.off_peak_usd_per_kwh),
        )
