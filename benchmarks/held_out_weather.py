"""A setpoint DQN and the rules on weather none of them was tuned on, beside that weather's bound.

The DQN's seeds and the pre-cooling window were picked on Fresno's July week. This scores the
Q-network ``--qnet`` over August on other sites' TMY3 weather (``--weather``, names of
``torchrl_hvac.envs.weather_names()``), each beside the perfect-foresight bound of that
weather (``evaluate("bound")``) and the rules a practitioner would have carried over unchanged:
the issue's pre-cooling rule (06–12 h at 19.6–20.4 °C, riding 23.0–23.8 °C), the same window
with the DQN's loop (bands ± ``--half-band``, riding 23.8 − 2K to 23.8 °C), the window tuned on
Fresno's July with that loop (``--tuned-start``, ``--tuned-centre``: ``precool_window.py``'s
pick) and the band-edge thermostat with it. Fresno is included as the reference. August, 3
replicas, seed 0, no faults, as ``torchrl-hvac evaluate --weather W`` runs them. About 4 min
per weather on one zone and 9 on four (2 cores).

    python benchmarks/held_out_weather.py --preset four_zone \\
        --qnet results/rc/setpoint_dqn_hourly_shared/four_zone_qnet.pt
"""

from __future__ import annotations

import argparse
import time

from precool_window import band_rule

from torchrl_hvac.configs import RuleConfig
from torchrl_hvac.envs.weather import weather_names
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.dqn import qnet_env_options


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--qnet", required=True, help="a setpoint Q-network's checkpoint")
    parser.add_argument("--weather", default="usa_ca_fresno,usa_az_phoenix,usa_fl_miami")
    parser.add_argument("--tuned-start", type=float, default=2.0, help="hour, Fresno's pick")
    parser.add_argument("--tuned-centre", type=float, default=19.6, help="°C, Fresno's pick")
    args = parser.parse_args()
    sites = [name.strip() for name in args.weather.split(",") if name.strip()]
    unknown = sorted(set(sites) - set(weather_names()))
    if unknown:
        parser.error(f"unknown weather {unknown}; expected names of {weather_names()}")
    net, _ = load_checkpoint(args.qnet, kind="qnet")
    half = qnet_env_options(net, args.preset).get("setpoint_deadband_c", 0.4)
    rules = {
        "the issue's pre-cooling rule (± 0.4 K)": ("precool", RuleConfig()),
        f"the issue's window, ± {half} K": ("precool", band_rule(6.0, 20.0, half)),
        f"the window tuned on Fresno's July, ± {half} K": (
            "precool",
            band_rule(args.tuned_start, args.tuned_centre, half),
        ),
        f"the band-edge thermostat, ± {half} K": ("thermostat", band_rule(6.0, 20.0, half)),
    }
    started = time.perf_counter()
    for i, site in enumerate(sites, 1):
        where = {"weather": site, "progress": False}
        try:
            bound = evaluate("bound", args.preset, **where)["bound"]
        except ValueError as err:  # a band the plant cannot hold there: the LP says where
            bound, note = float("nan"), f"no bound: {err}"
        else:
            note = f"bound {bound:.2f} $"
        rows = {"the DQN": evaluate("dqn", args.preset, parts=LearnedParts(qnet=net), **where)}
        for name, (controller, rule) in rules.items():
            rows[name] = evaluate(controller, args.preset, rules=rule, **where)
        minutes = (time.perf_counter() - started) / 60
        print(
            f"\n{site}, August, {args.preset} ({i}/{len(sites)}, {minutes:.1f} min, "
            f"~{minutes * (len(sites) - i) / i:.1f} min left); {note}",
            flush=True,
        )
        for name, out in rows.items():
            print(
                f"  {name}: {out['cost']:.2f} $, {out['cost'] / bound:.3f}× the bound, "
                f"θ {out['theta_mean']:.2f} %",
                flush=True,
            )


if __name__ == "__main__":
    main()
