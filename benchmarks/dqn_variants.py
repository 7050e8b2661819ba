"""DQNConfig fields that ``train-dqn`` has no flag for, tried one setting at a time on the recipe.

Each ``--set`` is a ``;``-separated list of ``field=value`` overrides of the tuned recipe
(:func:`~torchrl_hvac.configs.dqn_recipe`, the shipped weights' settings on RC) trained with
:func:`~torchrl_hvac.trainers.dqn.train_dqn` into ``OUT/<i>`` as ``train-dqn --recipe tuned``
trains it (epsilon over half the frames where neither sets ``eps_frames``), then scored over
August (3 replicas, seed 0, no faults) as ``torchrl-hvac evaluate --controller dqn --qnet
OUT/<i>/qnet.pt`` does. The kept network's July return is printed beside it: that is what a
seed or setting would be picked on, never August. Returns are in the reward's own units, so
compare them only between settings with the same reward (``reward_scale`` multiplies α, β and
the offset together).
About 7–8 min per setting on one zone (2 cores), 20 min on four zones; one at a time.

    python benchmarks/dqn_variants.py --preset single_zone --set "gamma=0.995" \\
        --set "violation_weight=3.125e-4" --set "reward_scale=100" --out runs/dqn_variants
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from torchrl_hvac.configs import DQNConfig, dqn_recipe, exploration_frames
from torchrl_hvac.evaluation import evaluate
from torchrl_hvac.evaluation.run import LearnedParts
from torchrl_hvac.trainers.dqn import train_dqn

REWARD_FIELDS = ("cost_weight", "violation_weight", "reward_offset")


def overrides(text: str, recipe: dict) -> dict:
    """``"gamma=0.995;eps_end=0.01"`` as DQNConfig fields; ``reward_scale=s`` multiplies the
    recipe's α, β (the building's 6.25e-4 when the recipe leaves it) and offset by ``s``."""
    fields = {f.name: f for f in dataclasses.fields(DQNConfig)}
    out = {}
    for item in filter(None, (part.strip() for part in text.split(";"))):
        name, _, value = item.partition("=")
        if name == "reward_scale":
            scale = float(value)
            base = {"violation_weight": 6.25e-4, **{k: v for k, v in recipe.items() if v}}
            out.update({k: scale * base[k] for k in REWARD_FIELDS if k in base})
        elif name in fields:
            default = getattr(DQNConfig(), name)
            if isinstance(default, bool):
                out[name] = value.lower() in ("1", "true", "yes")
            elif isinstance(default, (int, float, str)):
                out[name] = type(default)(value)
            elif isinstance(default, tuple):  # setpoints: "19.6,23.4"
                out[name] = tuple(float(part) for part in value.split(","))
            else:  # the reward weights, None for the building's
                out[name] = float(value)
        else:
            raise SystemExit(f"unknown DQNConfig field {name!r} in --set {text!r}")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="single_zone")
    parser.add_argument("--set", action="append", required=True, dest="settings")
    parser.add_argument("--out", default="runs/dqn_variants")
    args = parser.parse_args()
    recipe = dqn_recipe(args.preset)
    for i, text in enumerate(args.settings):
        changes = overrides(text, recipe)
        out = Path(args.out) / str(i)
        fields = {**recipe, **changes}
        fields["eps_frames"] = exploration_frames(
            fields["total_frames"], fields.get("eps_frames", 0)
        )
        config = DQNConfig(preset=args.preset, **fields, log_dir=out)
        print(f"setting {i + 1} of {len(args.settings)}: {text}", flush=True)
        started = time.perf_counter()
        metrics = train_dqn(config).metrics
        july = metrics["picked"] or metrics["final"]  # the return that kept the network
        minutes = (time.perf_counter() - started) / 60
        parts = LearnedParts(qnet=out / "qnet.pt")
        august = evaluate("dqn", args.preset, parts=parts, progress=False)
        print(
            f"{text}: {changes}; trained {minutes:.1f} min, kept frame {july['frames']}, July "
            f"return {july['return']:.5f}; August {august['cost']:.2f} $ at θ "
            f"{august['theta_mean']:.2f} %, {august['energy_kwh']:.0f} kWh",
            flush=True,
        )


if __name__ == "__main__":
    main()
