"""How closely the HVAC meter pins each zone's temperature, on the DQN's clean week.

The meter check (:class:`~torchrl_hvac.transforms.MeterCheck`, ``Reanchor(meter_k=...)``)
reads the building's electric power as a second witness of the zone temperatures. This
records the week the DQN of ``--models`` drove (``--start`` + 7 days, seed 1; by default the
July validation week) and prints, for the nameplate model (:meth:`MeterModel.of`, and on
EnergyPlus the same convention from its airflow actuation's COP and fans) and for one
fitted by least squares on the week before (``--fit-start``, :meth:`MeterModel.fit`), and
for the one kept in the pair's report where it keeps one (``torchrl-hvac fit-meter``), the
meter's error (W) and the offset of a zone's reading it amounts to, were that zone alone to
blame (K), over the minutes its fan runs, and how often it runs::

    python benchmarks/meter_witness.py --preset four_zone
    python benchmarks/meter_witness.py --preset single_zone --backend energyplus \\
        --models results/energyplus/models

About 15-35 s on RC and 20-60 s on EnergyPlus on 2 cores, mostly recording the weeks.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from reanchor_offline import SHIPPED
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hvac import keys
from torchrl_hvac.envs import Period
from torchrl_hvac.envs.energyplus import EnergyPlusBuildingEnv
from torchrl_hvac.evaluation.pair_rule import pair_meter
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.dqn import actor_from_qnet, qnet_env_options
from torchrl_hvac.transforms import MeterModel, make_env

SERIES = (keys.SENSOR_TEMPERATURE, keys.AIRFLOW, keys.POWER)


def _nameplate(base) -> MeterModel:
    """The RC env's meter (:meth:`MeterModel.of`), or for EnergyPlus's airflow actuation the
    same convention from its ``control`` (c_p / COP, fan power, supply air): what
    ``MeterModel.of`` refuses there, to show by how much it is off."""
    if isinstance(base, EnergyPlusBuildingEnv):
        control = base.control
        return MeterModel.nameplate(
            control.cooling_cop,
            control.fan_power_w_per_kg_per_s,
            base.config.supply_air_temperature_c,
            base.n_zones,
        )
    return MeterModel.of(base)


def dqn_minutes(preset: str, backend: str, qnet, start: str, seed: int):
    """``(env's meter model, [7 · 1440, ...] minutes)`` of the week the DQN drove."""
    env = make_env(
        preset,
        backend,
        keep_minutes=True,
        period=Period(start, 7),
        seed=seed,
        **qnet_env_options(qnet, preset),
    )
    try:
        nameplate = _nameplate(env.base_env)
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            actor = actor_from_qnet(qnet, env)
            td = env.reset()
            rows = [td.select(*SERIES).unsqueeze(0)]
            for _ in range(7 * 1440 // env.base_env.step_minutes):
                td = env.step(actor(td))["next"]
                rows.append(td.get(keys.MINUTES).select(*SERIES))
    finally:
        env.close()
    return nameplate, torch.cat(rows, 0)


def report(name: str, model: MeterModel, minutes) -> None:
    """Prints the meter's error against ``model`` and what it means per zone."""
    t = minutes.get(keys.SENSOR_TEMPERATURE).double()
    u = minutes.get(keys.AIRFLOW).double()[1:]
    error = minutes.get(keys.POWER).double()[1:] - model.predict(u, model.mean_of(t[:-1], t[1:]))
    watts = 1000 * error[:, 0]
    print(
        f"{name}: meter error {watts.pow(2).mean().sqrt():.2f} W RMS, {watts.abs().max():.1f} max"
    )
    for zone in range(u.shape[-1]):
        on = u[:, zone] > 0
        offset = error[on, 0] / (u[on, zone] * model.gain_kw[zone])  # off the whole minute
        print(
            f"  zone {zone + 1}: fan on {100 * on.float().mean():.1f} % of minutes; the reading "
            f"offset it amounts to {offset.pow(2).mean().sqrt():.4f} K RMS, "
            f"{offset.abs().quantile(0.99):.4f} K at the 99th percentile",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--models", default="", help="folder of the DQN ('' = shipped)")
    parser.add_argument("--start", default="07-15")
    parser.add_argument("--fit-start", default="07-08", help="the week the fitted model is fit on")
    args = parser.parse_args()
    torch.set_num_threads(2)
    models = Path(args.models) if args.models else SHIPPED
    qnet, _ = load_checkpoint(models / f"{args.preset}_qnet.pt", kind="qnet")
    _, fit_on = dqn_minutes(args.preset, args.backend, qnet, args.fit_start, 0)
    nameplate, week = dqn_minutes(args.preset, args.backend, qnet, args.start, 1)
    print(f"{args.preset} ({args.backend}), {args.start} + 7 days as {models} drove them")
    report("nameplate", nameplate, week)
    report(f"fitted on {args.fit_start} + 7 days", MeterModel.fit(fit_on), week)
    kept = pair_meter(models / f"{args.preset}_selector.pt")
    if kept is not None:
        report("kept in the pair's report (fitted on its training days)", kept, week)


if __name__ == "__main__":
    main()
