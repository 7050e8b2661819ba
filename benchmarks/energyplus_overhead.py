"""Cost of the EnergyPlus env against a plain EnergyPlus run of the same model, in one run.

For the shipped four-zone model over the same week (warm-up included in every timing):

* ``plain``: ``run_energyplus`` of the model with no callbacks;
* ``callback``: the floor of any Python-driven run: the env's actuators set once when warm-up
  completes and one callback per minute reading the env's variables, nothing sent anywhere;
* ``worker``: the env's worker process driven directly, one exchange per 15-minute control
  step: EnergyPlus plus the callbacks, the actuators and the pipe;
* ``env, T=15``: ``make_building(preset, backend="energyplus")`` stepped one control step
  (15 minutes, one exchange) at a time with a fixed action through ``step_and_maybe_reset``,
  the env's TensorDict work included (what ``make_env`` and the DQN use);
* ``env, T=1``: the same with ``step_minutes=1`` (what per-minute policies need).

It prints simulated minutes per second and the ratio to ``plain``; the last line is
``ratio <env, T=15 / plain>``.

Run: ``python benchmarks/energyplus_overhead.py [--preset four_zone] [--days 7]``
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.envs._energyplus_worker import SPIN_S
from torchrl_hvac.envs.energyplus import _Worker, epw_path, prepare_model
from torchrl_hvac.envs.energyplus_model import ASSETS
from torchrl_hvac.envs.period import MINUTES_PER_DAY


def timed_run(model: dict, weather: Path, folder: Path, name: str, setup=None) -> float:
    """Seconds of one ``run_energyplus`` of ``model``; ``setup(api, state)`` registers what
    the run needs (variables, callbacks) before it starts."""
    from pyenergyplus.api import EnergyPlusAPI

    path = folder / f"{name}.epJSON"
    path.write_text(json.dumps(model))
    api = EnergyPlusAPI()
    state = api.state_manager.new_state()
    api.runtime.set_console_output_status(state, False)
    if setup is not None:
        setup(api, state)
    started = time.perf_counter()
    code = api.runtime.run_energyplus(
        state, ["-d", str(folder / name), "-w", str(weather), str(path)]
    )
    elapsed = time.perf_counter() - started
    api.state_manager.delete_state(state)
    if code != 0:
        raise RuntimeError(f"the {name} EnergyPlus run failed with code {code}")
    return elapsed


def plain_run(model: dict, weather: Path, folder: Path) -> float:
    return timed_run(model, weather, folder, "plain")


def callback_run(env, model: dict, weather: Path, folder: Path) -> float:
    values = [v for _ in env.zones for v in (0.1, env.config.supply_air_temperature_c)]
    handles, rows = {}, []

    def setup(api, state):
        exchange = api.exchange
        get = exchange.api.getVariableValue
        for name, key in env._readings:
            exchange.request_variable(state, name, key)

        def warmup_complete(s):
            handles["readings"] = [exchange.get_variable_handle(s, *r) for r in env._readings]
            for actuator, value in zip(env._actuators, values, strict=True):
                exchange.set_actuator_value(s, exchange.get_actuator_handle(s, *actuator), value)

        def end(s):
            if "readings" in handles:
                rows.append([get(s, h) for h in handles["readings"]])

        api.runtime.callback_after_new_environment_warmup_complete(state, warmup_complete)
        api.runtime.callback_end_zone_timestep_after_zone_reporting(state, end)

    elapsed = timed_run(model, weather, folder, "callback", setup)
    if not rows:
        raise RuntimeError("the callback run read no minutes")
    return elapsed


def worker_run(env, model: dict, weather: Path, folder: Path, minutes: int) -> float:
    path = folder / "worker.epJSON"
    path.write_text(json.dumps(model))
    spec = {
        "model_path": str(path),
        "weather_path": str(weather),
        "output_dir": str(folder / "worker"),
        "actuators": env._actuators,
        "readings": env._readings,
        "start_temperatures": [(zone, 23.0) for zone in env.zones],
        "spin_s": SPIN_S,
    }
    values = [v for _ in env.zones for v in (0.1, env.config.supply_air_temperature_c)]
    worker = _Worker(SPIN_S)
    try:
        started = time.perf_counter()
        worker.start(spec, last_day=365)
        done = 0
        while done < minutes:
            block = min(env.config.control_step_minutes, minutes - done)
            worker.request(values, block)
            worker.collect()
            done += block
        elapsed = time.perf_counter() - started
    finally:
        worker.close()
    return elapsed


def env_run(preset: str, period: Period, step_minutes: int) -> float:
    env = make_building(
        preset, backend="energyplus", period=period, seed=0, step_minutes=step_minutes
    )
    try:
        started = time.perf_counter()
        td = env.reset()
        action = torch.ones(env.action_spec.shape, dtype=torch.int64)
        for _ in range(period.minutes // step_minutes - 1):  # the last step would reset
            _, td = env.step_and_maybe_reset(td.set("action", action))
        env.step(td.set("action", action))
        return time.perf_counter() - started
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--days", type=int, default=7)
    args = parser.parse_args()
    torch.set_num_threads(1)
    period = Period("08-01", args.days)
    minutes = period.minutes
    base = json.loads((ASSETS / f"{args.preset}.epJSON").read_text())
    model = prepare_model(base, period, period.start_days()[0], args.days)
    weather = epw_path(None)
    probe = make_building(args.preset, backend="energyplus", period=period, seed=0)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        timings = {
            "plain": plain_run(model, weather, folder),
            "callback": callback_run(probe, model, weather, folder),
            "worker": worker_run(probe, model, weather, folder, minutes),
        }
    probe.close()
    timings["env, T=15"] = env_run(args.preset, period, 15)
    timings["env, T=1"] = env_run(args.preset, period, 1)
    print(
        f"preset {args.preset}, {args.days} days ({minutes} minutes) from {period.start}, "
        f"warm-up included, {MINUTES_PER_DAY} timesteps per day"
    )
    print(f"{'run':>18} {'minutes/s':>10} {'/ plain':>8}")
    for name, seconds in timings.items():
        print(f"{name:>18} {minutes / seconds:>10,.0f} {timings['plain'] / seconds:>8.2f}")
    print(f"ratio {timings['plain'] / timings['env, T=15']:.2f}")


if __name__ == "__main__":
    main()
