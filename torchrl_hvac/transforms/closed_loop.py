"""Closed-loop history: the predictor and the selector read the *estimates*, not the raw readings.

The paper's stack (:class:`~torchrl_hvac.transforms.SensorHistory` →
:class:`~torchrl_hvac.transforms.TemperaturePredictor` →
:class:`~torchrl_hvac.transforms.ProposalSelector`) feeds the predictor the raw sensor window,
so once most of the window is faulty the prediction follows the faults (docs/predictor.md:
half the violations left at IID p₁ = 0.8). Here every simulated minute is cleaned as it
arrives: the predictor reads the last k *cleaned* minutes, the selector chooses between the
minute's raw reading and that prediction, and the chosen value — not the raw reading — is what
enters the window for the next minute. A rejected fault never reaches the history, so the
window stays on the true temperature however many readings are faulty, as long as the selector
keeps rejecting them; and because the window is clean, the predictor can lean on the last
minute and beat persistence on clean data.

:func:`clean_minutes` is the loop (offline and online share it); :class:`ClosedLoopEstimate`
is the transform that runs it over each step's minutes and writes the same keys as the
three-transform stack, so everything downstream (observation, DQN) is unchanged:
``make_env(..., predictor=..., selector=..., closed_loop=True)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import torch
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Binary, Composite, Unbounded
from torchrl.envs import Transform
from torchrl.envs.transforms.utils import _get_reset

from torchrl_hvac import keys
from torchrl_hvac.transforms.history import (
    DEFAULT_WINDOW_MINUTES,
    FALLBACK_TEMPERATURE_C,
    _ScalesAirflow,
    backfill,
    history_row,
    history_rows,
)
from torchrl_hvac.transforms.selector import select

#: The zone temperatures the closed loop believes (°C), a wider band than any zone is held in
#: and narrower than the paper's fault values (uniform in 10–40 °C): a reading outside it is
#: rejected (a range check, the first test of building sensor validation), the estimate is
#: held inside it, and the window at reset is started from readings inside it only.
PLAUSIBLE_C = (15.0, 30.0)


@dataclass(frozen=True)
class Reanchor:
    """When the closed loop trusts the readings again after rejecting them.

    A closed loop that has drifted more than the selector's tolerance away from the truth
    would reject every healthy reading from then on (it judges them by its own estimate).
    The readings themselves say when that happened: healthy readings agree with one another
    (relative to the estimate, whose shape follows the building's dynamics), faults drawn
    at random do not. When a rejected reading has at least ``agree`` earlier readings of the
    last ``minutes`` within ``tolerance_k`` of it (each measured from the estimate of its own
    minute), the zone's window is shifted onto it and the reading is taken.

    Readings that agree with one another are not always right: an attacker who holds a
    plausible value (:mod:`torchrl_hvac.transforms.attacks`) writes readings that agree
    perfectly. By default the readings must have moved by at least ``flat_k`` across the
    agreeing minutes, and a reading that has not moved for ``flat_minutes`` is rejected
    whatever the selector says: a sensor that stays put while a zone's temperature moves is
    stuck or held (the flat-line rule of building fault detection). Two stricter conditions
    are there to be measured, off by default because they keep healthy readings out too long
    and the predictor, run on its own outputs, drifts meanwhile (docs/predictor.md): the
    agreeing readings must include one at least ``span_minutes`` old, and, with
    ``drift_k_per_minute``, a reading is taken only within ``tolerance_k +
    drift_k_per_minute × m`` of the estimate, m the minutes since the zone last took one.
    One looser condition is there to be measured too, off by default: with ``raw_k``, the
    readings may also agree as read, within ``raw_k`` of one another, for when the estimate
    drifts fast on its own (then offsets from it never agree, while a steady zone's readings
    still do; seen on EnergyPlus at night, docs/predictor.md).

    Keyword Args:
        minutes: how far back the readings are compared. Defaults to ``30``.
        agree: earlier readings that must agree. Defaults to ``5``.
        tolerance_k: how closely they must agree, K. Defaults to ``0.4``.
        span_minutes: the oldest agreeing reading must be at least this old, minutes; ``1``
            for any. Defaults to ``1``.
        flat_k: the least the readings must move across the agreeing minutes, K; ``0`` for no
            flat-line rule. Defaults to ``0.001``: a simulated zone's temperature moves more
            than that in 10 minutes 99 % of the time, a held value not at all. For a sensor
            that quantizes (0.1 K steps), set it to ``0``, or its readings of a steady zone are
            flat lines.
        flat_minutes: with ``flat_k``, a reading is also rejected, whatever the selector
            says, when it and the zone's readings of the ``flat_minutes − 1`` minutes before
            it lie within ``flat_k`` of one another (a flat line); ``0`` never. Defaults to
            ``10``.
        drift_k_per_minute: how fast the estimate may drift on its own, K per minute, or
            ``None`` for no limit (any offset the readings agree on is taken). Defaults to
            ``None``.
        raw_k: readings within this many K of one another as read (not measured from the
            estimate) agree too, ``None`` for offsets only. Defaults to ``None``.
        cusum_k: the drift alarm's allowance, K per minute, or ``None`` for no alarm (see
            below). Defaults to ``None``.
        cusum_h: the drift alarm's threshold, K. Defaults to ``0.3``.
        cusum_clip_k: each minute's residual is clipped to ``±cusum_clip_k`` before it is
            summed, so a single jump (a control step's first minute) counts for little and a
            steady drift for all of it. Defaults to ``0.03``.
        cusum_tau_minutes: the residuals are taken from their own running mean over about
            this many minutes (the predictor's bias on this building), ``0`` for none.
            Defaults to ``240``.
        rejoin_slope_k: after an alarm, the zone takes readings again (re-anchored onto them)
            once at least ``agree`` of the last ``rejoin_minutes`` readings agree with the
            newest (offsets from the estimate within ``tolerance_k`` of its offset, as
            re-anchoring asks), their offsets are steady (least-squares slope within
            ``rejoin_slope_k`` K per minute, where a drifting reading's lean) and the offset is
            within ``rejoin_jump_k``. Defaults to ``0.005``.
        rejoin_minutes: see ``rejoin_slope_k``; in ``[2, minutes]``. Defaults to ``30``.
        rejoin_jump_k: see ``rejoin_slope_k``. Defaults to ``1.0``.
        suspect_minutes: an alarm lasts at most this long; then the zone re-anchors as
            usual. Defaults to ``240``.
        hold_after_minutes: a zone that has taken no reading for this many minutes holds
            its estimate instead of running the predictor on its own outputs any longer,
            ``None`` for no limit. Defaults to ``None``.
        margin_k: while a zone takes no reading, the estimate the controller is shown is
            moved this far toward the nearer edge of ``margin_band_c``, K, plus
            ``margin_k_per_hour`` for each hour the zone has gone without one, at most
            ``margin_max_k``; ``None`` for no margin (see below). Defaults to ``None``.
        margin_k_per_hour: see ``margin_k``. Defaults to ``0.0``.
        margin_max_k: see ``margin_k``. Defaults to ``1.0``.
        margin_band_c: the comfort band the margin pushes toward the edges of, ``(low,
            high)`` °C. Defaults to ``(19.0, 24.0)``, the buildings' band.
        check_minutes: the model check's segment, minutes, or ``None`` for no check (see
            below). Defaults to ``None``.
        check_k: a zone whose taken reading lies more than this many K from the
            predictor's free run over the segment is distrusted. Defaults to ``0.4``.
        check_rejoin_k: a distrusted zone is trusted again once its readings stand steadily
            off its estimate (as ``rejoin_slope_k`` asks, with ``check_rejoin_slope_k``) by
            at most this many K plus ``check_rejoin_k_per_hour`` for each hour distrusted.
            Defaults to ``1.0``.
        check_rejoin_k_per_hour: see ``check_rejoin_k``. Defaults to ``1.0``.
        check_rejoin_slope_k: see ``check_rejoin_k``, K per minute. Defaults to ``0.005``.
        check_max_minutes: the longest a zone stays distrusted by the check; then it
            re-anchors as usual. Defaults to ``240``.
        replay_minutes: the replay check's longest lag, minutes (``1440``: a day), or
            ``None`` for no check (see below). Defaults to ``None``.
        replay_from_minutes: its shortest lag, minutes; in ``[2, replay_minutes]``.
            Defaults to ``60``.
        replay_k: readings within this many K of the readings one lag earlier repeat them.
            Defaults to ``1e-4``.
        replay_run: a reading is rejected once it and the ``replay_run − 1`` before it
            repeat the readings of one lag earlier, and the newest ``replay_run − 1`` of
            them span ``flat_k`` at least (a flat line is the flat-line rule's); in
            ``[3, minutes + 2]``. Defaults to ``5``.
        replay_hold_minutes: with the replay check, a zone caught replaying stays caught
            until this many minutes have passed since its readings last repeated the tape,
            or until its reading jumps by more than ``replay_jump_k`` in a minute (the
            attacker's tape ends); ``None`` for only the minutes that repeat (see below).
            Defaults to ``None``.
        replay_jump_k: see ``replay_hold_minutes``, K. Defaults to ``0.2``.
        meter_k: with it, :func:`~torchrl_hvac.transforms.make_env` appends a
            :class:`~torchrl_hvac.transforms.MeterCheck` after the loop, which corrects the
            estimate the controller is shown by the HVAC meter's heat balance and counts a
            minute corrected by more than ``meter_k`` K as a rejected reading; ``None`` for
            no meter check. Defaults to ``None``.
        meter_noise_kw: the meter check's ``noise_kw``, how far the meter's model may be
            off, kW. Defaults to ``0.01``.

    The drift alarm (``cusum_k``) is for readings that move smoothly away from the truth
    (a slow ramp, an attacker walking the reading): each minute's readings agree with the
    last ones, so neither the selector nor re-anchoring sees anything, but the one-step
    residuals (reading minus the prediction) lean the same way minute after minute. A
    two-sided CUSUM (Page 1954) sums them over the readings the zone takes, each taken from
    their running mean (``cusum_tau_minutes``), clipped to ``±cusum_clip_k`` and less the
    allowance ``cusum_k``; when either sum passes ``cusum_h`` the zone's readings are
    rejected until they stand steadily off the estimate again (``rejoin_slope_k``) or
    ``suspect_minutes`` have passed. When it goes off, the estimate and the window are moved
    back by the clipped residuals summed since the CUSUM last stood at zero (the drift's
    likely start), so the drift the zone took is undone, as far as the clip lets it.
    It is off by default: measured, it catches most ramps on one zone but fires on clean data
    wherever the predictor's own residuals lean over an hour as much as a ramp does (on four
    zones, 11 times a zone-day), and each false alarm hands the zone to the predictor's free
    run (docs/predictor.md, "Plausible attacks and the re-anchoring rule").

    The margin (``margin_k``) is for the controller, not the loop: a zone whose readings are
    rejected runs on the predictor's free run, whose error grows with every minute without a
    reading, and a controller that rides close to a band edge on a free run leaves the band
    whenever the run errs toward the inside. Shown an estimate moved toward the nearer edge
    by about the free run's error, it keeps that much margin while its sensor is distrusted,
    and only then. The window and the memory keep the unmoved estimate, so the predictor
    never reads its own margin.

    The model check (``check_minutes``) is for the same slow lies as the drift alarm, judged
    against a free run instead of summed minute by minute: a one-step residual leans with
    the predictor's own error, which adds up over an hour as much as a 1 K-per-hour ramp
    does, while a free run of the predictor, which feeds its outputs back through the
    building's learned dynamics, drifts less than that. Every ``check_minutes`` a shadow
    free run of every zone starts from the loop's window; a zone whose taken reading lies
    more than ``check_k`` from the shadow, at any minute of the segment, is distrusted, its
    window is replaced by the shadow's (the segment's drift undone) and it runs free. A
    distrusted zone is re-anchored onto its reading once its readings stand steadily off its
    estimate and not far from it (the lie is over, or the alarm was false; an adversary at
    the mirrored value is steady but kelvins off), or after ``check_max_minutes`` in any
    case. A zone that re-anchors takes the shadow with it, so the check never undoes a
    re-anchoring. Off by default (docs/predictor.md, "A model check over a segment").

    The replay check (``replay_minutes``) is the flat-line rule at longer lags: a sensor
    whose last ``replay_run`` readings repeat, within ``replay_k``, the readings of one lag
    between ``replay_from_minutes`` and ``replay_minutes`` earlier is replaying a recording
    (an attacker's tape of yesterday, :class:`~torchrl_hvac.transforms.ReplayAttack`), and
    the reading is rejected and never re-anchored onto, as a flat line is. Readings that do
    not move are left to the flat-line rule: a value held or clamped at the band's edge
    repeats itself at every lag. A zone's
    temperature hardly ever retraces a stretch of itself to a ten-thousandth of a kelvin: on
    the simulated buildings 0.000–0.040 % of healthy minutes do (docs/predictor.md, "A replay
    check").
    It catches a verbatim replay only: a tape with noise added, or a quantizing sensor
    (whose readings repeat by themselves), needs ``replay_k`` rethought or the check off.
    The attacker's tape holds the zone's true readings, also of minutes the loop saw only as
    a lie (yesterday's attacks), and those stretches of it match nothing on the loop's tape.
    With ``replay_hold_minutes`` a zone once caught stays caught through them: a tape plays
    on continuously, and what ends it is the jump back to today's reading.
    """

    minutes: int = 30
    agree: int = 5
    tolerance_k: float = 0.4
    span_minutes: int = 1
    flat_k: float = 0.001
    flat_minutes: int = 10
    drift_k_per_minute: float | None = None
    raw_k: float | None = None
    cusum_k: float | None = None
    cusum_h: float = 0.3
    cusum_clip_k: float = 0.03
    cusum_tau_minutes: float = 240.0
    rejoin_slope_k: float = 0.005
    rejoin_minutes: int = 30
    rejoin_jump_k: float = 1.0
    suspect_minutes: int = 240
    hold_after_minutes: int | None = None
    margin_k: float | None = None
    margin_k_per_hour: float = 0.0
    margin_max_k: float = 1.0
    margin_band_c: tuple[float, float] = (19.0, 24.0)
    check_minutes: int | None = None
    check_k: float = 0.4
    check_rejoin_k: float = 1.0
    check_rejoin_k_per_hour: float = 1.0
    check_rejoin_slope_k: float = 0.005
    check_max_minutes: int = 240
    replay_minutes: int | None = None
    replay_from_minutes: int = 60
    replay_k: float = 1e-4
    replay_run: int = 5
    replay_hold_minutes: int | None = None
    replay_jump_k: float = 0.2
    meter_k: float | None = None
    meter_noise_kw: float = 0.01

    def __post_init__(self):
        if self.minutes < 1 or not 1 <= self.agree <= self.minutes or not self.tolerance_k > 0:
            raise ValueError(
                f"Reanchor needs minutes >= 1, 1 <= agree <= minutes and tolerance_k > 0, got "
                f"{self.minutes}, {self.agree}, {self.tolerance_k}"
            )
        if not 1 <= self.span_minutes <= self.minutes or self.flat_k < 0:
            raise ValueError(
                f"Reanchor needs 1 <= span_minutes <= minutes and flat_k >= 0, got "
                f"{self.span_minutes}, {self.flat_k}"
            )
        if self.flat_minutes and not 2 <= self.flat_minutes <= self.minutes + 1:
            raise ValueError(
                f"Reanchor's flat_minutes must be 0 or in [2, minutes + 1], got {self.flat_minutes}"
            )
        if self.drift_k_per_minute is not None and not self.drift_k_per_minute > 0:
            raise ValueError(
                f"Reanchor's drift_k_per_minute must be > 0 or None, got {self.drift_k_per_minute}"
            )
        if self.raw_k is not None and not self.raw_k > 0:
            raise ValueError(f"Reanchor's raw_k must be > 0 K or None, got {self.raw_k}")
        if self.hold_after_minutes is not None and self.hold_after_minutes < 1:
            raise ValueError(
                f"Reanchor's hold_after_minutes must be >= 1 or None, got {self.hold_after_minutes}"
            )
        if self.margin_k is not None and not (
            0 <= self.margin_k <= self.margin_max_k
            and self.margin_k_per_hour >= 0
            and self.margin_band_c[0] < self.margin_band_c[1]
        ):
            raise ValueError(
                f"Reanchor's margin needs 0 <= margin_k <= margin_max_k, margin_k_per_hour >= 0 "
                f"and margin_band_c (low, high) with low < high, got {self.margin_k}, "
                f"{self.margin_max_k}, {self.margin_k_per_hour}, {self.margin_band_c}"
            )
        if self.cusum_k is not None and not (
            self.cusum_k >= 0
            and self.cusum_h > 0
            and self.cusum_clip_k > 0
            and (self.cusum_tau_minutes == 0 or self.cusum_tau_minutes >= 1)
        ):
            raise ValueError(
                f"Reanchor's drift alarm needs cusum_k >= 0, cusum_h > 0, cusum_clip_k > 0 and "
                f"cusum_tau_minutes 0 or >= 1, got {self.cusum_k}, {self.cusum_h}, "
                f"{self.cusum_clip_k}, {self.cusum_tau_minutes}"
            )
        if self.cusum_k is not None and not (
            self.rejoin_slope_k > 0
            and self.rejoin_jump_k > 0
            and 2 <= self.rejoin_minutes <= self.minutes
            and self.suspect_minutes >= 1
        ):
            raise ValueError(
                f"Reanchor's drift alarm needs rejoin_slope_k > 0, rejoin_jump_k > 0, 2 <= "
                f"rejoin_minutes <= minutes and suspect_minutes >= 1, got {self.rejoin_slope_k}, "
                f"{self.rejoin_jump_k}, {self.rejoin_minutes}, {self.suspect_minutes}"
            )

        if self.check_minutes is not None and not (
            self.check_minutes >= 2
            and 0 < self.check_k <= self.check_rejoin_k
            and self.check_rejoin_k_per_hour >= 0
            and self.check_rejoin_slope_k > 0
            and self.check_max_minutes >= 1
        ):
            raise ValueError(
                f"Reanchor's model check needs check_minutes >= 2 (or None), 0 < check_k <= "
                f"check_rejoin_k and check_max_minutes >= 1, got {self.check_minutes}, "
                f"{self.check_k}, {self.check_rejoin_k}, {self.check_max_minutes}"
            )

        if self.replay_minutes is not None and not (
            2 <= self.replay_from_minutes <= self.replay_minutes
            and self.replay_k >= 0
            and 3 <= self.replay_run <= self.minutes + 2
            and (self.replay_hold_minutes is None or self.replay_hold_minutes >= 1)
            and self.replay_jump_k > 0
        ):
            raise ValueError(
                f"Reanchor's replay check needs 2 <= replay_from_minutes <= replay_minutes, "
                f"replay_k >= 0, 3 <= replay_run <= minutes + 2, replay_hold_minutes >= 1 "
                f"(or None) and replay_jump_k > 0, got {self.replay_from_minutes}, "
                f"{self.replay_minutes}, {self.replay_k}, {self.replay_run}, "
                f"{self.replay_hold_minutes}, {self.replay_jump_k}"
            )

        if self.meter_k is not None and not (self.meter_k > 0 and self.meter_noise_kw > 0):
            raise ValueError(
                f"Reanchor's meter check needs meter_k > 0 and meter_noise_kw > 0, got "
                f"{self.meter_k}, {self.meter_noise_kw}"
            )

    @classmethod
    def parse(cls, text: str) -> Reanchor:
        """The rule of ``"field=value,..."`` on top of the defaults (``""``: the defaults;
        ``None`` turns an option off; a ``(low, high)`` field is not settable this way).

        >>> from torchrl_hvac.transforms.closed_loop import Reanchor
        >>> Reanchor.parse("margin_k=0.1,margin_k_per_hour=0.4").margin_k_per_hour
        0.4
        """
        names = {f.name: f.type for f in fields(cls) if f.name != "margin_band_c"}
        settings = {}
        for pair in filter(None, (p.strip() for p in text.split(","))):
            name, _, value = pair.partition("=")
            name, value = name.strip(), value.strip()
            if name not in names or not value:
                raise ValueError(
                    f"a re-anchoring rule is 'field=value,...' with fields of {sorted(names)}; "
                    f"got {pair!r}"
                )
            if value == "None":
                settings[name] = None
                continue
            try:
                settings[name] = int(value) if names[name].startswith("int") else float(value)
            except ValueError:
                raise ValueError(
                    f"{name} of a re-anchoring rule is a number, got {value!r}"
                ) from None
        return cls(**settings)

    def key(self) -> dict:
        """The rule as results made under it are keyed (the sweep's cells): its fields, with
        those added later (``raw_k``) only where set, so that cells made before they existed
        stay current while the rule is the same."""
        fields = asdict(self)
        if self.cusum_k is None:  # the alarm's settings mean nothing without it
            fields = {k: v for k, v in fields.items() if k not in _ALARM_FIELDS}
        if self.margin_k is None:  # nor the margin's
            fields = {k: v for k, v in fields.items() if k not in _MARGIN_FIELDS}
        if self.check_minutes is None:  # nor the model check's
            fields = {k: v for k, v in fields.items() if k not in _CHECK_FIELDS}
        if self.replay_minutes is None:  # nor the replay check's
            fields = {k: v for k, v in fields.items() if k not in _REPLAY_FIELDS}
        if self.replay_minutes is None or self.replay_hold_minutes is None:  # nor its hold's
            fields = {k: v for k, v in fields.items() if k not in _REPLAY_HOLD_FIELDS}
        if self.meter_k is None:  # nor the meter check's
            fields = {k: v for k, v in fields.items() if k not in _METER_FIELDS}
        return {k: v for k, v in fields.items() if k not in _LATER_FIELDS or v is not None}


#: Reanchor fields added after results were keyed on the rule (left out of the key when off).
_LATER_FIELDS = (
    "raw_k",
    "cusum_k",
    "hold_after_minutes",
    "margin_k",
    "check_minutes",
    "replay_minutes",
    "meter_k",
)
#: The meter check's settings besides ``meter_k``.
_METER_FIELDS = ("meter_noise_kw",)
#: The replay check's settings besides ``replay_minutes``.
_REPLAY_FIELDS = ("replay_from_minutes", "replay_k", "replay_run")
#: Its hold's settings (added after results were keyed on the check; left out when off).
_REPLAY_HOLD_FIELDS = ("replay_hold_minutes", "replay_jump_k")
#: The margin's settings besides ``margin_k``.
_MARGIN_FIELDS = ("margin_k_per_hour", "margin_max_k", "margin_band_c")
#: The model check's settings besides ``check_minutes``.
_CHECK_FIELDS = (
    "check_k",
    "check_rejoin_k",
    "check_rejoin_k_per_hour",
    "check_rejoin_slope_k",
    "check_max_minutes",
)
#: The drift alarm's settings besides ``cusum_k``.
_ALARM_FIELDS = (
    "cusum_h",
    "cusum_clip_k",
    "cusum_tau_minutes",
    "rejoin_slope_k",
    "rejoin_jump_k",
    "rejoin_minutes",
    "suspect_minutes",
)


#: The re-anchoring rule the closed loop runs by default.
DEFAULT_REANCHOR = Reanchor()


@dataclass
class LoopMemory:
    """What the closed loop remembers of each zone beyond its window, for re-anchoring.

    Args:
        residuals: ``[N, M, n]``, each of the last M readings minus its minute's estimate
            (NaN: no reading), oldest first.
        readings: ``[N, M, n]``, those readings.
        rejected: ``[N, n]``, minutes since the zone last took a reading.
        alarm: ``[N, 6, n]``, the drift alarm's state: the CUSUM's upper and lower sums (K),
            the minutes since the alarm went off (0: none), the residuals' running mean and
            the minutes each sum has stood above zero.
        innovations: ``[N, M, n]``, the residuals the alarm summed (centred and clipped, 0
            where none), oldest first.
        check: the model check's state (:class:`Reanchor` ``check_minutes``), ``None`` until
            the check first runs (:class:`ModelCheck`).
        tape: the replay check's state (:class:`Reanchor` ``replay_minutes``), ``None``
            until the check first runs (:class:`ReplayTape`).
    """

    residuals: torch.Tensor
    readings: torch.Tensor
    rejected: torch.Tensor
    alarm: torch.Tensor
    innovations: torch.Tensor
    check: ModelCheck | None = None
    tape: ReplayTape | None = None

    @classmethod
    def empty(cls, count: int, minutes: int, n: int, like: torch.Tensor) -> LoopMemory:
        """A memory of ``count`` buildings with nothing in it."""
        blank = like.new_full((count, minutes, n), float("nan"))
        zeros = like.new_zeros
        return cls(blank, blank.clone(), zeros(count, n), zeros(count, 6, n), zeros(blank.shape))

    def forget(self, mask: torch.Tensor) -> LoopMemory:
        """This memory with the buildings where ``mask`` ``[N]`` is True emptied."""
        mask = mask.reshape(-1, 1, 1)
        return LoopMemory(
            self.residuals.masked_fill(mask, float("nan")),
            self.readings.masked_fill(mask, float("nan")),
            self.rejected.masked_fill(mask[..., 0], 0.0),
            self.alarm.masked_fill(mask, 0.0),
            self.innovations.masked_fill(mask, 0.0),
            None if self.check is None else self.check.forget(mask[:, 0, 0]),
            None if self.tape is None else self.tape.forget(mask[:, 0, 0]),
        )

    def remember(self, residual: torch.Tensor, reading: torch.Tensor, used: torch.Tensor):
        """Appends one minute (its residual and reading ``[N, n]``, whether the prediction was
        used) and drops the oldest."""
        self.residuals = torch.cat([self.residuals[:, 1:], residual.unsqueeze(1)], 1)
        self.readings = torch.cat([self.readings[:, 1:], reading.unsqueeze(1)], 1)
        self.rejected = torch.where(used, self.rejected + 1, 0.0)


@dataclass
class ModelCheck:
    """The model check's state (:class:`Reanchor` ``check_minutes``).

    Args:
        shadow: ``[N, k, 2+2n]``, the shadow free run's window, the newest minute last.
        age: ``[N]``, minutes since the shadow started (0: it starts at the next minute).
        suspect: ``[N, n]``, minutes since the check distrusted the zone (0: it does not).
    """

    shadow: torch.Tensor
    age: torch.Tensor
    suspect: torch.Tensor

    @classmethod
    def empty(cls, window: torch.Tensor) -> ModelCheck:
        """A check that starts its first shadow from ``window`` ``[N, k, 2+2n]``."""
        n = (window.shape[-1] - 2) // 2
        count = window.shape[0]
        return cls(window.clone(), window.new_zeros(count), window.new_zeros(count, n))

    def forget(self, mask: torch.Tensor) -> ModelCheck:
        """This state with the buildings where ``mask`` ``[N]`` is True started afresh."""
        return ModelCheck(
            self.shadow,
            self.age.masked_fill(mask, 0.0),
            self.suspect.masked_fill(mask.unsqueeze(-1), 0.0),
        )


@dataclass
class ReplayTape:
    """The replay check's state (:class:`Reanchor` ``replay_minutes``).

    Args:
        readings: ``[N, L, n]``, each zone's last L readings (L the longest lag), oldest
            first (NaN: none).
        runs: ``[N, L − L₀ + 1, n]``, for each lag from L (first) down to the shortest L₀,
            how many minutes in a row the reading has repeated the one that lag earlier.
        held: ``[N, n]``, minutes since the zone was last caught replaying, counting from 1
            while :class:`Reanchor` ``replay_hold_minutes`` holds it caught (0: it does not).
    """

    readings: torch.Tensor
    runs: torch.Tensor
    held: torch.Tensor

    @classmethod
    def empty(cls, rule: Reanchor, like: torch.Tensor) -> ReplayTape:
        """An empty tape for the readings ``like`` ``[N, n]``."""
        count, n = like.shape
        longest, lags = rule.replay_minutes, rule.replay_minutes - rule.replay_from_minutes + 1
        blank = like.new_full((count, longest, n), float("nan"))
        return cls(blank, like.new_zeros(count, lags, n), like.new_zeros(count, n))

    def forget(self, mask: torch.Tensor) -> ReplayTape:
        """This tape with the buildings where ``mask`` ``[N]`` is True emptied."""
        mask = mask.reshape(-1, 1, 1)
        return ReplayTape(
            self.readings.masked_fill(mask, float("nan")),
            self.runs.masked_fill(mask, 0.0),
            self.held.masked_fill(mask[:, 0], 0.0),
        )


def _replayed(rule: Reanchor, memory: LoopMemory, reading: torch.Tensor) -> torch.Tensor:
    """``[N, n]``: where ``reading`` and the ``replay_run − 1`` readings before it repeat
    the readings of one lag earlier and the newest ``replay_run − 1`` of them move (by
    ``flat_k`` at least, so a flat line is left to the flat-line rule), :class:`Reanchor`
    ``replay_minutes``, or where ``replay_hold_minutes`` still holds the zone caught;
    records it."""
    if memory.tape is None:
        memory.tape = ReplayTape.empty(rule, reading)
    tape = memory.tape
    lags = tape.runs.shape[1]  # tape position j holds the reading L − j minutes back
    same = (tape.readings[:, :lags] - reading.unsqueeze(1)).abs() <= rule.replay_k  # NaN: no
    tape.runs = torch.where(same, tape.runs + 1, 0.0)
    tape.readings = torch.cat([tape.readings[:, 1:], reading.unsqueeze(1)], 1)
    # A flat line is the flat-line rule's: this check is for a recording of a zone that moves
    # (the newest replay_run − 1 readings: this one and the replay_run − 2 before it).
    recent = torch.cat([memory.readings[:, 2 - rule.replay_run :], reading.unsqueeze(1)], 1)
    moving = recent.amax(1) - recent.amin(1) >= rule.flat_k
    caught = (tape.runs >= rule.replay_run).any(1) & moving
    if rule.replay_hold_minutes is None:
        return caught
    jump = (reading - memory.readings[:, -1]).abs() > rule.replay_jump_k  # NaN: no jump
    held = (tape.held > 0) & (tape.held < rule.replay_hold_minutes) & ~jump
    tape.held = torch.where(caught, 1.0, torch.where(held, tape.held + 1, 0.0))
    return caught | held


def _shadow_step(check: ModelCheck, predictor, window, row, plausible_c) -> torch.Tensor:
    """Moves the model check's shadow on by one minute (``row`` ``[N, 2+2n]``, restarted from
    the loop's ``window`` where a segment starts) and returns its temperatures ``[N, n]``."""
    n = (row.shape[-1] - 2) // 2
    start = (check.age == 0).reshape(-1, 1, 1)
    check.shadow = torch.where(start, window, check.shadow)
    guess = predictor(check.shadow).clone()
    if plausible_c is not None:
        guess = guess.clamp(*plausible_c)
    row = row.clone()
    row[:, 1 : 1 + n] = guess
    check.shadow = torch.cat([check.shadow[:, 1:], row.unsqueeze(1)], 1)
    check.age = check.age + 1
    return guess


def _trusted_again(rule: Reanchor, memory: LoopMemory, offset) -> torch.Tensor:
    """``[N, n]``: the zones the model check distrusts whose readings (the newest ``offset``
    from the estimate) now stand steadily off the estimate, and not far from it."""
    suspect = memory.check.suspect
    near = rule.check_rejoin_k + rule.check_rejoin_k_per_hour * suspect / 60.0
    steady = _steady(memory, offset, rule.minutes, rule, near, rule.check_rejoin_slope_k)
    return (suspect > 0) & steady


def _model_check(rule: Reanchor, check: ModelCheck, reading, shadow, taken, back) -> torch.Tensor:
    """``[N, n]``: the zones the check starts to distrust at the end of this minute (their
    ``taken`` reading lies more than ``check_k`` from the ``shadow``); updates ``check``,
    where the zones ``back`` were trusted again."""
    suspect = check.suspect > 0
    alarm = ~suspect & taken & ((reading - shadow).abs() > rule.check_k)  # NaN: never
    kept = suspect & ~back & (check.suspect < rule.check_max_minutes)
    check.suspect = torch.where(alarm, 1.0, torch.where(kept, check.suspect + 1, 0.0))
    restart = (check.age >= rule.check_minutes) | alarm.any(-1)
    check.age = torch.where(restart, 0.0, check.age)
    return alarm


def _steady(memory: LoopMemory, offset, minutes: int, rule: Reanchor, jump_k, slope_k):
    """``[N, n]``: where the reading (``offset`` from the estimate) and the zone's readings of
    the last ``minutes − 1`` minutes stand steadily off the estimate: more than ``agree`` of
    them within ``tolerance_k`` of its offset, their offsets' least-squares slope within
    ``slope_k`` K per minute, and the offset within ``jump_k``."""
    recent = torch.cat([memory.residuals[:, 1 - minutes :], offset.unsqueeze(1)], 1)
    agreeing = (recent - offset.unsqueeze(1)).abs() <= rule.tolerance_k  # NaN: never
    steady = (agreeing.sum(1) > rule.agree) & (offset.abs() <= jump_k)
    return steady & (_slope(recent, agreeing).abs() <= slope_k)


def _flat(rule: Reanchor, memory: LoopMemory, reading) -> torch.Tensor:
    """``[N, n]``: where ``reading`` and the ``flat_minutes − 1`` before it form a flat line."""
    if not rule.flat_minutes or rule.flat_k <= 0:
        return torch.zeros_like(reading, dtype=torch.bool)
    recent = torch.cat([memory.readings[:, 1 - rule.flat_minutes :], reading.unsqueeze(1)], 1)
    spread = recent.amax(1) - recent.amin(1)  # NaN (a missing reading) is never flat
    return spread < rule.flat_k


def _slope(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``[N, n]``: the least-squares slope per minute of ``values`` ``[N, M, n]`` (one a
    minute, oldest first) over the minutes where ``mask`` holds (0 where fewer than two)."""
    time = torch.arange(values.shape[1], dtype=values.dtype, device=values.device)
    time = time.reshape(1, -1, 1).expand_as(values)
    weight = mask.to(values.dtype)
    count = weight.sum(1).clamp(min=1.0)
    t_mean = (weight * time).sum(1) / count
    v = torch.where(mask, values, 0.0)
    v_mean = v.sum(1) / count
    dt = (time - t_mean.unsqueeze(1)) * weight
    spread = (dt * dt).sum(1)
    slope = (dt * (v - v_mean.unsqueeze(1))).sum(1) / spread.clamp(min=1e-9)
    return torch.where(spread > 0, slope, 0.0)


def _drift_alarm(
    rule: Reanchor, memory: LoopMemory, reading, offset, taken
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The drift alarm of :class:`Reanchor` for one minute, given each reading's ``offset``
    from the prediction and whether the closed loop would take it (``taken``); updates the
    alarm's state in ``memory``.

    Returns:
        ``(distrust, rejoin, rollback)``: ``[N, n]`` where the zone rejects its reading this
        minute, ``[N, n]`` where it takes it again after an alarm (its readings have stood
        steadily off the estimate for ``rejoin_minutes``: the window is shifted onto them),
        and ``[N, M, n]``, for each of the last M minutes (the newest last), how far the
        minute's estimate is moved where an alarm went off (back by the clipped residuals
        summed since the CUSUM last stood at zero; zero elsewhere).
    """
    high, low, since, mean, high_run, low_run = memory.alarm.unbind(1)
    suspect = since > 0
    # Rejoin: the readings stand steadily off the estimate (a healthy sensor after a false
    # alarm or an attack's end), not drifting from it (a ramp, an attacker's walk).
    steady = _steady(
        memory, offset, rule.rejoin_minutes, rule, rule.rejoin_jump_k, rule.rejoin_slope_k
    )
    rejoin = suspect & steady & ~reading.isnan()
    suspect = suspect & ~rejoin & (since < rule.suspect_minutes)
    counted = taken & ~suspect & ~rejoin
    clip = rule.cusum_clip_k
    step = torch.where(counted, offset - mean, 0.0).nan_to_num(0.0).clamp(-clip, clip)
    if rule.cusum_tau_minutes:
        mean = mean + step / rule.cusum_tau_minutes
    high = torch.where(counted, (high + step - rule.cusum_k).clamp(min=0.0), high)
    low = torch.where(counted, (low - step - rule.cusum_k).clamp(min=0.0), low)
    high_run = torch.where(high > 0, high_run + counted.float(), 0.0)
    low_run = torch.where(low > 0, low_run + counted.float(), 0.0)
    fired_high, fired_low = counted & (high > rule.cusum_h), counted & (low > rule.cusum_h)
    fired = fired_high | fired_low
    innovations = torch.cat([memory.innovations[:, 1:], step.unsqueeze(1)], 1)
    minutes = innovations.shape[1]
    run = torch.where(fired_high, high_run, low_run).clamp(max=minutes)
    position = torch.arange(minutes, device=run.device).reshape(1, -1, 1)
    in_run = fired.unsqueeze(1) & (position >= minutes - run.unsqueeze(1))
    rollback = -(innovations * in_run).cumsum(1)
    memory.innovations = innovations
    high, low = high.masked_fill(fired, 0.0), low.masked_fill(fired, 0.0)
    high_run, low_run = high_run.masked_fill(fired, 0.0), low_run.masked_fill(fired, 0.0)
    distrust = suspect | fired
    since = torch.where(distrust, since + 1, 0.0)
    memory.alarm = torch.stack([high, low, since, mean, high_run, low_run], 1)
    return distrust, rejoin, rollback


def margin_of(rule: Reanchor, estimate: torch.Tensor, free: torch.Tensor) -> torch.Tensor:
    """The rule's margin ``[N, n]`` (:class:`Reanchor`'s ``margin_k``) for a zone that has gone
    ``free`` minutes (``[N, n]``) without a reading, signed toward the edge of the rule's band
    nearer ``estimate``; 0 where ``free`` is 0."""
    low, high = rule.margin_band_c
    margin = (rule.margin_k + rule.margin_k_per_hour * free / 60.0).clamp(max=rule.margin_max_k)
    toward = torch.where(estimate >= (low + high) / 2, 1.0, -1.0)
    return torch.where(free > 0, toward * margin, 0.0)


def _with_margin(rule: Reanchor, estimate: torch.Tensor, free: torch.Tensor) -> torch.Tensor:
    """``estimate`` ``[N, n]`` as the controller is shown it: moved by :func:`margin_of`."""
    return estimate + margin_of(rule, estimate, free)


def _reanchored(rule: Reanchor, memory: LoopMemory, reading, offset) -> torch.Tensor:
    """``[N, n]``: where the rejected ``reading`` (``offset`` from the prediction) is taken."""
    agreeing = (memory.residuals - offset.unsqueeze(1)).abs() <= rule.tolerance_k  # [N, M, n]
    ok = _agree(rule, memory, reading, agreeing)
    if rule.drift_k_per_minute is not None:
        ok &= offset.abs() <= rule.tolerance_k + rule.drift_k_per_minute * memory.rejected
    if rule.raw_k is not None:
        as_read = (memory.readings - reading.unsqueeze(1)).abs() <= rule.raw_k
        ok |= _agree(rule, memory, reading, as_read)
    return ok


def _agree(rule: Reanchor, memory: LoopMemory, reading, agreeing) -> torch.Tensor:
    """``[N, n]``: where enough earlier readings agree (``agreeing`` ``[N, M, n]``) with a
    reading, old enough and not a flat line."""
    ok = ~reading.isnan() & (agreeing.sum(1) >= rule.agree)
    minutes = agreeing.shape[1]
    if rule.span_minutes > 1:  # position j is minutes − j minutes old
        ok &= agreeing[:, : minutes - rule.span_minutes + 1].any(1)
    if rule.flat_k > 0:
        inf = memory.readings.new_tensor(float("inf"))
        high = torch.where(agreeing, memory.readings, -inf).amax(1).maximum(reading)
        low = torch.where(agreeing, memory.readings, inf).amin(1).minimum(reading)
        ok &= high - low >= rule.flat_k
    return ok


@torch.no_grad()
def clean_minutes(
    predictor: nn.Module,
    selector: nn.Module,
    window: torch.Tensor,
    rows: torch.Tensor,
    memory: LoopMemory | None = None,
    reanchor: Reanchor | None = DEFAULT_REANCHOR,
    plausible_c: tuple[float, float] | None = PLAUSIBLE_C,
) -> tuple[torch.Tensor, LoopMemory | None, dict[str, torch.Tensor]]:
    """Cleans minutes ``rows`` ``[N, T, 2+2n]`` one at a time after the cleaned ``window``
    ``[N, k, 2+2n]``.

    For each minute: the predictor reads the window, the selector picks the minute's raw
    reading (NaN: always the prediction) or the prediction, and the row enters the window
    with the chosen temperature in place of the reading. With ``reanchor``, ``memory``
    (:class:`LoopMemory`, ``None``: empty) carries the recent readings and their offsets from
    the estimate, and a rejected reading that enough of them agree with is taken
    (:class:`Reanchor`). With ``plausible_c`` ``(low, high)`` °C, a reading outside the band
    is rejected whatever the selector says and never re-anchors, and the prediction is
    clamped to the band after the selector has judged it: between taken readings the
    predictor runs on its own outputs, and on a plant it has not learned well that free run
    can drift without limit (docs/predictor.md); held in the band, it drifts to the band's
    edge and stays there, where the healthy readings' offsets from it agree and
    re-anchoring can take them again. ``None``: neither.

    Returns:
        ``(history, memory, series)``: the window followed by the cleaned rows,
        ``[N, k + T, 2+2n]``; the memory after the last minute (``None`` without
        ``reanchor``); and ``series`` with ``"predicted"``, ``"use_predicted"``,
        ``"estimate"`` (what enters the window) and ``"shown"`` (the estimate as the
        controller is shown it: with the rule's ``margin_k``, moved by the margin where the
        zone runs free; else the estimate), each ``[N, T, n]``.
    """
    if plausible_c is not None and not plausible_c[0] < plausible_c[1]:
        raise ValueError(f"plausible_c must be (low, high) with low < high, got {plausible_c}")
    n, k = (rows.shape[-1] - 2) // 2, window.shape[1]
    history = torch.cat([window, rows], 1)
    if reanchor is not None and memory is None:
        memory = LoopMemory.empty(rows.shape[0], reanchor.minutes, n, rows)
    predicted, used, estimates, shown = [], [], [], []
    checking = reanchor is not None and reanchor.check_minutes is not None
    if checking and memory.check is None:
        memory.check = ModelCheck.empty(history[:, :k])
    for t in range(rows.shape[1]):
        window = history[:, t : t + k]
        guess = predictor(window).clone()  # its own tensor: the window moves on
        if checking:
            shadow = _shadow_step(memory.check, predictor, window, rows[:, t], plausible_c)
        if reanchor is not None and reanchor.hold_after_minutes is not None:
            held = memory.rejected >= reanchor.hold_after_minutes
            guess = torch.where(held, window[:, -1, 1 : 1 + n], guess)
        reading = rows[:, t, 1 : 1 + n]
        use, estimate = select(selector, window, reading, guess)
        implausible = torch.zeros_like(use)
        if plausible_c is not None:  # judged as made, then held in the band
            implausible = (reading < plausible_c[0]) | (reading > plausible_c[1])
            use = use | implausible
            guess = guess.clamp(*plausible_c)
            estimate = torch.where(use, guess, reading)
        if reanchor is not None:
            flat = _flat(reanchor, memory, reading)
            if reanchor.replay_minutes is not None:  # a replayed tape is refused as a flat line
                flat = flat | _replayed(reanchor, memory, reading)
            use, estimate = use | flat, torch.where(flat, guess, estimate)
            offset = reading - guess
            distrust = rejoin = torch.zeros_like(use)
            if reanchor.cusum_k is not None:
                distrust, rejoin, rollback = _drift_alarm(reanchor, memory, reading, offset, ~use)
                reach = min(k - 1, rollback.shape[1] - 1)  # the window's rows it moves
                if reach:
                    history[:, t + k - reach : t + k, 1 : 1 + n] += rollback[:, -1 - reach : -1]
                memory.residuals[:, 1:] -= rollback[:, :-1]  # one minute older than it
                guess = guess + rollback[:, -1]
                offset = reading - guess
                use, estimate = use | distrust, torch.where(distrust, guess, estimate)
            if checking:  # a zone the model check distrusts takes no reading until it is back
                suspect = memory.check.suspect > 0
                distrust = distrust | suspect
                use, estimate = use | suspect, torch.where(suspect, guess, estimate)
                back = _trusted_again(reanchor, memory, offset) & ~reading.isnan()
                rejoin = rejoin | back
            shift = use & ~flat & ~implausible & ~distrust
            shift = (shift & _reanchored(reanchor, memory, reading, offset)) | (
                rejoin & ~flat & ~implausible
            )
            if shift.any():
                delta = torch.where(shift, offset, 0.0)
                history[:, t + 1 : t + k, 1 : 1 + n] += delta.unsqueeze(1)
                memory.residuals = memory.residuals - delta.unsqueeze(1)
                use, estimate = use & ~shift, torch.where(shift, reading, estimate)
            if checking:
                taken = ~use & ~shift  # a reading re-anchored onto starts the shadow afresh
                back = back & shift
                alarm = _model_check(reanchor, memory.check, reading, shadow, taken, back)
                # Distrusted: the segment's drift undone, the zone on the shadow's window.
                mask = alarm.unsqueeze(1)
                rolled = memory.check.shadow[:, :-1, 1 : 1 + n]
                current = history[:, t + 1 : t + k, 1 : 1 + n]
                history[:, t + 1 : t + k, 1 : 1 + n] = torch.where(mask, rolled, current)
                memory.residuals = memory.residuals.masked_fill(mask, float("nan"))
                use, estimate = use | alarm, torch.where(alarm, shadow, estimate)
            memory.remember(reading - estimate, reading, use)
        history[:, t + k, 1 : 1 + n] = estimate
        if checking and shift.any():  # the shadow follows the loop where it re-anchored
            shadow = memory.check.shadow[..., 1 : 1 + n]
            now = history[:, t + 1 : t + k + 1, 1 : 1 + n]
            memory.check.shadow[..., 1 : 1 + n] = torch.where(shift.unsqueeze(1), now, shadow)
        if reanchor is not None and reanchor.margin_k is not None:
            shown.append(_with_margin(reanchor, estimate, memory.rejected))
        predicted.append(guess)
        used.append(use)
        estimates.append(estimate)
    # What each minute output (re-anchoring later moves the window, not what was said).
    series = {
        "predicted": torch.stack(predicted, 1),
        "use_predicted": torch.stack(used, 1),
        "estimate": torch.stack(estimates, 1),
    }
    series["shown"] = torch.stack(shown, 1) if shown else series["estimate"]
    return history, memory, series


def start_window(
    row: torch.Tensor, k: int, fallback_c: float, plausible_c: tuple[float, float]
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(window [N, k, F], believed [N, n])``: a window back-filled from one row ``[N, F]``
    with each reading outside ``plausible_c`` (NaN included) replaced by ``fallback_c``."""
    n = (row.shape[-1] - 2) // 2
    reading = row[:, 1 : 1 + n]
    low, high = plausible_c
    believed = (reading >= low) & (reading <= high)
    row = row.clone()
    row[:, 1 : 1 + n] = torch.where(believed, reading, fallback_c)
    return backfill(row, k), believed


class ClosedLoopEstimate(_ScalesAirflow, Transform):
    """The predictor and the selector on a closed-loop history, minute by minute.

    Replaces ``SensorHistory → TemperaturePredictor → ProposalSelector``: it keeps the k-minute
    window of *cleaned* minutes (each minute's row with the selected temperature in place of
    the reading, see :mod:`torchrl_hvac.transforms.closed_loop`), runs the two networks on
    every minute of a step's ``("minutes", ...)`` series, and writes, for the step's last
    minute, ``("history","states")`` (the cleaned window before it),
    ``("proposal","predicted")``, ``("proposal","use_predicted")`` and
    ``("estimate","zone_temperature")``; every minute's decision and estimate go under
    ``("minutes", "proposal", "use_predicted")`` and ``("minutes", "estimate",
    "zone_temperature")`` (kept with ``make_env(keep_minutes=True)``, for the detection
    metrics of :mod:`torchrl_hvac.evaluation.detection`).

    At reset there is no earlier minute to check the reading against; the window is
    back-filled with the reset reading where it lies in ``plausible_c`` and with
    ``fallback_c`` elsewhere (a NaN reading included), so that one wild reading at start-up
    does not become the reference every later reading is judged by. After reset the same
    band is a range check: a reading outside it is rejected and the estimate is held inside
    it (:func:`clean_minutes`).

    Args:
        predictor: maps ``[*B, k, 2+2n]`` windows to ``[*B, n]`` (a
            :class:`~torchrl_hvac.modules.PredictorNet`).
        selector: maps ``(window, raw, predicted)`` to ``[*B, n, 2]`` logits (a
            :class:`~torchrl_hvac.modules.SelectorNet`).

    Keyword Args:
        k: window length in minutes; must match the networks'. Defaults to ``20``.
        fallback_c: the start-up estimate of a zone whose reset reading is implausible.
            Defaults to ``22.0``.
        plausible_c: the zone temperatures believed, ``(low, high)`` °C: readings outside
            are rejected, the estimate is held inside and the window at reset starts from
            readings inside (:data:`PLAUSIBLE_C`). Defaults to ``(15.0, 30.0)``.
        reanchor: when rejected readings that agree with one another are taken after all
            (:class:`Reanchor`); ``None`` never. Defaults to ``Reanchor()``.

    Examples:
        >>> from torchrl_hvac import pretrained
        >>> from torchrl_hvac.transforms import IIDFault, make_env
        >>> env = make_env("four_zone", faults=[IIDFault(0.8)], seed=0, closed_loop=True,
        ...                predictor=pretrained.load("four_zone", "predictor"),
        ...                selector=pretrained.load("four_zone", "selector"))
        >>> td = env.rollout(4)
        >>> td["next", "estimate", "zone_temperature"].shape
        torch.Size([4, 4])
    """

    def __init__(
        self,
        predictor: nn.Module,
        selector: nn.Module,
        *,
        k: int = DEFAULT_WINDOW_MINUTES,
        fallback_c: float = FALLBACK_TEMPERATURE_C,
        plausible_c: tuple[float, float] = PLAUSIBLE_C,
        reanchor: Reanchor | None = DEFAULT_REANCHOR,
    ):
        if int(k) != k or k < 1:
            raise ValueError(f"history length k must be a positive integer, got {k}")
        low, high = (float(v) for v in plausible_c)
        if not low < high:
            raise ValueError(f"plausible_c must be (low, high) with low < high, got {plausible_c}")
        for name, net in (("predictor", predictor), ("selector", selector)):
            net_k = getattr(getattr(net, "config", None), "k", k)
            if net_k != k:
                raise ValueError(
                    f"the {name} reads k={net_k}-minute windows, the history has k={k}"
                )
        super().__init__(
            in_keys=[keys.SENSOR_TEMPERATURE],
            out_keys=[
                keys.HISTORY_STATES,
                keys.PROPOSAL_PREDICTED,
                keys.PROPOSAL_USE_PREDICTED,
                keys.ESTIMATE_TEMPERATURE,
            ],
        )
        self.predictor, self.selector = predictor.eval(), selector.eval()
        self.k, self.fallback_c, self.plausible_c = int(k), float(fallback_c), (low, high)
        self.register_buffer("_states", None)
        self.register_buffer("_last_used", None)
        self._memory: LoopMemory | None = None
        self.reanchor = reanchor
        self.register_buffer("_max_airflow", None, persistent=False)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        row = history_row(tensordict_reset, self._max_airflow_kg_per_s())
        n = (row.shape[-1] - 2) // 2
        # k + 1 rows: the k minutes before the newest (the output), then the newest.
        states, believed = start_window(row, self.k + 1, self.fallback_c, self.plausible_c)
        partial = tensordict is not None and tensordict.get(keys.RESET, None) is not None
        if partial and self._states is not None and self._states.shape == states.shape:
            mask = _get_reset(keys.RESET, tensordict)
            states = torch.where(mask.reshape(-1, 1, 1), states, self._states)
            believed = torch.where(mask.reshape(-1, 1), believed, ~self._last_used)
            if self._memory is not None:
                self._memory = self._memory.forget(mask)
        else:
            self._memory = None
        self._states = states
        estimate = states[:, -1, 1 : 1 + n]
        self._write_minutes(tensordict_reset, ~believed.unsqueeze(1), estimate.unsqueeze(1))
        return self._write(tensordict_reset, estimate, ~believed, estimate)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        series = next_tensordict.get(keys.MINUTES, None) is not None
        rows = history_rows(
            next_tensordict, self._max_airflow_kg_per_s(), series=series, owner=self
        )
        self.predictor.eval()
        self.selector.eval()
        history, self._memory, cleaned = clean_minutes(
            self.predictor,
            self.selector,
            self._states[:, 1:],
            rows,
            self._memory,
            self.reanchor,
            self.plausible_c,
        )
        self._states = history[:, -(self.k + 1) :]
        if series:
            self._write_minutes(next_tensordict, cleaned["use_predicted"], cleaned["shown"])
        last = {name: value[:, -1] for name, value in cleaned.items()}
        return self._write(next_tensordict, last["predicted"], last["use_predicted"], last["shown"])

    def _write(self, td, predicted, use_predicted, estimate) -> TensorDictBase:
        self._last_used = use_predicted
        batch, n = td.batch_size, estimate.shape[-1]
        window = self._states[:, :-1]
        td.set(keys.HISTORY_STATES, window.reshape(*batch, *window.shape[1:]))
        td.set(keys.PROPOSAL_PREDICTED, predicted.reshape(*batch, n))
        td.set(keys.PROPOSAL_USE_PREDICTED, use_predicted.reshape(*batch, n))
        return td.set(keys.ESTIMATE_TEMPERATURE, estimate.reshape(*batch, n))

    def _write_minutes(self, td, use_predicted, estimate) -> None:
        """Each minute's decision and estimate under ``("minutes", ...)``, if the step has
        its minutes (``[N, T, n]``; a reset's one row ``[N, 1, n]`` is repeated over them)."""
        minutes = td.get(keys.MINUTES, None)
        if minutes is None:
            return
        shape = minutes.get(keys.SENSOR_TEMPERATURE).shape
        minutes.set(
            keys.PROPOSAL_USE_PREDICTED, use_predicted.expand(-1, shape[-2], -1).reshape(shape)
        )
        minutes.set(keys.ESTIMATE_TEMPERATURE, estimate.expand(-1, shape[-2], -1).reshape(shape))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            "ClosedLoopEstimate is stateful: append it to an env, it has no offline use "
            "(clean_minutes is the offline loop)"
        )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        n = observation_spec[keys.SENSOR_TEMPERATURE].shape[-1]
        shape = observation_spec.shape
        observation_spec[keys.HISTORY_STATES] = Unbounded(shape=(*shape, self.k, 2 + 2 * n))
        observation_spec[keys.PROPOSAL_PREDICTED] = Unbounded(shape=(*shape, n))
        observation_spec[keys.PROPOSAL_USE_PREDICTED] = Binary(
            n=n, shape=(*shape, n), dtype=torch.bool
        )
        observation_spec[keys.ESTIMATE_TEMPERATURE] = Unbounded(shape=(*shape, n))
        if keys.MINUTES in observation_spec.keys():
            minutes = observation_spec[keys.MINUTES]
            series = minutes[keys.SENSOR_TEMPERATURE].shape
            minutes[keys.PROPOSAL_USE_PREDICTED] = Binary(n=n, shape=series, dtype=torch.bool)
            minutes[keys.ESTIMATE_TEMPERATURE] = Unbounded(shape=series)
        return observation_spec
