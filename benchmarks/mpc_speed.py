"""The MPC's linear programs: a solve from scratch against one warm-started from the last.

Builds the MPC's program (12 h of 15-minute blocks, ``MPCConfig()``'s margin and slack) on a
preset's RC model and walks a receding horizon over a day from 08-01: each step solves from
the state the last plan reached after its first block, the window moved on by 15 minutes. The
same 96 programs are then solved from scratch (``linprog``, what the MPC did before) and
warm-started (:class:`~torchrl_hvac.control.program.WarmSolver`), one after the other in
this run; it prints each's milliseconds per solve, the ratio and the largest difference of
the optimal costs. About 15 s a preset.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from torchrl_hvac.configs import MPCConfig
from torchrl_hvac.control.program import CoolingProgram, RCModel
from torchrl_hvac.envs import Period, make_building

DAY_START = 212 * 1440  # 08-01, minute of the year


def programs(preset: str, steps: int):
    """``(program, [(x0, w, price)] * steps)`` along one warm-started receding horizon."""
    model = RCModel(make_building(preset, period=Period("08-01", 2), seed=0))
    config = MPCConfig()
    program = CoolingProgram(
        model,
        15,
        48,
        every_minute=False,
        slack_usd_per_k=config.slack_usd_per_k,
        high_c=model.high - config.margin_c,
    )
    x, walk = np.full(model.s, 23.0), []
    for step in range(steps):
        minute = DAY_START + 15 * step
        w, price = model.inputs(minute, 720), model.prices(minute, 720)
        walk.append((x, w, price))
        result, _ = program.solve(x, w, price, warm="walk")
        x = result.x[program.x_index[0]]
    return program, walk


def timed(program, walk, warm) -> tuple[float, list[float]]:
    started, costs = time.perf_counter(), []
    for x, w, price in walk:
        costs.append(program.solve(x, w, price, warm=warm)[0].fun)
    return (time.perf_counter() - started) / len(walk), costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", nargs="+", default=["single_zone", "four_zone"])
    parser.add_argument("--steps", type=int, default=96, help="control steps (96: a day)")
    args = parser.parse_args()
    for preset in args.preset:
        program, walk = programs(preset, args.steps)
        cold, cold_costs = timed(program, walk, None)
        warm, warm_costs = timed(program, walk, "timed")
        gap = max(abs(a - b) for a, b in zip(cold_costs, warm_costs, strict=True))
        print(
            f"{preset}: {len(walk)} solves, from scratch {1000 * cold:.1f} ms, warm-started "
            f"{1000 * warm:.1f} ms: {cold / warm:.1f}x faster; largest cost difference "
            f"{gap:.1e} $",
            flush=True,
        )


if __name__ == "__main__":
    main()
