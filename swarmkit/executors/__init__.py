"""Where the runs of an experiment execute: here, a process pool, or Dask.

Every run is one task: a plain dict (the resolved single-run scenario, the
run file's path, the experiment folder and the run's index entry) handed
to `run_task`, a module-level function, so it pickles to any worker. A task
never raises: a run that fails is returned as `status = "failed"` with its
error, and the other runs go on. A run whose files hold a checkpoint
resumes from it, wherever it runs.

`Executor.results(tasks)` yields outcome dicts: `{"path", "status"}` with
status `running` when a task starts (where the executor knows), then one
final outcome per task (`complete`, `failed`, `interrupted`) with `error`,
`wall_s`, `resumed_from` and `attempts`. With a `report(path, step, steps,
steps_per_s)` callback, executors that can carry it from their workers
(in-process, the process pool, Dask) call it as each run goes (see
`swarmkit.progress.Reporter`).
"""

from __future__ import annotations

import contextlib
import gc
import sys
import time
import traceback
import types
from collections.abc import Callable, Iterator
from pathlib import Path

from ..errors import SwarmkitError

SCHEDULER_TIMEOUT_S = 5


class ExecutorError(SwarmkitError):
    """An executor could not be started (e.g. no Dask scheduler answers)."""


def run_task(task: dict, report: Callable[[int, int, float], None] | None = None):
    """Run one task {"scenario": dict, "path": str, ...}; return its outcome.

    :param report: called with (step, steps, steps_per_s) as the run goes.
    """
    from ..errors import RunFailed, RunInterrupted
    from ..progress import Reporter
    from ..runner import execute_at
    from ..scenario import load_scenario

    start = time.perf_counter()
    outcome = {
        "path": task["path"],
        "status": "failed",
        "error": "",
        "wall_s": 0.0,
        "resumed_from": None,
    }
    try:
        scenario = load_scenario(task["scenario"])
        result = execute_at(
            scenario,
            Path(task["path"]),
            overwrite=task.get("overwrite", False),
            replace=True,  # the experiment's own folder: nothing else to keep
            observers=[Reporter(report)] if report is not None else [],
        )
        outcome["status"] = "complete"
        outcome["resumed_from"] = result.resumed_from
    except RunFailed as exc:
        outcome["error"] = str(exc)
    except (RunInterrupted, KeyboardInterrupt):
        outcome["status"] = "interrupted"
    except SwarmkitError as exc:  # e.g. another process holds the run's lock
        outcome["error"] = str(exc)
    except Exception as exc:  # a task must report, never raise
        outcome["error"] = f"{type(exc).__name__}: {exc}"
        outcome["traceback"] = traceback.format_exc(limit=5)
    outcome["wall_s"] = time.perf_counter() - start
    # a finished run is cyclic garbage: free its world now, or a worker builds
    # the next run's beside it (at N = 100,000, twice the memory); a full
    # collection costs about 50 ms, once per run
    gc.collect()
    return outcome


@contextlib.contextmanager
def main_hidden():
    """Start workers without them re-running the parent's main script.

    A spawned child imports the parent's `__main__` first, so a script that
    calls `run_experiment(jobs=2)` without an `if __name__ == "__main__":`
    guard would start the experiment again in every worker, which dies of
    it. Workers run only swarmkit's task function and need nothing from
    the script, so they are shown an empty `__main__` while they start.
    """
    main = sys.modules["__main__"]
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        sys.modules["__main__"] = main


class Executor:
    """Runs tasks; `results(tasks)` yields outcome dicts as runs start and end."""

    name = ""
    workers = 1

    def results(self, tasks: list[dict], report=None) -> Iterator[dict]:
        """Outcomes as runs start and end; `report(path, step, steps,
        steps_per_s)` as they go, where the executor can carry it."""
        raise NotImplementedError

    def close(self) -> None:
        """Release workers."""


class InProcess(Executor):
    """One run after the other, in this process (`--jobs 1`)."""

    name = "in-process"

    def results(self, tasks, report=None):
        for task in tasks:
            yield {"path": task["path"], "status": "running"}
            outcome = run_task(task, _for_path(report, task["path"]))
            outcome["attempts"] = 1
            yield outcome
            if outcome["status"] == "interrupted":  # Ctrl-C: stop the experiment
                raise KeyboardInterrupt


def _for_path(report, path: str):
    if report is None:
        return None
    return lambda step, steps, rate: report(path, step, steps, rate)


def make_executor(kind: str, jobs: int, scheduler: str | None) -> Executor:
    """The executor for `--executor KIND --jobs N [--scheduler ADDR]`."""
    if kind == "dask":
        from .cluster import Dask

        return Dask(scheduler, jobs)
    if scheduler:
        raise ExecutorError("--scheduler needs --executor dask")
    if jobs <= 1:
        return InProcess()
    from .pool import ProcessPool

    return ProcessPool(jobs)


__all__ = [
    "SCHEDULER_TIMEOUT_S",
    "Executor",
    "ExecutorError",
    "InProcess",
    "main_hidden",
    "make_executor",
    "run_task",
]
