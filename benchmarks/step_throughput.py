"""Step throughput of a thesis setup at several swarm sizes.

`--setup selection-pressure` (default; ch. 5, N = 50, 200, 1000),
`--setup collaborative-foraging` (ch. 6: the 35-input sensor, the LED
colour effector and the collaborative collection rule; N = 50, 200, 1000)
or `--setup odneat-navigation` (ch. 7: odNEAT, Gene Clocks, NEAT networks,
energy navigation; N = 100, 400, 1000, the thesis density of 100 robots in
512 x 512 px).

Measures the real step (sensing, control, motion, collisions, collection,
communication and the strategy) with the arena area and the item count
scaled with N (the setup's own density, walls scaled along). Each size runs
in its own process after a warm-up run (numba compilation), the sizes taking
their timed runs in turn, and reports the median of `--repeats` timed
runs, as wall-clock and as CPU-time rates (the machine is shared: CPU
time is what the process itself used), and the process's peak resident
memory; then, for each size after the first, its time per robot-step
against the first size's, round by round (runs that met the machine in
the same state):

    python benchmarks/step_throughput.py
    robots=50 robot_steps_per_s=... peak_mib=... cpu_robot_steps_per_s=... setup=...
    ...
      paired robots=1000 against robots=50 time_per_robot_step_ratio=... rounds=...

`--reference DIR` (the fused-step reference, e.g. ../shared/reference/
fused-step; not part of the project) also runs the reference's one-thread
fused step (`nb_serial_run`) at the same N and density, alternating with
swarmkit's repeats in the same process, and prints its rates and the ratio
swarmkit / reference. `peak_mib` is swarmkit's own: on Linux the peak
is measured over swarmkit's runs only (VmHWM, reset before each), so the
reference's memory is not counted.

Quiet steps run several per compiled call, as in a thesis-length run
(`swarmkit.steps`; a timed run here is shorter than `MIN_STEPS`, so the
benchmark sets SWARMKIT_FUSED_STEPS=1 unless it is set already; the warm-up
then compiles the fused steps too). From N = 30,000 (on a large grid) the
ray cast runs on numba's threads, one per core; each row ends with
`threads=T`, and NUMBA_NUM_THREADS=1 measures one core. On a large grid
(from about 3,000 robots) the robots are numbered in grid order at set-up
and renumbered every 200 steps (`swarmkit.renumbering`); a timed run is
at least 200 steps (2×10⁷ robot-steps at N = 100,000, whose one
renumbering would come after its last step, where none is made), so
`--robot-steps 100000000` (1,000 steps) measures a longer run, with its
renumberings.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import resource
import statistics
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numba

from swarmkit.plugins import hookimpl

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
#: setup -> (robots, items per robot) of the setup's own density
SETUPS = {
    "selection-pressure": (50, 3),
    "collaborative-foraging": (200, 0.5),
    "odneat-navigation": (100, 0),
}
SIZES = {
    "selection-pressure": [50, 200, 1000],
    "collaborative-foraging": [50, 200, 1000],
    "odneat-navigation": [100, 400, 1000],
}


def scaled_scenario(n: int, setup: str = "selection-pressure") -> dict:
    """The setup's scenario with area (and items) scaled to n robots."""
    data = tomllib.loads((SCENARIOS / f"{setup}.toml").read_text())
    data.pop("sweep", None)
    data.pop("schedule", None)
    base_n, items = SETUPS[setup]
    scale = math.sqrt(n / base_n)
    world = data["world"]
    for key in ("width", "height", "size", "radius"):
        if key in world:
            world[key] = world[key] * scale
    if "walls" in world:
        world["walls"] = [[c * scale for c in seg] for seg in world["walls"]]
    if "items" in world:
        world["items"]["count"] = round(items * n)
    data["robot"]["count"] = n
    return data


def reference_world(n: int, setup: str):
    """(N, items, side, interior walls) of the reference at the setup's density."""
    data = scaled_scenario(n, setup)
    world = data["world"]
    side = world.get("width", world.get("size"))
    items = world.get("items", {}).get("count", 0)
    return n, items, side, len(world.get("walls", []))


class Reference:
    """The reference's one-thread fused step (`nb_serial_run`), from DIR."""

    def __init__(self, folder: Path, n: int, setup: str):
        sys.path.insert(0, str(folder))
        from common import make_world
        from nb_sim import NbSim

        self._make, self._sim = make_world, NbSim
        n, m, side, walls = reference_world(n, setup)
        # built anew for each run (the same seed, the same world), so that
        # nothing of the reference stays resident while swarmkit runs
        self._world_args = (n, max(1, m), float(side), walls, 0)
        self.time(2)  # compile

    def time(self, steps: int) -> tuple[float, float]:
        """(wall s, CPU s) of `steps` steps from the same start."""
        import numpy as np

        sim = self._sim(self._make(*self._world_args), np.random.default_rng(1))
        wall, cpu = time.perf_counter(), time.process_time()
        sim.run(steps)
        return time.perf_counter() - wall, time.process_time() - cpu


def reset_peak() -> bool:
    """Start a new peak-memory window: Linux's VmHWM, reset through
    /proc/self/clear_refs; False where that is not available."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return False
    return True


def peak_mib(windowed: bool) -> float:
    """The process's peak resident memory (MiB) since the last
    `reset_peak`, or since it started when the reset was not available."""
    if windowed:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


class Clock:
    """Wall and CPU time from the run's start (set-up done) to its end."""

    #: reads no per-robot arrays (`swarmkit.renumbering`)
    follows_robot_ids = True

    @hookimpl
    def swarmkit_run_start(self, run):
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    @hookimpl
    def swarmkit_run_end(self, run, status, error):
        self.wall = time.perf_counter() - self.wall
        self.cpu = time.process_time() - self.cpu


def measure(
    n: int,
    steps: int,
    repeats: int,
    setup: str,
    reference=None,
    stages=False,
    serve=False,
) -> None:
    """Time `repeats` runs of `steps` steps (after a warm-up) and print a
    line; with a reference folder, its run of the same length after each;
    with `stages`, the time of each part of the compiled steps. With
    `serve`, each timed run waits for a line on stdin (`main` interleaves
    the sizes' runs) and reports its times on a line of its own."""
    from swarmkit import kernels
    from swarmkit.engine import Run
    from swarmkit.scenario import load_scenario

    data = scaled_scenario(n, setup)
    data["record"] = {"every": 0}  # what the step costs, not the recording
    ref = Reference(reference, n, setup) if reference else None
    walls, cpus, ref_walls, ref_cpus = [], [], [], []
    parts: dict[str, int] = {}
    peak = 0.0
    for r in range(repeats + 1):
        if serve and r:
            print(READY, flush=True)
            sys.stdin.readline()
        # the warm-up is as long as a timed run: odNEAT's first lives end
        # after hundreds of steps, and the first calls of what a birth runs
        # (loaded from numba's cache) are not the step's cost
        data["scenario"]["steps"] = steps
        data["scenario"]["seed"] = r
        # swarmkit's own peak: the window opens after the reference's run
        # (at N = 100,000 the reference alone peaks near 3 GiB)
        windowed = reset_peak()
        clock = Clock()
        run = Run(load_scenario(data), observers=[clock])
        run.execute()
        wall, cpu = clock.wall, clock.cpu  # the steps, not the set-up
        # a finished run is cyclic garbage: collect it before the next one is
        # built, or the peak counts two worlds (N = 100,000: 1.3 GiB, not 0.5)
        del run
        gc.collect()
        peak = max(peak, peak_mib(windowed))
        for label, cycles in kernels.stage_cycles().items():  # {} unclocked
            parts[label] = parts.get(label, 0) + (cycles if r else 0)
        if r:  # r == 0 is the warm-up
            walls.append(wall)
            cpus.append(cpu)
            if serve:
                print(f"{TIMED} {n * steps / wall}", flush=True)
            if ref is not None:
                w, c = ref.time(steps)
                ref_walls.append(w)
                ref_cpus.append(c)
    if serve:
        print(READY, flush=True)
        sys.stdin.readline()  # the sizes' lines come out in order
    rate = n * steps / statistics.median(walls)
    cpu_rate = n * steps / statistics.median(cpus)
    print(
        f"robots={n} robot_steps_per_s={rate:.0f} peak_mib={peak:.0f} "
        f"cpu_robot_steps_per_s={cpu_rate:.0f} setup={setup} "
        f"threads={numba.get_num_threads()}",
        flush=True,
    )
    if stages:
        print_stages(parts, n * steps * repeats, sum(walls))
    if ref is not None:
        ref_rate = n * steps / statistics.median(ref_walls)
        ref_cpu = n * steps / statistics.median(ref_cpus)
        print(
            f"  reference robots={n} robot_steps_per_s={ref_rate:.0f} "
            f"cpu_robot_steps_per_s={ref_cpu:.0f} ratio={rate / ref_rate:.2f} "
            f"cpu_ratio={cpu_rate / ref_cpu:.2f}",
            flush=True,
        )


#: what a worker of `interleaved` prints when it waits for its next run,
#: and before the rate of each timed run (robot-steps per second, wall)
READY, TIMED = "@ready", "@timed"


def interleaved(sizes: list[int], worker_args: list[str], repeats: int) -> None:
    """One process per size, their timed runs taken in turn (the first
    size's first run, the second's first, ..., then the second runs), so
    that each round of runs meets the machine in one state: on a shared
    machine its speed drifts over minutes, more than between sizes. Then
    each size's line, and for each size after the first the time per
    robot-step against the first size's, round by round (`paired`)."""
    workers = []
    try:
        for n in sizes:  # set up one at a time: placement at N = 100,000 is long
            w = subprocess.Popen(
                [sys.executable, __file__, "--one", str(n), "--serve", *worker_args],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            _until_ready(w)
            workers.append(w)
        rates = [[] for _ in sizes]
        for _ in range(repeats):
            for k, w in enumerate(workers):
                w.stdin.write("\n")
                w.stdin.flush()
                rates[k].append(_until_ready(w))
        for w in workers:
            w.stdin.write("\n")
            w.stdin.flush()
            for line in w.stdout:
                print(line, end="", flush=True)
            if w.wait():
                sys.exit(w.returncode)
    finally:  # a worker that failed ends the others too
        for w in workers:
            if w.poll() is None:
                w.kill()
    for k in range(1, len(sizes)):
        ratios = [a / b for a, b in zip(rates[0], rates[k], strict=True)]
        print(
            f"  paired robots={sizes[k]} against robots={sizes[0]} "
            f"time_per_robot_step_ratio={statistics.median(ratios):.2f} "
            f"rounds={' '.join(f'{x:.2f}' for x in ratios)}",
            flush=True,
        )


def _until_ready(worker) -> float | None:
    """Pass the worker's lines through until it waits; the rate of the
    timed run it reported on the way, if any."""
    rate = None
    for line in worker.stdout:
        if line.startswith(READY):
            return rate
        if line.startswith(TIMED):
            rate = float(line.split()[1])
        else:
            print(line, end="", flush=True)
    sys.exit(worker.wait() or 1)  # it ended without waiting: it failed


def print_stages(parts: dict[str, int], robot_steps: int, wall: float) -> None:
    """One line per part of the compiled steps: ns per robot-step and its
    share of the timed runs' wall time; the rest is Python and dispatch."""
    from swarmkit.cycles import cycles_per_second

    if not parts:
        print("  stages: none clocked (no fused steps ran)", flush=True)
        return
    hz = cycles_per_second()
    clocked = 0.0
    for label, cycles in parts.items():
        seconds = cycles / hz
        clocked += seconds
        print(
            f"  stage {label:<26} ns_per_robot_step={seconds / robot_steps * 1e9:.1f} "
            f"share={seconds / wall:.1%}",
            flush=True,
        )
    rest = wall - clocked
    print(
        f"  stage {'(outside the steps)':<26} "
        f"ns_per_robot_step={rest / robot_steps * 1e9:.1f} share={rest / wall:.1%}",
        flush=True,
    )


def robots(text: str) -> int:
    """A swarm size of the command line: a whole number of robots, at least 1."""
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"a swarm has at least 1 robot, not {n}")
    return n


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setup", choices=list(SETUPS), default="selection-pressure")
    ap.add_argument("--sizes", type=robots, nargs="+")
    ap.add_argument(
        "--robot-steps",
        type=int,
        default=2_000_000,
        help="robot-steps per timed run (steps = this / N)",
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--reference",
        type=Path,
        help="the fused-step reference folder: run it alongside, print the ratio",
    )
    ap.add_argument(
        "--stages",
        action="store_true",
        help="also time each part of the compiled steps (x86-64; adds a few "
        "counter reads per step)",
    )
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    return ap


def main() -> None:
    args = parser().parse_args()
    os.environ.setdefault("SWARMKIT_FUSED_STEPS", "1")  # as in a long run
    if args.stages:  # read when the steps are composed
        from swarmkit.cycles import check_supported
        from swarmkit.errors import SwarmkitError
        from swarmkit.kernels import STAGE_CLOCK_VARIABLE

        try:  # before any run: a clear error, not a failed run
            check_supported()
        except SwarmkitError as exc:
            sys.exit(f"error: {exc}")
        os.environ[STAGE_CLOCK_VARIABLE] = "1"
    if args.one is not None:
        steps = max(200, args.robot_steps // args.one)
        measure(args.one, steps, args.repeats, args.setup, args.reference,
                args.stages, args.serve)  # fmt: skip
        return
    sizes = args.sizes or SIZES[args.setup]
    worker_args = [
        "--robot-steps",
        str(args.robot_steps),
        "--repeats",
        str(args.repeats),
        "--setup",
        args.setup,
        *(["--reference", str(args.reference)] if args.reference else []),
        *(["--stages"] if args.stages else []),
    ]
    # one process per size, so peak memory is per size
    interleaved(sizes, worker_args, args.repeats)


if __name__ == "__main__":
    main()
