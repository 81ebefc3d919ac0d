"""What recording behaviour costs: run-file size and wall time, per scenario.

Runs each shipped scenario (one condition of a sweep, full length unless
`--steps`) through `swarmkit.run` with `[record] every = 0` and with the
default recording, `--repeats` times in ABBA order, and prints one line per
scenario: the file sizes, the growth, the median wall and CPU times and
the slowdowns (CPU time is the steadier on a shared machine):

    python benchmarks/record_cost.py [--scenarios quickstart selection-pressure]
        [--steps N] [--repeats 1]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = [
    "quickstart",
    "selection-pressure",
    "collaborative-foraging",
    "faea-regression",
    "faea-swarm-cyclic",
    "odneat-navigation",
    "odneat-collection",
]


def one(name: str, record: bool, steps, out: Path) -> tuple[float, float, int]:
    from _common import one_condition

    import swarmkit

    scenario = ROOT / "scenarios" / f"{name}.toml"
    overrides = one_condition(scenario) | ({} if record else {"record.every": 0})
    start, cpu = time.perf_counter(), time.process_time()
    path = swarmkit.run(
        scenario,
        out=out,
        steps=steps,
        overrides=overrides,
        overwrite=True,
    )
    return time.perf_counter() - start, time.process_time() - cpu, path.stat().st_size


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--repeats", type=int, default=1)
    return ap


def main() -> None:
    args = parser().parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios:
            one(name, True, 50, Path(tmp) / "warm")  # numba compilation
            runs: dict[bool, list[tuple[float, float, int]]] = {False: [], True: []}
            for r in range(args.repeats):
                order = (False, True) if r % 2 == 0 else (True, False)
                for record in order:
                    runs[record].append(one(name, record, args.steps, Path(tmp) / name))
            wall = {k: statistics.median(r[0] for r in v) for k, v in runs.items()}
            cpu = {k: statistics.median(r[1] for r in v) for k, v in runs.items()}
            size = {k: v[-1][2] for k, v in runs.items()}
            print(
                f"scenario={name} file_off_kib={size[False] / 1024:.0f} "
                f"file_on_kib={size[True] / 1024:.0f} "
                f"growth={100 * (size[True] / size[False] - 1):.0f}% "
                f"wall_off_s={wall[False]:.2f} wall_on_s={wall[True]:.2f} "
                f"slowdown={100 * (wall[True] / wall[False] - 1):.1f}% "
                f"cpu_off_s={cpu[False]:.2f} cpu_on_s={cpu[True]:.2f} "
                f"cpu_slowdown={100 * (cpu[True] / cpu[False] - 1):.1f}%",
                flush=True,
            )


if __name__ == "__main__":
    main()
