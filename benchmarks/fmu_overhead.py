"""Cost of the FMU env against a plain ``fmpy.simulate_fmu`` of the same FMU, in one run.

For the shipped RC building FMU of a preset, over the same period and the same inputs:

* ``env``: ``make_building(preset, backend="fmu")`` stepped one 15-minute control step at a
  time with a fixed (random) action through ``step_and_maybe_reset``, i.e. the FMU (its minute
  loop inside the backend) plus the env's clock, weather, tariff, KPIs, reward, specs, the
  per-minute series and the TensorDict plumbing;
* ``simulate_fmu``: fmpy's own simulation loop over the same minutes, fed the same inputs
  (outdoor temperature, supply temperature, airflow, solar and internal gains) as a table.

It checks that both end at the same zone temperatures, then prints simulated building-minutes
per second of the FMU env (one building, then a batch of FMU instances), of the RC env in the
same batch (the env's TensorDict plumbing, which dominates at batch 1), of
``simulate_fmu``, and the ratio FMU env / simulate_fmu.

Run: ``python benchmarks/fmu_overhead.py [--preset four_zone] [--days 7]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from env_throughput import time_env  # same folder: the one timing loop every benchmark uses

from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs.fmu_export import build_rc_fmu
from torchrl_hvac.envs.period import MINUTES_PER_DAY
from torchrl_hvac.envs.presets import preset_parameters


def fmu_inputs(env, start: int, minutes: int, airflow_kg_per_s) -> np.ndarray:
    """The env's inputs for ``minutes`` from minute-of-year ``start``, as fmpy's input table."""
    names = ["T_out", "T_supply"]
    columns = [
        env._table[start : start + minutes + 1, 0].double().numpy(),
        np.full(minutes + 1, env.config.supply_air_temperature_c),
    ]
    for i in range(env.n_zones):
        names.append(f"zone[{i + 1}].m_flow")
        columns.append(np.full(minutes + 1, float(airflow_kg_per_s[i])))
    for j, name in enumerate(env.boundary_names):
        names.append(name)
        columns.append(env._boundary[start : start + minutes + 1, j].numpy())
    time_s = (start + np.arange(minutes + 1)) * 60.0
    table = np.zeros(minutes + 1, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])
    table["time"] = time_s
    for name, column in zip(names, columns, strict=True):
        table[name] = column
    return table


def compare_with_simulate_fmu(preset: str, period: Period) -> tuple[float, float, float]:
    """``(env min/s, simulate_fmu min/s, end-temperature gap K)`` for one building."""
    from fmpy import simulate_fmu

    start_temperature = 23.0  # every node, in both runs
    path = build_rc_fmu(preset_parameters(preset), f"torchrl_hvac_{preset}")
    env = make_building(
        preset,
        backend="fmu",
        period=period,
        seed=0,
        initial_temperature_range_c=(start_temperature, start_temperature),
    )
    start = period.start_days()[0] * MINUTES_PER_DAY
    t = env.step_minutes
    env_steps = period.minutes // t - 1  # stop one step short of the end: no reset in the loop
    steps = env_steps * t  # simulated minutes, the 10 untimed warm-up steps included
    env_s = time_env(env, env_steps - 10)  # time_env steps 10 times before it starts timing
    env_end = env._temperature[0].clone()
    n = env.n_zones
    start_values = {
        f"zone[{i + 1}].T_start_{node}": start_temperature
        for i in range(n)
        for node in ("air", "mass")
    }
    started = time.perf_counter()
    result = simulate_fmu(
        str(path),
        start_time=start * 60.0,
        stop_time=(start + steps) * 60.0,
        step_size=60.0,
        output_interval=60.0,
        input=fmu_inputs(env, start, steps, env._airflow[0]),
        start_values=start_values,
        output=[f"zone[{i + 1}].T_air" for i in range(n)],
    )
    fmpy_s = time.perf_counter() - started
    env.close()
    fmpy_end = torch.tensor([result[f"zone[{i + 1}].T_air"][-1] for i in range(n)])
    gap = (fmpy_end - env_end.double()).abs().max().item()
    return (env_steps - 10) * t / env_s, steps / fmpy_s, gap


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--batch", type=int, nargs="+", default=[16])
    args = parser.parse_args()
    torch.set_num_threads(1)
    period = Period("08-01", args.days)
    env_rate, fmpy_rate, gap = compare_with_simulate_fmu(args.preset, period)
    print(
        f"torch {torch.__version__}, 1 thread, preset {args.preset}, {args.days} days from "
        f"{period.start}; env and simulate_fmu end within {gap:.2e} K of each other"
    )
    print(f"{'batch':>5} {'FMU env':>12} {'RC env':>12} {'simulate_fmu':>13} {'FMU env/':>9}")
    print(f"{'':>5} {'bldg-min/s':>12} {'bldg-min/s':>12} {'min/s':>13} {'simulate':>9}")
    rc_rate = time_rate(make_building(args.preset, period=period, seed=0), period)
    print(
        f"{1:>5} {env_rate:>12,.0f} {rc_rate:>12,.0f} {fmpy_rate:>13,.0f} "
        f"{env_rate / fmpy_rate:>9.2f}"
    )
    for batch in args.batch:
        fmu = make_building(args.preset, backend="fmu", batch_size=(batch,), period=period, seed=0)
        rate = time_rate(fmu, period)
        fmu.close()
        rc_rate = time_rate(
            make_building(args.preset, batch_size=(batch,), period=period, seed=0), period
        )
        print(
            f"{batch:>5} {rate:>12,.0f} {rc_rate:>12,.0f} {fmpy_rate:>13,.0f} "
            f"{rate / fmpy_rate:>9.2f}"
        )


def time_rate(env, period: Period, steps: int = 200) -> float:
    """Simulated building-minutes per second of ``env`` over ``steps`` env steps."""
    steps = min(steps, period.minutes // env.step_minutes - 11)
    minutes = steps * env.step_minutes
    return minutes * max(1, env.batch_size.numel()) / time_env(env, steps)


if __name__ == "__main__":
    main()
