"""Bytes per stored frame in a replay buffer, with and without the per-minute series.

``make_env`` drops ``"minutes"`` (the step's per-minute series) right after the history is
built (:class:`~torchrl_hvac.transforms.DropMinuteSeries`). This builds the canonical stack
with IID faults on a batch of buildings, once as ``make_env`` does and once with the drop
removed, rolls out one day of control steps, stores the frames in a TorchRL
``LazyTensorStorage`` and prints the bytes each frame takes in it.

Run: ``python benchmarks/replay_bytes.py [--preset four_zone]``
"""

from __future__ import annotations

import argparse

import torch
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, TransformedEnv

from torchrl_hvac.envs import Period
from torchrl_hvac.transforms import DropMinuteSeries, IIDFault, make_env


def bytes_per_frame(env, steps: int) -> float:
    frames = env.rollout(steps, break_when_any_done=False).reshape(-1)
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames.numel()))
    buffer.extend(frames)
    stored = buffer.storage._storage
    total = sum(t.numel() * t.element_size() for t in stored.values(True, True))
    return total / frames.numel()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    args = parser.parse_args()
    options = dict(faults=[IIDFault(0.2)], batch_size=(4,), period=Period("08-01", 1), seed=0)
    dropped = make_env(args.preset, **options)
    kept = make_env(args.preset, **options)
    transforms = [t for t in kept.transform if not isinstance(t, DropMinuteSeries)]
    kept = TransformedEnv(kept.base_env, Compose(*[t.clone() for t in transforms]))
    with torch.no_grad():
        after, before = bytes_per_frame(dropped, 96), bytes_per_frame(kept, 96)
    print(f"preset {args.preset}, T = {dropped.base_env.step_minutes} minutes per frame")
    print(f"with the per-minute series: {before:,.0f} bytes per stored frame")
    print(f"as make_env stores them:   {after:,.0f} bytes per stored frame")
    print(f"ratio {after / before:.2f}")


if __name__ == "__main__":
    main()
