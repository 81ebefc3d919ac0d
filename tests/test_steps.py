"""Fused steps (`swarmkit.steps`): quiet steps run many per call and the
run file is the one the step-by-step loop writes; the quiet tests of the
task and the strategy agree with their Python steps."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarmkit.steps as steps_module
from swarmkit import testing
from swarmkit.scenario import set_dotted
from swarmkit_plugins import foraging, local_lists
from swarmkit_plugins.local_lists import LocalLists

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def _shipped(name: str, steps: int, **changes) -> dict:
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    data.pop("sweep", None)
    data["scenario"]["steps"] = steps
    data["scenario"]["sample_every"] = 250
    for key, value in changes.items():
        set_dotted(data, key.replace("__", "."), value, "test")
    return data


class _Calls:
    """Counts fused calls and the quiet steps they completed."""

    def __init__(self, monkeypatch):
        self.calls = self.quiet = 0
        run = steps_module.FusedSteps.run

        def counted(fused, t, k, active):
            q = run(fused, t, k, active)
            self.calls += 1
            self.quiet += q
            return q

        monkeypatch.setattr(steps_module.FusedSteps, "run", counted)


def _fused_and_stepwise(data, tmp_path, monkeypatch) -> tuple[dict, dict, _Calls]:
    calls = _Calls(monkeypatch)
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    fused = testing.datasets(testing.run_small(data, tmp_path / "f.h5").path)
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "0")
    before = calls.calls
    stepwise = testing.datasets(testing.run_small(data, tmp_path / "s.h5").path)
    assert calls.calls == before, "SWARMKIT_FUSED_STEPS=0 still fused steps"
    return fused, stepwise, calls


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    differ = [
        k
        for k in a
        if not (
            np.shape(a[k]) == np.shape(b[k])
            and np.array_equal(a[k], b[k], equal_nan=np.asarray(a[k]).dtype.kind == "f")
        )
    ]
    assert not differ, differ


@pytest.mark.parametrize(
    "changes",
    [
        {},  # two-phase mEDEA: listening robots store, evaluating ones send
        {"evolution__type": "vanilla-ee"},  # stores while evaluating
        {"evolution__type": "medea"},  # random selection, robots wait inactive
    ],
    ids=["two-phase", "vanilla", "medea"],
)
def test_fused_steps_write_the_run_file_of_the_step_by_step_loop(
    changes, tmp_path, monkeypatch
):
    data = _shipped("selection-pressure", 3000, **changes)
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    # most steps were quiet and ran in calls of several steps
    assert calls.quiet > 1500 and calls.quiet > 2 * calls.calls


def test_fused_steps_stop_for_schedules_samples_and_periodic_calls(
    tmp_path, monkeypatch
):
    """A colour-reward swap at step 1,111 (not a sample step), samples
    every 97 steps and positions recorded every 50: each ends a call at
    the right step, and the file is the step-by-step loop's."""
    data = _shipped(
        "selection-pressure", 2500, world__items__colours=2,
        task__colour_rewards=[1.0, 0.5], scenario__sample_every=97,
    )  # fmt: skip
    data["schedule"] = [{"at": [1111], "set": {"task.colour_rewards": [0.5, 1.0]}}]
    data["record"] = {"every": 50}
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    assert calls.quiet > 1000


def test_a_fused_run_stopped_and_resumed_writes_the_same_file(tmp_path, monkeypatch):
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    calls = _Calls(monkeypatch)
    testing.check_resume(_shipped("selection-pressure", 2400), tmp_path)
    assert calls.quiet > 1000


def test_a_piece_without_a_quiet_kernel_keeps_every_step_in_python(monkeypatch):
    """Collaborative collection has no quiet test: nothing is fused, and a
    short run does not fuse (compiling would cost more than it gains)."""
    run = testing.build_run(_shipped("collaborative-foraging", 10))
    fused = steps_module.FusedSteps(run.world, run._control, run.task,
                                    run.communication, run.strategy, {})  # fmt: skip
    assert not fused.ready
    monkeypatch.delenv("SWARMKIT_FUSED_STEPS", raising=False)
    assert not steps_module.steps_enabled(steps_module.MIN_STEPS - 1)
    assert steps_module.steps_enabled(steps_module.MIN_STEPS)
    monkeypatch.setenv("SWARMKIT_FUSED", "0")
    assert not steps_module.steps_enabled(10**9)


# -- the quiet tests against the Python steps ---------------------------------


@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 12).flatmap(
        lambda n: st.tuples(
            st.lists(st.integers(-1, 4), min_size=n, max_size=n),
            st.lists(st.booleans(), min_size=n, max_size=n),
        )
    )
)
def test_no_item_taken_exactly_when_the_collection_takes_none(case):
    on_item, active = (np.array(x) for x in case)
    on_item = on_item.astype(np.int64)
    n = len(on_item)
    m = foraging._take_items(on_item, active, np.zeros(5, np.bool_),
                             np.zeros(n, np.int64), np.zeros(n, np.int64))  # fmt: skip
    assert foraging._nothing_taken(active, on_item) == (m == 0)


def _lists_state(lists: LocalLists) -> tuple:
    return (
        lists.sender.copy(), lists.gid.copy(), lists.fitness.copy(),
        lists.fill.copy(), lists.count.copy(),
        [dict(o) for o in lists.overflow], [dict(e) for e in lists.extra],
        dict(lists.genome),
    )  # fmt: skip


def _same_state(a: tuple, b: tuple) -> bool:
    arrays = all(np.array_equal(x, y) for x, y in zip(a[:5], b[:5], strict=True))
    return arrays and a[5:7] == b[5:7] and a[7].keys() == b[7].keys()


@settings(max_examples=300, deadline=None)
@given(
    n=st.integers(2, 7),
    history=st.lists(
        st.tuples(st.integers(0, 6), st.integers(0, 6), st.integers(0, 3)), max_size=25
    ),  # fmt: skip
    pairs=st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), max_size=10),
    phase=st.lists(st.integers(0, 2), min_size=7, max_size=7),
    store=st.integers(0, 2),
    due=st.integers(0, 3),
    capacity=st.integers(1, 4),
    slots=st.integers(1, 3),
)
def test_a_quiet_strategy_step_is_the_python_delivery_or_changes_nothing(
    n, history, pairs, phase, store, due, capacity, slots
):
    """Lists filled by earlier deliveries (small slots: some overflow, some
    senders changed genome), then one step's pairs: `_quiet_deliver` either
    does exactly what `deliver` does, or returns False, writes nothing, and
    the step is not quiet (a deadline has come or a pair is new)."""
    lists = LocalLists(n, capacity, slots=slots)
    genomes = [np.full(2, float(r)) for r in range(n)]
    everyone = np.ones(n, bool)
    for s, r, g in history:
        s, r = s % n, r % n
        ids = np.arange(n, dtype=np.int64) * 10 + g
        lists.deliver(np.array([s]), np.array([r]), everyone, everyone, ids,
                      np.arange(n, dtype=float) + g, genomes)  # fmt: skip
    phase = np.array(phase[:n], np.int8)
    ids = np.arange(n, dtype=np.int64) * 10 + 1
    fitness = np.linspace(0.5, 3.0, n)
    deadline = np.full(n, 10, np.int64)
    deadline[0] = due
    step = 2
    senders = np.array([p[0] % n for p in pairs], np.int64)
    receivers = np.array([p[1] % n for p in pairs], np.int64)
    broadcasting = phase == 0
    storing = np.ones(n, bool) if store == 2 else phase == store

    python = LocalLists(n, capacity, slots=slots)
    python.restore_state(lists.checkpoint_state())
    if len(senders):
        python.deliver(senders, receivers, broadcasting, storing, ids, fitness,
                       genomes)  # fmt: skip
    before = _lists_state(lists)
    kernel = lists.quiet_kernel(phase, deadline, store, ids, fitness)
    quiet = kernel.function(step, senders, receivers, *kernel.args)
    if quiet:
        assert step < deadline.min()
        assert _same_state(_lists_state(lists), _lists_state(python))
    else:
        assert _same_state(_lists_state(lists), before)
        kept = broadcasting[senders] & storing[receivers]
        held = [
            local_lists._slot_of(lists.sender, lists.fill, r, s) >= 0
            and lists.gid[r, local_lists._slot_of(lists.sender, lists.fill, r, s)]
            == ids[s]
            for s, r in zip(senders[kept], receivers[kept], strict=True)
        ]
        assert step >= deadline.min() or not all(held)
