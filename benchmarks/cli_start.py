"""Wall time of ``torchrl-hvac`` calls that do no work: ``--help``, each ``COMMAND --help`` and
an argument error, each in a fresh process (what a user waits for before anything happens).

The package imports neither torch nor TorchRL until a command runs, so these calls take a few
tenths of a second; the issue that asked for it set 1 s. It prints each call's time and the
slowest.

Run: ``python benchmarks/cli_start.py``
"""

from __future__ import annotations

import subprocess
import sys
import time

from torchrl_hvac.cli import COMMANDS


def seconds(*args: str) -> float:
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "torchrl_hvac.cli", *args], capture_output=True, check=False
    )
    return time.perf_counter() - started


def main() -> None:
    calls = [("--help",), *((name, "--help") for name in COMMANDS), ("evaluate", "--days", "x")]
    timings = {" ".join(call): seconds(*call) for call in calls}
    for call, took in timings.items():
        print(f"{took:6.2f} s  torchrl-hvac {call}")
    print(f"slowest {max(timings.values()):.2f} s (target <= 1 s)")


if __name__ == "__main__":
    main()
