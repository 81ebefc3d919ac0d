"""A progress bar with steps/s and ETA, on stderr (an observer).

The CLI adds it to every run; it redraws at most 5 times a second on a
terminal and prints a line every 10 % otherwise (e.g. in CI logs).
"""

from __future__ import annotations

import sys
import time

from swarmkit import NoParams, Observer, hookimpl


class Progress(Observer):
    """Draws `[#####-----] 50% 1000/2000 steps 12,345 steps/s ETA 0:01`; the
    rate and ETA count from the first sample (after the kernels compile)."""

    name = "progress"
    Params = NoParams
    stream = None

    @hookimpl
    def swarmkit_run_start(self, run):
        self.out = self.stream or sys.stderr
        self.tty = self.out.isatty()
        self._last = 0.0
        self._decile = -1
        self._since = None  # (step, time) of the first sample: see _line

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        now = time.monotonic()
        if self._since is None:
            self._since = (step, now)
        frac = step / run.steps
        if self.tty:
            if now - self._last < 0.2 and step < run.steps:
                return
            self._last = now
            self.out.write("\r" + self._line(run, step, frac, now))
        elif int(frac * 10) > self._decile:
            self._decile = int(frac * 10)
            self.out.write(self._line(run, step, frac, now) + "\n")
        self.out.flush()

    @hookimpl
    def swarmkit_run_end(self, run, status, error):
        if getattr(self, "tty", False):
            self.out.write("\n")
            self.out.flush()

    def _line(self, run, step, frac, now) -> str:
        # the rate since the first sample: the steps before it include numba
        # compiling (or loading) the kernels, which made a 10 s run's first
        # ETA read half an hour
        step0, t0 = self._since
        rate = (step - step0) / (now - t0) if now > t0 and step > step0 else 0.0
        bar = "#" * int(frac * 20)
        if rate > 0:
            eta = int((run.steps - step) / rate)
            timing = f"{rate:,.0f} steps/s  ETA {eta // 60}:{eta % 60:02d}"
        else:
            timing = "starting (compiling kernels)"
        return f"[{bar:<20}] {frac:4.0%} {step}/{run.steps} steps  {timing}"


@hookimpl
def swarmkit_register_components():
    return [Progress]
