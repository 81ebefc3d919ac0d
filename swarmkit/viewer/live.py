"""The live view: the newest frame of a running simulation, for the page.

`LiveFeed` is an observer passed to a run from outside the scenario (like
the progress bar), so it is neither in the scenario nor in a checkpoint.
At most `rate` times a second of wall time it copies one frame
(`behaviour.capture`) into a slot the server thread reads; the simulation
never waits for the page: a page slower than the run simply sees fewer
frames. It draws no random numbers and writes nothing, so the run file is
the same with and without a live view.
"""

from __future__ import annotations

import threading
import time

from ..behaviour import capture, scene_of, state_names
from ..plugins import hookimpl
from .payload import plain, scene_json

#: steps between looks at the clock (a frame is shared at most `rate` a second)
TICK_STEPS = 5


class LiveFeed:
    """Shares a run's newest frame with the viewer's server thread."""

    #: its frames come from `behaviour.capture`, in robot-id order
    follows_robot_ids = True

    def __init__(self, rate: float = 25.0):
        self.interval = 1.0 / rate
        self._lock = threading.Lock()
        self._last = -1.0
        self.seq = -1
        self.status = "starting"
        self.finished_path: str | None = None
        self._meta: dict | None = None
        self._frame: dict | None = None

    @hookimpl
    def swarmkit_run_start(self, run):
        """Describe the scene and start sampling frames."""
        world = run.world
        scene = scene_of(world)
        self._states = state_names(world)
        info = run.scenario.meta
        meta = {
            "name": info.name,
            "title": info.description or info.name,
            "total_steps": int(run.steps),
            "n_robots": int(world.n),
            "n_items": int(len(world.item_pos)),
            "path": str(run.path) if run.path else None,
            "scene": scene_json(scene, run.scenario.setup.world.type),
        }
        first = capture(run, self._states)
        meta["series"] = sorted(first)
        with self._lock:
            self._meta = meta
            self.status = "running"
        self._share(run, run.step)
        # a look at the clock every few steps: every step cost ~5 % at N = 8
        run.call_every(TICK_STEPS, self._tick)

    def _tick(self, run, step: int) -> None:
        now = time.monotonic()
        if now - self._last >= self.interval:
            self._last = now
            self._share(run, step)

    def _share(self, run, step: int) -> None:
        frame = capture(run, self._states)
        with self._lock:
            self._frame = {"step": int(step), **frame}
            self.seq += 1

    @hookimpl
    def swarmkit_run_end(self, run):
        """Share the final frame and say the run is over."""
        if self._meta is None:
            return
        self._share(run, run.step)
        with self._lock:
            self.status = "finished"

    def finished(self, path) -> None:
        """The run file is complete at `path`: the page can open it."""
        with self._lock:
            self.finished_path = str(path)
            self.status = "complete"

    def stopped(self, why: str) -> None:
        """The run ended without a complete file (interrupted, failed)."""
        with self._lock:
            self.status = why

    def poll(self, since: int) -> dict:
        """What the page asks for: the status, and the frame if newer."""
        with self._lock:
            meta, frame, seq, status = self._meta, self._frame, self.seq, self.status
        out = {"seq": seq, "status": status, "complete": self.finished_path is not None}
        if since < 0 and meta is not None:
            out["meta"] = meta
        if frame is not None and seq != since:
            out["frame"] = _encode(frame)
        return out


def _encode(frame: dict) -> dict:
    out = {}
    for key, values in frame.items():
        if key == "step":
            out[key] = values
        elif key == "pose":
            out[key] = plain(values, 3)
        else:
            out[key] = plain(values, 4)
    return out
