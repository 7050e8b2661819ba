"""Wall time of the RC fault sweep on the local engine against Ray, in one run.

The grid is the one ``torchrl-hvac reproduce`` runs (both presets, both fault tables, every
controller: 88 cells) with the shipped weights, each cell ``--replicas`` buildings over
``--days`` days from August 1. It runs first on the local engine (a spawn process pool of
``--workers`` processes), then on a fresh local Ray instance with ``--workers`` CPUs (its start-up
included), each into its own scratch folder so nothing is reused, checks that both give the
same numbers, and prints both wall times and the ratio Ray / local.

Run: ``python benchmarks/sweep_engines.py [--days 31] [--workers 2]`` (needs the ray extra).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from torchrl_hvac import pretrained
from torchrl_hvac.evaluation.report import PRESETS, model_paths
from torchrl_hvac.evaluation.sweep import SweepSettings, grid, sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=int, default=31, help="days per cell from 08-01")
    parser.add_argument("--replicas", type=int, default=3, help="buildings per cell")
    parser.add_argument("--workers", type=int, default=2, help="processes / Ray CPUs")
    args = parser.parse_args()
    cells = grid(PRESETS)
    settings = SweepSettings(replicas=args.replicas, period_days=args.days)
    models = Path(pretrained.__file__).parent
    seconds, results = {}, {}
    with tempfile.TemporaryDirectory() as scratch:
        for engine in ("local", "ray"):
            started = time.perf_counter()
            records = sweep(
                cells,
                lambda preset: model_paths(models, preset),
                Path(scratch) / engine,
                settings,
                workers=args.workers,
                engine=engine,
                progress=False,
            )
            seconds[engine] = time.perf_counter() - started
            results[engine] = {name: record["result"] for name, record in records.items()}
            print(f"{engine:>5}: {len(cells)} cells in {seconds[engine]:.1f} s", flush=True)
    same = results["ray"] == results["local"]
    ratio = seconds["ray"] / seconds["local"]
    print(
        f"{len(cells)} cells × {args.replicas} buildings × {args.days} days, "
        f"{args.workers} workers: local {seconds['local'] / 60:.2f} min, "
        f"ray {seconds['ray'] / 60:.2f} min, ratio ray/local {ratio:.3f}; "
        f"identical results: {same}"
    )
    if not same:
        raise SystemExit("the engines disagree")


if __name__ == "__main__":
    main()
