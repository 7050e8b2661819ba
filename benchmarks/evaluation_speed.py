"""Wall time of the evaluation work the reproduction is made of, on the control-step env.

* ``ftf``: one FTF evaluation cell, the shipped four-zone DQN behind the shipped predictor
  and selector, IID faults p = 0.4, August (31 days), 3 replicas batched, on one thread;
  for scale it also times the ``onoff`` cell of the same grid (per-minute, T = 1);
* ``--sweep``: the whole RC fault sweep of ``torchrl-hvac reproduce`` (88 cells: both presets,
  both fault tables, every controller) with the shipped weights on ``--workers`` processes,
  into a scratch folder so that nothing is reused.

Targets of the control-step issue: the FTF cell in <= 5 s on one thread, the 88-cell sweep in
<= 8 minutes on 2 cores.

Run: ``python benchmarks/evaluation_speed.py [--sweep] [--workers 2]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from torchrl_hvac import pretrained
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.evaluation.report import PRESETS, model_paths
from torchrl_hvac.evaluation.sweep import SweepSettings, grid, sweep
from torchrl_hvac.transforms import IIDFault


def time_cell(controller: str) -> float:
    parts = LearnedParts(**{p: pretrained.load("four_zone", p) for p in pretrained.PARTS})
    started = time.perf_counter()
    evaluate(controller, "four_zone", [IIDFault(0.4)], parts=parts, replicas=3)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", action="store_true", help="also time the 88-cell sweep")
    parser.add_argument("--workers", type=int, default=2, help="sweep processes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, 1 thread; August, 3 replicas, four zones, IID p = 0.4")
    for controller in ("ftf", "onoff"):
        seconds = time_cell(controller)
        print(f"{controller:>6} cell: {seconds:6.2f} s")
        if controller == "ftf":
            print(f"ftf target <= 5 s: {'met' if seconds <= 5.0 else 'missed'}")
    if not args.sweep:
        return
    cells = grid(PRESETS)
    models = Path(pretrained.__file__).parent
    with tempfile.TemporaryDirectory() as scratch:
        started = time.perf_counter()
        sweep(
            cells,
            lambda preset: model_paths(models, preset),
            Path(scratch),
            SweepSettings(),
            workers=args.workers,
            progress=True,
        )
        seconds = time.perf_counter() - started
    print(
        f"sweep: {len(cells)} cells on {args.workers} workers in {seconds / 60:.2f} min "
        f"(target <= 8 min: {'met' if seconds <= 480 else 'missed'})"
    )


if __name__ == "__main__":
    main()
