"""The predictor's one-minute error by the minute of the control step, on a week the DQN drove.

The reports check the predictor at FTF's control steps (the last minute of each step, where the
airflow has not changed for a quarter-hour and repeating the last reading is hardest to beat);
issue 19 asks for it over every minute of the DQN's clean rollouts. This prints both, and the
minutes between, for the pair of ``--models`` and any predictors given to ``--compare``, beside
persistence (the window's newest reading)::

    python benchmarks/predictor_by_minute.py --preset four_zone --backend energyplus \\
        --models results/energyplus/models --compare OLD/four_zone_predictor.pt

The week is the one ``pretrain`` measures on (08-01 + 7 days, seed 1, the DQN of ``--models``),
windows of every minute of each day; about 20 s to record on EnergyPlus, a second per predictor.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from reanchor_offline import SHIPPED, dqn_week

from torchrl_hvac import keys
from torchrl_hvac.modules.checkpoint import load_checkpoint
from torchrl_hvac.trainers.data import windows

#: Minutes of the control step grouped as printed: the first minutes after an action, the
#: rest, and the step's last minute (what the reports' check reads).
GROUPS = {"minutes 1-5": range(1, 6), "minutes 6-14": range(6, 15), "last minute": (0,)}


def errors(net, week, step_minutes: int, k: int = 20):
    """``(prediction error, persistence error, minute of the step)`` over every minute."""
    samples = windows(week, k=k, stride=1)
    history = samples.get(keys.HISTORY_STATES).flatten(0, 1)
    truth = samples.get(keys.TRUE_TEMPERATURE).flatten(0, 1)
    n = truth.shape[-1]
    with torch.no_grad():
        predicted = torch.cat([net(chunk) for chunk in history.split(4096)])
    minute = (torch.arange(1, samples.shape[1] + 1) % step_minutes).repeat(samples.shape[0])
    return predicted - truth, history[:, -1, 1 : 1 + n] - truth, minute


def rmse(error: torch.Tensor) -> str:
    return "/".join(f"{v:.3f}" for v in error.pow(2).mean(0).sqrt().tolist())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--backend", default="rc")
    parser.add_argument("--models", default="", help="folder of the DQN and pair ('' = shipped)")
    parser.add_argument("--compare", default="", help="';'-separated predictor checkpoints")
    parser.add_argument("--step-minutes", type=int, default=15)
    args = parser.parse_args()
    torch.set_num_threads(1)
    models = Path(args.models) if args.models else SHIPPED
    week, predictor, _ = dqn_week(args.preset, models, args.backend)
    nets = {str(models / f"{args.preset}_predictor.pt"): predictor}
    for path in filter(None, args.compare.split(";")):
        nets[path] = load_checkpoint(path, kind="predictor")[0]
    print("RMSE in K per zone, clean week")
    for i, (name, net) in enumerate(nets.items()):
        error, last, minute = errors(net, week, args.step_minutes)
        rows = {"every minute": slice(None)} | {
            group: torch.isin(minute, torch.tensor(list(m))) for group, m in GROUPS.items()
        }
        print(name)
        for group, where in rows.items():
            line = f"  {group:>13}: predictor {rmse(error[where])}"
            if i == 0:
                line += f", persistence {rmse(last[where])}"
            print(line)


if __name__ == "__main__":
    main()
