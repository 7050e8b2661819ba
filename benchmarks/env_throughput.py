"""Throughput of the RC building env against a bare torch loop of the same physics.

For each batch size, in one run, it times:

* ``env``: ``RCBuildingEnv.step_and_maybe_reset`` (what TorchRL collectors call) with a fixed
  random action, i.e. the physics plus the env's clock, weather, tariff, KPIs, reward, specs and
  TensorDict plumbing;
* ``bare``: a plain loop doing the same state update with the same precomputed matrices and
  input table (input lookup, the all-joint-action GEMM, the per-building row pick, the power),
  with nothing around it.

It prints simulated zone-minutes per second for both and the ratio env / bare.

Run: ``python benchmarks/env_throughput.py [--preset four_zone] [--batch 1 64 4096]``
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import make_building


def time_env(env, steps: int) -> float:
    td = env.reset()
    td.set(keys.ACTION, env.action_spec.rand())
    action = td.get(keys.ACTION)
    for _ in range(10):
        _, td = env.step_and_maybe_reset(td)
        td.set(keys.ACTION, action)
    start = time.perf_counter()
    for _ in range(steps):
        _, td = env.step_and_maybe_reset(td)
        td.set(keys.ACTION, action)
    return time.perf_counter() - start


def time_bare(env, steps: int) -> float:
    """The env's physics with nothing around it."""
    env.reset()
    net = env.network
    levels = env.action_spec.rand().reshape(-1, env.n_zones)
    airflow = env.airflow_levels_kg_per_s.gather(1, levels.T).T
    x = env.state_c.clone()
    minute = torch.full((x.shape[0],), 212 * 1440)
    inputs = env._inputs
    for _ in range(10):
        x, cooling = net.step(x, inputs.index_select(0, minute), levels)
    start = time.perf_counter()
    for _ in range(steps):
        x, cooling = net.step(x, inputs.index_select(0, minute), levels)
        power = net.electric_power_kw(airflow, cooling)
        minute = minute + 1
    elapsed = time.perf_counter() - start
    assert torch.isfinite(power).all()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 64, 4096])
    parser.add_argument("--steps", type=int, default=1000)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, preset {args.preset}")
    print(f"{'batch':>6} {'env zone-min/s':>16} {'bare zone-min/s':>16} {'env/bare':>9}")
    for batch in args.batch:
        env = make_building(args.preset, batch_size=(batch,), period="august", seed=0)
        steps = max(200, args.steps if batch >= 1024 else 5 * args.steps)
        zone_minutes = steps * batch * env.n_zones
        env_s = time_env(env, steps)
        bare_s = time_bare(env, steps)
        print(
            f"{batch:>6} {zone_minutes / env_s:>16,.0f} {zone_minutes / bare_s:>16,.0f} "
            f"{bare_s / env_s:>9.2f}"
        )


if __name__ == "__main__":
    main()
