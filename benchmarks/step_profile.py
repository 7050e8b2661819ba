"""Where one simulated minute of ``BuildingEnv.step`` goes: a cProfile of the env stepped minute
by minute with a fixed action, split into our ``_step`` and TorchRL's bookkeeping around it.

Run: ``python benchmarks/step_profile.py [--backend rc] [--minutes 1440]``
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import torch
from env_throughput import time_env  # same folder: the one timing loop every benchmark uses

from torchrl_hvac.envs import Period, make_building


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--backend", default="rc", help="rc, energyplus or fmu")
    parser.add_argument("--minutes", type=int, default=1440)
    parser.add_argument("--top", type=int, default=15, help="functions to list")
    args = parser.parse_args()
    torch.set_num_threads(1)
    options = {"handover": "control_step"} if args.backend == "energyplus" else {}
    env = make_building(args.preset, args.backend, period=Period("08-01", 2), seed=0, **options)
    try:
        unprofiled = time_env(env, args.minutes)
        profile = cProfile.Profile()
        profile.enable()
        time_env(env, args.minutes)
        profile.disable()
    finally:
        env.close()
    stats = pstats.Stats(profile)
    total = stats.total_tt
    ours = sum(
        entry[3]  # cumulative time
        for (filename, _, name), entry in stats.stats.items()
        if name == "_step" and filename.endswith("torchrl_hvac/envs/building.py")
    )
    share = 100 * ours / total
    print(
        f"{args.preset} on {args.backend}: {unprofiled / args.minutes * 1e6:.0f} µs per simulated "
        f"minute unprofiled; under the profiler BuildingEnv._step is {share:.0f} % of the step, "
        f"TorchRL's step_and_maybe_reset around it the other {100 - share:.0f} %"
    )
    stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
