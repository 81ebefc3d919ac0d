"""Where the runs of an experiment execute: here, a process pool, or Dask.

Every run is one task: a plain dict (the resolved single-run scenario and
the run file's path) handed to `run_task`, a module-level function, so it
pickles to any worker. A task never raises: a run that fails is returned as
`status = "failed"` with its error, and the other runs go on.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import time
import traceback
from collections.abc import Iterator
from pathlib import Path

from .errors import SwarmkitError
from .interrupts import absorb_sigint, deferred_sigint

SCHEDULER_TIMEOUT_S = 5


class ExecutorError(SwarmkitError):
    """An executor could not be started (e.g. no Dask scheduler answers)."""


def run_task(task: dict) -> dict:
    """Run one task {"scenario": dict, "path": str}; return its outcome dict."""
    from .errors import RunFailed, RunInterrupted
    from .runner import execute_at
    from .scenario import load_scenario

    start = time.perf_counter()
    outcome = {"path": task["path"], "status": "failed", "error": "", "wall_s": 0.0}
    try:
        scenario = load_scenario(task["scenario"])
        execute_at(scenario, Path(task["path"]), overwrite=True)
        outcome["status"] = "complete"
    except RunFailed as exc:
        outcome["error"] = str(exc)
    except (RunInterrupted, KeyboardInterrupt):
        outcome["status"] = "interrupted"
    except Exception as exc:  # a task must report, never raise
        outcome["error"] = f"{type(exc).__name__}: {exc}"
        outcome["traceback"] = traceback.format_exc(limit=5)
    outcome["wall_s"] = time.perf_counter() - start
    return outcome


class Executor:
    """Runs tasks; `results(tasks)` yields outcome dicts as runs finish."""

    name = ""
    workers = 1

    def results(self, tasks: list[dict]) -> Iterator[dict]:
        raise NotImplementedError

    def close(self) -> None:
        """Release workers."""


class InProcess(Executor):
    """One run after the other, in this process (`--jobs 1`)."""

    name = "in-process"

    def results(self, tasks):
        for task in tasks:
            outcome = run_task(task)
            yield outcome
            if outcome["status"] == "interrupted":  # Ctrl-C: stop the experiment
                raise KeyboardInterrupt


class ProcessPool(Executor):
    """A local process pool of `jobs` workers (spawned, not forked).

    On Ctrl-C, runs not yet started are cancelled and the running ones stop
    at their next step (status interrupted); their outcomes are still
    reported before KeyboardInterrupt is raised.
    """

    name = "process pool"

    def __init__(self, jobs: int):
        self.workers = jobs
        ctx = multiprocessing.get_context("spawn")
        self.pool = cf.ProcessPoolExecutor(
            max_workers=jobs, mp_context=ctx, initializer=absorb_sigint
        )

    def results(self, tasks):
        futures = {self.pool.submit(run_task, t): t for t in tasks}
        pending = set(futures)
        with deferred_sigint() as interrupt:
            stopping = False
            while pending:
                done, pending = cf.wait(
                    pending, timeout=0.25, return_when=cf.FIRST_COMPLETED
                )
                if interrupt.requested and not stopping:
                    stopping = True  # cancel what has not started; the
                    for future in pending:  # running runs stop at their
                        future.cancel()  # next step (their own handler)
                    pending = {f for f in pending if not f.cancelled()}
                for future in done:
                    if not future.cancelled():
                        yield _outcome(future, futures[future])
        if stopping:
            raise KeyboardInterrupt

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


class Dask(Executor):
    """Tasks submitted to a Dask distributed cluster.

    With an address, connects to that scheduler (giving up after
    SCHEDULER_TIMEOUT_S seconds); without one, starts a local cluster of
    `jobs` single-threaded worker processes.
    """

    name = "dask"

    def __init__(self, scheduler: str | None, jobs: int):
        try:
            import distributed
        except ImportError:
            raise ExecutorError(
                "--executor dask needs the dask extra: pip install 'swarmkit[dask]'"
            ) from None
        self._cluster = None
        try:
            if scheduler:
                self.client = distributed.Client(
                    scheduler, timeout=SCHEDULER_TIMEOUT_S, set_as_default=False
                )
            else:
                self._cluster = distributed.LocalCluster(
                    n_workers=jobs,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
                self.client = distributed.Client(self._cluster, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ExecutorError(
                f"no Dask scheduler answered at {scheduler} within "
                f"{SCHEDULER_TIMEOUT_S} s ({type(exc).__name__}). Check the "
                f"address (tcp://HOST:PORT) and that the scheduler is running."
            ) from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def results(self, tasks):
        import distributed

        futures = self.client.map(run_task, tasks, pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks, strict=True)}
        try:
            with self.client.as_current():
                for future in distributed.as_completed(futures):
                    yield _outcome(future, by_key[future.key])
        except BaseException:
            self.client.cancel(futures)
            raise

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def _outcome(future, task) -> dict:
    try:
        return future.result()
    except Exception as exc:  # the worker itself died
        return {
            "path": task["path"],
            "status": "failed",
            "wall_s": 0.0,
            "error": f"the worker running it was lost: {type(exc).__name__}: {exc}",
        }


def make_executor(kind: str, jobs: int, scheduler: str | None) -> Executor:
    """The executor for `--executor KIND --jobs N [--scheduler ADDR]`."""
    if kind == "dask":
        return Dask(scheduler, jobs)
    if scheduler:
        raise ExecutorError("--scheduler needs --executor dask")
    return InProcess() if jobs <= 1 else ProcessPool(jobs)
