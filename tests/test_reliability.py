"""Runs that survive faults: SIGKILL at any wall-clock moment, SIGTERM and
SIGHUP stop with a checkpoint; full disks; one writer per file;
--overwrite never destroys a complete run early; stale runs. (A run
killed at any step equals the run never interrupted: test_resume.py.)

Faults happen in child processes (tests/fault_child.py and the CLI), for
real: SIGKILL leaves nothing a chance to clean up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner
from faults import ROOT, assert_same_datasets, child, cli

import swarmkit
from swarmkit.cli import main
from swarmkit.locks import FileLock
from swarmkit.store import RunFiles
from swarmkit.testing import datasets

QUICK = ROOT / "scenarios" / "quickstart.toml"
LONG = ["--set", "scenario.checkpoint_every=1000", "--quiet"]
LONG_60K = [*LONG, "--set", "scenario.steps=60000"]


def test_sigkill_at_any_moment_then_the_same_command_resumes(tmp_path):
    """Kills at wall-clock moments (mid-write, mid-checkpoint, anywhere)."""
    ref = tmp_path / "ref"
    done = cli("run", QUICK, "--out", ref, *LONG)
    done.communicate(timeout=300)
    assert done.returncode == 0
    expected = datasets(ref / "quickstart-seed1.h5")
    rng = np.random.default_rng(7)
    out = tmp_path / "killed"
    for delay in rng.uniform(1.0, 2.5, 3):
        proc = cli("run", QUICK, "--out", out, *LONG)
        time.sleep(delay)
        proc.kill()
        proc.communicate(timeout=60)
    again = cli("run", QUICK, "--out", out, *LONG)
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert "Traceback" not in err
    assert_same_datasets(expected, datasets(out / "quickstart-seed1.h5"))


@pytest.mark.parametrize(
    "sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"]
)
def test_sigterm_and_sighup_stop_with_a_checkpoint_and_resume(tmp_path, sig):
    out = tmp_path / "run.h5"
    stopped = child("quickstart", out, "--term-at", 1000)
    assert stopped.returncode == 130, stopped.stderr
    # SIGHUP the same way: through the CLI, at a random moment (60,000
    # steps: the quickstart's 20,000 could end inside the wait below)
    proc = cli("run", QUICK, "--out", tmp_path / "cli", *LONG_60K)
    part = tmp_path / "cli" / "quickstart-seed1.h5.part"
    deadline = time.monotonic() + 60
    while not part.exists() and time.monotonic() < deadline:
        time.sleep(0.02)  # stepping has begun: the run handles signals now
    time.sleep(0.3)
    os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal")  # a very fast machine
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "checkpoint at step" in err
    run = swarmkit.load(part)
    assert run.status == "interrupted"
    step = run.attrs["steps_done"]
    again = cli("run", QUICK, "--out", tmp_path / "cli", *LONG_60K)
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0 and f"from step {step}" in err, err
    files = RunFiles.of(out)
    run = swarmkit.load(files.part)
    assert run.status == "interrupted" and run.attrs["steps_done"] == 1000
    assert child("quickstart", out).returncode == 0
    assert swarmkit.load(out).attrs["resumed_from"] == [1000]


def test_a_full_file_size_limit_stops_cleanly_and_resumes(tmp_path):
    ref = datasets(_complete(tmp_path / "ref.h5"))
    out = tmp_path / "run.h5"
    files = RunFiles.of(out)
    # the file outgrows the limit (with its 1 MiB margin) after checkpoints
    stopped = child("quickstart", out, "--fsize", 2**20 + 300_000, *LONGER)
    assert stopped.returncode == 1, stopped.stderr
    assert "file-size limit" in stopped.stderr and "Traceback" not in stopped.stderr
    assert "resume from step" in stopped.stderr
    part = swarmkit.load(files.part)  # whole: the write was refused before
    assert part.status == "failed" and "file-size limit" in part.attrs["error"]
    assert swarmkit.load(files.checkpoint).attrs["steps_done"] > 0
    done = child("quickstart", out, *LONGER)
    assert done.returncode == 0 and "resuming" in done.stderr, done.stderr
    assert_same_datasets(ref, datasets(out))


def test_a_write_that_fails_inside_hdf5_is_abandoned_not_a_crash(tmp_path):
    ref = datasets(_complete(tmp_path / "ref.h5"))
    out = tmp_path / "run.h5"
    files = RunFiles.of(out)
    stopped = child(
        "quickstart", out, "--fsize", 200_000, "--no-space-check", *LONGER
    )  # the file reaches about 285 kB
    # HDF5 fails half-way through a write: no segfault, one clear message
    assert stopped.returncode == 1, stopped.stderr
    assert "file-size limit" in stopped.stderr and "damaged" in stopped.stderr
    assert "Traceback" not in stopped.stderr
    assert swarmkit.load(files.checkpoint).attrs["steps_done"] > 0
    done = child("quickstart", out, *LONGER)
    assert done.returncode == 0 and "resuming" in done.stderr, done.stderr
    assert_same_datasets(ref, datasets(out))


LONGER = ["--set", "scenario.steps=20000", "--set", "scenario.checkpoint_every=2000"]


def _complete(path):
    done = child("quickstart", path, *LONGER)
    assert done.returncode == 0, done.stderr
    return path


def test_a_tiny_filesystem_fills_up_cleanly(tmp_path):
    mount = tmp_path / "tiny"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1400k", "tmpfs", str(mount)],
        capture_output=True,
    )
    if made.returncode != 0:
        pytest.skip("cannot mount a small tmpfs here")
    try:
        out = mount / "run.h5"
        stopped = child("quickstart", out, *LONGER)  # ~2 x 285 kB + 1 MiB kept free
        assert stopped.returncode == 1, stopped.stderr
        assert "disk is full" in stopped.stderr
        assert "Traceback" not in stopped.stderr
        files = RunFiles.of(out)
        assert swarmkit.load(files.part).status == "failed"
        assert swarmkit.load(files.checkpoint).attrs["steps_done"] > 0
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def test_memory_running_out_keeps_the_checkpoint(tmp_path, small, monkeypatch):
    small["scenario"].update(plugins=["failing_plugin"], checkpoint_every=100)
    small["task"] = {"type": "failing-task", "at_step": 250, "memory": True}
    with pytest.raises(swarmkit.RunStopped, match="memory ran out") as info:
        swarmkit.run(small, out=tmp_path)
    assert info.value.checkpoint_step == 200
    assert "resume from step 200" in str(info.value)


def test_overwrite_never_destroys_a_complete_run_before_the_new_one_is(tmp_path):
    out = tmp_path / "run.h5"
    assert child("quickstart", out).returncode == 0
    before = datasets(out)
    killed = child(
        "quickstart", out, "--set", "scenario.seed=9", "--kill-at", 1500
    )  # a different run, asked to overwrite, killed half-way
    assert killed.returncode == 1 and "different run" in killed.stderr
    proc = cli("run", QUICK, "--out", tmp_path / "o", *LONG)
    proc.communicate(timeout=300)
    complete = tmp_path / "o" / "quickstart-seed1.h5"
    kept = datasets(complete)
    args = ("run", QUICK, "--out", tmp_path / "o", "--seed", "1", "--overwrite",
            "--set", "world.items.count=30", *LONG)  # fmt: skip
    # killed once it has written a checkpoint (step 1,000 of 20,000), not
    # after a fixed sleep: on a fast machine the whole run took under 1.5 s
    pending = RunFiles.of(complete).checkpoint
    assert not pending.exists()  # a complete run keeps none
    other = cli(*args)
    deadline = time.monotonic() + 120
    while not pending.exists() and time.monotonic() < deadline:
        assert other.poll() is None, "the new run ended before it was killed"
        time.sleep(0.01)
    other.kill()
    other.communicate(timeout=60)
    assert swarmkit.load(complete).status == "complete"
    assert_same_datasets(kept, datasets(complete))
    assert_same_datasets(before, datasets(out))
    had_checkpoint = RunFiles.of(complete).checkpoint.exists()
    again = cli(*args)  # the same command: resumes, then replaces the old run
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert ("resuming" in err) == had_checkpoint
    assert swarmkit.load(complete).scenario["world"]["items"]["count"] == 30


def test_a_second_writer_is_refused_and_the_first_run_is_untouched(tmp_path):
    # long enough to still be writing when the second process has started
    first = cli("run", QUICK, "--out", tmp_path, "--set", "scenario.steps=200000",
                *LONG)  # fmt: skip
    lock = tmp_path / "quickstart-seed1.h5.lock"
    deadline = time.monotonic() + 60
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run(
        [sys.executable, "-m", "swarmkit.cli", "run", str(QUICK), "--out",
         str(tmp_path), "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert second.returncode == 1
    assert "is being written by pid" in second.stderr
    assert f"pid {first.pid}" in second.stderr and "Traceback" not in second.stderr
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert swarmkit.load(tmp_path / "quickstart-seed1.h5").status == "complete"


def test_a_stale_lock_is_taken_over(tmp_path, small):
    path = tmp_path / "small-seed1.h5.lock"
    path.write_text('{"pid": 999999, "host": "gone", "since": "then"}')
    assert swarmkit.run(small, out=tmp_path).exists()  # nobody holds the flock
    held = FileLock(tmp_path / "x.lock", "x").acquire()
    with pytest.raises(swarmkit.SwarmkitError, match="being written by pid"):
        FileLock(tmp_path / "x.lock", "x").acquire()
    held.release()
    assert not (tmp_path / "x.lock").exists()


def test_a_refusal_names_the_holder_while_it_rewrites_its_information(tmp_path):
    # the holder's heartbeat rewrites the lock file; a refused writer reading
    # it meanwhile must still find the pid (it used to read an emptied file)
    path = tmp_path / "x.lock"
    path.write_text('{"pid": 1, "host": "a much longer host name than ours"}')
    held = FileLock(path, "x").acquire()  # over a dead holder's longer text
    stop = threading.Event()

    def beat():
        k = 0
        while not stop.is_set():
            k += 1
            held.update(heartbeat="x" * (k % 40))  # longer and shorter

    beating = threading.Thread(target=beat)
    beating.start()
    try:
        for _ in range(300):
            with pytest.raises(swarmkit.SwarmkitError) as refused:
                FileLock(path, "x").acquire()
            assert f"being written by pid {os.getpid()}" in str(refused.value)
    finally:
        stop.set()
        beating.join()
        held.release()


def test_a_killed_run_shows_as_stale_and_says_where_it_resumes(tmp_path):
    out = tmp_path / "run.h5"
    assert child("quickstart", out, "--kill-at", 1600).returncode == -9
    res = CliRunner().invoke(main, ["info", str(out)])
    assert res.exit_code == 0, res.output
    assert "stale: the process that wrote it (pid" in res.output
    assert "last advanced at" in res.output
    assert "checkpoint           step 1400" in res.output
    assert swarmkit.load(out).status == "stale"


def test_a_run_in_progress_shows_as_running(tmp_path):
    # long enough to be seen (the quickstart's steps take 0.5 s); stopped
    # once seen
    proc = cli("run", QUICK, "--out", tmp_path, "--set", "scenario.steps=400000",
               *LONG)  # fmt: skip
    part = tmp_path / "quickstart-seed1.h5.part"
    deadline = time.monotonic() + 60
    status = None
    while time.monotonic() < deadline and proc.poll() is None:
        if part.exists():
            try:
                status = swarmkit.load(tmp_path / "quickstart-seed1.h5").status
                break
            except swarmkit.RunFileError:
                pass  # caught mid-flush: retry
        time.sleep(0.05)
    proc.kill()
    proc.communicate(timeout=60)
    assert status == "running"
