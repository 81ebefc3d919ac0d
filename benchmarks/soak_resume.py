"""Soak: kill a run at random moments until it completes; compare the result.

Runs `swarmkit run SCENARIO` as a user would, sends SIGKILL (or SIGTERM)
at a random moment, runs the same command again — resuming from the last
checkpoint — and repeats until the run completes; then checks that every
dataset equals an uninterrupted run's. Repeats for several seeds and prints
one line per seed and a total:

    python benchmarks/soak_resume.py [--scenario scenarios/quickstart.toml]
        [--steps 100000] [--seeds 1 2 3] [--checkpoint-every 2000]
        [--max-delay 3] [--signal KILL]

The tests kill shortened runs a few times; this is the long version.
"""

from __future__ import annotations

import argparse
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def same(a: dict, b: dict) -> list[str]:
    """The datasets that differ (or exist in one file only)."""
    bad = sorted(set(a) ^ set(b))
    for key in set(a) & set(b):
        x, y = np.asarray(a[key]), np.asarray(b[key])
        if x.shape != y.shape or not np.array_equal(
            x, y, equal_nan=x.dtype.kind == "f"
        ):
            bad.append(key)
    return bad


def command(scenario, out, seed, every, steps) -> list[str]:
    return [sys.executable, "-m", "swarmkit.cli", "run", str(scenario), "--out",
            str(out), "--seed", str(seed), "--steps", str(steps), "--quiet",
            "--set", f"scenario.checkpoint_every={every}"]  # fmt: skip


def soak(scenario, seed, args, sig, rng, tmp) -> tuple[int, list[str]]:
    ref, out = tmp / f"ref-{seed}", tmp / f"soak-{seed}"
    every, steps = args.checkpoint_every, args.steps
    subprocess.run(
        command(scenario, ref, seed, every, steps),
        check=True,
        stdout=subprocess.DEVNULL,
    )
    kills = 0
    while True:
        proc = subprocess.Popen(
            command(scenario, out, seed, every, steps),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            proc.wait(timeout=rng.uniform(0.5, args.max_delay))
        except subprocess.TimeoutExpired:
            proc.send_signal(sig)
            kills += 1
        _, err = proc.communicate()
        if "Traceback" in err:
            raise SystemExit(f"a traceback after {kills} kills:\n{err}")
        if proc.returncode == 0:
            break
    from swarmkit.testing import datasets

    bad = []  # an experiment scenario gives one file per run: compare each
    for path in sorted(ref.rglob("*.h5")):
        rel = path.relative_to(ref)
        other = out / rel
        if not other.exists():
            bad.append(f"{rel} missing")
            continue
        bad += [f"{rel}:{k}" for k in same(datasets(path), datasets(other))]
    return kills, bad


def parser() -> argparse.ArgumentParser:
    """The command line (the docs' commands are checked against it)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios/quickstart.toml"))
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--checkpoint-every", type=int, default=2000)
    ap.add_argument("--max-delay", type=float, default=3.0)
    ap.add_argument("--signal", choices=["KILL", "TERM"], default="KILL")
    return ap


def main() -> None:
    args = parser().parse_args()
    sig = getattr(signal, f"SIG{args.signal}")
    rng = random.Random(0)
    total, failures = 0, 0
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            kills, bad = soak(args.scenario, seed, args, sig, rng, Path(tmp))
            total += kills
            failures += bool(bad)
            verdict = "identical" if not bad else f"DIFFERENT: {', '.join(bad)}"
            print(f"seed={seed} kills={kills} result={verdict}", flush=True)
    print(
        f"total kills={total} seeds={len(args.seeds)} different={failures} "
        f"wall_s={time.monotonic() - start:.0f}"
    )
    if failures:
        sys.exit(1)


if __name__ == "__main__":
    main()
