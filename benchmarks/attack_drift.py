"""How far FTF's estimate of the attacked zone drifts while an attack runs, step by step.

FTF (the DQN behind the predictor and the selector) over August (seed 0, 3 replicas) under one
of the attack table's attacks (``torchrl_hvac.evaluation.sweep.ATTACKS``: 2-hour attacks on
zone 1, one every 8 hours on average), as ``reproduce --table attacks`` runs it. Over the
control steps of the attacked zone it prints the estimate's error against the true
temperature (mean and RMS) with and without the attack, the error by how many steps the
attack has run, and how often the zone ends a step above or below the band. A caught attack
leaves the zone to the predictor's free run; this shows how fast that run drifts, and to which
side. The rollout keeps every step, which makes it slow: 11–26 min for one zone on EnergyPlus
with other work on the 2 cores.

    python benchmarks/attack_drift.py --backend energyplus --preset single_zone --attack hold

``--models DIR`` measures other weights, e.g. an earlier commit's (``git show
REV:torchrl_hvac/pretrained/four_zone_qnet.pt > DIR/four_zone_qnet.pt``, and the pair).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

import torchrl_hvac
from torchrl_hvac import keys
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.evaluation.sweep import ATTACK_MINUTES, ATTACKS, fault_models

#: Where each backend's FTF parts are (the reports' ``--models``).
MODELS = {
    "rc": Path(torchrl_hvac.__file__).parent / "pretrained",
    "energyplus": Path(__file__).parents[1] / "results" / "energyplus" / "models",
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="energyplus", choices=tuple(MODELS))
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--attack", default="hold", choices=tuple(ATTACKS))
    parser.add_argument(
        "--models",
        type=Path,
        default=None,
        help="folder of P_qnet.pt, P_predictor.pt and P_selector.pt (default: the backend's)",
    )
    args = parser.parse_args()
    folder = args.models or MODELS[args.backend]
    parts = LearnedParts(
        **{name: folder / f"{args.preset}_{name}.pt" for name in ("qnet", "predictor", "selector")}
    )
    faults = fault_models(args.attack, ATTACK_MINUTES)
    out = evaluate("ftf", args.preset, faults, parts=parts, backend=args.backend, trajectory=True)
    trajectory = out["trajectory"]
    estimate = trajectory[keys.ESTIMATE_TEMPERATURE][..., 0].double()
    error = estimate - trajectory[keys.TRUE_TEMPERATURE][..., 0].double()
    attacked = trajectory[keys.SENSOR_FAULT][..., 0]
    after = trajectory["next", keys.TRUE_TEMPERATURE][..., 0].double()
    low, high = 19.0, 24.0
    print(f"FTF, {args.attack} attacks on zone 1, {args.preset} on {args.backend}, August:")
    print(f"  θ of the attacked zone {out['theta'][0]:.2f} %")
    for name, where in (("attacked", attacked), ("not attacked", ~attacked)):
        e = error[where]
        print(
            f"  {name}: {int(where.sum())} steps, estimate error mean {e.mean():+.3f} K, "
            f"RMS {e.pow(2).mean().sqrt():.3f} K; the zone ends the step above the band "
            f"{100 * (after[where] > high).double().mean():.2f} %, below it "
            f"{100 * (after[where] < low).double().mean():.2f} %"
        )
    # how many steps each attack has run at each step (0 where none runs)
    run = torch.zeros_like(error)
    for t in range(error.shape[-1]):
        previous = run[..., t - 1] if t else torch.zeros_like(run[..., 0])
        run[..., t] = torch.where(attacked[..., t], previous + 1, 0.0)
    # (two attacks back to back count as one long one; those few steps are left out)
    print("  by the step of the attack (1 = its first quarter-hour):")
    for step in range(1, int(run.max()) + 1):
        e = error[run == step]
        if e.numel() >= 10:
            print(
                f"    {step}: mean {e.mean():+.3f} K, RMS {e.pow(2).mean().sqrt():.3f} K, "
                f"n {e.numel()}"
            )


if __name__ == "__main__":
    main()
