"""The pre-cooling rule's window and band, picked on the July validation week as a
practitioner would tune them, then scored over August.

The ``precool`` rule (:class:`~torchrl_hvac.configs.RuleConfig`) cools weekday mornings from
``--starts`` to 12:00 (the tariff's peak) inside a 0.8 K band centred on each of
``--centres``, and rides 23.0-23.8 °C otherwise (``--half-band K``: bands of ± K, riding
23.8 - 2K to 23.8 °C, the loop of a setpoint DQN with ``setpoint_deadband_c=K``). Every pair
runs over the July week the DQN's seeds are picked on (07-18, 7 days, 3 replicas, seed 0, no
faults); the cheapest one at θ ≤ 0.1 % is then run over August, beside the shipped rule
(06:00, 19.6-20.4 °C; with ``--half-band`` its window at 20.0 ± K) and the band-edge
thermostat, as ``torchrl-hvac evaluate --controller precool`` runs them (every minute, on the
raw sensor). About 20 s per pair on one zone (2 cores).

    python benchmarks/precool_window.py --preset single_zone [--half-band 0.2]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from torchrl_hvac.configs import RuleConfig
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import evaluate

JULY = Period("07-18", 7)
#: θ (%) a window must hold over the July week to be picked (benchmarks/energyplus_rules.py's)
HELD_THETA = 0.1


def band_rule(start: float, centre: float, half: float = 0.4) -> RuleConfig:
    """The pre-cooling rule from ``start`` to 12:00 at ``centre`` ± ``half``, riding
    23.8 − 2·``half`` to 23.8 °C otherwise."""
    top = RuleConfig().on_above_c
    return dataclasses.replace(
        RuleConfig(),
        off_below_c=round(top - 2 * half, 6),
        precool_hours=(start, 12.0),
        precool_off_below_c=round(centre - half, 6),
        precool_on_above_c=round(centre + half, 6),
    )


def _floats(text: str) -> list[float]:
    return [float(part) for part in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--starts", default="0,2,3,4,5,6", help="window starts, hours")
    parser.add_argument("--centres", default="19.6,20.0,20.4", help="band centres, °C")
    parser.add_argument(
        "--half-band", type=float, default=0.4, help="half the width of every band, K"
    )
    args = parser.parse_args()
    if not 0 < args.half_band < 1:
        parser.error(f"--half-band must be between 0 and 1 K, got {args.half_band}")
    pairs = [(s, c) for s in _floats(args.starts) for c in _floats(args.centres)]
    started, july = time.perf_counter(), {}
    for i, (start, centre) in enumerate(pairs, 1):
        out = evaluate(
            "precool",
            args.preset,
            period=JULY,
            rules=band_rule(start, centre, args.half_band),
            progress=False,
        )
        july[start, centre] = out
        minutes = (time.perf_counter() - started) / 60
        print(
            f"July, {start:04.1f}-12 h at {centre - args.half_band:.1f}-"
            f"{centre + args.half_band:.1f} °C: "
            f"{out['cost']:.2f} $ at θ {out['theta_mean']:.3f} % ({i}/{len(pairs)}, "
            f"{minutes:.1f} min, ~{minutes * (len(pairs) - i) / i:.1f} min left)",
            flush=True,
        )
    held = {pair: out for pair, out in july.items() if out["theta_mean"] <= HELD_THETA}
    if not held:
        raise SystemExit("no window held the band over the July week")
    pick = min(held, key=lambda pair: held[pair]["cost"])
    shipped = RuleConfig() if args.half_band == 0.4 else band_rule(6.0, 20.0, args.half_band)
    for name, rule in (("picked", band_rule(*pick, args.half_band)), ("shipped", shipped)):
        out = evaluate("precool", args.preset, rules=rule, progress=False)
        start, end = rule.precool_hours
        print(
            f"August, {name} rule ({start:04.1f}-{end:04.1f} h at {rule.precool_off_below_c:.1f}-"
            f"{rule.precool_on_above_c:.1f} °C): {out['cost']:.2f} $ at θ "
            f"{out['theta_mean']:.2f} %, {out['energy_kwh']:.0f} kWh",
            flush=True,
        )
    out = evaluate("thermostat", args.preset, rules=shipped, progress=False)
    print(
        f"August, the thermostat ({shipped.off_below_c:.1f}-{shipped.on_above_c:.1f} °C): "
        f"{out['cost']:.2f} $ at θ {out['theta_mean']:.2f} %, {out['energy_kwh']:.0f} kWh",
        flush=True,
    )


if __name__ == "__main__":
    main()
