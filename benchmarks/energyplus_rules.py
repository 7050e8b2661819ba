"""The EnergyPlus plant against its RC preset, and the rule baselines retuned for it.

What docs/controllers.md ("Rules, MPC and a DQN from scratch on EnergyPlus") quotes:

* ``step``: one zone from midnight of 08-03, an hour of full airflow then an hour off in
  15-minute steps, on both backends: the true zone temperature after each step;
* ``bands``: the thermostat and the pre-cooling rule with four bands on the EnergyPlus July
  validation week (07-18, 7 days, one replica, seed 10,000), cost and θ;
* ``august``: the highest band whose July θ is <= 0.1 % (on every preset asked), over August
  on EnergyPlus, 3 replicas, seed 0; ``--august-band ON/OFF`` (repeatable) adds a band of
  your own over August (a band is the building's setpoint loop held at its middle: the
  references of a setpoint DQN's actions).

About 3 min per preset on 2 cores (``--preset single_zone four_zone``, the default), 40 s more
a preset and band with ``--august-band``.
"""

from __future__ import annotations

import argparse

import torch

from torchrl_hvac import keys
from torchrl_hvac.configs import RuleConfig
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.evaluation import evaluate

BANDS = ((23.8, 23.0), (23.5, 22.7), (23.2, 22.4), (22.9, 22.1))  # (on above, off below) °C
JULY = Period(start="07-18", days=7)


def step_response() -> None:
    for backend in ("rc", "energyplus"):
        env = make_building("single_zone", backend, period=Period(start="08-03", days=1), seed=0)
        td = env.reset()
        temperatures = [td.get(keys.TRUE_TEMPERATURE).item()]
        for level in [1] * 4 + [0] * 4:
            td["action"] = torch.tensor([level])
            td = env.step(td)["next"]
            temperatures.append(td.get(keys.TRUE_TEMPERATURE).item())
        env.close()
        print(f"step {backend:>10}: " + " ".join(f"{t:.2f}" for t in temperatures), flush=True)


def rules(preset: str, period: Period, band, replicas: int, seed: int) -> float:
    """Runs both rules with ``band``; returns the thermostat's θ."""
    config = RuleConfig(on_above_c=band[0], off_below_c=band[1])
    for controller in ("thermostat", "precool"):
        kpis = evaluate(
            controller,
            preset,
            backend="energyplus",
            period=period,
            replicas=replicas,
            seed=seed,
            rules=config,
            progress=False,
        )
        print(
            f"{period.start}+{period.days}d {preset} {controller} {band[1]}-{band[0]} °C: "
            f"{kpis['cost']:.2f} $, θ {kpis['theta_mean']:.3f} %, {kpis['energy_kwh']:.1f} kWh",
            flush=True,
        )
        if controller == "thermostat":
            theta = kpis["theta_mean"]
    return theta


def _band(text: str) -> tuple[float, float]:
    try:
        on, off = (float(part) for part in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a band is ON/OFF in °C (on above, off below), e.g. 23.5/22.7, got {text!r}"
        ) from None
    if not on > off:
        raise argparse.ArgumentTypeError(f"a band's ON must be above its OFF, got {text!r}")
    return on, off


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", nargs="+", default=["single_zone", "four_zone"])
    parser.add_argument(
        "--august-band",
        action="append",
        default=[],
        type=_band,
        metavar="ON/OFF",
        help="a band (on above / off below, °C) to run over August too, e.g. 23.5/22.7",
    )
    args = parser.parse_args()
    step_response()
    chosen = {}
    for preset in args.preset:
        ok = [band for band in BANDS if rules(preset, JULY, band, 1, 10_000) <= 0.1]
        chosen[preset] = ok[0] if ok else BANDS[-1]
    for preset, band in chosen.items():
        for each in (band, *args.august_band):
            rules(preset, Period(start="08-01", days=31), each, 3, 0)


if __name__ == "__main__":
    main()
