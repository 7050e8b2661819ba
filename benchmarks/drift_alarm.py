"""How far the predictor's one-step residuals lean on clean data, against the lean of an attack.

The drift alarm of :class:`~torchrl_hvac.transforms.closed_loop.Reanchor` (``cusum_k``) sums
each minute's residual (reading minus the closed loop's prediction); it can tell a ramp from a
healthy sensor only if the predictor's own residuals lean less than the ramp does. This plays
the shipped pair's closed loop (no alarm) over the week the shipped DQN drove (08-01 + 7 days,
seed 1, as ``pretrain`` reports on), prints the residuals' mean and spread and their hourly
means on clean data, then runs a two-sided CUSUM over the residuals (taken from their running
mean over ``tau`` minutes, clipped to ±``clip`` K, less ``k`` K per minute, alarm at ``h`` K)
for each setting and prints its alarms per zone and
day on clean data and, under the attack table's 2-hour attacks on zone 1 added to the same
week, the share of attacks it alarms within and the mean minutes to the first alarm::

    python benchmarks/drift_alarm.py --preset single_zone \\
        --settings "0.01,0.3,0.03,240;0.01,0.3,0.03,0"

About 30 s on 2 cores.
"""

from __future__ import annotations

import argparse

import torch
from reanchor_offline import dqn_week

from torchrl_hvac import keys
from torchrl_hvac.evaluation.sweep import ATTACK_MINUTES, ATTACK_P, ATTACK_ZONES, ATTACKS
from torchrl_hvac.trainers.closed_loop import pieces, trajectory_rows
from torchrl_hvac.trainers.data import with_faults
from torchrl_hvac.transforms.closed_loop import PLAUSIBLE_C, clean_minutes, start_window
from torchrl_hvac.transforms.history import FALLBACK_TEMPERATURE_C


def residuals(predictor, selector, trajectory):
    """``(residual, fault)`` ``[pieces, T, n]``: reading minus prediction, and the fault mask."""
    parts = pieces(trajectory, 8)
    rows = trajectory_rows(parts)
    window, _ = start_window(rows[:, 0], 20, FALLBACK_TEMPERATURE_C, PLAUSIBLE_C)
    _, _, series = clean_minutes(predictor, selector, window, rows[:, 1:], None)
    labels = parts[:, 1:]
    return labels.get(keys.SENSOR_TEMPERATURE) - series["predicted"], labels.get(keys.SENSOR_FAULT)


def cusum(residual, k, h, clip, tau):
    """``[pieces, T, n]``: the minutes a two-sided CUSUM alarms (restarted after each), the
    residuals taken from their running mean over ``tau`` minutes (0: none), as the alarm of
    :class:`~torchrl_hvac.transforms.closed_loop.Reanchor` does."""
    count, minutes, n = residual.shape
    high, low, mean = torch.zeros(count, n), torch.zeros(count, n), torch.zeros(count, n)
    alarm = torch.zeros(residual.shape, dtype=torch.bool)
    for t in range(minutes):
        step = (residual[:, t].nan_to_num(0.0) - mean).clamp(-clip, clip)
        mean = mean + step / tau if tau else mean
        high, low = (high + step - k).clamp(min=0.0), (low - step - k).clamp(min=0.0)
        alarm[:, t] = (high > h) | (low > h)
        high, low = high.masked_fill(alarm[:, t], 0.0), low.masked_fill(alarm[:, t], 0.0)
    return alarm


def caught(alarm, fault):
    """``(attacks on zone 1, share alarmed within, mean minutes to the first alarm)``."""
    found, delays, episodes = 0, [], 0
    for piece in range(fault.shape[0]):
        attacked, alarmed = fault[piece, :, 0].tolist(), alarm[piece, :, 0].tolist()
        t = 0
        while t < len(attacked):
            if not attacked[t]:
                t += 1
                continue
            start = t
            while t < len(attacked) and attacked[t]:
                t += 1
            episodes += 1
            hits = [m - start for m in range(start, t) if alarmed[m]]
            if hits:
                found, delays = found + 1, delays + [hits[0]]
    mean = sum(delays) / len(delays) if delays else float("nan")
    return episodes, found / max(episodes, 1), mean


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument(
        "--settings",
        default="0.01,0.3,0.03,0;0.01,0.2,0.03,240;0.01,0.3,0.03,240;0.01,0.5,0.03,240",
        help="';'-separated k,h,clip,tau (K per minute, K, K, minutes)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    week, predictor, selector = dqn_week(args.preset)
    clean, _ = residuals(predictor, selector, week)
    finite = clean[~clean.isnan()]
    usable = clean.shape[1] // 60 * 60
    hourly = clean[:, :usable].reshape(clean.shape[0], -1, 60, clean.shape[2]).nanmean(2)
    print(
        "residual (K per minute): mean "
        f"{finite.mean():+.4f}, sd {finite.std():.4f}; hourly means sd {hourly.std():.4f}, "
        f"from {hourly.min():+.4f} to {hourly.max():+.4f} (a 1 K/h ramp leans -0.0167)"
    )
    attacked = {
        name: residuals(
            predictor,
            selector,
            with_faults(week, model(ATTACK_P, ATTACK_MINUTES, zones=ATTACK_ZONES), seed=1),
        )
        for name, model in ATTACKS.items()
        if name != "hold"  # a flat line: the flat-line rule's, not the alarm's
    }
    days = clean.shape[0] * clean.shape[1] / 1440
    for text in args.settings.split(";"):
        k, h, clip, tau = (float(v) for v in text.split(","))
        rate = cusum(clean, k, h, clip, tau).sum().item() / days / clean.shape[2]
        line = f"k {k} h {h} clip {clip} tau {tau:g}: {rate:.2f} alarms per zone-day, clean"
        for name, (residual, fault) in attacked.items():
            count, share, delay = caught(cusum(residual, k, h, clip, tau), fault)
            line += f" | {name} {100 * share:.0f} % of {count} caught, {delay:.0f} min"
        print(line, flush=True)


if __name__ == "__main__":
    main()
