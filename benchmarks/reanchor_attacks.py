"""FTF under the paper's faults and the plausible attacks, one re-anchoring rule at a time.

The table behind the closed loop's re-anchoring rule (docs/predictor.md, "Plausible attacks
and the re-anchoring rule"): the shipped DQN behind the shipped predictor and selector on the
July validation week (07-15 to 07-21; August is the test month), θ per zone (%), cost and the
detection metrics, for each rule given::

    python benchmarks/reanchor_attacks.py --preset single_zone
    python benchmarks/reanchor_attacks.py --preset four_zone --rules "before;shipped" \\
        --scenarios clean,hold,adversarial

A rule is ``before`` (no flat-line rule), ``shipped`` (``Reanchor()``) or ``Reanchor`` keyword
arguments (``"flat_k=0.01,flat_minutes=0"``, ``Reanchor.parse``; ``"margin_k=0.1"`` adds the
controller's margin). About 25 s per scenario and rule on 2 cores (75 s on EnergyPlus).
``--models DIR`` puts another predictor and selector (``pretrain --out DIR``) behind the
shipped DQN, or behind the folder's own DQN where it holds one (``--models
results/energyplus/models --backend energyplus``); ``--controller mpc_ftf`` puts the tables'
MPC (perfect forecasts, 5 levels) behind the loop instead of the DQN. ``--flatness`` first
prints how often a healthy reading is a flat line: the share of 10-minute windows of the
DQN's fault-free week whose readings move less than 0.001 K and 0.01 K; ``--repeats`` how
often one repeats an earlier stretch (the replay check's false alarms): the share of
fault-free minutes whose reading and the 4 before it lie within 1e-3 K (and 1e-4 K) of the
readings of one lag earlier.

``--reuse`` takes the rows of the table the pair's report keeps (below) instead of running
those rules again, where they were measured on the same days and scenarios. ``--adopt`` then
chooses among the rules by the rule fixed in advance
(:func:`torchrl_hvac.evaluation.pair_rule.adopt`: the first rule is the baseline; of the others
whose θ without faults rises by at most 0.05 pp and under every fault by at most 0.1 pp, the
lowest held-value θ, or the lowest θ under the scenario ``--aim`` names) and keeps the choice,
with this table, in the pair's report, where ``torchrl-hvac evaluate`` and the reports read it
(it needs the scenarios ``clean`` and ``hold``, or the aim)::

    python benchmarks/reanchor_attacks.py --preset single_zone --rules \
        "shipped;margin_k=0.1,margin_k_per_hour=0.4,margin_max_k=0.8" \
        --scenarios clean,iid0.8,continuous5,hold --adopt
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import torch

from torchrl_hvac._io import versions
from torchrl_hvac.envs import Period
from torchrl_hvac.evaluation import LearnedParts, evaluate
from torchrl_hvac.evaluation.pair_rule import AIM, adopt, pair_meter, write_pair_rule
from torchrl_hvac.evaluation.report import MPC_AIRFLOW_LEVELS, model_paths
from torchrl_hvac.evaluation.sweep import ATTACK_MINUTES, ATTACK_P, ATTACK_ZONES, ATTACKS
from torchrl_hvac.transforms import ContinuousFault, IIDFault
from torchrl_hvac.transforms.closed_loop import Reanchor

RULES = {"before": "flat_k=0.0,flat_minutes=0", "shipped": ""}


def scenarios() -> dict:
    """Scenario name -> a function making fresh fault models."""
    out = {
        "clean": lambda: [],
        "iid0.8": lambda: [IIDFault(0.8)],
        "continuous5": lambda: [ContinuousFault(0.1, 5)],
    }
    for name, model in ATTACKS.items():
        out[name] = lambda model=model: [model(ATTACK_P, ATTACK_MINUTES, zones=ATTACK_ZONES)]
    return out


def rule_of(text: str) -> Reanchor:
    """A :class:`Reanchor` from a rule name or ``key=value`` pairs."""
    return Reanchor.parse(RULES.get(text, text))


def flatness(readings: torch.Tensor, minutes: int = 10) -> None:
    """Prints, per zone, the share of ``minutes``-long windows of fault-free ``readings``
    (``[replicas, minutes, zones]``, :func:`fault_free_readings`) that move less than 0.001 K
    and 0.01 K."""
    windows = readings.unfold(1, minutes, 1)  # [replicas, windows, zones, minutes]
    spread = windows.amax(-1) - windows.amin(-1)
    for threshold in (0.001, 0.01):
        shares = ", ".join(f"{100 * v:.1f}" for v in (spread < threshold).float().mean((0, 1)))
        print(f"{minutes}-minute windows moving < {threshold} K, per zone: {shares} %")


def repeats(readings: torch.Tensor, run: int = 5) -> None:
    """Prints, per zone, the share of fault-free minutes (``readings`` as for
    :func:`flatness`) whose reading and the ``run − 1`` before it repeat, within 1e-3 K and
    1e-4 K, the readings of one lag earlier, for lags from 2, 60 or 1440 minutes to a day:
    what the replay check (``Reanchor`` ``replay_minutes=1440``, ``replay_from_minutes``)
    would reject on a healthy sensor."""
    longest = 1440
    for tolerance_k in (1e-3, 1e-4):
        flagged = {lag: torch.zeros_like(readings, dtype=torch.bool) for lag in (2, 60, 1440)}
        for lag in range(2, longest + 1):
            same = (readings[:, lag:] - readings[:, :-lag]).abs() <= tolerance_k
            ends = same.unfold(1, run, 1).all(-1)  # a run ending at minute lag + run − 1 + i
            for shortest, mask in flagged.items():
                if lag >= shortest:
                    mask[:, lag + run - 1 :] |= ends
        for shortest, mask in flagged.items():
            shares = ", ".join(f"{100 * v:.3f}" for v in mask.float().mean((0, 1)))
            print(
                f"minutes repeating, for {run} minutes within {tolerance_k:g} K, the readings "
                f"of one lag in {shortest}-{longest} min, per zone: {shares} %"
            )


@torch.no_grad()
def fault_free_readings(preset: str, period: Period, backend: str, qnet: str) -> torch.Tensor:
    """``[3, minutes, zones]``: the readings of ``period`` without faults, the DQN of the
    checkpoint ``qnet`` in control."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from torchrl_hvac.modules.checkpoint import load_checkpoint
    from torchrl_hvac.trainers.dqn import actor_from_qnet, qnet_env_options
    from torchrl_hvac.transforms import make_env

    net, _ = load_checkpoint(qnet, kind="qnet")
    options = qnet_env_options(net, preset)
    env = make_env(
        preset, backend, period=period, seed=0, batch_size=(3,), keep_minutes=True, **options
    )
    actor = actor_from_qnet(net, env)
    steps = period.minutes // env.base_env.step_minutes
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(steps, actor, break_when_any_done=False)
    readings = rollout["next", "minutes", "sensor", "zone_temperature"]
    return readings.reshape(readings.shape[0], -1, readings.shape[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--rules", default="before;shipped", help="';'-separated rules")
    parser.add_argument("--scenarios", default=",".join(scenarios()))
    parser.add_argument("--start", default="07-15")
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--flatness", action="store_true", help="print flat-line shares first")
    parser.add_argument(
        "--repeats", action="store_true", help="print how often healthy readings repeat first"
    )
    parser.add_argument(
        "--models",
        default="",
        help="folder of the predictor and selector, and of the DQN if it holds one "
        "('' = the shipped)",
    )
    parser.add_argument("--backend", default="rc", help="simulator (rc, energyplus)")
    parser.add_argument(
        "--controller",
        default="ftf",
        choices=("ftf", "mpc_ftf"),
        help="the controller behind the closed loop: the DQN (ftf) or the tables' MPC (mpc_ftf)",
    )
    parser.add_argument(
        "--adopt",
        action="store_true",
        help="choose a rule (the first is the baseline) and keep it in the pair's report",
    )
    parser.add_argument(
        "--aim",
        default=AIM,
        help=f"with --adopt, the scenario whose θ picks among the passing rules ({AIM!r})",
    )
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="take the θ of rules the pair's report already keeps in its table (measured on "
        "the same days, backend, controller and scenarios) instead of running them again",
    )
    args = parser.parse_args()
    torch.set_num_threads(1)
    shipped = Path(__file__).parents[1] / "torchrl_hvac" / "pretrained"
    parts = model_paths(shipped, args.preset)
    if args.models:  # another predictor and selector, behind the folder's DQN or the shipped
        own = model_paths(Path(args.models), args.preset)
        parts.update({k: v for k, v in own.items() if k != "qnet" or Path(v).exists()})
    if args.flatness or args.repeats:  # one fault-free rollout for both
        readings = fault_free_readings(
            args.preset, Period(args.start, args.days), args.backend, parts["qnet"]
        )
        if args.flatness:
            flatness(readings)
        if args.repeats:
            repeats(readings)
    known = scenarios()
    chosen = [s.strip() for s in args.scenarios.split(",") if s.strip()]
    unknown = [s for s in chosen if s not in known]
    if unknown:
        parser.error(f"unknown scenarios {unknown}; expected some of {list(known)}")
    rules = [text.strip() for text in args.rules.split(";")]
    if args.adopt and (not {"clean", args.aim} <= set(chosen) or len(rules) < 2):
        parser.error(f"--adopt needs the scenarios clean and {args.aim}, and two rules or more")
    for text in rules:
        rule_of(text)  # a bad rule fails before the first run
    print(
        f"{args.controller} on {args.preset} ({args.backend}), {args.start} + {args.days} "
        f"days, 3 replicas, seed 0, DQN {parts['qnet']}, predictor and selector from "
        f"{Path(parts['selector']).parent}"
    )
    table: dict[str, dict[str, float]] = {}  # rule -> scenario -> θ (the attacked zone's)
    kept = kept_table(parts["selector"], args, chosen) if args.reuse else {}
    for text in rules:
        if text in kept:
            table[text] = kept[text]
            shown = ", ".join(f"{name} {theta:.2f}" for name, theta in kept[text].items())
            print(f"{text:>12}: θ {shown} % (kept in the pair's report, not rerun)")
            continue
        rule = rule_of(text)
        for name in chosen:
            started = time.perf_counter()
            out = evaluate(
                args.controller,
                args.preset,
                known[name](),
                parts=LearnedParts(**parts),
                period=Period(args.start, args.days),
                backend=args.backend,
                progress=False,
                reanchor=rule,
                airflow_levels=MPC_AIRFLOW_LEVELS if args.controller == "mpc_ftf" else None,
            )
            found = out.get("detection") or {}
            recall = found.get("recall")
            theta = ", ".join(f"{t:.2f}" for t in out["theta"])
            print(
                f"{text:>12} {name:>12}: θ {theta} %, ${out['cost']:.2f}, estimate RMSE "
                + ", ".join(f"{e:.3f}" for e in out["estimator"]["estimate_rmse"])
                + " K, recall "
                + ("–" if recall is None else f"{100 * recall:.1f} %")
                + f" ({time.perf_counter() - started:.0f} s)",
                flush=True,
            )
            attacked = [out["theta"][z] for z in ATTACK_ZONES] if name in ATTACKS else out["theta"]
            table.setdefault(text, {})[name] = sum(attacked) / len(attacked)
    if args.adopt:
        keep(table, rules[0], parts["selector"], args)


def kept_table(selector: str, args, chosen: list[str]) -> dict[str, dict[str, float]]:
    """The θ rows of the table the pair's report keeps with its rule, where it was measured
    as ``args`` would measure it (the same days, backend, controller and scenarios)."""
    import json

    from torchrl_hvac.evaluation.pair_rule import REPORT_KEY, pair_report

    path = pair_report(selector)
    entry = json.loads(path.read_text()).get(REPORT_KEY) or {} if path.is_file() else {}
    same = (
        entry.get("period") == f"{args.start} + {args.days} days"
        and entry.get("backend") == args.backend
        and entry.get("controller") == args.controller
    )
    theta = entry.get("theta", {}) if same else {}
    meter = pair_meter(selector)
    # a rule with the meter check was measured on the meter model it kept; only on that one
    same_meter = entry.get("meter") == (None if meter is None else meter.as_dict())
    return {
        rule: row
        for rule, row in theta.items()
        if set(row) == set(chosen) and (same_meter or rule_of(rule).meter_k is None)
    }


def keep(table: dict[str, dict[str, float]], baseline: str, selector: str, args) -> None:
    """Chooses a rule from ``table`` and keeps it, with the table, in the pair's report."""
    chosen = adopt(table, baseline, aim=args.aim)
    meter = pair_meter(selector)  # the model the rules with the meter check ran on
    path = write_pair_rule(
        selector,
        RULES.get(chosen, chosen),
        {
            "adopted": chosen,
            "baseline": baseline,
            "how": "of the rules whose θ without faults is within 0.05 pp of the baseline's "
            f"and under every fault within 0.1 pp, the lowest θ under {args.aim!r} (the "
            "attacked zone's, for an attack); else the baseline",
            "period": f"{args.start} + {args.days} days",
            "replicas": 3,
            "seed": 0,
            "backend": args.backend,
            "controller": args.controller,
            "meter": None if meter is None else meter.as_dict(),
            "theta": table,
            "command": shlex.join(["python", "benchmarks/reanchor_attacks.py", *sys.argv[1:]]),
            "versions": versions(),
        },
    )
    print(f"adopted {chosen!r} (baseline {baseline!r}), kept in {path}")


if __name__ == "__main__":
    main()
