"""A progress bar with steps/s and ETA, on stderr (an observer).

The CLI adds it to every single run. On a terminal it is a rich bar redrawn
a few times a second; elsewhere (a CI log) it prints a line every 10 %.
"""

from __future__ import annotations

import time

from swarmkit import NoParams, Observer, hookimpl
from swarmkit.display import RunBar


class Progress(Observer):
    """Draws `[#####-----] 50% 1000/2000 steps  12,345 steps/s  ETA 0:01`;
    the rate and ETA count from the first sample (after the kernels
    compile). `stream` and `live` choose where and how (tests set them)."""

    robot_rows = frozenset()
    #: reads no per-robot arrays (`swarmkit.renumbering`)
    follows_robot_ids = True

    name = "progress"
    Params = NoParams
    transient = frozenset({"bar"})  # a display: rebuilt at every run start
    stream = None
    live = None

    @hookimpl
    def swarmkit_run_start(self, run):
        title = run.scenario.meta.name
        self.bar = RunBar(title, int(run.steps), stream=self.stream, live=self.live)

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        self.bar.update(int(step), time.monotonic())

    @hookimpl
    def swarmkit_run_end(self, run, status, error):
        if hasattr(self, "bar"):
            self.bar.close()


@hookimpl
def swarmkit_register_components():
    return [Progress]
