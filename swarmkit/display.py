"""Progress on the terminal, drawn with rich: runs, experiments, renders.

On a terminal (or in a notebook) each is a live display redrawn a few
times a second; elsewhere (a CI log, a file) it prints plain lines now and
then instead, so a log shows how far a job got without carriage-return
noise. The numbers come from `swarmkit.progress`.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Iterable, Iterator

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Column

from .progress import StepRate, eta_text


def _live(console: Console) -> bool:
    if console.is_terminal:
        return True
    if not console.is_jupyter:
        return False
    # rich draws live displays in a notebook with ipywidgets; without it,
    # plain lines (and no warning about it)
    return importlib.util.find_spec("ipywidgets") is not None


def _console(stream=None, live: bool | None = None) -> Console:
    # live=None: whatever the stream is; True/False forces it (tests, pipes)
    forced = {} if live is None else {"force_terminal": live, "force_jupyter": False}
    return Console(file=stream or sys.stderr, highlight=False, **forced)


def _bars(console: Console) -> Progress:
    return Progress(
        TextColumn(
            "{task.description}",
            markup=False,
            table_column=Column(no_wrap=True, overflow="ellipsis", max_width=44),
        ),
        BarColumn(bar_width=24),
        TextColumn(
            "{task.fields[info]}", markup=False, table_column=Column(no_wrap=True)
        ),
        console=console,
        refresh_per_second=5,
        redirect_stdout=False,
        redirect_stderr=False,
    )


def run_info(step: int, steps: int, rate: float) -> str:
    """`1,200/5,000 steps  12,345 steps/s` (or `starting` before a rate)."""
    where = f"{step:,}/{steps:,} steps"
    if rate <= 0:
        return f"{where}  starting (compiling kernels)"
    return f"{where}  {rate:,.0f} steps/s"


class ExperimentDisplay:
    """Draws `run_experiment`'s progress snapshots: call it with each one.

    Live: an overall bar (runs done of all, running, failed, the smoothed
    ETA) and a line per running run with its own steps and steps/s. Plain:
    one line each time a run ends.
    """

    def __init__(self, stream=None, live: bool | None = None):
        self.console = _console(stream, live)
        self.live = _live(self.console)
        self._bars: Progress | None = None
        self._rows: dict[str, int] = {}
        self._ended = -1

    def __call__(self, snap: dict) -> None:
        summary = (
            f"{snap['done']}/{snap['total']} done, {snap['running']} running, "
            f"{snap['failed']} failed, ETA {eta_text(snap['eta_s'])}"
        )
        if self.live:
            self._draw(snap, summary)
        elif snap["done"] + snap["failed"] != self._ended:
            self._ended = snap["done"] + snap["failed"]
            self.console.print(f"runs {summary}", soft_wrap=True, markup=False)

    def _draw(self, snap: dict, summary: str) -> None:
        if self._bars is None:
            self._bars = _bars(self.console)
            self._bars.start()
            self._overall = self._bars.add_task("runs", total=snap["total"], info="")
        bars = self._bars
        ended = snap["done"] + snap["failed"]
        bars.update(self._overall, completed=ended, info=summary)
        running = {r["file"]: r for r in snap["runs"]}
        for file in list(self._rows):
            if file not in running:
                bars.remove_task(self._rows.pop(file))
        for file, r in running.items():
            if file not in self._rows:
                self._rows[file] = bars.add_task(f"  {file}", total=None, info="")
            bars.update(
                self._rows[file],
                completed=r["step"],
                total=r["steps"] or None,
                info=run_info(r["step"], r["steps"], r["steps_per_s"]),
            )

    def close(self) -> None:
        """Stop drawing (the last state stays on the screen)."""
        if self._bars is not None:
            self._bars.stop()  # after Ctrl-C the runs' lines show where they were
            self._bars = None
            self._rows.clear()


class RunBar:
    """One run's bar with steps/s and ETA, the rate from the first sample.

    Plain: a line every 10 % (and the first), as
    `[#####-----] 50% 1000/2000 steps  12,345 steps/s  ETA 0:01`.
    """

    def __init__(self, title: str, steps: int, stream=None, live=None):
        self.console = _console(stream, live)
        self.live = _live(self.console)
        self.steps = steps
        self.meter = StepRate()
        self._decile = -1
        self._bars = None
        if self.live:
            self._bars = _bars(self.console)
            self._task = self._bars.add_task(title, total=steps, info="")
            self._bars.start()

    def update(self, step: int, now: float) -> None:
        """The run reached `step` at time `now` (a sample)."""
        rate = self.meter.update(step, now)
        if self._bars is not None:
            info = run_info(step, self.steps, rate)
            if rate > 0:
                info += f"  ETA {eta_text(self.meter.eta(step, self.steps))}"
            self._bars.update(self._task, completed=step, info=info)
            return
        frac = step / self.steps
        if int(frac * 10) > self._decile:
            self._decile = int(frac * 10)
            self.console.print(self.line(step, rate), soft_wrap=True, markup=False)

    def line(self, step: int, rate: float) -> str:
        """The plain line at `step`."""
        frac = step / self.steps
        bar = "#" * int(frac * 20)
        if rate > 0:
            timing = (
                f"{rate:,.0f} steps/s  ETA {eta_text(self.meter.eta(step, self.steps))}"
            )
        else:
            timing = "starting (compiling kernels)"
        return f"[{bar:<20}] {frac:4.0%} {step}/{self.steps} steps  {timing}"

    def close(self) -> None:
        """Stop drawing (the last state stays on the screen)."""
        if self._bars is not None:
            self._bars.stop()
            self._bars = None


def track(items: Iterable, total: int, label: str, quiet=False) -> Iterator:
    """Iterate `items` with a bar on a terminal (nothing elsewhere or if quiet)."""
    console = _console()
    if quiet or not _live(console):
        yield from items
        return
    bars = _bars(console)
    task = bars.add_task(label, total=total, info="")
    with bars:
        for i, item in enumerate(items, 1):
            yield item
            bars.update(task, completed=i, info=f"{i}/{total}")
