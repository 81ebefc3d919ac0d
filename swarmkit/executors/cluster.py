"""Tasks submitted to a Dask distributed cluster (`--executor dask`).

With an address, connects to that scheduler within SCHEDULER_TIMEOUT_S
seconds — also when something accepts the connection but never speaks the
Dask protocol — and refuses a malformed address before trying; without
one, starts a local cluster of `jobs` single-threaded worker processes.
Dask retries a task whose worker died; a run it gives up on is reported
failed with the cause. Workers send each run's progress as events on a
topic of this experiment's own (`Worker.log_event`), which the client
subscribes to; the events are handed on from the thread that yields the
outcomes, never from Dask's.
"""

from __future__ import annotations

import queue
import threading
import time
import uuid

from . import SCHEDULER_TIMEOUT_S, Executor, ExecutorError, main_hidden, run_task


def check_address(address: str) -> None:
    """Raise ExecutorError unless `address` looks like a Dask scheduler address."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address, strict=True)
        if scheme in ("tcp", "tls"):
            host, port = parse_host_port(location)
            if not host or port is None or not 0 < int(port) < 65536:
                raise ValueError("no host or port")
    except Exception as exc:
        raise ExecutorError(
            f"--scheduler {address!r} is not a Dask scheduler address ({exc}); "
            f"use tcp://HOST:PORT."
        ) from None


def _connect(address: str, timeout: float):
    import distributed

    box: dict = {}

    def target():
        try:
            box["client"] = distributed.Client(
                address, timeout=timeout, set_as_default=False
            )
        except BaseException as exc:  # reported below, in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=target, daemon=True, name="dask-connect")
    thread.start()
    thread.join(timeout + 2)
    if thread.is_alive() or "error" in box:
        why = (
            "something accepted the connection but never answered"
            if thread.is_alive()
            else type(box["error"]).__name__
        )
        raise ExecutorError(
            f"no Dask scheduler answered at {address} within {timeout:g} s ({why}). "
            f"Check the address (tcp://HOST:PORT) and that the scheduler is running."
        )
    return box["client"]


class Dask(Executor):
    """Tasks submitted to a Dask distributed cluster (see the module doc)."""

    name = "dask"

    def __init__(self, scheduler: str | None, jobs: int):
        try:
            import distributed
        except ImportError:
            raise ExecutorError(
                "--executor dask needs the dask extra: pip install 'swarmkit[dask]'"
            ) from None
        self._cluster = None
        if scheduler:
            check_address(scheduler)
            self.client = _connect(scheduler, SCHEDULER_TIMEOUT_S)
        else:
            try:
                with main_hidden():
                    self._cluster = distributed.LocalCluster(
                        n_workers=jobs,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                    )
                self.client = distributed.Client(self._cluster, set_as_default=False)
            except (OSError, TimeoutError) as exc:
                raise ExecutorError(
                    f"a local Dask cluster could not start ({exc})."
                ) from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def results(self, tasks, report=None):
        import distributed

        topic = f"swarmkit-progress-{uuid.uuid4().hex}"
        events: queue.SimpleQueue = queue.SimpleQueue()
        if report is not None:
            self.client.subscribe_topic(topic, events.put)
            tasks = [{**t, "progress_topic": topic} for t in tasks]
        futures = self.client.map(run_reporting_task, tasks, pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        try:
            with self.client.as_current():
                pending = distributed.as_completed(futures)
                while not pending.is_empty():
                    batch = pending.next_batch(block=False)
                    _hand_on(events, report)
                    for future in batch:
                        yield _outcome(future, by_key[future.key])
                    if not batch:
                        time.sleep(0.25)
        except BaseException:
            self.client.cancel(futures)
            raise
        finally:
            if report is not None:
                self.client.unsubscribe_topic(topic)

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def run_reporting_task(task: dict) -> dict:
    """`run_task` on a Dask worker, its progress as events on the task's topic."""
    topic = task.get("progress_topic")
    if topic is None:
        return run_task(task)
    from distributed import get_worker

    worker, path = get_worker(), task["path"]

    def report(step, steps, rate):
        worker.log_event(topic, {"path": path, "at": (step, steps, rate)})

    return run_task(task, report)


def _hand_on(events: queue.SimpleQueue, report) -> None:
    while True:
        try:
            _, message = events.get_nowait()
        except queue.Empty:
            return
        report(message["path"], *message["at"])


def _outcome(future, task) -> dict:
    try:
        outcome = future.result()
    except Exception as exc:  # the worker itself died (Dask gave up retrying)
        return {
            "path": task["path"],
            "status": "failed",
            "wall_s": 0.0,
            "error": f"the worker running it was lost: {type(exc).__name__}: {exc}",
        }
    outcome.setdefault("attempts", 1)
    return outcome
