"""The ``torchrl-hvac`` command line.

Each subcommand's settings are one documented dataclass; its fields are the flags (``--days``),
their ``help`` metadata the help text, and their defaults the defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import torch

import torchrl_hvac


@dataclass
class DemoSettings:
    """Run the embedded four-zone RC building for one August week under an ON-OFF thermostat."""

    preset: str = field(default="four_zone", metadata={"help": "building preset"})
    start: str = field(default="08-01", metadata={"help": "first day, MM-DD"})
    days: int = field(default=7, metadata={"help": "number of simulated days"})
    seed: int = field(default=0, metadata={"help": "seed of the env's generator"})
    out: Path = field(default=Path("demo-output"), metadata={"help": "folder for the figure"})


def demo(settings: DemoSettings) -> int:
    from torchrl_hvac.envs import Period, make_building
    from torchrl_hvac.evaluation import KPIs, kpi_table, plot_zone_temperatures
    from torchrl_hvac.modules import OnOffController

    period = Period(start=settings.start, days=settings.days)
    env = make_building(settings.preset, period=period, seed=settings.seed)
    policy = OnOffController(env.n_zones, levels=env.config.airflow_levels)
    started = time.perf_counter()
    with torch.no_grad():
        trajectory = env.rollout(period.minutes, policy, break_when_any_done=False)
    elapsed = time.perf_counter() - started
    kpis = {"onoff, no faults": KPIs.from_tensordict(trajectory[-1]["next"])}
    print(
        f"{settings.preset}, {settings.days} days from {settings.start}, weather "
        f"{env.weather.name}, {period.minutes} simulated minutes in {elapsed:.1f} s"
    )
    print(kpi_table(kpis))
    band = (env.config.comfort_low_c, env.config.comfort_high_c)
    figure = plot_zone_temperatures(
        {label: trajectory for label in kpis},
        settings.out / f"{settings.preset}_onoff.png",
        comfort_band_c=band,
        title=f"{settings.preset}: ON-OFF thermostat, {settings.days} days from {settings.start}",
    )
    print(f"figure: {figure}")
    return 0


COMMANDS: dict[str, tuple[type, Callable[[object], int]]] = {
    "demo": (DemoSettings, demo),
}


def _add_settings(parser: argparse.ArgumentParser, settings_type: type) -> None:
    hints = typing.get_type_hints(settings_type)
    for f in dataclasses.fields(settings_type):
        parser.add_argument(
            "--" + f.name.replace("_", "-"),
            type=hints[f.name],
            default=f.default,
            help=f"{f.metadata.get('help', '')} (default: {f.default})",
        )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="torchrl-hvac",
        description="Sensor fault-tolerant HVAC control with TorchRL.",
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {torchrl_hvac.__version__}"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (settings_type, _) in COMMANDS.items():
        _add_settings(
            sub.add_parser(name, help=settings_type.__doc__, description=settings_type.__doc__),
            settings_type,
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    settings_type, run = COMMANDS[args.command]
    values = {f.name: getattr(args, f.name) for f in dataclasses.fields(settings_type)}
    try:
        return run(settings_type(**values))
    except ValueError as err:
        print(f"torchrl-hvac {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
