"""Simulation periods and the calendar: which days an episode covers, and what day it is.

An episode starts at midnight of a start day and lasts a whole number of days. The start day is
either fixed (``"08-01"``) or drawn uniformly, per batch element, from a window of the year (the
training default: June 1 to September 30). Days of the week follow a calendar year (the
``year`` of a :class:`~torchrl_hvac.envs.Period`, default 2021, the paper's year); TMY weather
has no year of its own, and February 29 never occurs.
"""

from __future__ import annotations

import datetime
from dataclasses import dataclass

import numpy as np

MINUTES_PER_DAY = 1440
DAYS_PER_YEAR = 365
_REFERENCE_YEAR = 2021  # non-leap: only used to turn "MM-DD" into a day of the year


def day_of_year(month_day: str) -> int:
    """0-based day of the year of a ``"MM-DD"`` date.

    Examples:
        >>> from torchrl_hvac.envs.period import day_of_year
        >>> day_of_year("08-01")
        212
    """
    try:
        month, day = (int(part) for part in month_day.split("-"))
        date = datetime.date(_REFERENCE_YEAR, month, day)
    except (ValueError, AttributeError) as err:
        raise ValueError(f"expected a date as 'MM-DD' (e.g. '08-01'), got {month_day!r}") from err
    return date.timetuple().tm_yday - 1


@dataclass(frozen=True)
class Period:
    """The days an episode covers.

    Args:
        start: the first day as ``"MM-DD"``, or ``None`` to draw it uniformly between
            ``earliest`` and ``latest`` for each episode. Defaults to ``None``.
        days: the number of days. Defaults to ``1``.

    Keyword Args:
        earliest: first possible start day when ``start`` is ``None``. Defaults to ``"06-01"``.
        latest: last day a drawn episode may cover. Defaults to ``"09-30"``.
        year: calendar year for days of the week. Defaults to ``2021``.

    Examples:
        >>> from torchrl_hvac.envs import Period
        >>> Period(start="08-01", days=7).start_days()
        (212, 212)
        >>> Period.parse("train").start_days()
        (151, 272)
    """

    start: str | None = None
    days: int = 1
    earliest: str = "06-01"
    latest: str = "09-30"
    year: int = _REFERENCE_YEAR

    def __post_init__(self):
        if not isinstance(self.days, int) or self.days < 1:
            raise ValueError(f"period days must be a positive integer, got {self.days!r}")
        first, last = self.start_days()
        if last + self.days > DAYS_PER_YEAR:
            raise ValueError(
                f"period {self} runs past December 31; episodes must lie within one year"
            )
        if first > last:
            raise ValueError(
                f"period of {self.days} days does not fit between {self.earliest} and {self.latest}"
            )

    @property
    def minutes(self) -> int:
        """Episode length in simulated minutes."""
        return self.days * MINUTES_PER_DAY

    def start_days(self) -> tuple[int, int]:
        """The range ``(first, last)`` of possible 0-based start days, both included."""
        if self.start is not None:
            day = day_of_year(self.start)
            return day, day
        return day_of_year(self.earliest), day_of_year(self.latest) - self.days + 1

    @classmethod
    def parse(cls, period: str | Period) -> Period:
        """``"train"``, ``"august"`` or a :class:`Period`.

        ``"train"`` is one day starting at a random day of June-September; ``"august"`` is
        August 1-31, the evaluation month.
        """
        if isinstance(period, Period):
            return period
        named = {"train": cls(), "august": cls(start="08-01", days=31)}
        if period not in named:
            raise ValueError(
                f"unknown period {period!r}: expected one of {sorted(named)} or a Period"
            )
        return named[period]

    def calendar(self) -> tuple[np.ndarray, np.ndarray]:
        """Hour of day (fractional) and day of week (0 = Monday) for every minute of the year."""
        minutes = np.arange(DAYS_PER_YEAR * MINUTES_PER_DAY)
        hour_of_day = (minutes % MINUTES_PER_DAY) / 60.0
        first_weekday = datetime.date(self.year, 1, 1).weekday()
        day_of_week = (first_weekday + minutes // MINUTES_PER_DAY) % 7
        return hour_of_day, day_of_week
