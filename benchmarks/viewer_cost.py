"""What the viewer costs: opening a run, scrubbing, exporting, watching live.

For a run file (default: a thesis-scale selection-pressure run, 5x10^5 steps
and 50 robots, made first if absent) it serves the file and times, through
HTTP as the page asks, what opening needs (`/api/runs`, `/api/meta`, the
first block of frames) and a scrub to random frames (one block each), with
a fresh server per repeat so nothing is cached; then the export's size and
time. With `--live` it also measures a run's CPU time with and without the
live feed (no page attached; ABBA order):

    python benchmarks/viewer_cost.py [--run FILE.h5] [--repeats 5] [--live]

Prints medians over the repeats.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def thesis_scale_run(folder: Path) -> Path:
    import swarmkit

    return swarmkit.run(
        ROOT / "scenarios" / "selection-pressure.toml",
        out=folder,
        overrides={"evolution.selection.pressure": 0.5},
    )


def fetch(url: str):
    with urllib.request.urlopen(url, timeout=60) as r:
        return json.loads(r.read())


def open_and_scrub(path: Path, scrubs: int, rng: random.Random) -> tuple[float, float]:
    from swarmkit.viewer.server import Viewer, ViewerServer

    start = time.perf_counter()
    server = ViewerServer(Viewer(path))
    server.start()
    try:
        fetch(server.url + "api/runs")
        meta = fetch(server.url + "api/meta?run=0")
        fetch(server.url + "api/frames?run=0&start=0&count=32")
        opened = time.perf_counter() - start
        times = []
        for _ in range(scrubs):
            i = rng.randrange(len(meta["steps"]))
            t = time.perf_counter()
            fetch(server.url + f"api/frames?run=0&start={i - i % 32}&count=32")
            times.append(time.perf_counter() - t)
        return opened, statistics.median(times)
    finally:
        server.shutdown()
        server.server_close()


def live_cost(repeats: int, steps: int) -> None:
    import swarmkit
    from swarmkit.viewer.live import LiveFeed

    cpu = {"plain": [], "live": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for kind in ("plain", "live", "live", "plain"):
                t = time.process_time()
                swarmkit.run(
                    ROOT / "scenarios" / "quickstart.toml", out=Path(tmp) / kind,
                    steps=steps, overwrite=True,
                    observers=[LiveFeed()] if kind == "live" else [],
                )  # fmt: skip
                cpu[kind].append(time.process_time() - t)
    a, b = statistics.median(cpu["plain"]), statistics.median(cpu["live"])
    print(
        f"live feed (quickstart, {steps} steps, no page): CPU {a:.2f} s without, "
        f"{b:.2f} s with ({100 * (b / a - 1):+.1f} %), medians of {2 * repeats}"
    )


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, help="run file (default: thesis scale)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scrubs", type=int, default=20)
    ap.add_argument("--live", action="store_true", help="also the live feed")
    ap.add_argument("--live-steps", type=int, default=100_000)
    return ap


def main() -> None:
    args = parser().parse_args()
    import swarmkit
    from swarmkit.viewer.export import export_html

    with tempfile.TemporaryDirectory() as tmp:
        path = args.run or thesis_scale_run(Path(tmp))
        data = swarmkit.load(path)
        rec = data.recording()
        print(
            f"{path.name}: {data.attrs['steps']} steps, {data.n_robots} robots, "
            f"{data.genomes_born} genomes, {rec.n_frames} frames, "
            f"{path.stat().st_size / 1e6:.1f} MB"
        )
        rng = random.Random(1)
        runs = [open_and_scrub(path, args.scrubs, rng) for _ in range(args.repeats)]
        opened = statistics.median(r[0] for r in runs)
        scrub = statistics.median(r[1] for r in runs)
        print(
            f"open (runs, meta, first block, new server): {opened * 1000:.0f} ms; "
            f"scrub to a random block of 32 frames: {scrub * 1000:.1f} ms "
            f"(medians of {args.repeats})"
        )
        t = time.perf_counter()
        page = export_html(path)
        print(
            f"export: {len(page.encode()) / 1e6:.2f} MB in "
            f"{time.perf_counter() - t:.1f} s"
        )
    if args.live:
        live_cost(args.repeats, args.live_steps)


if __name__ == "__main__":
    main()
