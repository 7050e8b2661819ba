"""What setpoint actions cost on the EnergyPlus backend, against airflow actions, in one run.

For one preset and batch of buildings it times, in control steps per second (all buildings):

* ``airflow``: the airflow level held over the step (one request per step and building);
* ``setpoints``: a setpoint per zone, the building's deadband loop run by each EnergyPlus
  worker inside its timestep callbacks (one request per step, the shipped path);
* ``setpoints, loop in the env``: the same loop run by the env, one request per minute
  (:meth:`~torchrl_hvac.envs.building.BuildingEnv._setpoint_block`, the generic path that
  backends without their own loop take).

It prints the rates and their ratios to ``airflow``. About 1 min on 2 cores.

Run: ``python benchmarks/energyplus_setpoints.py [--preset four_zone] [--batch 2] [--steps 150]``
"""

from __future__ import annotations

import argparse
import time
import types

import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.building import BuildingEnv

SETPOINTS = (22.8, 23.1)


def rate(preset: str, batch: int, steps: int, setpoints, generic: bool = False) -> float:
    """Control steps per second over ``steps`` steps of ``batch`` buildings, after 5."""
    options = {"setpoints_c": setpoints} if setpoints else {}
    days = -(-(steps + 5) // 96)  # the episode holds every step timed
    env = make_building(
        preset,
        backend="energyplus",
        period=Period("08-01", days),
        seed=0,
        batch_size=(batch,),
        **options,
    )
    if generic:  # the base class's loop, one EnergyPlus request per minute
        env._setpoint_block = types.MethodType(BuildingEnv._setpoint_block, env)
    try:
        td = env.reset()
        action = torch.zeros(batch, env.n_zones, dtype=torch.int64)
        for _ in range(5):
            td = env.step(td.set(keys.ACTION, action))["next"]
        start = time.perf_counter()
        for _ in range(steps):
            td = env.step(td.set(keys.ACTION, action))["next"]
        return steps * batch / (time.perf_counter() - start)
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--batch", type=int, default=2)
    parser.add_argument("--steps", type=int, default=150)
    args = parser.parse_args()
    rates = {
        "airflow": rate(args.preset, args.batch, args.steps, ()),
        "setpoints": rate(args.preset, args.batch, args.steps, SETPOINTS),
        "setpoints, loop in the env": rate(
            args.preset, args.batch, args.steps, SETPOINTS, generic=True
        ),
    }
    for name, value in rates.items():
        print(
            f"{args.preset}, {args.batch} buildings, {name}: {value:,.0f} control steps/s "
            f"({value / rates['airflow']:.2f} of airflow)",
            flush=True,
        )


if __name__ == "__main__":
    main()
