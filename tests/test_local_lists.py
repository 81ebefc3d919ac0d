"""The O(N) local lists against the earlier N x N layout (the oracle): the
same list, in the same order, for every robot after any sequence of
receptions and clears — with lists longer than the slots (overflow), the
capacity rule, senders that change genome, and checkpoints."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from nxn_local_lists import NxNLocalLists

from swarmkit_plugins.local_lists import (
    ADDED_BUDGET,
    SLOT_BUDGET,
    SLOTS,
    LocalLists,
    added_rows,
)


@st.composite
def histories(draw):
    n = draw(st.integers(2, 7))
    robot = st.integers(0, n - 1)
    pair = st.tuples(robot, robot, st.integers(0, 2), st.sampled_from([0.0, 1.0, 2.5]))
    op = st.one_of(
        st.tuples(st.just("receive"), st.lists(pair, min_size=1, max_size=12)),
        st.tuples(st.just("clear"), robot),
    )
    slots = draw(st.integers(1, 3))
    capacity = draw(st.integers(1, 6))
    return n, slots, capacity, draw(st.lists(op, max_size=25))


def same_lists(new: LocalLists, old: NxNLocalLists, n: int) -> None:
    for r in range(n):
        gids, fitness, genomes = new.entries(r)
        want_gids, want_fitness, want_genomes = old.entries(r)
        assert gids == want_gids, r
        assert fitness == want_fitness, r
        assert all(
            np.array_equal(a, b) for a, b in zip(genomes, want_genomes, strict=True)
        )
    assert new.count.tolist() == old.count.tolist()


@settings(max_examples=120, deadline=None)
@given(histories())
def test_the_o_n_lists_equal_the_n_by_n_lists(history):
    n, slots, capacity, ops = history
    new, old = LocalLists(n, capacity, slots=slots), NxNLocalLists(n, capacity)
    for kind, arg in ops:
        if kind == "clear":
            new.clear(arg)
            old.clear(arg)
        else:
            receivers = np.array([p[0] for p in arg])
            senders = np.array([p[1] for p in arg])
            # a sender's genome id: its index and a version (senders change genome)
            gids = np.array([10 * p[1] + p[2] for p in arg])
            fitness = np.array([p[3] for p in arg])
            genomes = [np.full(2, float(s)) for s in range(n)]  # fresh objects
            new.receive(receivers, senders, gids, fitness, genomes)
            old.receive(receivers, senders, gids, fitness, genomes)
        same_lists(new, old, n)
    again = LocalLists(n, capacity, slots=slots)
    again.restore_state(new.checkpoint_state())
    same_lists(again, old, n)
    for other in (1, slots + 2):  # a checkpoint of a run with other slots
        elsewhere = LocalLists(n, capacity, slots=other)
        elsewhere.restore_state(new.checkpoint_state())
        same_lists(elsewhere, old, n)
        assert elsewhere.aside.tolist() == [
            len(o) + len(e)
            for o, e in zip(elsewhere.overflow, elsewhere.extra, strict=True)
        ]
    from_nxn = LocalLists(n, capacity, slots=slots)
    from_nxn.restore_state(old.checkpoint_state())  # a checkpoint of before
    same_lists(from_nxn, old, n)


def test_a_robot_hearing_more_senders_than_slots_keeps_them_all():
    n = 40
    lists = LocalLists(n, capacity=1000, slots=4)
    genomes = [np.full(1, float(s)) for s in range(n)]
    senders = np.arange(1, n)
    lists.receive(np.zeros(n - 1, np.int64), senders, senders, senders * 1.0, genomes)
    assert lists.fill[0] == 4 and len(lists.overflow[0]) == n - 5
    gids, fitness, _ = lists.entries(0)
    assert gids == list(range(1, n)) and fitness == list(range(1, n))
    # refreshing an overflow entry and a slot entry: the latest fitness wins
    lists.receive(np.array([0, 0]), np.array([2, 30]), np.array([2, 30]),
                  np.array([7.0, 8.0]), genomes)  # fmt: skip
    assert lists.as_dict(0)[2][0] == 7.0 and lists.as_dict(0)[30][0] == 8.0


def test_memory_is_linear_in_the_swarm_size():
    for n in [200, 1_000, 3_000, 10_000, 100_000]:
        lists = LocalLists(n, capacity=10_000)
        held = lists.sender.nbytes + lists.gid.nbytes + lists.fitness.nbytes
        assert held == LocalLists.memory_estimate(n)
        # a fixed budget, then SLOTS per robot (the N x N layout: 24 N^2)
        assert held <= max(SLOT_BUDGET, 24 * SLOTS * n)
        assert lists.sender.shape[1] >= min(n, SLOTS)
    assert LocalLists(200, 10).sender.shape[1] == 200  # a slot for every sender
    assert LocalLists(100_000, 10).sender.shape[1] == SLOTS  # 77 MiB
    # the step kernel's record of added entries: 8 rows per robot in a
    # chapter 6 swarm, 2 per robot (as before) where 8 would pass 8 MiB
    assert added_rows(200, 105) == 8 * 200
    assert added_rows(100_000, 38) == 2 * 100_000
    rows = added_rows(10_000, 38)  # between: the budget
    assert 2 * 10_000 < rows < 8 * 10_000 and rows * (38 + 2) * 8 <= ADDED_BUDGET


@st.composite
def broadcasts(draw):
    """Steps of a swarm: each robot's genome version and fitness, who
    broadcasts and who stores, and the contact pairs (receiver, sender)."""
    n = draw(st.integers(2, 7))
    robot = st.integers(0, n - 1)
    flags = st.lists(st.booleans(), min_size=n, max_size=n)
    step = st.tuples(
        st.lists(st.integers(0, 2), min_size=n, max_size=n),
        st.lists(st.sampled_from([0.0, 1.0, 2.5]), min_size=n, max_size=n),
        flags,
        flags,
        st.lists(st.tuples(robot, robot), max_size=12),
    )
    slots, capacity = draw(st.integers(1, 3)), draw(st.integers(1, 6))
    return n, slots, capacity, draw(st.lists(step, min_size=1, max_size=15))


@settings(max_examples=120, deadline=None)
@given(broadcasts())
def test_delivering_a_step_is_filtering_then_receiving(history):
    # deliver(): the strategy's one-pass path (filter, refresh, then the
    # rest), against the plain filter-and-receive on the N x N oracle
    n, slots, capacity, steps = history
    new, old = LocalLists(n, capacity, slots=slots), NxNLocalLists(n, capacity)
    genomes = [np.full(2, float(s)) for s in range(n)]
    for versions, fitness, broadcasting, storing, pairs in steps:
        ids = 10 * np.arange(n) + np.array(versions)
        fitness = np.array(fitness)
        broadcasting, storing = np.array(broadcasting), np.array(storing)
        receivers = np.array([p[0] for p in pairs], np.int64)
        senders = np.array([p[1] for p in pairs], np.int64)
        new.deliver(senders, receivers, broadcasting, storing, ids, fitness, genomes)
        ok = broadcasting[senders] & storing[receivers] if len(pairs) else []
        sent = senders[ok]
        old.receive(receivers[ok], sent, ids[sent], fitness[sent], genomes)
        same_lists(new, old, n)
