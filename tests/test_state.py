"""State trees: what checkpoints hold, written and read back exactly, put
back in place, and refused when they are not plain data."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarmkit import RunFileError
from swarmkit.state import (
    CheckpointError,
    StatefulState,
    check_tree,
    default_restore,
    default_state,
    restore_into,
)
from swarmkit.store.checkpoint import read_tree, write_tree

DTYPES = st.sampled_from(
    [np.bool_, np.int8, np.int32, np.int64, np.uint8, np.uint64, np.float32,
     np.float64]
)  # fmt: skip
arrays = DTYPES.flatmap(
    lambda dt: hnp.arrays(dt, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4))
)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.builds(np.int64, st.integers(-(2**63), 2**63 - 1)),
    st.builds(np.float32, st.floats(width=32)),
)
trees = st.recursive(
    st.one_of(scalars, arrays),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.lists(inner, max_size=3).map(tuple),
        st.dictionaries(st.text(max_size=5), inner, max_size=3),
        st.dictionaries(st.integers(-5, 5), inner, max_size=3),
    ),
    max_leaves=12,
)


def equal(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
        )
    if isinstance(a, np.generic):
        return type(a) is type(b) and (a == b or (np.isnan(a) and np.isnan(b)))
    if isinstance(a, float):
        return isinstance(b, float) and (a == b or (a != a and b != b))
    if isinstance(a, list | tuple):
        return (
            type(a) is type(b)
            and len(a) == len(b)
            and all(equal(x, y) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, dict):
        return list(a) == list(b) and all(equal(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


@settings(max_examples=150, deadline=None)
@given(tree=st.dictionaries(st.text(min_size=1, max_size=6), trees, max_size=5))
def test_state_trees_round_trip_exactly(tmp_path_factory, tree):
    path = tmp_path_factory.mktemp("t") / "s.h5"
    with h5py.File(path, "w") as f:
        write_tree(f.create_group("g"), tree)
    with h5py.File(path, "r") as f:
        back = read_tree(f["g"], "test")
    assert equal(tree, back)


def test_generators_and_stateful_objects_round_trip(tmp_path):
    rng = np.random.default_rng(5)
    rng.random(3)
    mt = np.random.Generator(np.random.MT19937(2))
    tree = {"rng": rng, "mt": mt, "obj": StatefulState({"a": np.arange(3)})}
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        write_tree(f.create_group("g"), tree)
    with h5py.File(path, "r") as f:
        back = read_tree(f["g"], "test")
    assert back["rng"].random() == rng.random()
    assert back["mt"].integers(1000) == mt.integers(1000)
    assert isinstance(back["obj"], StatefulState)
    assert np.array_equal(back["obj"].tree["a"], np.arange(3))


class Holder:
    """A component-like object for the default state and restore."""

    def __init__(self):
        self.params = "not state"
        self.rng = np.random.default_rng(1)
        self.pos = np.zeros((3, 2))
        self.shared = self.pos  # another name for the same array
        self.table = {"led": np.zeros(3, np.int64)}
        self.count = 0
        self.items = [np.ones(2), np.ones(4)]


def test_restore_puts_values_back_in_place_and_keeps_arrays_shared():
    h = Holder()
    h.pos[:] = 7.0
    h.table["led"][:] = 2
    h.count = 5
    h.rng.random()
    h.items.append(np.zeros(1))
    saved = {k: (v.copy() if isinstance(v, np.ndarray) else v)
             for k, v in default_state(h, "holder").items()}  # fmt: skip
    saved["rng"] = np.random.default_rng(1)
    saved["rng"].bit_generator.state = h.rng.bit_generator.state
    fresh = Holder()
    pos, led, rng = fresh.pos, fresh.table["led"], fresh.rng
    default_restore(fresh, saved, "holder")
    assert fresh.pos is pos and fresh.shared is pos and (pos == 7).all()
    assert fresh.table["led"] is led and (led == 2).all()
    assert fresh.rng is rng and fresh.rng.random() == h.rng.random()
    assert fresh.count == 5 and len(fresh.items) == 3
    assert "params" not in saved


def test_what_a_checkpoint_cannot_hold_is_named():
    class Opaque:
        pass

    with pytest.raises(CheckpointError, match="attribute 'x' holds a Opaque"):
        check_tree(Opaque(), "task 't': attribute 'x'")
    with pytest.raises(CheckpointError, match="dtype object"):
        check_tree(np.array([1, "a"], object), "where")
    with pytest.raises(CheckpointError, match="key of type tuple"):
        check_tree({(1, 2): 3}, "where")
    with pytest.raises(CheckpointError, match="set-up run has no object"):
        restore_into(object(), StatefulState({}), "where")


@pytest.mark.parametrize(
    "body, message",
    [
        ({"x": {"$nope": 1}}, "unknown entry"),
        ({"x": {"$a": ["float64", 0, [10**9]]}}, "no array buffer"),
        ({"x": {"$rng": {"bit_generator": "os.system", "state": {}}}}, "unknown bit"),
        ({"x": {"$s": "O", "v": 1}}, "unsupported dtype"),
        ({"x": {"$d": [[[1], 2]]}}, "not a string or an integer"),
        ([1, 2], "not a table"),
    ],
)
def test_a_crafted_state_tree_is_refused(tmp_path, body, message):
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("g")
        g["tree"] = np.frombuffer(json.dumps(body).encode(), np.uint8)
    with h5py.File(path, "r") as f, pytest.raises(RunFileError, match=message):
        read_tree(f["g"], "test")


def test_an_array_reference_outside_its_buffer_is_refused(tmp_path):
    path = tmp_path / "s.h5"
    with h5py.File(path, "w") as f:
        g = f.create_group("g")
        g[".buffer.float64"] = np.zeros(4)
        body = {"x": {"$a": ["float64", 2, [5]]}}
        g["tree"] = np.frombuffer(json.dumps(body).encode(), np.uint8)
    with h5py.File(path, "r") as f, pytest.raises(RunFileError, match="outside"):
        read_tree(f["g"], "test")


def test_rows_saved_as_a_list_go_into_the_live_array():
    """A checkpoint from before a component kept its rows in one array
    (mEDEA's genomes were a list of arrays) restores into that array in
    place; rows that do not fit the live array replace it, as before."""
    live = np.zeros((3, 2))
    rows = [np.full(2, float(i)) for i in range(3)]
    assert restore_into(live, rows, "test") is live
    assert np.array_equal(live, [[0, 0], [1, 1], [2, 2]])
    ragged = restore_into(np.zeros((2, 2)), [np.zeros(2), np.ones(3)], "test")
    assert isinstance(ragged, list) and [len(r) for r in ragged] == [2, 3]
