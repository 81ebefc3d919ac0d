"""Progress of runs and experiments: rates that leave out compiling, ETAs.

A run's rate counts from its first sample: the steps before it include
numba compiling (or loading) the kernels, which once made a 10 s run's
first ETA read half an hour.

`Reporter` is an observer passed to a run from outside the scenario (like
the live view), so it is neither in the scenario nor in a checkpoint: at
most twice a second it hands `(step, steps, steps_per_s)` to a callback.
Executors use it to carry each run's progress from its worker to the
experiment. `ExperimentProgress` folds run starts, reports and ends into
the snapshot `run_experiment` gives its `progress` callback; the terminal
display (`swarmkit.display`) draws those snapshots.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .plugins import hookimpl

#: seconds over which the experiment's per-worker rate is smoothed
SMOOTHING_S = 10.0


class StepRate:
    """Steps per second since the first sample a run reached."""

    def __init__(self):
        self.first: tuple[int, float] | None = None
        self.rate = 0.0

    def update(self, step: int, now: float) -> float:
        """The rate at `step`, reached at time `now`; 0 until it is known."""
        if self.first is None:
            self.first = (step, now)
        step0, t0 = self.first
        self.rate = (step - step0) / (now - t0) if now > t0 and step > step0 else 0.0
        return self.rate

    def eta(self, step: int, steps: int) -> float:
        """Seconds left at the current rate; NaN while the rate is unknown."""
        return (steps - step) / self.rate if self.rate > 0 else math.nan


class Reporter:
    """An observer calling `report(step, steps, steps_per_s)` as a run goes.

    It reports at the start (rate 0), then at samples at most every
    `interval` seconds, and always at the last step. It draws no random
    numbers and writes nothing, so the run file is the same without it.
    """

    #: reads no per-robot arrays (`swarmkit.renumbering`)
    follows_robot_ids = True

    def __init__(self, report: Callable[[int, int, float], None], interval=0.5):
        self.report = report
        self.interval = interval

    @hookimpl
    def swarmkit_run_start(self, run):
        """Report the starting step (after a resume, the checkpoint's)."""
        self._meter = StepRate()
        self._last = time.monotonic()
        self.report(int(run.step), int(run.steps), 0.0)

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        """Report the step and rate, unless a report went out just now."""
        now = time.monotonic()
        rate = self._meter.update(step, now)
        if now - self._last >= self.interval or step >= run.steps:
            self._last = now
            self.report(int(step), int(run.steps), rate)


class ExperimentProgress:
    """What an experiment has done, is doing and has left, as a snapshot.

    `steps` maps each file still to run to its run length. The ETA is the
    steps left (of running and waiting runs) over the throughput: the
    per-worker rate (mean over the running runs that know theirs, smoothed
    over about `SMOOTHING_S` seconds) times the workers that still have
    something to do, and never less than the slowest running run needs on
    its own. Executors that report no rates (Dask) fall back to the median
    wall time of finished runs, leaving out each worker's first run (it
    compiles the kernels).
    """

    def __init__(self, total: int, done: int, steps: dict[str, int], workers: int):
        self.total = total
        self.done = done
        self.failed = 0
        self.workers = max(1, workers)
        self.steps = dict(steps)
        self.waiting = dict(steps)
        self.running: dict[str, dict] = {}
        self.ended: set[str] = set()
        self.walls: list[float] = []
        self._per_worker: float | None = None
        self._smoothed_at = 0.0

    def started(self, file: str) -> None:
        """A run began (it may spend a while compiling before it reports)."""
        self.ended.discard(file)  # a retried run starts again
        self.waiting.pop(file, None)
        steps = self.steps.get(file, 0)
        self.running[file] = {"step": 0, "steps": steps, "steps_per_s": 0.0}

    def advanced(self, file: str, step: int, steps: int, rate: float, now=None):
        """A running run reported its step and rate (a report that arrives
        after the run's end, as Dask's may, is dropped)."""
        if file in self.ended:
            return
        if file not in self.running:
            self.started(file)
        self.running[file] = {"step": step, "steps": steps, "steps_per_s": rate}
        self._smooth(time.monotonic() if now is None else now)

    def finished(self, file: str, state: str, wall_s: float) -> None:
        """A run ended: complete, failed or interrupted."""
        self.running.pop(file, None)
        self.waiting.pop(file, None)
        self.ended.add(file)
        if state == "complete":
            self.done += 1
        elif state == "failed":
            self.failed += 1
        self.walls.append(wall_s)

    def _smooth(self, now: float) -> None:
        rates = [r["steps_per_s"] for r in self.running.values() if r["steps_per_s"]]
        if not rates:
            return
        mean = float(np.mean(rates))
        if self._per_worker is None:
            self._per_worker = mean
        else:
            keep = math.exp(-max(0.0, now - self._smoothed_at) / SMOOTHING_S)
            self._per_worker = keep * self._per_worker + (1 - keep) * mean
        self._smoothed_at = now

    def eta_s(self) -> float:
        """Seconds until every run has ended; NaN while nothing is known."""
        left_runs = len(self.running) + len(self.waiting)
        if left_runs == 0:
            return 0.0
        if self._per_worker:
            left = sum(r["steps"] - r["step"] for r in self.running.values())
            left += sum(self.waiting.values())
            eta = left / (self._per_worker * min(self.workers, left_runs))
            alone = [
                (r["steps"] - r["step"]) / r["steps_per_s"]
                for r in self.running.values()
                if r["steps_per_s"]
            ]
            return max([eta, *alone])
        steady = self.walls[self.workers :] or self.walls
        if not steady:
            return math.nan
        return float(np.median(steady)) * left_runs / self.workers

    def snapshot(self) -> dict:
        """done, failed, running, total, eta_s and one entry per running run
        (file, step, steps, steps_per_s), as `run_experiment` reports it."""
        return {
            "done": self.done,
            "failed": self.failed,
            "running": len(self.running),
            "total": self.total,
            "eta_s": self.eta_s(),
            "runs": [{"file": f, **r} for f, r in self.running.items()],
        }


def eta_text(seconds: float) -> str:
    """h:mm:ss (or m:ss); "?" when unknown."""
    if not math.isfinite(seconds):
        return "?"
    s = int(seconds)
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
        if s >= 3600
        else (f"{s // 60}:{s % 60:02d}")
    )
