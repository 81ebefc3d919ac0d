"""A plugin for the tests: a task that raises, or interrupts, at a given step."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import attrs
import numpy as np

from swarmkit import Task, hookimpl, param


@attrs.frozen
class FailingParams:
    """Parameters of `failing-task`."""

    at_step: int = param(50, help="step at which to fail")
    interrupt: bool = param(False, help="raise KeyboardInterrupt instead")
    memory: bool = param(False, help="raise MemoryError instead")
    kill_at: int = param(0, help="SIGKILL this process at this step (0: never)")
    kill_once: str = param(
        "", help="with kill_at: only if this file does not exist (it is created)"
    )
    threads_file: str = param(
        "", help="write numba's thread count into this file at set-up"
    )


class FailingTask(Task):
    """Rewards nothing, then raises at `at_step`."""

    name = "failing-task"
    Params = FailingParams

    def setup(self, world) -> None:
        self.n = world.n
        self.t = 0
        if self.params.threads_file:
            import numba

            Path(self.params.threads_file).write_text(str(numba.get_num_threads()))

    def step(self, world, active):
        self.t += 1
        if self.params.kill_at and self.t == self.params.kill_at:
            marker = Path(self.params.kill_once) if self.params.kill_once else None
            if marker is None or not marker.exists():
                if marker is not None:
                    marker.write_text("killed once")
                os.kill(os.getpid(), signal.SIGKILL)
        if self.t >= self.params.at_step:
            if self.params.interrupt:
                raise KeyboardInterrupt
            if self.params.memory:
                raise MemoryError("cannot allocate 8.00 GiB")
            raise ValueError("the sensor fell off")
        return np.zeros(self.n)


@hookimpl
def swarmkit_register_components():
    return [FailingTask]
