"""A run killed (SIGKILL) at any moment and run again by the same command
equals, dataset for dataset, the run never interrupted: every shipped
scenario and the example plugin's. The other faults: test_reliability.py."""

from __future__ import annotations

import signal

import pytest
from faults import SHORT, assert_same_datasets, child, reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swarmkit
from swarmkit.store import RunFiles
from swarmkit.testing import datasets


@pytest.mark.parametrize("name", [n for n in SHORT if n != "quickstart"])
@settings(
    max_examples=1,  # a kill moment per scenario (any moment: the next test)
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    kills=st.lists(st.floats(0.05, 0.95), min_size=1, max_size=2),
    seed=st.sampled_from([1, 2, 3]),
)
def test_resume_after_sigkill_equals_an_uninterrupted_run(
    name, kills, seed, tmp_path_factory
):
    ref = reference(name, seed, tmp_path_factory)
    _, steps, _ = SHORT[name]
    out = tmp_path_factory.mktemp(name) / "run.h5"
    files = RunFiles.of(out)
    seeded = ["--set", f"scenario.seed={seed}"]
    for frac in kills:
        killed = child(name, out, "--kill-at", int(frac * steps), *seeded)
        assert killed.returncode == -signal.SIGKILL, killed.stderr
        assert not files.final.exists()  # only a complete run gets the name
    had_checkpoint = files.checkpoint.exists()
    done = child(name, out, *seeded)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    if had_checkpoint:
        assert "resuming" in done.stderr and "is gone" in done.stderr
        run = swarmkit.load(out)
        assert run.attrs["resumed_from"]
    assert_same_datasets(ref, datasets(out))
    assert not files.part.exists() and not files.checkpoint.exists()
    assert not files.lock.exists()
