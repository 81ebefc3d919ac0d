"""Borrowed arrays (`swarmkit.borrowed`): the same data without reference
counting, for the composed pass."""

from __future__ import annotations

import sys

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numba.core.runtime import _nrt_python, rtsys

from swarmkit.borrowed import borrow
from swarmkit.kernels import Kernel, Stage, compose


@numba.njit
def _write_through(a, value):
    b = borrow(a)
    view = b[1:]
    view[:] = value
    return b.copy()


@numba.njit
def _through_tuple(pair, value):
    arrays, scale = borrow(pair)
    arrays[0][0] = value * scale
    return arrays[1].sum()


@numba.njit
def _allocating_caller(a):
    # calls and allocates: what kept every array's count alive before
    b = borrow(a)
    out = np.empty(b.shape[0])
    out[:] = _write_through(b, 2.0)
    return out.sum()


@numba.njit
def _last_write(a, i):
    a = borrow(a)
    a[i] += 1.0  # nothing reads `a` after this store


@numba.njit
def _last_write_in_tuple(arrays, i):
    arrays = borrow(arrays)
    counts, totals = arrays[0], arrays[1]
    totals[i] += 2.0
    counts[i] += 1


@pytest.fixture
def nrt_stats():
    """numba's allocation counters, switched on for the test."""
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    yield rtsys.get_allocation_stats
    if not was_on:
        _nrt_python.memsys_disable_stats()


@settings(max_examples=40, deadline=None)
@given(
    hnp.arrays(np.float64, st.integers(2, 30), elements=st.floats(-1e6, 1e6)),
    st.floats(-10, 10),
    st.sampled_from([1, 2, 3]),
)
def test_a_borrowed_array_is_the_same_memory(values, value, step):
    array = values[::step] if values[::step].shape[0] >= 2 else values
    expected = array.copy()
    expected[1:] = value
    copy = _write_through(array, value)
    np.testing.assert_array_equal(copy, expected)
    np.testing.assert_array_equal(array, expected)  # written in place


def test_a_tuple_borrows_its_arrays_and_keeps_the_rest():
    first, second = np.zeros(3), np.arange(4.0)
    assert _through_tuple(((first, second), 2.0), 1.5) == 6.0
    assert first[0] == 3.0


def test_a_store_that_nothing_reads_afterwards_still_lands():
    # numba's dead-code removal drops such a store unless it knows the
    # borrowed array is its argument's memory
    a = np.ones(4)
    _last_write(a, 2)
    assert a.tolist() == [1.0, 1.0, 2.0, 1.0]
    counts, totals = np.zeros(3, np.int64), np.zeros((3,))
    _last_write_in_tuple((counts, totals), 1)
    assert counts.tolist() == [0, 1, 0] and totals.tolist() == [0.0, 2.0, 0.0]


def test_borrowing_leaks_nothing_and_leaves_the_owner_counted(nrt_stats):
    a = np.ones(8)
    _allocating_caller(a)  # compiled
    owners = sys.getrefcount(a)
    before = nrt_stats()
    for _ in range(200):
        assert _allocating_caller(a) == 15.0  # 1 + 7 * 2
    after = nrt_stats()
    assert sys.getrefcount(a) == owners
    # every meminfo made in the loop (the output arrays) was freed
    made = after.mi_alloc - before.mi_alloc
    freed = after.mi_free - before.mi_free
    assert made == freed > 0


@numba.njit
def _scaled(i, out, source, factor):
    out[0] = source[i] * factor


def test_the_composed_pass_borrows_its_arrays_and_computes_the_same(nrt_stats):
    source = np.arange(5.0)
    fn, args = compose([Stage("sensor", (0, 1), Kernel(_scaled, (source, 3.0)))])
    inputs, outputs = np.zeros((5, 1)), np.zeros((5, 1))
    before = nrt_stats()
    fn(5, inputs, outputs, *args)
    after = nrt_stats()
    np.testing.assert_array_equal(inputs[:, 0], source * 3.0)
    assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free
    source_code = sys.modules[fn.py_func.__module__].__file__
    with open(source_code) as f:
        text = f.read()
    assert "inputs = _borrow(inputs)" in text and "a0 = _borrow(a0)" in text
