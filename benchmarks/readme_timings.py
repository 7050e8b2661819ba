"""Wall time of the README's "Use" snippets and of its command-line lines, each in a fresh
process, so the README can say how long each takes (and anyone can check it).

The snippets run as written. The commands run as written too, except where a full run takes
many minutes: ``train-selector`` and ``train-dqn`` run a short budget and the full run is
extrapolated per epoch or frame (the line says so). ``reproduce`` is not run here: its
reports record their own wall time (``results/*/report.md``, ``mal.md``).

Run: ``python benchmarks/readme_timings.py`` (about 4 minutes on 2 cores; the lines run in
order, later commands reading what earlier ones wrote).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

SNIPPETS = {
    "snippet: one day, 8 buildings, ON-OFF": """
        from torchrl_hvac.envs import Period, make_building
        from torchrl_hvac.modules import OnOffController

        env = make_building("four_zone", batch_size=(8,), period="august", seed=0, step_minutes=1)
        trajectory = env.rollout(1440, OnOffController(env.n_zones))
        trajectory["next", "kpi", "cost"][:, -1]
    """,
    "snippet: the fault-tolerant stack": """
        from torchrl.collectors import Collector
        from torchrl_hvac.transforms import ContinuousFault, IIDFault, make_env

        env = make_env("four_zone", faults=[IIDFault(0.2), ContinuousFault(0.1, 3)],
                       batch_size=(4,), seed=0)
        env.rollout(96)["observation"].shape
        collector = Collector(env, policy=None, frames_per_batch=64, total_frames=640)
    """,
    "snippet: FTF over August, 3 replicas": """
        from torchrl_hvac import pretrained
        from torchrl_hvac.evaluation import LearnedParts, evaluate
        from torchrl_hvac.transforms import IIDFault, make_env

        env = make_env("four_zone", faults=[IIDFault(0.3)],
                       predictor=pretrained.load("four_zone", "predictor"),
                       selector=pretrained.load("four_zone", "selector"), seed=0)
        parts = LearnedParts(**{p: pretrained.load("four_zone", p) for p in pretrained.PARTS})
        evaluate("ftf", "four_zone", [IIDFault(0.4)], parts=parts)["theta"]
    """,
}


def commands(folder: Path) -> dict[str, tuple[list[str], float]]:
    """``{line: (argv, scale)}``: the measured time times ``scale`` is the full run's."""
    data, predictor = str(folder / "data.pt"), str(folder / "predictor.pt")
    return {
        "collect --days 8": (["collect", "--days", "8", "--out", data], 1.0),
        "train-predictor (early stopping)": (
            [
                "train-predictor",
                "--data",
                data,
                "--out",
                predictor,
                "--metrics",
                str(folder / "p.json"),
            ],
            1.0,
        ),
        "train-selector (2 of 50 epochs, x25)": (
            [
                "train-selector",
                "--data",
                data,
                "--predictor",
                predictor,
                "--epochs",
                "2",
                "--out",
                str(folder / "selector.pt"),
                "--metrics",
                str(folder / "s.json"),
            ],
            25.0,
        ),
        "train-dqn (20,000 of 200,000 frames, x10)": (
            [
                "train-dqn",
                "--frames",
                "20000",
                "--eval-interval",
                "10000",
                "--out",
                str(folder / "dqn"),
            ],
            10.0,
        ),
        "evaluate --controller ftf --x 0.4": (
            ["evaluate", "--controller", "ftf", "--x", "0.4"],
            1.0,
        ),
        "train-mal --samples 1440": (
            [
                "train-mal",
                "--data",
                data,
                "--samples",
                "1440",
                "--out",
                str(folder / "mal.pt"),
                "--metrics",
                str(folder / "mal.json"),
            ],
            1.0,
        ),
    }


def timed(argv: list[str]) -> float:
    started = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True)
    return time.perf_counter() - started


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        lines = {
            name: ([sys.executable, "-c", textwrap.dedent(code)], 1.0)
            for name, code in SNIPPETS.items()
        }
        lines.update(
            {
                f"torchrl-hvac {name}": (
                    [sys.executable, "-m", "torchrl_hvac.cli", *argv, "--quiet"],
                    scale,
                )
                for name, (argv, scale) in commands(folder).items()
            }
        )
        for name, (argv, scale) in lines.items():
            seconds = timed(argv)
            full = f" -> {seconds * scale / 60:.1f} min for the full run" if scale != 1 else ""
            print(f"{seconds:8.1f} s  {name}{full}", flush=True)


if __name__ == "__main__":
    main()
