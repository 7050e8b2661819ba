"""The open-loop (paper) and the closed-loop estimators on the same faulty week, and the
ablations behind the closed loop's design, in one run.

Every number is an estimate RMSE against the true temperature over every minute of the August
week (seed 1, which training never sees) of a preset's ON-OFF trajectory, per zone:

1. ``open`` against ``closed``: the paper's stack (the predictor on the raw sensor window,
   :func:`~torchrl_hvac.trainers.selector.selection_quality` on every minute's window) and the
   closed-loop history with re-anchoring
   (:func:`~torchrl_hvac.trainers.closed_loop.closed_loop_quality`), and the ratio;
2. predictor drift: each predictor in the closed loop with the *ideal* selector (which knows
   the faults: :func:`~torchrl_hvac.trainers.closed_loop.closed_loop_windows`), so only the
   predictor's own errors compound;
3. the selector in the closed loop: the closed-loop pair, the closed-loop predictor with the
   open-loop selector, each with and without re-anchoring;
4. with ``--grid``, the re-anchoring settings on a July validation week (07-15, seed 2), where
   the default was picked.

By default the closed-loop pair is the shipped one; the open-loop pair is the one made by
``torchrl-hvac pretrain --open-loop --out DIR`` (or the weights shipped before the closed loop,
``git show 830d4e8:torchrl_hvac/pretrained/four_zone_predictor.pt``).

Run: ``python benchmarks/estimator_quality.py --open DIR/four_zone_predictor.pt
DIR/four_zone_selector.pt [--preset four_zone] [--grid]`` (about 3 min on 2 cores).
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_hvac import keys, pretrained
from torchrl_hvac.envs import Period, make_building
from torchrl_hvac.modules import OnOffController, load_checkpoint
from torchrl_hvac.trainers.closed_loop import closed_loop_quality, closed_loop_windows
from torchrl_hvac.trainers.data import collect, windows, with_faults
from torchrl_hvac.trainers.selector import selection_quality
from torchrl_hvac.transforms import ContinuousFault, IIDFault
from torchrl_hvac.transforms.closed_loop import Reanchor

SETTINGS = {
    "clean": [],
    "IID p=0.3": [IIDFault(0.3)],
    "IID p=0.6": [IIDFault(0.6)],
    "IID p=0.8": [IIDFault(0.8)],
    "continuous w=5": [ContinuousFault(0.1, 5)],
}
GRID = [(20, 3, 0.25), (20, 4, 0.25), (20, 5, 0.25), (20, 4, 0.15), (20, 4, 0.4), (30, 4, 0.25)]
GRID += [(30, 5, 0.25), (30, 5, 0.4), (40, 6, 0.3), (20, 3, 0.15)]


def _zones(values) -> str:
    return " ".join(f"{v:.3f}" for v in values)


def _week(preset: str, start: str, seed: int):
    env = make_building(preset, period=Period(start, 7), seed=seed, step_minutes=1)
    return collect(env, OnOffController(env.n_zones), 7 * 1440, progress=False)


def ideal_selector_rmse(predictor, trajectory, models, k: int) -> list[float]:
    """RMSE per zone of the closed loop whose selector knows the faults."""
    visited = closed_loop_windows(predictor, trajectory, [models], k=k, stride=1)
    truth = visited.get(keys.TRUE_TEMPERATURE)
    fault = visited.get(keys.SENSOR_FAULT)
    estimate = torch.where(fault, visited.get(keys.PROPOSAL_PREDICTED), truth)
    return (estimate - truth).pow(2).mean(0).sqrt().tolist()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--open", nargs=2, required=True, metavar=("PREDICTOR", "SELECTOR"))
    parser.add_argument("--closed", nargs=2, metavar=("PREDICTOR", "SELECTOR"))
    parser.add_argument("--grid", action="store_true", help="also the re-anchoring grid")
    args = parser.parse_args()
    torch.set_num_threads(2)
    open_pair = [load_checkpoint(path)[0] for path in args.open]
    if args.closed:
        closed_pair = [load_checkpoint(path)[0] for path in args.closed]
    else:
        closed_pair = [pretrained.load(args.preset, p) for p in ("predictor", "selector")]
    k = closed_pair[0].config.k
    clean = _week(args.preset, "08-01", 1)
    weeks = {name: with_faults(clean, *m, seed=1) if m else clean for name, m in SETTINGS.items()}

    print(f"{args.preset}, August week, seed 1; estimate RMSE (K)")
    print("\n1. open (paper) against closed loop, mean over zones")
    print(f"{'faults':>16} {'open':>8} {'closed':>8} {'closed/open':>12} {'s':>5}")
    for name, week in weeks.items():
        started = time.perf_counter()
        predictor, selector = open_pair
        opened = selection_quality(selector, predictor, windows(week, k=k, stride=1))
        closed = closed_loop_quality(closed_pair[1], closed_pair[0], week, k=k)
        a = sum(opened["estimate_rmse"]) / len(opened["estimate_rmse"])
        b = sum(closed["estimate_rmse"]) / len(closed["estimate_rmse"])
        seconds = time.perf_counter() - started
        print(f"{name:>16} {a:>8.3f} {b:>8.3f} {b / a:>12.2f} {seconds:>5.0f}")

    print("\n2. predictor drift: the ideal selector, per zone")
    for name in ("IID p=0.3", "IID p=0.8"):
        for label, predictor in (("open-loop", open_pair[0]), ("closed-loop", closed_pair[0])):
            rmse = ideal_selector_rmse(predictor, clean, SETTINGS[name], k)
            print(f"{name:>16} {label + ' predictor':>24} {_zones(rmse)}")

    print("\n3. the selector in the closed loop (closed-loop predictor), per zone")
    for name in ("IID p=0.3", "IID p=0.8"):
        for label, selector in (("closed-loop", closed_pair[1]), ("open-loop", open_pair[1])):
            for anchor in (Reanchor(), None):
                quality = closed_loop_quality(
                    selector, closed_pair[0], weeks[name], k=k, reanchor=anchor
                )
                tag = f"{label} selector, {'re-anchoring' if anchor else 'no re-anchoring'}"
                print(f"{name:>16} {tag:>40} {_zones(quality['estimate_rmse'])}")

    if args.grid:
        july = _week(args.preset, "07-15", 2)
        faulty = {
            name: with_faults(july, *SETTINGS[name], seed=3)
            for name in ("IID p=0.3", "IID p=0.8", "continuous w=5")
        }
        print("\n4. re-anchoring on the July validation week: mean / worst zone")
        for minutes, agree, tolerance in GRID:
            rule = Reanchor(minutes, agree, tolerance)
            cells = []
            for name, week in faulty.items():
                rmse = closed_loop_quality(closed_pair[1], closed_pair[0], week, k=k, reanchor=rule)
                values = rmse["estimate_rmse"]
                cells.append(f"{name} {sum(values) / len(values):.3f}/{max(values):.3f}")
            print(f"  minutes={minutes} agree={agree} tolerance={tolerance}: " + " | ".join(cells))


if __name__ == "__main__":
    main()
