"""Throughput of the RC building env against a bare torch loop of the same physics.

For each batch size, in one run, it times:

* ``env``: ``RCBuildingEnv.step_and_maybe_reset`` (what TorchRL collectors call) with a fixed
  random action, one 15-minute control step per call, the block advanced by the fused block
  matrix: the physics plus the env's clock, weather, tariff, KPIs, reward, specs, the
  per-minute series and the TensorDict plumbing;
* ``env, loop``: the same env with ``fused=False``: the block as 15 one-minute products;
* ``bare``: a plain per-minute loop doing the same state update with the same precomputed
  matrices and input table (input lookup, the all-joint-action GEMM, the per-building row
  pick, the power), with nothing around it.

It prints simulated zone-minutes per second and the ratios to ``bare``.

Run: ``python benchmarks/env_throughput.py [--preset four_zone] [--batch 1 64 4096]``
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_hvac import keys
from torchrl_hvac.envs import RCBuildingEnv, make_building
from torchrl_hvac.envs.presets import preset_parameters


def time_env(env, steps: int) -> float:
    """Seconds for ``steps`` env steps (after 10 warm-up steps) under a fixed random action."""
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
    print(
        f"{'batch':>6} {'env zone-min/s':>15} {'env, loop':>13} {'bare':>13} {'env/bare':>9} "
        f"{'loop/bare':>9}"
    )
    for batch in args.batch:
        fused = make_building(args.preset, batch_size=(batch,), period="august", seed=0)
        loop = RCBuildingEnv(
            preset_parameters(args.preset),
            batch_size=(batch,),
            period="august",
            seed=0,
            fused=False,
        )
        minute = make_building(
            args.preset, batch_size=(batch,), period="august", seed=0, step_minutes=1
        )
        t = fused.step_minutes
        steps = max(40, args.steps // 15 if batch >= 1024 else args.steps // 3)
        zone_minutes = steps * t * batch * fused.n_zones
        fused_s, loop_s = time_env(fused, steps), time_env(loop, steps)
        bare_s = time_bare(minute, steps * t)
        print(
            f"{batch:>6} {zone_minutes / fused_s:>15,.0f} {zone_minutes / loop_s:>13,.0f} "
            f"{zone_minutes / bare_s:>13,.0f} {bare_s / fused_s:>9.2f} {bare_s / loop_s:>9.2f}"
        )


if __name__ == "__main__":
    main()
