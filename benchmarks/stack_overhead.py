"""Cost of the fault-tolerant stack against the bare building env, in one run.

For each batch size it times, per simulated minute of every building:

* ``bare``: the building env stepped one control step (15 minutes) at a time with a fixed
  action;
* ``dqn``: the full ``make_env`` stack with IID faults and the raw-sensor estimate (faults on
  the step's minutes, history, dropping the minutes, observation, joint action), stepped the
  same way;
* ``ftf``: the same stack with the shipped predictor and selector in it, on the closed-loop
  history (both networks every minute, :mod:`torchrl_hvac.transforms.closed_loop`);
* ``ftf_open``: the same networks in the paper's stack (once per control step, on the raw
  sensor window: ``closed_loop=False``).

It prints simulated building-minutes per second and the ratios to ``bare``.

Run: ``python benchmarks/stack_overhead.py [--preset four_zone] [--batch 1 64]``
"""

from __future__ import annotations

import argparse

import torch
from env_throughput import time_env  # same folder: the one timing loop both benchmarks use

from torchrl_hvac import pretrained
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.transforms import IIDFault, make_env


def minutes_per_second(env, steps: int, minutes_per_step: int) -> float:
    batch = max(1, env.batch_size.numel())
    return steps * minutes_per_step * batch / time_env(env, steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 64])
    parser.add_argument("--control-steps", type=int, default=96)
    args = parser.parse_args()
    torch.set_num_threads(2)
    period = Period("08-01", 7)
    parts = {p: pretrained.load(args.preset, p) for p in ("predictor", "selector")}
    print(f"{args.preset}, torch {torch.__version__}, {torch.get_num_threads()} threads")
    print(
        f"{'batch':>6} {'bare min/s':>12} {'dqn min/s':>12} {'ftf min/s':>12} "
        f"{'open min/s':>12} {'dqn/bare':>9} {'ftf/bare':>9} {'open/bare':>9}"
    )
    for batch in args.batch:
        with torch.no_grad():
            bare = make_building(args.preset, batch_size=(batch,), period=period, seed=0)
            speeds = {"bare": minutes_per_second(bare, args.control_steps, bare.step_minutes)}
            stacks = (
                ("dqn", {}),
                ("ftf", {**parts, "closed_loop": True}),
                ("ftf_open", {**parts, "closed_loop": False}),
            )
            for name, extra in stacks:
                env = make_env(
                    args.preset,
                    faults=[IIDFault(0.2)],
                    batch_size=(batch,),
                    period=period,
                    seed=0,
                    **extra,
                )
                speeds[name] = minutes_per_second(env, args.control_steps, 15)
        print(
            f"{batch:>6} {speeds['bare']:>12,.0f} {speeds['dqn']:>12,.0f} "
            f"{speeds['ftf']:>12,.0f} {speeds['ftf_open']:>12,.0f} "
            f"{speeds['dqn'] / speeds['bare']:>9.2f} {speeds['ftf'] / speeds['bare']:>9.2f} "
            f"{speeds['ftf_open'] / speeds['bare']:>9.2f}"
        )


if __name__ == "__main__":
    main()
