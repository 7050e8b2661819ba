"""DQN training on the EnergyPlus buildings: frames per second, and what resets cost.

* ``throughput``: the stock TorchRL ``DQNTrainer`` (``train_dqn``, the ``train-dqn`` command)
  on the EnergyPlus building for ``--frames`` control steps with ``--num-envs`` buildings (one
  EnergyPlus worker each), no greedy evaluation, wall time from start to the last gradient
  step: training frames (control steps) per second;
* ``resets``: the training env alone (``period="train"``, one-day episodes) stepped through
  ``--episodes`` episodes per building with random actions, timing every reset of the
  EnergyPlus backend (a new run with its warm-up, or a continued run), with
  ``episodes="continue"`` (the default) and ``episodes="restart"``: reset time as a share of
  a training episode's wall time.

Run: ``python benchmarks/energyplus_training.py [--preset four_zone] [--frames 20000]``
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch

from torchrl_hvac.envs import make_building
from torchrl_hvac.trainers.dqn import DQNConfig, train_dqn


def throughput(preset: str, frames: int, num_envs: int) -> float:
    with tempfile.TemporaryDirectory() as scratch:
        config = DQNConfig(
            preset=preset,
            backend="energyplus",
            num_envs=num_envs,
            total_frames=frames,
            init_random_frames=min(2_000, frames // 4),
            eval_interval=0,
            keep_best=False,
            log_dir=Path(scratch),
            logger="none",
            progress=False,
        )
        started = time.perf_counter()
        train_dqn(config)
        return frames / (time.perf_counter() - started)


def reset_share(preset: str, episodes: int, mode: str) -> tuple[float, float, list[int]]:
    """``(reset seconds, total seconds, runs started per building)``."""
    env = make_building(preset, backend="energyplus", period="train", seed=0)
    env.episodes = mode  # read at every reset
    spent = [0.0]
    physics_reset = env._physics_reset

    def timed(index, temperature):  # the backend's part of a reset: start or continue a run
        started = time.perf_counter()
        physics_reset(index, temperature)
        spent[0] += time.perf_counter() - started

    env._physics_reset = timed
    generator = torch.Generator().manual_seed(0)
    steps = episodes * env.period.minutes // env.step_minutes
    try:
        started = time.perf_counter()
        td = env.reset()
        for _ in range(steps):
            td.set("action", torch.randint(0, 2, env.action_spec.shape, generator=generator))
            _, td = env.step_and_maybe_reset(td)
        total = time.perf_counter() - started
        return spent[0], total, env.restarts
    finally:
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="four_zone")
    parser.add_argument("--frames", type=int, default=20_000, help="0: skip the training")
    parser.add_argument("--num-envs", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    for mode in ("continue", "restart"):
        resets, total, runs = reset_share(args.preset, args.episodes, mode)
        print(
            f"episodes={mode!r}: {args.episodes} one-day episodes in {total:.1f} s, resets "
            f"{resets:.2f} s = {100 * resets / total:.1f} % of the wall time, "
            f"{runs[0]} EnergyPlus run(s) started",
            flush=True,
        )
    if args.frames <= 0:
        return
    rate = throughput(args.preset, args.frames, args.num_envs)
    print(
        f"train_dqn on EnergyPlus ({args.preset}, {args.num_envs} buildings, stock "
        f"DQNTrainer): {rate:.0f} training frames/s ({rate * 15:,.0f} simulated minutes/s)"
    )


if __name__ == "__main__":
    main()
