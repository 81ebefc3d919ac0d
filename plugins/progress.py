"""A progress bar with steps/s and ETA, on stderr (an observer).

The CLI adds it to every run; it redraws at most 5 times a second on a
terminal and prints a line every 10 % otherwise (e.g. in CI logs).
"""

from __future__ import annotations

import sys
import time

from swarmkit import NoParams, Observer, hookimpl


class Progress(Observer):
    """Draws `[#####-----] 50% 1000/2000 steps 12,345 steps/s ETA 0:01`."""

    name = "progress"
    Params = NoParams
    stream = None

    @hookimpl
    def swarmkit_run_start(self, run):
        self.out = self.stream or sys.stderr
        self.tty = self.out.isatty()
        self._last = 0.0
        self._decile = -1

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        now = time.monotonic()
        frac = step / run.steps
        if self.tty:
            if now - self._last < 0.2 and step < run.steps:
                return
            self._last = now
            self.out.write("\r" + self._line(run, step, frac))
        elif int(frac * 10) > self._decile:
            self._decile = int(frac * 10)
            self.out.write(self._line(run, step, frac) + "\n")
        self.out.flush()

    @hookimpl
    def swarmkit_run_end(self, run, status, error):
        if getattr(self, "tty", False):
            self.out.write("\n")
            self.out.flush()

    @staticmethod
    def _line(run, step, frac) -> str:
        rate = step / run.wall_time if run.wall_time > 0 else 0.0
        eta = (run.steps - step) / rate if rate > 0 else 0.0
        bar = "#" * int(frac * 20)
        return (
            f"[{bar:<20}] {frac:4.0%} {step}/{run.steps} steps  "
            f"{rate:,.0f} steps/s  ETA {int(eta) // 60}:{int(eta) % 60:02d}"
        )


@hookimpl
def swarmkit_register_components():
    return [Progress]
