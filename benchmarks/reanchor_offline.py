"""The closed-loop estimate under re-anchoring rules, offline, on a week the DQN drove.

Where :mod:`reanchor_attacks` runs FTF in control (the DQN acts on the estimate), this plays
the closed loop over a recorded clean week with faults added (actions fixed, as
``pretrain``'s ``dqn_week`` report does), so a rule is judged in seconds rather than minutes,
on RC or EnergyPlus::

    python benchmarks/reanchor_offline.py --preset single_zone --backend energyplus \\
        --models results/energyplus/models --rules "shipped;raw_k=0.1" --plausible "15:30;none"

It prints, per fault setting, rule and range check (``--plausible``: the band of
:func:`~torchrl_hvac.transforms.closed_loop.clean_minutes`, ``none`` for none), the mean over
zones of the estimate's RMSE (K), the share of healthy readings rejected and the share of
faulty minutes let through more than 1 K off
(:func:`~torchrl_hvac.trainers.closed_loop.closed_loop_quality`). The week is the one
``pretrain`` measures on (08-01 + 7 days, seed 1, the DQN of ``--models`` or the shipped one),
about a minute to record on EnergyPlus; each row takes 5-15 s on RC and 10-20 s on EnergyPlus.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from reanchor_attacks import rule_of

from torchrl_hvac.evaluation.sweep import ATTACKS
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.closed_loop import closed_loop_quality
from torchrl_hvac.trainers.data import collect_mix, with_faults
from torchrl_hvac.transforms import ContinuousFault, IIDFault


def settings() -> dict:
    """Fault setting name -> fresh fault models (attacks on every zone, one every 4 hours)."""
    return {
        "clean": lambda: [],
        "iid0.4": lambda: [IIDFault(0.4)],
        "iid0.8": lambda: [IIDFault(0.8)],
        "continuous5": lambda: [ContinuousFault(0.1, 5)],
        **{name: lambda m=model: [m(1 / 240, 120)] for name, model in ATTACKS.items()},
    }


def band_of(text: str) -> tuple[float, float] | None:
    """A range check from ``low:high`` (°C), or ``None`` for ``none``."""
    if text == "none":
        return None
    low, _, high = text.partition(":")
    return float(low), float(high)


#: The package's shipped weights.
SHIPPED = Path(__file__).parents[1] / "torchrl_hvac" / "pretrained"


def dqn_week(
    preset: str,
    models: Path = SHIPPED,
    backend: str = "rc",
    start: str = "08-01",
    days: int = 7,
    seed: int = 1,
):
    """``(week, predictor, selector)``: the days the DQN of ``models`` drove (by default
    08-01 + 7 days, seed 1, the week ``pretrain`` reports on; printed with the seconds it took
    to record) and the folder's predictor and selector."""
    qnet = models / f"{preset}_qnet.pt"
    started = time.perf_counter()
    week = collect_mix(
        preset, "dqn", start, days, seed=seed, backend=backend, qnet=qnet, progress=False
    )
    seconds = time.perf_counter() - started
    print(
        f"{preset} ({backend}), {start} + {days} days (seed {seed}) as {qnet} drove them "
        f"({seconds:.0f} s to record)"
    )
    predictor = load_checkpoint(models / f"{preset}_predictor.pt", kind="predictor")[0]
    selector = load_checkpoint(models / f"{preset}_selector.pt", kind="selector")[0]
    return week, predictor, selector


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--models", default="", help="folder of the pair ('' = the shipped)")
    parser.add_argument("--rules", default="shipped;raw_k=0.1", help="';'-separated rules")
    parser.add_argument(
        "--plausible",
        default="15:30;none",
        help="';'-separated range checks, low:high degC or 'none' (each rule runs with each)",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    models = Path(args.models) if args.models else SHIPPED
    week, predictor, selector = dqn_week(args.preset, models, args.backend)
    for name, make in settings().items():
        faulty = with_faults(week, *make(), seed=1) if name != "clean" else week
        cells = []
        for text in args.rules.split(";"):
            for band in args.plausible.split(";"):
                q = closed_loop_quality(
                    selector,
                    predictor,
                    faulty,
                    k=20,
                    reanchor=rule_of(text),
                    plausible_c=band_of(band),
                )
                mean = {key: sum(v) / len(v) for key, v in q.items()}
                cells.append(
                    f"{text or 'shipped'} [{band}] est {mean['estimate_rmse']:.3f} K, healthy "
                    f"rejected {mean['rejected_healthy']:.3f}, let through "
                    f"{mean['let_through']:.4f}"
                )
        print(f"{name:>12}: " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
