"""Where each controller keeps the zone, hour by hour: the DQN, the pre-cooling rule, the bound.

The mean true zone temperature (°C, over zones and days) per hour of the day, over the first
two weeks of August (08-01, 14 days, seed 1, no faults) on the RC building: the shipped DQN and
the pre-cooling rule as :func:`~torchrl_hvac.trainers.data.collect_mix` runs them (each day
from its own reset), and the plan of the per-minute perfect-foresight bound
(:func:`~torchrl_hvac.control.perfect_foresight_bound`, ``hold_minutes=1``) over the same
fortnight from one reset. What it shows is a strategy, not a cost: which hours each one cools
in and how close to the band's top it rides; and how often each switches a zone's airflow
(a tighter setpoint deadband cycles the fan more). About 1.5 min for one zone (2 cores).

    python benchmarks/hourly_profile.py --preset single_zone
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from torchrl_hvac import keys, pretrained
from torchrl_hvac.control import perfect_foresight_bound
from torchrl_hvac.envs import Period
from torchrl_hvac.trainers.data import collect_mix
from torchrl_hvac.transforms import make_env

START, DAYS, SEED = "08-01", 14, 1


def hourly(temperature: np.ndarray) -> np.ndarray:
    """``[24]``: the mean of ``[days, 1440, n]`` per-minute temperatures per hour of day."""
    return temperature.reshape(temperature.shape[0], 24, 60, -1).mean(axis=(0, 2, 3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--qnet", default="", help="the DQN's checkpoint ('' = the shipped)")
    args = parser.parse_args()
    torch.set_num_threads(2)
    qnet = args.qnet or pretrained.load(args.preset, "qnet")
    columns, switches = {}, {}
    for policy in ("dqn", "precool"):
        days = collect_mix(args.preset, policy, START, DAYS, seed=SEED, qnet=qnet, progress=False)
        truth = days.get(keys.TRUE_TEMPERATURE)[:, 1:].numpy()  # row 0 is the reset's
        columns[policy] = hourly(truth.reshape(DAYS, 1440, -1))
        airflow = days.get(keys.AIRFLOW)[:, 1:]
        changed = (airflow[:, 1:] != airflow[:, :-1]).float()
        switches[policy] = changed.mean().item() * 60  # per zone and hour
    env = make_env(args.preset, batch_size=(1,), period=Period(start=START, days=DAYS), seed=SEED)
    env.reset()
    bound = perfect_foresight_bound(env.base_env, hold_minutes=1)
    columns["bound"] = hourly(bound.temperature_c.reshape(DAYS, 1440, -1))
    print(f"{args.preset}, {START} + {DAYS} days: mean zone temperature (°C) by hour")
    print("hour  " + "  ".join(f"{name:>7}" for name in columns))
    for hour in range(24):
        print(f"{hour:4d}  " + "  ".join(f"{columns[name][hour]:7.2f}" for name in columns))
    print(f"the bound's plan costs {bound.cost:.2f} $ over the fortnight")
    print(
        "airflow switches per zone and hour: "
        + ", ".join(f"{name} {count:.1f}" for name, count in switches.items())
    )


if __name__ == "__main__":
    main()
