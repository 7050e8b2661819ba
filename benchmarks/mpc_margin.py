"""The margin of the MPC that acts every minute, chosen on the July validation week.

``MPCConfig.margin_c`` keeps the plan below the band's top, room for the airflow to miss a
plan that rides the edge. Acting once per 15-minute step with on/off airflow it needs 0.3 K;
acting every minute it can follow the plan closely, and what is left to cover is the
forecast's miss. So each margin runs the per-minute MPC (``act_minutes=1``, five levels) with
perfect and with persistence forecasts (yesterday's weather) over the July validation week
(07-18, 7 days, one replica, seed 10,000: never August), and the smallest margin whose θ is
≤ 0.1 % with both on every preset asked is printed as the choice. About 1 min per run on one
zone and 3–4 min on four zones (2 cores).
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_hvac.configs import FORECASTS, MPCConfig
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import evaluate

JULY = Period(start="07-18", days=7)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", nargs="+", default=["single_zone", "four_zone"])
    parser.add_argument("--margins", default="0.3,0.1,0.05,0", help="comma list, K")
    args = parser.parse_args()
    torch.set_num_threads(1)
    margins = sorted((float(m) for m in args.margins.split(",")), reverse=True)
    held = dict.fromkeys(margins, True)
    for preset in args.preset:
        for margin, forecast in ((m, f) for m in margins for f in FORECASTS):
            config = MPCConfig(act_minutes=1, margin_c=margin, forecast=forecast)
            started = time.perf_counter()
            kpis = evaluate(
                "mpc",
                preset,
                replicas=1,
                seed=10_000,
                period=JULY,
                airflow_levels=5,
                mpc=config,
                progress=False,
            )
            held[margin] &= kpis["theta_mean"] <= 0.1
            print(
                f"{preset} July, {forecast}, margin {margin:g} K: {kpis['cost']:.2f} $, θ "
                f"{kpis['theta_mean']:.3f} %, {kpis['energy_kwh']:.1f} kWh "
                f"({time.perf_counter() - started:.0f} s)",
                flush=True,
            )
    ok = [margin for margin in margins if held[margin]]
    print(f"smallest margin with θ <= 0.1 % on {args.preset}: {min(ok) if ok else None}")


if __name__ == "__main__":
    main()
