"""What checkpoints cost: a real run with and without them, side by side.

Runs one scenario through `swarmkit.run` (the run file, its flushes and its
checkpoints included) with `scenario.checkpoint_every = 0` and with the
interval given, alternating the two `--repeats` times in ABBA order (the
machine is shared: alternating spreads its noise, and the order's drift,
over both), and prints the median
wall and CPU times, the overhead, the checkpoint count and the file size:

    python benchmarks/checkpoint_cost.py [--scenario scenarios/selection-pressure.toml]
        [--every 50000] [--steps N] [--repeats 3]
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one(
    scenario: Path, every: int, steps: int | None, out: Path
) -> tuple[float, float]:
    from _common import one_condition

    import swarmkit

    overrides = one_condition(scenario) | {"scenario.checkpoint_every": every}
    cpu0 = resource.getrusage(resource.RUSAGE_SELF).ru_utime
    start = time.perf_counter()
    swarmkit.run(scenario, out=out, steps=steps, overrides=overrides, overwrite=True)
    wall = time.perf_counter() - start
    cpu = resource.getrusage(resource.RUSAGE_SELF).ru_utime - cpu0
    return wall, cpu


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scenario", default=str(ROOT / "scenarios/selection-pressure.toml")
    )
    ap.add_argument("--every", type=int, default=50_000)
    ap.add_argument("--steps", type=int)
    ap.add_argument("--repeats", type=int, default=3)
    return ap


def main() -> None:
    args = parser().parse_args()
    scenario = Path(args.scenario)
    times: dict[int, list[tuple[float, float]]] = {0: [], args.every: []}
    with tempfile.TemporaryDirectory() as tmp:
        one(scenario, 0, 200, Path(tmp) / "warm")  # numba compilation
        for r in range(args.repeats):  # ABBA: the order's own drift cancels
            order = (0, args.every) if r % 2 == 0 else (args.every, 0)
            for every in order:
                times[every].append(one(scenario, every, args.steps, Path(tmp) / "o"))
        size = next((Path(tmp) / "o").glob("*.h5")).stat().st_size
    import swarmkit.scenario as sc

    steps = args.steps or sc.load_scenario(scenario).meta.steps
    count = (steps - 1) // args.every
    wall = {k: statistics.median(w for w, _ in v) for k, v in times.items()}
    cpu = {k: statistics.median(c for _, c in v) for k, v in times.items()}
    extra = wall[args.every] - wall[0]
    print(
        f"scenario={scenario.name} steps={steps} file_mib={size / 2**20:.1f} "
        f"checkpoints={count}\n"
        f"no_checkpoints wall_s={wall[0]:.2f} cpu_s={cpu[0]:.2f}\n"
        f"every_{args.every} wall_s={wall[args.every]:.2f} cpu_s={cpu[args.every]:.2f}"
        f"\noverhead wall={100 * extra / wall[0]:.1f}% "
        f"cpu={100 * (cpu[args.every] - cpu[0]) / cpu[0]:.1f}% "
        f"per_checkpoint_ms={1000 * extra / max(count, 1):.0f} "
        f"(medians of {args.repeats}, ABBA order)"
    )


if __name__ == "__main__":
    main()
