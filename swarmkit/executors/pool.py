"""A local pool of worker processes that survives its workers and its parent.

Each worker is a spawned process with two pipes from the parent: tasks
(one at a time, outcomes back) and control (a "stop" request). The parent
knows which task each worker holds, so:

- a worker that dies (killed, out of memory, a crash in native code) costs
  only its run: the run is retried once in a fresh worker — resuming from
  its checkpoint — and then reported failed with the cause;
- Ctrl-C, SIGTERM or SIGHUP to the parent stops the workers' runs at their
  next step (through the control pipe, never a second signal) and reports
  them interrupted;
- when the parent dies, however it dies, its end of the control pipe
  closes: each worker stops its run at the next step, records the outcome
  in the experiment's index itself, and exits — within seconds.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections import deque
from multiprocessing.connection import wait

from ..interrupts import absorb_sigint, clear_stop, deferred_signals, request_stop
from . import Executor, main_hidden, run_task

#: a worker whose parent died gets this long to stop its run cleanly
ORPHAN_GRACE_S = 30
ATTEMPTS = 2


def worker_threads(jobs: int, cores: int | None = None) -> int | None:
    """How many threads each of `jobs` workers gives numba's parallel
    kernels (the large-grid ray cast): the cores shared out, at least one,
    so the pool does not run more threads than cores. None when the user
    chose with NUMBA_NUM_THREADS (each worker then keeps numba's own)."""
    if os.environ.get("NUMBA_NUM_THREADS"):
        return None
    if cores is None:
        import numba

        cores = numba.config.NUMBA_DEFAULT_NUM_THREADS  # the usable cores
    return max(1, cores // max(1, jobs))


class _Worker:
    def __init__(self, ctx, threads: int | None = None):
        self.tasks, child_tasks = ctx.Pipe()
        self.control, child_control = ctx.Pipe()
        self.proc = ctx.Process(
            target=worker_main,
            args=(child_tasks, child_control, threads),
            daemon=True,
        )
        with main_hidden():
            self.proc.start()
        child_tasks.close()
        child_control.close()
        self.task: dict | None = None
        self.attempt = 0

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.control.send("stop")

    def close(self) -> None:
        for conn in (self.tasks, self.control):
            with contextlib.suppress(OSError):
                conn.close()


def _exit_cause(code: int | None) -> str:
    if code is None:
        return "it vanished"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        hint = " (killed: out of memory, or by a user)" if -code == 9 else ""
        return f"it was killed by {name}{hint}"
    return f"it exited with code {code}"


class ProcessPool(Executor):
    """A local pool of `jobs` spawned worker processes (see the module doc)."""

    name = "process pool"

    def __init__(self, jobs: int):
        self.workers = jobs
        self._ctx = multiprocessing.get_context("spawn")
        self._idle: list[_Worker] = []
        self._all: list[_Worker] = []

    def _worker(self) -> _Worker:
        if self._idle:
            return self._idle.pop()
        w = _Worker(self._ctx, worker_threads(self.workers))
        self._all.append(w)
        return w

    def results(self, tasks, report=None):
        queue = deque((t, 1) for t in tasks)
        busy: list[_Worker] = []
        stopping = False
        with deferred_signals() as interrupt:
            while queue or busy:
                while queue and not stopping and len(busy) < self.workers:
                    task, attempt = queue.popleft()
                    w = self._worker()
                    try:
                        w.tasks.send(task)
                    except OSError:  # died while idle: forget it, try another
                        self._discard(w)
                        queue.appendleft((task, attempt))
                        continue
                    w.task, w.attempt = task, attempt
                    busy.append(w)
                    yield {"path": task["path"], "status": "running"}
                conns = [w.tasks for w in busy] + [w.proc.sentinel for w in busy]
                ready = set(wait(conns, timeout=0.25)) if conns else set()
                for w in list(busy):
                    outcome = self._collect(w, ready, report)
                    if outcome is None:
                        continue
                    busy.remove(w)
                    if outcome.get("status") == "retry":
                        if not stopping:
                            queue.appendleft((w.task, w.attempt + 1))
                            continue
                        outcome = {"path": w.task["path"], "status": "interrupted"}
                    yield outcome
                if interrupt.requested and not stopping:
                    stopping = True  # runs not started stay planned
                    queue.clear()
                    for w in busy:
                        w.stop()
        if stopping:
            raise KeyboardInterrupt

    def _collect(self, w: _Worker, ready: set, report) -> dict | None:
        """The worker's outcome if it finished (or died), else None; progress
        messages on the way go to `report`."""
        while w.tasks in ready or w.tasks.poll():
            ready = ()
            try:
                outcome = w.tasks.recv()
            except (EOFError, OSError):
                break
            if outcome.get("status") == "progress":
                if report is not None:
                    report(outcome["path"], *outcome["at"])
                continue
            outcome["attempts"] = w.attempt
            self._idle.append(w)
            return outcome
        if w.proc.is_alive():
            return None
        w.proc.join(1)
        cause = _exit_cause(w.proc.exitcode)
        self._discard(w)
        if w.attempt < ATTEMPTS:
            return {"status": "retry"}
        return {
            "path": w.task["path"],
            "status": "failed",
            "wall_s": 0.0,
            "attempts": w.attempt,
            "error": f"the worker process running it died twice; the last time "
            f"{cause}. Its files keep what was written up to its last checkpoint.",
        }

    def _discard(self, w: _Worker) -> None:
        w.close()
        if w in self._all:
            self._all.remove(w)
        if w in self._idle:
            self._idle.remove(w)

    def close(self):
        for w in self._all:
            with contextlib.suppress(OSError):
                w.tasks.send(None)
        deadline = time.monotonic() + 10
        for w in self._all:
            w.proc.join(max(0.1, deadline - time.monotonic()))
            if w.proc.is_alive():
                w.proc.kill()
                w.proc.join(1)
            w.close()
        self._all.clear()
        self._idle.clear()


# -- the worker process ---------------------------------------------------------


def worker_main(tasks, control, threads: int | None = None) -> None:
    """A worker: run tasks until told to stop or until the parent is gone;
    numba's parallel kernels use `threads` threads (None: numba's default)."""
    absorb_sigint()  # the parent decides what to stop (a run installs its own)
    if threads is not None:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    orphaned = threading.Event()
    threading.Thread(
        target=_listen, args=(control, orphaned), daemon=True, name="control"
    ).start()
    while not orphaned.is_set():
        try:
            task = tasks.recv()
        except (EOFError, OSError):
            return
        if task is None:
            return
        clear_stop()
        outcome = run_task(task, _sender(tasks, task["path"]))
        try:
            tasks.send(outcome)
        except OSError:  # the parent is gone: keep the index true ourselves
            _record_orphan(task, outcome)
            return


def _sender(tasks, path: str):
    """Progress of the worker's run as messages to the parent."""

    def report(step, steps, rate):
        with contextlib.suppress(OSError):  # the parent is gone: run on
            tasks.send({"path": path, "status": "progress", "at": (step, steps, rate)})

    return report


def _listen(control, orphaned: threading.Event) -> None:
    """Stop requests from the parent; its death closes the pipe."""
    while True:
        try:
            message = control.recv()
        except (EOFError, OSError):
            orphaned.set()
            request_stop()
            timer = threading.Timer(ORPHAN_GRACE_S, os._exit, args=(3,))
            timer.daemon = True  # a worker that stopped in time exits at once
            timer.start()
            return
        if message == "stop":
            request_stop()


def _record_orphan(task: dict, outcome: dict) -> None:
    index = task.get("index")
    if not index:
        return
    from ..experiment import record_outcome

    with contextlib.suppress(Exception):
        record_outcome(
            index["folder"], index["file"], outcome["status"], outcome.get("error", "")
        )
