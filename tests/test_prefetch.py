"""Software prefetch (`swarmkit.prefetch`): a hint in the compiled code
that changes no result, for any array and any index."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarmkit.prefetch import prefetch, prefetch_row


@numba.njit
def _row_sums(a, order, ahead):
    """Row sums in `order`, prefetching `ahead` rows ahead (past the end
    too: a hint on an address out of range must be harmless)."""
    out = np.zeros(order.shape[0])
    for k in range(order.shape[0]):
        if ahead:
            prefetch_row(a, order[k] + ahead)
        for c in range(a.shape[1]):
            out[k] += a[order[k], c]
    return out


@numba.njit
def _first_of_each(a, b3):
    total = 0.0
    for i in range(a.shape[0]):
        prefetch(a, (i,))
        prefetch(b3, (0, i, 0))
        prefetch_row(b3[1], i)
        total += a[i] + b3[0, i, 0]
    return total


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([np.int8, np.int32, np.int64, np.float64]),
    st.integers(1, 40),
    st.integers(0, 19),
    st.integers(0, 1000),
    st.data(),
)
def test_prefetching_rows_changes_no_result(dtype, rows, columns, ahead, data):
    a = data.draw(hnp.arrays(dtype, (rows, columns), elements=st.integers(-9, 9)))
    order = np.array(data.draw(st.permutations(range(rows))), np.int64)
    assert np.array_equal(_row_sums(a, order, ahead), _row_sums(a, order, 0))
    assert np.array_equal(_row_sums(a, order, 0), a[order].sum(axis=1))


def test_prefetch_takes_any_dimension_and_views():
    a = np.arange(10.0)
    b3 = np.arange(2 * 10 * 3, dtype=np.int32).reshape(2, 10, 3)
    assert _first_of_each(a, b3) == a.sum() + b3[0, :, 0].sum()


def test_the_compiled_code_holds_the_hint():
    _first_of_each(np.zeros(2), np.zeros((2, 2, 2)))
    for llvm in _first_of_each.inspect_llvm().values():
        assert "llvm.prefetch" in llvm


def test_an_index_of_the_wrong_length_does_not_compile():
    @numba.njit
    def wrong(a):
        prefetch(a, (0,))

    with pytest.raises(numba.core.errors.TypingError):
        wrong(np.zeros((2, 2)))
