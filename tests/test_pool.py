"""Sweeps survive their workers and their parent: a dead worker costs only
its run (retried once, resuming from its checkpoint, then failed with the
cause); the parent's death or SIGTERM stops the workers within seconds; the
index always says what the files say; one sweep per folder."""

from __future__ import annotations

import contextlib
import gc
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w
from conftest import default_signals

import swarmkit
from swarmkit import testing
from swarmkit.engine import Run
from swarmkit.errors import SwarmkitError
from swarmkit.executors import run_task
from swarmkit.experiment import read_index, run_experiment
from swarmkit.scenario import load_scenario

TESTS = Path(__file__).resolve().parent


def killing_scenario(tmp_path, kill_at, once=True, steps=400):
    data = testing.small_scenario(scenario__steps=steps, scenario__checkpoint_every=100)
    data["scenario"]["plugins"] = ["failing_plugin"]
    data["task"] = {
        "type": "failing-task",
        "at_step": 10**6,
        "kill_at": 0,
        "kill_once": str(tmp_path / "killed-once") if once else "",
    }
    data["sweep"] = {"task.kill_at": [0, kill_at]}
    return data


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(TESTS), e.get("PYTHONPATH", "")])
    return e


def test_a_killed_worker_costs_only_its_run_which_is_retried(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", env()["PYTHONPATH"])  # spawned workers
    data = killing_scenario(tmp_path, kill_at=250)
    result = run_experiment(load_scenario(data), out=tmp_path / "e", replicates=2,
                            jobs=2)  # fmt: skip
    assert (result.complete, result.failed, result.retried) == (4, 0, 1)
    assert result.resumed == 1  # the retry went on from its checkpoint
    assert (tmp_path / "killed-once").exists()
    rows = read_index(tmp_path / "e")
    assert [r["status"] for r in rows] == ["complete"] * 4
    for row in rows:
        assert swarmkit.load(tmp_path / "e" / row["file"]).status == "complete"


def test_a_worker_that_always_dies_is_failed_with_the_cause(tmp_path, monkeypatch):
    monkeypatch.setenv("PYTHONPATH", env()["PYTHONPATH"])
    data = killing_scenario(tmp_path, kill_at=250, once=False)
    result = run_experiment(load_scenario(data), out=tmp_path / "e", replicates=1,
                            jobs=2)  # fmt: skip
    assert (result.complete, result.failed) == (1, 1)
    ((file, error),) = result.errors
    assert file.startswith("kill_at=250/")
    assert "died twice" in error and "SIGKILL" in error
    rows = {r["file"]: r["status"] for r in read_index(tmp_path / "e")}
    assert sorted(rows.values()) == ["complete", "failed"]


def _sweep(tmp_path, jobs=2, steps=100_000):
    # long enough to be stopped half-way on a fast machine's fast hour (a
    # 40,000-step run took 1.3 s of steps, against the tests' 0.5 s wait)
    data = testing.small_scenario(scenario__steps=steps, scenario__checkpoint_every=500)
    data["sweep"] = {"evolution.selection.pressure": [0.0, 1.0]}
    path = tmp_path / "exp.toml"
    path.write_text(tomli_w.dumps(data))
    proc = subprocess.Popen(
        [sys.executable, "-m", "swarmkit.cli", "run", str(path), "--jobs", str(jobs),
         "--out", str(tmp_path / "e")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True, env=env(), preexec_fn=default_signals,
    )  # fmt: skip
    return data, proc


def _worker_pids(folder: Path, n: int, timeout=90) -> list[int]:
    """The pids in the run locks, once `n` runs are being written."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pids = []
        for lock in folder.rglob("*.h5.lock"):
            with contextlib.suppress(OSError, ValueError, KeyError):
                pids.append(json.loads(lock.read_text())["pid"])
        if len(pids) >= n:
            return pids
        time.sleep(0.1)
    raise AssertionError("the workers did not start")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _gone_within(pids, seconds) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


def _agree(folder: Path) -> list[str]:
    """Every index row's status, checked against its files."""
    statuses = []
    for row in read_index(folder):
        try:
            status = swarmkit.load(folder / row["file"]).status
        except swarmkit.RunFileError:
            status = "planned"  # no file yet
        assert row["status"] == status, row
        statuses.append(status)
    return statuses


def test_the_parents_death_stops_its_workers_within_seconds(tmp_path):
    data, proc = _sweep(tmp_path)
    pids = _worker_pids(tmp_path / "e", 2)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGKILL)  # the parent only, nothing can clean up
    proc.communicate(timeout=30)
    assert _gone_within(pids, 15), "orphaned workers kept running"
    statuses = _agree(tmp_path / "e")
    assert statuses == ["interrupted", "interrupted"]
    again = run_experiment(
        load_scenario(data), out=tmp_path / "e", replicates=1, jobs=2
    )  # both resumed at once: this test is long enough
    assert (again.complete, again.resumed) == (2, 2)


def test_sigterm_to_the_parent_stops_the_sweep_and_keeps_the_index_true(tmp_path):
    data, proc = _sweep(tmp_path)
    pids = _worker_pids(tmp_path / "e", 2)
    time.sleep(0.5)
    os.kill(proc.pid, signal.SIGTERM)  # not the process group: only the parent
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert _gone_within(pids, 15)
    assert _agree(tmp_path / "e") == ["interrupted", "interrupted"]


def test_a_second_sweep_in_the_same_folder_is_refused(tmp_path):
    data, proc = _sweep(tmp_path, jobs=1)
    _worker_pids(tmp_path / "e", 1)
    try:
        with pytest.raises(SwarmkitError, match="is being written by pid"):
            run_experiment(load_scenario(data), out=tmp_path / "e", replicates=1)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=60)
    assert _agree(tmp_path / "e")  # the first sweep's files are whole


def test_a_task_leaves_no_run_behind_for_the_next_one(tmp_path):
    """A worker runs its tasks one after another: each task frees its run
    (a cycle of components and engine) before the next run is built, even
    with the automatic collector off, so a worker never holds two worlds."""
    task = {"scenario": testing.small_scenario(), "path": str(tmp_path / "a.h5")}
    gc.collect()
    gc.disable()
    try:
        outcome = run_task(task)
        alive = [o for o in gc.get_objects() if isinstance(o, Run)]
    finally:
        gc.enable()
    assert outcome["status"] == "complete", outcome
    assert alive == []


def test_workers_share_the_cores_among_numbas_threads(tmp_path, monkeypatch):
    import numba

    from swarmkit.executors.pool import worker_threads

    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    assert [worker_threads(jobs, cores=4) for jobs in (1, 2, 3, 4, 8)] == [
        4,
        2,
        1,
        1,
        1,
    ]
    # each worker of a pool of two takes its share before its run
    monkeypatch.setenv("PYTHONPATH", env()["PYTHONPATH"])  # spawned workers
    data = killing_scenario(tmp_path, kill_at=0, once=False, steps=20)
    data["sweep"] = {"task.at_step": [10**6, 10**6 + 1]}  # two runs, two files
    data["task"]["threads_file"] = str(tmp_path / "threads")
    result = run_experiment(load_scenario(data), out=tmp_path / "e", jobs=2)
    assert result.complete == 2
    share = max(1, numba.config.NUMBA_DEFAULT_NUM_THREADS // 2)
    assert (tmp_path / "threads").read_text() == str(share)
    monkeypatch.setenv("NUMBA_NUM_THREADS", "2")
    assert worker_threads(2, cores=4) is None  # the user's choice stands
