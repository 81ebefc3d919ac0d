"""Step throughput of a thesis setup at several swarm sizes.

`--setup selection-pressure` (default; N = 50, 200, 1000) or
`--setup odneat-navigation` (ch. 7: odNEAT, Gene Clocks, NEAT networks,
energy navigation; N = 100, 400, 1000, the thesis density of 100 robots in
512 x 512 px).

Measures the real step (sensing, control, motion, collisions, collection,
communication and the two-phase mEDEA strategy) with the arena area and the
item count scaled with N (the thesis density: 50 robots and 150 items in
1024 x 1024 px, with the twenty walls scaled along). Each size runs in its
own process after a warm-up (numba compilation), and reports the median of
`--repeats` timed runs and the process's peak resident memory:

    python benchmarks/step_throughput.py
    robots=50 robot_steps_per_s=... peak_mib=...

Set NUMBA_NUM_THREADS=1 or not: the kernels are single-threaded.
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
#: setup -> (robots, arena side, items per robot) of the thesis density
SETUPS = {
    "selection-pressure": (50, 1024, 3),
    "odneat-navigation": (100, 512, 0),
}
SIZES = {"selection-pressure": [50, 200, 1000], "odneat-navigation": [100, 400, 1000]}


def scaled_scenario(n: int, setup: str = "selection-pressure") -> dict:
    """The setup's scenario with area (and items) scaled to n robots."""
    data = tomllib.loads((SCENARIOS / f"{setup}.toml").read_text())
    data.pop("sweep", None)
    base_n, side, items = SETUPS[setup]
    scale = math.sqrt(n / base_n)
    world = data["world"]
    world["width"] = world["height"] = side * scale
    world["walls"] = [[c * scale for c in seg] for seg in world["walls"]]
    world["items"]["count"] = items * n
    data["robot"]["count"] = n
    return data


def measure(n: int, steps: int, repeats: int, setup: str) -> None:
    """Time `repeats` runs of `steps` steps (after a warm-up) and print a line."""
    from swarmkit.engine import Run
    from swarmkit.scenario import load_scenario

    data = scaled_scenario(n, setup)
    rates = []
    for r in range(repeats + 1):
        data["scenario"]["steps"] = steps if r else 50
        data["scenario"]["seed"] = r
        run = Run(load_scenario(data))
        start = time.perf_counter()
        run.execute()
        elapsed = time.perf_counter() - start
        if r:  # r == 0 is the warm-up
            rates.append(n * steps / elapsed)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"setup={setup} robots={n} robot_steps_per_s={statistics.median(rates):.0f} "
        f"peak_mib={peak_mib:.0f}",
        flush=True,
    )


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setup", choices=list(SETUPS), default="selection-pressure")
    ap.add_argument("--sizes", type=int, nargs="+")
    ap.add_argument(
        "--robot-steps",
        type=int,
        default=2_000_000,
        help="robot-steps per timed run (steps = this / N)",
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    return ap


def main() -> None:
    args = parser().parse_args()
    if args.one:
        measure(
            args.one, max(200, args.robot_steps // args.one), args.repeats, args.setup
        )
        return
    for n in (
        args.sizes or SIZES[args.setup]
    ):  # one process per size, so peak memory is per size
        subprocess.run(
            [
                sys.executable,
                __file__,
                "--one",
                str(n),
                "--robot-steps",
                str(args.robot_steps),
                "--repeats",
                str(args.repeats),
                "--setup",
                args.setup,
            ],
            check=True,
        )


if __name__ == "__main__":
    main()
