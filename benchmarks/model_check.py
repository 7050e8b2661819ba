"""How often the predictor's free run strays past a threshold over a segment, on clean data.

The model check of :class:`~torchrl_hvac.transforms.closed_loop.Reanchor` (``check_minutes``,
``check_k``) distrusts a zone whose reading lies more than ``check_k`` from a shadow free run
of the predictor started at the segment's start; on a healthy sensor that happens only when
the free run itself errs that far. This records the week the DQN of ``--models`` drove
(``--start`` + 7 days, seed 1; by default the July validation week), runs the folder's
predictor free for ``S`` minutes from every ``S``-th minute, one zone free at a time
(:func:`~torchrl_hvac.trainers.free_run.free_runs`), and prints the quantiles of the error at
the segment's end and, for each threshold, the false alarms a zone would see a day if it were
tested there, beside how far a 1 K-per-hour ramp moves in the same segment::

    python benchmarks/model_check.py --preset four_zone --segments 15,30,45,60

Under a minute on an idle 2-core machine on RC (mostly recording the week).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from reanchor_offline import SHIPPED, dqn_week

from torchrl_hvac.trainers.closed_loop import pieces, trajectory_rows
from torchrl_hvac.trainers.free_run import free_runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--models", default="", help="folder of the DQN and pair ('' = shipped)")
    parser.add_argument("--start", default="07-15")
    parser.add_argument("--segments", default="15,30,45,60", help="segment lengths, minutes")
    parser.add_argument("--thresholds", default="0.2,0.3,0.4,0.5", help="check_k values, K")
    args = parser.parse_args()
    torch.set_num_threads(2)
    models = Path(args.models) if args.models else SHIPPED
    week, predictor, _ = dqn_week(args.preset, models, args.backend, start=args.start)
    rows = trajectory_rows(pieces(week, 8))
    thresholds = [float(h) for h in args.thresholds.split(",")]
    for minutes in (int(m) for m in args.segments.split(",")):
        _, each, error = free_runs(predictor, rows, k=20, minutes=minutes, every=minutes)
        end = error[each >= 0, -1]  # one zone free per run; NaN in the zones that read
        end = end[~end.isnan()].abs()
        q = torch.quantile(end, torch.tensor([0.5, 0.9, 0.99])).tolist()
        alarms = ", ".join(
            f"{h:g} K: {(end > h).float().mean().item() * 1440 / minutes:.2f}" for h in thresholds
        )
        print(
            f"{minutes:3d} min ({end.numel()} runs): |error| median {q[0]:.3f}, 90 % {q[1]:.3f}, "
            f"99 % {q[2]:.3f} K; a 1 K/h ramp moves {minutes / 60:.2f} K; "
            f"false alarms per zone-day at {alarms}",
            flush=True,
        )


if __name__ == "__main__":
    main()
