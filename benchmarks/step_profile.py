"""Where one ``BuildingEnv.step`` goes: a cProfile of the env stepped with a fixed action, split
into our ``_step`` (physics, KPIs, the observation) and TorchRL's bookkeeping around it.

Run: ``python benchmarks/step_profile.py [--backend rc] [--step-minutes 15] [--steps 1440]``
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
    parser.add_argument("--steps", type=int, default=1440)
    parser.add_argument("--step-minutes", type=int, default=15)
    parser.add_argument("--top", type=int, default=15, help="functions to list")
    args = parser.parse_args()
    torch.set_num_threads(1)
    days = max(2, -(-(args.steps + 20) * args.step_minutes // 1440))
    env = make_building(
        args.preset,
        args.backend,
        period=Period("08-01", days),
        seed=0,
        step_minutes=args.step_minutes,
    )
    try:
        unprofiled = time_env(env, args.steps)
        profile = cProfile.Profile()
        profile.enable()
        time_env(env, args.steps)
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
        f"{args.preset} on {args.backend}, T = {args.step_minutes}: "
        f"{unprofiled / args.steps * 1e6:.0f} µs per step unprofiled; under the profiler "
        f"BuildingEnv._step is {share:.0f} % of the step, "
        f"TorchRL's step_and_maybe_reset around it the other {100 - share:.0f} %"
    )
    stats.sort_stats("tottime").print_stats(args.top)


if __name__ == "__main__":
    main()
