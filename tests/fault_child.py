"""A run in a child process that faults on purpose (test_resume, test_reliability).

    python tests/fault_child.py SCENARIO OUT.h5 [--set KEY=VALUE ...]
        [--kill-at STEP] [--term-at STEP] [--fsize BYTES] [--no-space-check]

`--kill-at` sends SIGKILL to the process at the first sample at or after
STEP (nothing gets to clean up: the fault a checkpoint is for); `--term-at`
sends SIGTERM instead. `--fsize` sets the file-size limit (`ulimit -f`) so
that the run file outgrows it; `--no-space-check` disables the writer's
pre-write check, so the write itself fails inside HDF5. The outcome is
printed as one line on stderr; the exit code is 0 (complete), 1 (error) or
130 (interrupted).
"""

from __future__ import annotations

import argparse
import os
import resource
import signal
import sys
from pathlib import Path

import swarmkit
from swarmkit.errors import RunInterrupted, SwarmkitError


class Fault:
    """Sends `sig` to this process at the first sample at or after `at`."""

    def __init__(self, at: int, sig: int):
        self.at, self.sig, self.sent = at, sig, False

    @swarmkit.hookimpl
    def swarmkit_sample(self, run, step, measures):
        if step >= self.at and not self.sent:
            self.sent = True
            os.kill(os.getpid(), self.sig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("out")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--kill-at", type=int)
    ap.add_argument("--term-at", type=int)
    ap.add_argument("--fsize", type=int)
    ap.add_argument("--no-space-check", action="store_true")
    args = ap.parse_args(argv)
    from swarmkit.runner import execute_at, prepare_scenario

    if args.no_space_check:
        import swarmkit.store.checkpoint as checkpoint
        import swarmkit.store.writer as writer

        writer.ensure_space = checkpoint.ensure_space = lambda *a, **k: None
    observers = []
    if args.kill_at is not None:
        observers.append(Fault(args.kill_at, signal.SIGKILL))
    if args.term_at is not None:
        observers.append(Fault(args.term_at, signal.SIGTERM))
    scenario = prepare_scenario(args.scenario, overrides=args.overrides)
    if args.fsize is not None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (args.fsize, resource.RLIM_INFINITY))
    try:
        result = execute_at(scenario, Path(args.out), observers=observers, notify=_say)
    except RunInterrupted as exc:
        _say(f"interrupted: {exc}")
        return 130
    except SwarmkitError as exc:
        _say(f"error: {exc}")
        return 1
    _say(f"complete: resumed_from={result.resumed_from}")
    return 0


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


if __name__ == "__main__":
    sys.exit(main())
