"""Where the predictor's free run drifts: by time of day and by day, on the week its DQN drove.

A zone whose readings the closed loop rejects runs on the predictor's own outputs
(:mod:`torchrl_hvac.trainers.free_run`). This records the week the DQN of ``--models`` drove
(by default 08-01 + 7 days, seed 1, the week ``pretrain`` reports on), runs
:func:`~torchrl_hvac.trainers.free_run.free_run_error`'s free runs
(:func:`~torchrl_hvac.trainers.free_run.free_runs`: every 97 minutes, one zone free at a time,
120 minutes) for the folder's predictor and for each predictor checkpoint of
``--compare``, and prints the RMSE and mean error after 15 / 30 / 60 / 120 minutes, then the
120-minute error by the hour the run starts (3-hour bins) and by day, with the mean airflow,
outdoor temperature and the longest fan-off stretch of each, so that a drift can be traced to
the weather or the controller's habits::

    python benchmarks/free_run_drift.py --backend energyplus --preset single_zone \\
        --models results/energyplus/models --compare OLD/single_zone_predictor.pt

``--compare persistence`` runs the trivial free run beside them: each zone's last
temperature held (after two hours it is off by what the zone moved, which the DQN's cycling
bounds). ``--start``, ``--days`` and ``--seed`` take other days the DQN drives (e.g. ``--start 07-09
--days 6 --seed 50``, six July days after the training ones).

15-30 s on 2 cores on EnergyPlus (mostly the week's recording), a few seconds on RC.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from reanchor_offline import SHIPPED, dqn_week

from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.closed_loop import trajectory_rows
from torchrl_hvac.trainers.free_run import (
    REPORT_MINUTES,
    START_EVERY_MINUTES,
    Persistence,
    free_runs,
)

MINUTES = REPORT_MINUTES[-1]


def longest_off(airflow: torch.Tensor) -> int:
    """The longest run of minutes with every zone's airflow under 1 %."""
    best = run = 0
    for off in (airflow < 0.01).all(-1).tolist():
        run = run + 1 if off else 0
        best = max(best, run)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--models", default="", help="folder of the DQN and pair ('' = shipped)")
    parser.add_argument(
        "--compare",
        default="",
        help="';'-separated predictor checkpoints to run beside it ('persistence': the "
        "newest temperature held)",
    )
    parser.add_argument("--start", default="08-01", help="the first day the DQN drives, MM-DD")
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--seed", type=int, default=1, help="day i runs with seed + i")
    args = parser.parse_args()
    torch.set_num_threads(2)
    models = Path(args.models) if args.models else SHIPPED
    week, predictor, _ = dqn_week(
        args.preset, models, args.backend, args.start, args.days, args.seed
    )
    nets = {str(models / f"{args.preset}_predictor.pt"): predictor}
    for path in filter(None, args.compare.split(";")):
        if path == "persistence":
            nets[path] = Persistence(predictor.config.n_zones)
        else:
            nets[path] = load_checkpoint(path, kind="predictor")[0]
    # [days, 1441, 2 + 2n]: the week by day, the pieces the runs start in (as free_run_error's)
    day_rows = trajectory_rows(week)
    days = day_rows.shape[0]
    for path, net in nets.items():
        net = net.eval()
        k = predictor.config.k
        seg, each, error = free_runs(net, day_rows, k=k, minutes=MINUTES, every=START_EVERY_MINUTES)
        one = each >= 0
        seg, zone = seg[one], each[one]
        # the free zone's error of each run [S, T]
        error = error[one].gather(2, zone[:, None, None].expand(-1, MINUTES, 1))[..., 0]
        rows = seg[:, k:]
        n = (seg.shape[-1] - 2) // 2
        print(f"\n{path}: {len(error)} runs (one zone free at a time)")
        for m in REPORT_MINUTES:
            e = error[:, m - 1]
            print(
                f"  after {m:3d} min: RMSE {e.pow(2).mean().sqrt():.3f} K, mean {e.mean():+.3f} K"
            )
        last = error[:, -1]
        if n > 1:
            by_zone = ", ".join(
                f"zone {z + 1} {last[zone == z].pow(2).mean().sqrt():.3f} K "
                f"(mean {last[zone == z].mean():+.2f})"
                for z in range(n)
            )
            print(f"  after 120 min, by the zone run free: {by_zone}")
        hour = rows[:, 0, 0]
        airflow = rows[..., 2 + n :].mean((1, 2))
        outdoor = rows[..., 1 + n].mean(1)
        print("  after 120 min, by the hour the run starts:")
        for low in range(0, 24, 3):
            at = (hour >= low) & (hour < low + 3)
            if at.any():
                e = last[at]
                print(
                    f"    {low:02d}-{low + 3:02d} h: {int(at.sum()):3d} runs, RMSE "
                    f"{e.pow(2).mean().sqrt():.2f} K, mean {e.mean():+.2f} K, airflow "
                    f"{airflow[at].mean():.2f}, outdoor {outdoor[at].mean():.1f} C"
                )
        print("  after 120 min, by day (the runs of each of the week's days):")
        per_day = last.reshape(n, days, -1).transpose(0, 1).reshape(days, -1)
        for day in range(days):
            e = per_day[day]
            print(
                f"    day {day}: RMSE {e.pow(2).mean().sqrt():.2f} K, mean {e.mean():+.2f} K; "
                f"outdoor min {day_rows[day, :, 1 + n].min():.1f} C, longest fan-off "
                f"{longest_off(day_rows[day, :, 2 + n :])} min"
            )


if __name__ == "__main__":
    main()
