"""Fused steps (`swarmkit.steps`): quiet steps run many per call and the
run file is the one the step-by-step loop writes; the quiet tests of the
task and the strategy agree with their Python steps."""

from __future__ import annotations

import importlib
import os
import platform
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import swarmkit
import swarmkit.steps as steps_module
import swarmkit.world as world_module
from swarmkit import STEP_EVENTS, testing
from swarmkit.scenario import set_dotted
from swarmkit_plugins import local_lists
from swarmkit_plugins.arena import CircularArena, RectangularArena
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
            out = run(fused, t, k, active)
            self.calls += 1
            self.quiet += out[0]
            return out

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


def test_a_large_swarms_calls_are_short_and_the_file_the_same(tmp_path, monkeypatch):
    """Calls stop after about MAX_ROBOT_STEPS robot-steps (an interrupt
    waits for the call): 20 robots and a bound of 140 give calls of 7."""
    assert steps_module.steps_per_call(10**6) == 1
    assert steps_module.steps_per_call(1) == steps_module.MAX_STEPS
    monkeypatch.setattr(steps_module, "MAX_ROBOT_STEPS", 140)
    asked = []
    run = steps_module.FusedSteps.run

    def asking(fused, t, k, active):
        asked.append(k)
        return run(fused, t, k, active)

    monkeypatch.setattr(steps_module.FusedSteps, "run", asking)
    data = _shipped("quickstart", 1500)
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    assert max(asked) == 7 and calls.quiet > 700


def test_uniforms_drawn_ahead_in_more_blocks_keep_collection_in_compiled_code(
    tmp_path, monkeypatch
):
    """Blocks of 500 uniforms (15 batches of candidates and 20 uniforms
    skipped; placing one item may take 63 batches): with one block drawn
    at a time every collecting step leaves compiled code for Python, with
    more drawn ahead (up to 16) few do, and the run file is the
    step-by-step loop's either way."""
    monkeypatch.setattr(world_module, "UNIFORMS", 500)
    data = _shipped("selection-pressure", 3000)
    removed = []  # (fused steps?, items) of every removal Python made
    remove = world_module.World.remove_items

    def counted(world, items):
        removed.append((os.environ.get("SWARMKIT_FUSED_STEPS"), len(items)))
        return remove(world, items)

    monkeypatch.setattr(world_module.World, "remove_items", counted)
    fused, stepwise, _ = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    ahead = sum(1 for flag, m in removed if flag == "1" and m)
    monkeypatch.setattr(world_module, "UNIFORM_BLOCKS", 1)
    removed.clear()
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    one = testing.datasets(testing.run_small(data, tmp_path / "one.h5").path)
    _assert_same(one, stepwise)
    collecting = sum(1 for _, m in removed if m)
    assert collecting >= 40 and ahead < collecting / 10
    # a checkpoint draws the blocks ahead again, from the generator they came from
    monkeypatch.setattr(world_module, "UNIFORM_BLOCKS", 16)
    testing.check_resume(data, tmp_path / "resumed")


@pytest.mark.parametrize(
    "name, changes",
    [("selection-pressure", {}), ("odneat-navigation", {"robot__count": 60})],
    ids=["medea", "odneat"],
)
def test_a_fused_run_stopped_and_resumed_writes_the_same_file(
    name, changes, tmp_path, monkeypatch
):
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    calls = _Calls(monkeypatch)
    testing.check_resume(_shipped(name, 2400, **changes), tmp_path)
    assert calls.quiet > 1000


@pytest.mark.parametrize("selection", ["best", "random"])
def test_collaborative_foraging_fuses_steps_and_writes_the_same_file(
    selection, tmp_path, monkeypatch
):
    """Chapter 6 (the colour rule, items placed anew in the circular
    arena's disc, synchronous generations) with 60 robots; vanilla EE's
    births (no listening phase) happen in compiled code too."""
    from swarmkit_plugins import medea

    data = _shipped("collaborative-foraging", 1700, robot__count=60,
                    evolution__selection__type=selection)  # fmt: skip
    data["evolution"]["evaluation_steps"] = 400
    in_python = []
    reproduce = medea.EmbodiedEvolution._reproduce

    def counted(strategy, step, robots):
        in_python.append((os.environ.get("SWARMKIT_FUSED_STEPS"), len(robots)))
        return reproduce(strategy, step, robots)

    monkeypatch.setattr(medea.EmbodiedEvolution, "_reproduce", counted)
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    assert calls.quiet > 800
    assert fused["samples/items_collected"].sum() > 0
    born = len(fused["lineage/genome"]) - 60  # after the founders
    fused_in_python = sum(k for flag, k in in_python if flag == "1")
    assert born >= 4 * 60 and fused_in_python < born / 2


@pytest.mark.parametrize("marker", ["gene-clocks", "timestamps", "drifting-timestamps"])
def test_odneat_fuses_steps_and_writes_the_same_file(marker, tmp_path, monkeypatch):
    """Chapter 7 navigation (60 robots): steps without a replacement run in
    the call, energy, fitness samples, broadcast draws, the marker's
    reception and the deliveries included; lives that end, and deliveries
    that need a longer tabu row, go to Python."""
    from swarmkit_plugins import odneat_populations

    data = _shipped("odneat-navigation", 1500, robot__count=60,
                    evolution__marker__type=marker)  # fmt: skip
    grown = []
    widen = odneat_populations.LocalPopulations.widen

    def counted(pops, need):
        if need > pops.tabu_gid.shape[1]:  # the rows grow
            grown.append((os.environ.get("SWARMKIT_FUSED_STEPS"), need))
        return widen(pops, need)

    monkeypatch.setattr(odneat_populations.LocalPopulations, "widen", counted)
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    assert calls.quiet > 500
    assert len(fused["lineage/genome"]) > 60 + 30  # lives ended, in Python
    # the rows grew at the same needs (from Python steps when fused)
    needs = {flag: [k for f, k in grown if f == flag] for flag in "10"}
    assert needs["1"] == needs["0"] and needs["1"]


def test_odneats_step_kernel_is_the_same_object_until_an_array_is_replaced():
    run = testing.build_run(_shipped("odneat-navigation", 10))
    strategy = run.strategy
    kernel = strategy.step_kernel()
    assert strategy.step_kernel() is kernel
    strategy.populations.widen(strategy.populations.tabu_gid.shape[1] + 1)
    grown = strategy.step_kernel()
    assert grown is not kernel  # a grown tabu row: new arrays
    assert any(a is strategy.populations.tabu_gid for a in grown.args[12])


def test_a_shorter_run_fuses_only_steps_compiled_before(tmp_path, monkeypatch):
    """Between MIN_CACHED_STEPS and MIN_STEPS a run fuses the steps this
    machine has compiled (a marker beside the cached module says so), and
    never compiles them itself; the file is the same either way."""
    from swarmkit import kernels

    marker = kernels._compiled_marker
    markers = tmp_path / "markers"  # this test's own: others compile too
    markers.mkdir()

    def own_marker(fn, signature):
        path = marker(fn, signature)
        return None if path is None else markers / path.name

    monkeypatch.setattr(kernels, "_compiled_marker", own_marker)
    monkeypatch.delenv("SWARMKIT_FUSED_STEPS", raising=False)
    monkeypatch.setattr(steps_module, "MIN_CACHED_STEPS", 500)
    monkeypatch.setattr(steps_module, "MIN_STEPS", 10**6)
    calls = _Calls(monkeypatch)
    composed = []
    compose = steps_module.compose_steps

    def counted(stages, robots=0):
        composed.append(1)
        return compose(stages, robots)

    monkeypatch.setattr(steps_module, "compose_steps", counted)
    data = _shipped("quickstart", 1500)
    cold = testing.datasets(testing.run_small(data, tmp_path / "cold.h5").path)
    assert calls.calls == 0  # not compiled "here" yet: every step in Python
    # ... and not composed again at each of them (0.5 ms a step): only when
    # a piece's kernel changed (births, at most a few dozen here)
    assert 0 < len(composed) < 100
    seen = set(markers.iterdir())  # the fused passes'
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")  # a run that compiles
    testing.run_small(data, tmp_path / "forced.h5")
    assert set(markers.iterdir()) > seen
    monkeypatch.delenv("SWARMKIT_FUSED_STEPS")
    before = calls.quiet
    warm = testing.datasets(testing.run_small(data, tmp_path / "warm.h5").path)
    assert calls.quiet - before > 700
    _assert_same(cold, warm)
    monkeypatch.setattr(steps_module, "MIN_CACHED_STEPS", 2000)  # too short
    assert not steps_module.steps_if_compiled(1500)


def test_a_piece_without_a_step_kernel_keeps_every_step_in_python(monkeypatch):
    """odNEAT's collection task (energy-collection) has no step kernel:
    nothing is fused, and a short run does not fuse (compiling would cost
    more than it gains)."""
    run = testing.build_run(_shipped("odneat-collection", 10))
    fused = steps_module.FusedSteps(run.world, run._control, run.task,
                                    run.communication, run.strategy, {})  # fmt: skip
    assert not fused.ready
    monkeypatch.delenv("SWARMKIT_FUSED_STEPS", raising=False)
    assert not steps_module.steps_enabled(steps_module.MIN_STEPS - 1)
    assert steps_module.steps_enabled(steps_module.MIN_STEPS)
    monkeypatch.setenv("SWARMKIT_FUSED", "0")
    assert not steps_module.steps_enabled(10**9)


# -- the quiet tests against the Python steps ---------------------------------


def _collection_run(seed: int, colours: int, box: bool, monkeypatch):
    data = _shipped("selection-pressure", 10, scenario__seed=seed)
    data["world"]["height"] = 1100  # not square: x and y are told apart
    if colours > 1:  # sums that depend on the order of additions
        data["world"]["items"]["colours"] = colours
        data["task"]["colour_rewards"] = [0.1, 0.7, -1.3][:colours]
    if not box:
        with monkeypatch.context() as m:
            m.setattr(RectangularArena, "placement_box", lambda self: None)
            return testing.build_run(data)
    return testing.build_run(data)


def _world_state(world) -> list[np.ndarray]:
    return [world.item_pos.copy(), world.item_active.copy(), world._i_start.copy(),
            world._i_order.copy(), world._r_start.copy()]  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 3),
    colours=st.sampled_from([1, 3]),
    on=st.lists(st.integers(-1, 149), min_size=50, max_size=50),
    active=st.lists(st.booleans(), min_size=50, max_size=50),
    rounds=st.integers(1, 4),
    uniforms=st.sampled_from([4096, world_module.UNIFORMS]),
)
@example(  # eight valued items: NumPy's sum of eight differs from a loop's
    seed=0,
    colours=3,
    on=list(range(8)) + [-1] * 42,
    active=[True] * 50,
    rounds=1,
    uniforms=world_module.UNIFORMS,
)
def test_the_collection_kernel_is_the_python_step_or_declines(
    seed, colours, on, active, rounds, uniforms
):
    """Robots put on items (several on one, eight or more at once
    sometimes), collected by `ItemCollection.step` in a world placing from
    `sample_points`, and by `_collect_step` in the same world placing from
    uniforms drawn ahead (a small buffer: refills and uniforms that run out
    mid-placement, or the full one): the same rewards, counts, items and
    grids, round after round, unless the kernel declines (eight or more
    valued items, or too few uniforms left) having changed nothing."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(world_module, "UNIFORMS", uniforms)
        python = _collection_run(seed, colours, False, monkeypatch)
        fused = _collection_run(seed, colours, True, monkeypatch)
        _collect_rounds(python, fused, colours, on, active, rounds)


def _collect_rounds(python, fused, colours, on, active, rounds) -> None:
    active = np.array(active)
    kernel = fused.task.step_kernel(fused.world)
    for _ in range(rounds):
        on_item = np.array(on, np.int64)
        on_item[on_item >= 0] %= len(python.world.item_pos)
        for run in (python, fused):
            run.world.on_item[:] = np.where(run.world.item_active[on_item], on_item, -1)
        expected = python.task.step(python.world, active)
        fused.world.top_up()  # as fused steps do before each call
        before = _world_state(fused.world)
        rewards = np.full(50, np.nan)
        if not kernel.function(active, rewards, *kernel.args):
            m = np.count_nonzero(expected)
            left = world_module.UNIFORMS - fused.world._u_next[0]
            assert (colours > 1 and m >= 8) or m * fused.world._per_item > left
            assert all(np.array_equal(x, y) for x, y in zip(
                before, _world_state(fused.world), strict=True))  # fmt: skip
            fused.task.step(fused.world, active)  # Python does it instead
        else:
            assert np.array_equal(rewards, expected)
        for x, y in zip(_world_state(python.world), _world_state(fused.world),
                        strict=True):  # fmt: skip
            assert np.array_equal(x, y)
        assert python.task.sample() == fused.task.sample()
        assert python.task.total == fused.task.total
        on = on[7:] + on[:7]


def _collaborative_run(seed: int, disc: bool):
    data = _shipped("collaborative-foraging", 10, scenario__seed=seed,
                    robot__count=50, world__items__count=40)  # fmt: skip
    if not disc:
        with pytest.MonkeyPatch.context() as m:
            m.setattr(CircularArena, "placement_disc", lambda self: None)
            return testing.build_run(data)
    return testing.build_run(data)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 3),
    on=st.lists(st.integers(-1, 39), min_size=50, max_size=50),
    led=st.lists(st.integers(0, 7), min_size=50, max_size=50),
    active=st.lists(st.booleans(), min_size=50, max_size=50),
    rounds=st.integers(1, 4),
    uniforms=st.sampled_from([4096, world_module.UNIFORMS]),
)
def test_the_collaborative_kernel_is_the_python_step_or_declines(
    seed, on, led, active, rounds, uniforms
):
    """Robots with LED colours put on items (pairs and crowds of one
    colour or mixed), collected by `CollaborativeCollection.step` in a
    circular arena placing from `sample_points` and by its step kernel in
    one placing from uniforms drawn ahead: the same rewards, samples and
    items, round after round, unless the kernel declines (too few
    uniforms left) having counted nothing."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(world_module, "UNIFORMS", uniforms)
        python = _collaborative_run(seed, False)
        fused = _collaborative_run(seed, True)
        assert python.world._uniform_region is None
        assert fused.world._uniform_region is not None
        _collaborative_rounds(python, fused, on, led, active, rounds)


def _collaborative_rounds(python, fused, on, led, active, rounds) -> None:
    kernel = fused.task.step_kernel(fused.world)
    active = np.array(active)
    for _ in range(rounds):
        on_item = np.array(on, np.int64)
        for run in (python, fused):
            run.world.on_item[:] = np.where(run.world.item_active[on_item % 40],
                                            on_item, -1)  # fmt: skip
            run.world.robot_state["led"][:] = led
        expected = python.task.step(python.world, active).copy()
        fused.world.top_up()
        counts = fused.task._counts.copy()
        rewards = np.full(50, np.nan)
        if not kernel.function(active, rewards, *kernel.args):
            assert np.array_equal(counts, fused.task._counts)
            fused.task.step(fused.world, active)
        else:
            assert np.array_equal(rewards, expected)
        for x, y in zip(_world_state(python.world), _world_state(fused.world),
                        strict=True):  # fmt: skip
            assert np.array_equal(x, y)
        a, b = python.task.sample(), fused.task.sample()
        assert a.keys() == b.keys()
        assert all(a[k] == b[k] or (np.isnan(a[k]) and np.isnan(b[k])) for k in a)
        assert python.task.total == fused.task.total
        on, led = on[7:] + on[:7], led[3:] + led[:3]


def test_a_checkpoint_with_the_collaborative_counters_as_numbers_restores():
    """Checkpoints written before the counters were arrays."""
    run = testing.build_run(_shipped("collaborative-foraging", 10, robot__count=20))
    task = run.task
    state = {k: v for k, v in vars(task).items() if k not in task.transient
             and k not in ("_counts", "_sums", "params")}  # fmt: skip
    state.update(total=17, _collected=5, _steps=40, _rewarded_robots=9,
                 _possible=1.25, _efficiency=0.5)  # fmt: skip
    task.restore_state(state)
    assert task.total == 17
    assert task.sample()["items_collected"] == 5.0
    assert task.sample()["items_collected"] == 0.0  # the window was reset


def _lists_state(lists: LocalLists) -> tuple:
    return (
        lists.sender.copy(), lists.gid.copy(), lists.fitness.copy(),
        lists.fill.copy(), lists.count.copy(),
        [dict(o) for o in lists.overflow], [dict(e) for e in lists.extra],
        dict(lists.genome),
    )  # fmt: skip


def _same_state(a: tuple, b: tuple) -> bool:
    arrays = all(np.array_equal(x, y) for x, y in zip(a[:5], b[:5], strict=True))
    genomes = a[7].keys() == b[7].keys() and all(
        np.array_equal(a[7][g], b[7][g]) for g in a[7]
    )
    return arrays and a[5:7] == b[5:7] and genomes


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
    listening=st.sampled_from([0, 3]),
)
def test_a_quiet_strategy_step_is_the_python_delivery_or_changes_nothing(
    n, history, pairs, phase, store, due, capacity, slots, listening
):
    """Lists filled by earlier deliveries (small slots: some overflow, some
    senders changed genome), then one step's pairs: `_quiet_deliver` either
    does exactly what `deliver` does (new entries' genomes once flushed)
    and, with a listening phase, ends the evaluations due as
    `MEDEA._transitions` would (robot 0's deadline may have come), or
    returns 0, writes nothing, and the step needs Python (a deadline has
    come for a robot that does not evaluate or with no listening phase, a
    sender changed genome, or a new entry finds no free slot or no room
    under the capacity)."""
    lists = LocalLists(n, capacity, slots=slots)
    genomes = np.array([np.full(2, float(r)) for r in range(n)])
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
    if len(senders):  # the strategy adds the rewards first (see below)
        rewarded = fitness + np.linspace(0.0, 1.0, n)
        python.deliver(senders, receivers, broadcasting, storing, ids, rewarded,
                       genomes)  # fmt: skip
    before = _lists_state(lists)
    rewards = np.linspace(0.0, 1.0, n)
    kept = broadcasting[senders] & storing[receivers]
    slot = [local_lists._slot_of(lists.sender, lists.fill, r, s)
            for s, r in zip(senders[kept], receivers[kept], strict=True)]  # fmt: skip
    changed = any(k >= 0 and lists.gid[r, k] != ids[s] for k, s, r in
                  zip(slot, senders[kept], receivers[kept], strict=True))  # fmt: skip
    new = np.bincount(receivers[kept][np.array(slot, int) < 0], minlength=n)
    room = (new == 0) | (
        (lists.fill + new <= lists.sender.shape[1]) & (lists.count + new <= capacity)
    )
    ended = np.zeros(n + 1, np.int64)
    kernel = lists.step_kernel(phase, deadline, store, ids, fitness, genomes,
                               listening, ended)  # fmt: skip
    fitness_before, phase_before = fitness.copy(), phase.copy()
    deadline_before = deadline.copy()
    done = kernel.function(step, rewards, senders, receivers, *kernel.args)
    # declined exactly when Python is needed (a repeated new pair counts twice)
    due_robots = np.flatnonzero(deadline_before <= step)
    ends_only = not len(due_robots) or (
        listening > 0 and bool(np.all(phase_before[due_robots] == 0))
    )
    assert bool(done) == (ends_only and not changed and room.all())
    if done:
        assert np.array_equal(fitness, fitness_before + rewards)
        lists.flush()
        assert _same_state(_lists_state(lists), _lists_state(python))
        assert done == (STEP_EVENTS if len(due_robots) else 1)
        assert ended[1 : ended[0] + 1].tolist() == due_robots.tolist()
        assert np.all(phase[due_robots] == 1)
        assert np.all(deadline[due_robots] == step + listening)
        kept = np.ones(n, bool)
        kept[due_robots] = False
        assert np.array_equal(phase[kept], phase_before[kept])
        assert np.array_equal(deadline[kept], deadline_before[kept])
    else:
        assert np.array_equal(fitness, fitness_before)
        assert np.array_equal(phase, phase_before)
        assert np.array_equal(deadline, deadline_before)
        assert ended[0] == 0
        assert _same_state(_lists_state(lists), before)


def _guide_example(folder: Path, monkeypatch):
    """The plugin guide's step-kernel task, written out as a module."""
    guide = Path(__file__).resolve().parent.parent / "docs" / "plugin-guide.md"
    blocks = re.findall(r"```python\n(.*?)```", guide.read_text(), re.S)
    (block,) = [b for b in blocks if "class StayLit" in b]
    (folder / "stay_lit_guide.py").write_text(block)
    monkeypatch.syspath_prepend(str(folder))
    return importlib.import_module("stay_lit_guide")


class _StayLitPlugin:
    """Registers one component (the guide's task, a test's world)."""

    def __init__(self, task):
        self.task = task

    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [self.task]


def test_the_plugin_guides_step_kernel_task_joins_fused_steps(tmp_path, monkeypatch):
    example = _guide_example(tmp_path, monkeypatch)
    plugin = _StayLitPlugin(example.StayLit)
    testing.check_task("stay-lit", plugins=[plugin])
    data = _shipped("selection-pressure", 2000, task__type="stay-lit")
    registry = testing.registry(plugin)
    calls = _Calls(monkeypatch)
    files = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("SWARMKIT_FUSED_STEPS", flag)
        path = tmp_path / f"{flag}.h5"
        files[flag] = testing.datasets(testing.run_small(data, path, registry).path)
    _assert_same(files["1"], files["0"])
    assert calls.quiet > 1000  # the task never declines: only the strategy's ends
    lit = files["1"]["samples/robot_steps_lit"]
    assert lit[-1] > 0 and np.all(np.diff(lit) >= 0)


def test_the_quiet_step_declines_when_its_record_of_added_entries_is_full():
    """Entries added in compiled code wait in a fixed-size record until the
    strategy's next Python step flushes it: a step that would overfill it
    is left to Python, and after a flush it fits."""
    n = 3
    lists = LocalLists(n, capacity=10)
    genomes = np.array([np.full(2, float(r)) for r in range(n)])
    phase = np.zeros(n, np.int8)  # everyone evaluates: sends and stores
    ids, fitness = np.array([10, 20, 30]), np.ones(n)
    deadline = np.full(n, 100, np.int64)
    lists.step_kernel(phase, deadline, 0, ids, fitness, genomes)  # sizes the record
    lists._added_rows = np.zeros((1, 2), np.int64)  # room for one entry
    kernel = lists.step_kernel(phase, deadline, 0, ids, fitness, genomes)
    step = kernel.function
    two_new = (np.array([0, 1]), np.array([2, 2]))  # robot 2 hears 0 and 1
    assert not step(1, np.zeros(n), *two_new, *kernel.args)
    assert lists.fill.tolist() == [0, 0, 0] and lists._added[0] == 0
    assert step(1, np.zeros(n), two_new[0][:1], two_new[1][:1], *kernel.args)
    assert lists._added[0] == 1 and lists.fill[2] == 1
    assert not step(2, np.zeros(n), two_new[0][1:], two_new[1][1:], *kernel.args)
    lists.flush()
    assert list(lists.genome) == [10]
    assert np.array_equal(lists.genome[10], genomes[0])
    assert lists._added[0] == 0
    assert step(2, np.zeros(n), two_new[0][1:], two_new[1][1:], *kernel.args)
    lists.flush()
    assert sorted(lists.entries(2)[0]) == [10, 20]


def test_an_arena_that_draws_its_own_points_places_items_from_python():
    """A subclass of the rectangular arena with its own `sample_points` is
    not uniform in the box any more: no placement box, so no removal
    kernel, and item collection keeps its steps in Python."""

    class Corner(RectangularArena):
        name = "corner-arena"

        def sample_points(self, k, rng):
            return 100.0 + 200.0 * rng.random((k, 2))

    data = _shipped("selection-pressure", 10)
    data["world"]["type"] = "corner-arena"  # the same table, the subclass
    run = testing.build_run(data, testing.registry(_StayLitPlugin(Corner)))
    assert type(run.world) is Corner and run.world.placement_box() is None
    assert run.world.removal_kernel() is None
    assert run.task.step_kernel(run.world) is None
    plain = testing.build_run(_shipped("selection-pressure", 10))
    assert plain.task.step_kernel(plain.world) is not None


class _Births:
    """Sees every births event and the step the run says it is at, and
    counts the robots born after the founders."""

    def __init__(self, accepts: bool):
        self.accepts_deferred_events = accepts
        self.seen: list[tuple[int, int]] = []

    @swarmkit.hookimpl
    def swarmkit_births(self, run, births):
        self.seen.append((births.step, run.step))
        self.robots = getattr(self, "robots", -len(births.ids)) + len(births.ids)


def _run_with(data, path, observer):
    from swarmkit.engine import Run
    from swarmkit.scenario import load_scenario
    from swarmkit.store.writer import RunWriter

    run = Run(load_scenario(data), observers=[RunWriter(path), observer])
    run.execute()
    return run


@pytest.mark.parametrize("accepts", [True, False])
def test_births_in_compiled_code_are_the_python_births(accepts, tmp_path, monkeypatch):
    """With every observer of births accepting deferred events, two-phase
    mEDEA gives birth inside fused calls and the events come after the
    call, each at its step; an observer that does not accept them keeps
    the calls ending at every event, so it sees the world of the event's
    step. The file is the step-by-step loop's either way."""
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    data = _shipped("selection-pressure", 3000)
    from swarmkit_plugins import medea

    in_python = []
    reproduce = medea.EmbodiedEvolution._reproduce

    def counted(strategy, step, robots):
        in_python.extend(robots.tolist())
        return reproduce(strategy, step, robots)

    monkeypatch.setattr(medea.EmbodiedEvolution, "_reproduce", counted)
    seen = _Births(accepts)
    run = _run_with(data, tmp_path / "f.h5", seen)
    assert run.defer_events is accepts
    fused_in_python = len(in_python)
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "0")
    stepwise = testing.datasets(testing.run_small(data, tmp_path / "s.h5").path)
    _assert_same(testing.datasets(tmp_path / "f.h5"), stepwise)
    born = [step for step, _ in seen.seen[1:]]  # after the founders
    assert len(born) > 20 and born == sorted(born)
    assert all(step == now for step, now in seen.seen)  # the run's step is each's
    if accepts:  # most births in compiled code
        assert fused_in_python < seen.robots / 4
    else:  # births in Python: the world is at the event's step
        assert fused_in_python == seen.robots


def test_a_full_record_of_compiled_events_leaves_the_step_to_python(
    tmp_path, monkeypatch
):
    """A step whose events would not fit the kernel's record is done in
    Python (after the recorded ones are emitted): room for one event."""
    from swarmkit_plugins import medea

    monkeypatch.setattr(medea, "_event_rows", lambda n: 1)
    data = _shipped("selection-pressure", 3000)
    fused, stepwise, calls = _fused_and_stepwise(data, tmp_path, monkeypatch)
    _assert_same(fused, stepwise)
    assert calls.quiet > 1500


class _Batches(_Births):
    """`_Births` that also takes one batch of events per fused call."""

    accepts_event_batches = True

    def __init__(self):
        super().__init__(True)
        self.rows: list[tuple[int, int]] = []  # (birth step, genome id)

    @swarmkit.hookimpl
    def swarmkit_births(self, run, births):
        super().swarmkit_births(run, births)
        steps = (
            births.steps
            if births.steps is not None
            else [births.step] * len(births.ids)
        )
        self.rows += [(int(s), int(g)) for s, g in zip(steps, births.ids, strict=True)]
        self.spans = max(
            getattr(self, "spans", 0), len(set(np.asarray(steps).tolist()))
        )


def test_an_observer_that_takes_batches_gets_one_event_per_call(tmp_path, monkeypatch):
    """With every observer taking batches, a fused call's births come as
    one record, each row with its step: the rows a per-step observer sees,
    fewer events, and the same run file as with batches off."""
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    data = _shipped("selection-pressure", 3000)
    batches = _Batches()
    run = _run_with(data, tmp_path / "b.h5", batches)
    assert run.batch_events
    monkeypatch.setenv("SWARMKIT_BATCH_EVENTS", "0")
    steps = _Batches()
    run = _run_with(data, tmp_path / "s.h5", steps)
    assert run.defer_events and not run.batch_events
    assert batches.rows == steps.rows and len(steps.rows) > 50
    assert len(batches.seen) < len(steps.seen)  # fewer, larger events
    assert batches.spans > 1  # one event held the births of several steps
    assert all(step == now for step, now in steps.seen)
    _assert_same(
        testing.datasets(tmp_path / "b.h5"), testing.datasets(tmp_path / "s.h5")
    )


@pytest.mark.skipif(
    platform.machine() not in ("x86_64", "AMD64"),
    reason="the stage clock reads the x86-64 time-stamp counter",
)
def test_the_stage_clock_times_every_part_and_changes_no_result(tmp_path, monkeypatch):
    from swarmkit import kernels

    data = _shipped("selection-pressure", 2000)
    monkeypatch.setenv("SWARMKIT_FUSED_STEPS", "1")
    plain = testing.datasets(testing.run_small(data, tmp_path / "a.h5").path)
    assert kernels.stage_cycles() == {}  # nothing clocked without the variable
    monkeypatch.setenv(kernels.STAGE_CLOCK_VARIABLE, "1")
    clocked = testing.datasets(testing.run_small(data, tmp_path / "b.h5").path)
    parts = kernels.stage_cycles()
    labels = ["world: sense", "per-robot kernels", *kernels.SWARM_STAGES]
    assert list(parts) == labels and all(c > 0 for c in parts.values()), parts
    assert kernels.stage_cycles() == dict.fromkeys(labels, 0)  # counted anew
    _assert_same(plain, clocked)
