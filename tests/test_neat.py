"""NEAT genomes and innovation markers: properties (hypothesis) and hand-built cases."""

from __future__ import annotations

import copy
from functools import partial

import neat_objects
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit_plugins.markers import (
    DriftingTimestamps,
    DriftParams,
    GeneClockParams,
    GeneClocks,
    Timestamps,
)
from swarmkit_plugins.neat import (
    BIAS,
    HIDDEN,
    add_link,
    add_node,
    crossover,
    decode,
    distance,
    encode,
    initial_genome,
    is_recurrent,
    marker,
    marker_parts,
    mutate_weights,
    n_initial_links,
)

N_IN, N_OUT = 3, 2


def clocks(n_robots=4) -> GeneClocks:
    gc = GeneClocks(GeneClockParams(), np.random.default_rng(0))
    gc.setup(n_robots, 1 + N_IN + N_OUT, n_initial_links(N_IN, N_OUT))
    return gc


def evolve(seed: int, steps: int, robot: int = 0, gc=None):
    """A genome grown by `steps` random structural and weight mutations."""
    rng = np.random.default_rng(seed)
    gc = gc or clocks()
    g = initial_genome(N_IN, N_OUT, rng)
    for t in range(steps):
        u = rng.random()
        if u < 0.3:
            new = add_node(
                g, rng, partial(gc.new_node, robot, t), partial(gc.new_link, robot, t)
            )
        elif u < 0.7:
            new = add_link(g, rng, 0.3, partial(gc.new_link, robot, t))
        else:
            new = mutate_weights(g, rng, 0.5)
        g = new if new is not None else g
    return g


genomes = st.builds(evolve, st.integers(0, 10**6), st.integers(0, 25))


def check_invariants(g):
    assert np.all(np.diff(g.link_key) > 0) and np.all(np.diff(g.node_key) > 0)
    nodes = set(g.node_key.tolist())
    assert set(g.src.tolist()) <= nodes and set(g.dst.tolist()) <= nodes
    kinds = dict(zip(g.node_key.tolist(), g.node_kind.tolist(), strict=True))
    assert all(kinds[d] >= 2 for d in g.dst.tolist())  # never into bias/inputs
    pairs = list(zip(g.src.tolist(), g.dst.tolist(), strict=True))
    assert len(pairs) == len(set(pairs))
    assert np.all(np.abs(g.weight) <= 10)


@settings(max_examples=60, deadline=None)
@given(genomes)
def test_mutations_keep_a_genome_well_formed_and_round_trip(g):
    check_invariants(g)
    back = decode(encode(g))
    for field in (
        "node_key",
        "node_kind",
        "link_key",
        "src",
        "dst",
        "weight",
        "enabled",
        "recurrent",
    ):
        np.testing.assert_array_equal(getattr(back, field), getattr(g, field))


@settings(max_examples=60, deadline=None)
@given(genomes, genomes)
def test_distance_is_symmetric_non_negative_and_zero_for_identical(a, b):
    assert distance(a, a) == 0.0 and distance(b, b) == 0.0
    assert distance(a, b) == pytest.approx(distance(b, a))
    assert distance(a, b) >= 0
    assert distance(a, b, 0.0, 0.0, 0.0) == 0.0


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 10**6),
    st.integers(0, 20),
    st.integers(0, 20),
    st.floats(0, 10),
    st.floats(0, 10),
)
def test_crossover_aligns_by_marker(seed, steps_a, steps_b, fa, fb):
    gc = clocks()
    a = evolve(seed, steps_a, robot=0, gc=gc)
    b = evolve(seed + 1, steps_b, robot=1, gc=gc)
    child = crossover(a, fa, b, fb, np.random.default_rng(seed))
    check_invariants(child)
    fitter = a if fa > fb or (fa == fb and len(a.link_key) <= len(b.link_key)) else b
    other = b if fitter is a else a
    keys = set(child.link_key.tolist())
    # every marker comes from a parent; nothing of the weaker parent's own
    assert keys <= set(fitter.link_key.tolist())
    # matching genes are kept unless they would repeat a connection
    matching = set(fitter.link_key.tolist()) & set(other.link_key.tolist())
    assert matching <= keys
    # each gene's weight is one of its parents' copies
    wa = dict(zip(a.link_key.tolist(), a.weight.tolist(), strict=True))
    wb = dict(zip(b.link_key.tolist(), b.weight.tolist(), strict=True))
    for k, w in zip(child.link_key.tolist(), child.weight.tolist(), strict=True):
        assert w in (wa.get(k), wb.get(k))


def test_distance_on_a_hand_built_pair():
    rng = np.random.default_rng(1)
    base = initial_genome(1, 1, rng)  # links <-1,1> bias->out, <-1,2> in->out
    gc = clocks()
    gc.setup(2, 3, 2)
    a = add_link(base, rng, 1.0, lambda: gc.new_link(0, 0))  # a recurrent self-loop
    assert a is not None and len(a.link_key) == 3
    b = base.with_links(weight=base.weight + np.array([0.5, -1.0]))
    # one excess gene out of N = 3, no disjoint, W = 0.5 + 1.0 summed
    assert distance(a, b) == pytest.approx(0.5 * 1 / 3 + 0.4 * 1.5)
    assert distance(a, b, weight_term="mean") == pytest.approx(0.5 / 3 + 0.4 * 0.75)


def test_add_node_splits_a_link():
    rng = np.random.default_rng(2)
    g = initial_genome(2, 1, rng)
    gc = clocks()
    gc.setup(4, 1 + 2 + 1, n_initial_links(2, 1))
    child = add_node(g, rng, lambda: gc.new_node(3, 0), lambda: gc.new_link(3, 0))
    (split,) = np.flatnonzero(~child.enabled)
    s, d, w = child.src[split], child.dst[split], child.weight[split]
    (hidden,) = child.node_key[child.node_kind == HIDDEN]
    assert marker_parts(hidden) == (1 + 2 + 1, 3)
    into = (child.src == s) & (child.dst == hidden)
    out = (child.src == hidden) & (child.dst == d)
    assert child.weight[into] == 1.0 and child.weight[out] == w
    assert s != child.node_key[child.node_kind == BIAS][0]  # never splits a bias link
    assert marker_parts(child.link_key[into][0]) == (n_initial_links(2, 1), 3)


def test_gene_clocks_are_unique_totally_ordered_and_merged():
    gc = clocks(3)
    issued = [gc.new_link(r, 0) for r in (0, 1, 2, 0, 1)]
    assert len(set(issued)) == 5  # unique across robots
    assert issued[0] < issued[3]  # a robot's own markers increase
    # same counter: the robot id breaks the tie, counter first
    assert marker(5, 2) < marker(6, 0) and marker(5, 0) < marker(5, 2)
    before = gc.links.copy()
    gc.links[1] = 40
    gc.receive(np.array([0, 2]), np.array([1, 1]))
    assert gc.links[0] == 40 and gc.links[2] == 40
    assert gc.new_link(0, 1) > max(issued)  # never reuses a seen value
    gc.links[:] = before
    gc.receive(np.array([1]), np.array([0]))  # max: a smaller sender changes nothing
    assert gc.links[1] == before[1]


@given(
    st.lists(st.integers(0, 50), min_size=5, max_size=5),
    st.lists(st.integers(0, 50), min_size=5, max_size=5),
    st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), max_size=30),
)
def test_gene_clocks_merge_a_step_from_the_values_sent(nodes, links, messages):
    """One step's messages carry the senders' counters as they were before
    the step: a chain a -> b -> c within a step does not reach c."""
    gc = clocks(5)
    gc.nodes[:], gc.links[:] = nodes, links
    receivers = np.array([r for _, r in messages], np.int64)
    senders = np.array([s for s, _ in messages], np.int64)
    want_nodes, want_links = np.array(nodes), np.array(links)
    for s, r in zip(senders, receivers, strict=True):
        want_nodes[r] = max(want_nodes[r], nodes[s])
        want_links[r] = max(want_links[r], links[s])
    gc.receive(receivers, senders)
    assert gc.nodes.tolist() == want_nodes.tolist()
    assert gc.links.tolist() == want_links.tolist()


@given(st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), max_size=60))
def test_gene_clocks_never_reuse_a_marker(events):
    gc = clocks(5)
    seen = set()
    for a, b in events:
        if a == b:
            seen.add(gc.new_link(a, 0))
            seen.add(gc.new_node(a, 0))
        else:
            gc.receive(np.array([a]), np.array([b]))
    keys = [gc.new_link(r, 1) for r in range(5)]
    assert not (set(keys) & seen) and len(set(keys)) == 5


def test_no_update_ablation_keeps_counters():
    gc = GeneClocks(GeneClockParams(update=False), np.random.default_rng(0))
    gc.setup(2, 3, 2)
    gc.links[1] = 9
    gc.receive(np.array([0]), np.array([1]))
    assert gc.links[0] == 2


def test_timestamps_are_global_and_drifting_clocks_collide():
    ts = Timestamps(None, np.random.default_rng(0))
    ts.setup(3, 6, 8)
    keys = [ts.new_link(r, 0) for r in (0, 1, 2, 1)]
    assert keys == sorted(keys) and len(set(keys)) == 4
    dt = DriftingTimestamps(
        DriftParams(offset_sd=0.0, drift_sd=0.0), np.random.default_rng(0)
    )
    dt.setup(2, 6, 8)
    a, b = dt.new_link(0, 10), dt.new_link(1, 10)
    assert a == b  # same tick on two robots: a false match
    assert dt.new_link(0, 10) > a  # a robot never reuses its own reading
    skew = DriftingTimestamps(DriftParams(offset_sd=100.0), np.random.default_rng(3))
    skew.setup(2, 6, 8)
    late, early = (0, 1) if skew.offset[0] < skew.offset[1] else (1, 0)
    # the robot whose clock runs behind marks a later innovation as older
    assert skew.new_link(late, 100) < skew.new_link(early, 50)


def test_a_colliding_marker_drops_the_innovation():
    rng = np.random.default_rng(0)
    g = initial_genome(N_IN, N_OUT, rng)
    taken = int(g.link_key[0])
    assert add_link(g, rng, 0.0, lambda: taken) is None
    fresh = iter([marker(99, 0), taken, marker(100, 0)])
    assert add_node(g, rng, lambda: marker(50, 0), lambda: next(fresh)) is None


FIELDS = ("node_key", "node_kind", "link_key", "src", "dst", "weight", "enabled",
          "recurrent")  # fmt: skip


def _markers(kind: str, seed: int):
    if kind == "gene-clocks":
        return clocks()
    if kind == "timestamps":
        m = Timestamps(None, np.random.default_rng(seed))
    else:  # coarse clocks: markers collide with genes already in the genome
        params = DriftParams(offset_sd=3.0, drift_sd=0.5, ticks_per_cycle=0.05)
        m = DriftingTimestamps(params, np.random.default_rng(seed))
    m.setup(4, 1 + N_IN + N_OUT, n_initial_links(N_IN, N_OUT))
    return m


@settings(max_examples=80, deadline=None)
@given(
    st.integers(0, 10**6),
    st.sampled_from(["gene-clocks", "timestamps", "drifting-timestamps"]),
    st.lists(st.tuples(st.sampled_from("nlw"), st.integers(0, 3)), max_size=40),
    st.sampled_from([0.0, 0.3, 1.0]),
)
def test_compiled_mutations_are_the_python_ones(seed, kind, ops, p_recurrent):
    """add_node and add_link, compiled, against the Python code they
    replaced (tests/neat_objects.py): the same genome or None, in the same
    dtypes, the generator and the marker left in the same state."""
    rng = np.random.default_rng(seed)
    g = initial_genome(N_IN, N_OUT, rng)
    mine = _markers(kind, seed)
    theirs = copy.deepcopy(mine)
    rng_o = copy.deepcopy(rng)
    for t, (op, robot) in enumerate(ops):
        if op == "n":
            new = add_node(g, rng, partial(mine.new_node, robot, t),
                           partial(mine.new_link, robot, t))  # fmt: skip
            old = neat_objects.add_node(g, rng_o, partial(theirs.new_node, robot, t),
                                        partial(theirs.new_link, robot, t))  # fmt: skip
        elif op == "l":
            new = add_link(g, rng, p_recurrent, partial(mine.new_link, robot, t))
            old = neat_objects.add_link(g, rng_o, p_recurrent,
                                        partial(theirs.new_link, robot, t))  # fmt: skip
        else:
            new = old = mutate_weights(g, rng, 0.5)
            mutate_weights(g, rng_o, 0.5)
        assert (new is None) == (old is None)
        if new is not None:
            for field in FIELDS:
                a, b = getattr(new, field), getattr(old, field)
                assert a.dtype == b.dtype and np.array_equal(a, b), field
            g = new
        assert rng.bit_generator.state == rng_o.bit_generator.state
        assert vars(mine).keys() == vars(theirs).keys()
        for name, value in vars(mine).items():
            other = vars(theirs)[name]
            if isinstance(value, np.random.Generator):
                assert value.bit_generator.state == other.bit_generator.state
            elif isinstance(value, np.ndarray | int | float):
                assert np.array_equal(value, other), name
    for s in g.node_key.tolist():
        for d in g.node_key.tolist():
            if d in g.dst.tolist() or s == d:
                assert is_recurrent(g, s, d) == neat_objects.is_recurrent(g, s, d)
