"""The online measures against hand-computed examples (thesis §4.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmkit import metrics

F = np.array([0, 2, 4, 6, 8, 10, 9, 10, 12, 11], float)  # G = 10


def test_budget_point_and_window():
    assert metrics.budget_index(10, 0.9) == 9
    assert metrics.budget_index(250, 0.9) == 225
    assert metrics.f_b(F, 0.9) == 11.0
    assert metrics.f_c(F, 0.9) == 11.0  # mean of the last 10 %: one value
    assert metrics.f_c(F, 0.7) == pytest.approx((10 + 12 + 11) / 3)
    assert metrics.f_b(F, 0.7) == 10.0


def test_time_to_target_and_accumulated_excess():
    target = 0.75 * 12  # 9
    assert metrics.g_f(F, target) == 5  # F[5] = 10 is the first >= 9
    # excess over 9 at generations 5..9: 1 + 0 + 1 + 3 + 2
    assert metrics.f_a(F, target) == 7.0
    # ties: a value equal to the target reaches it and adds nothing
    assert metrics.g_f(np.array([1.0, 9.0, 8.0]), 9.0) == 1
    assert metrics.f_a(np.array([1.0, 9.0, 8.0]), 9.0) == 0.0


def test_never_reaching_the_target():
    low = np.array([1.0, 2.0, 3.0])
    assert metrics.g_f(low, 10.0) == 3  # G, one past the last generation
    assert metrics.f_a(low, 10.0) == 0.0


def test_batched_over_runs_and_target_over_all_conditions():
    runs = np.array([F, F / 2])
    m = metrics.online_measures(runs, target=9.0, budget=0.9)
    assert m["g_f"].tolist() == [5, 10]
    assert m["f_a"].tolist() == [7.0, 0.0]
    groups = {"a": runs, "b": np.array([[0.0, 20.0]])}
    assert metrics.target_of(groups, 0.75) == 15.0


def test_pairwise_mann_whitney():
    table = metrics.pairwise_mann_whitney(
        {"low": [1, 2, 3, 4, 5], "high": [6, 7, 8, 9, 10], "same": [0, 0, 0, 0, 0]}
    )
    by_pair = {(a, b): p for a, b, _, p in table}
    assert by_pair[("low", "high")] == pytest.approx(0.0079, abs=1e-3)
    assert len(table) == 3
    flat = metrics.pairwise_mann_whitney({"x": [0, 0], "y": [0, 0]})
    assert flat == [("x", "y", 2.0, 1.0)]


def test_invalid_budget():
    with pytest.raises(ValueError, match="budget"):
        metrics.f_c(F, 1.0)


@given(st.lists(st.floats(0, 1e3), min_size=1, max_size=60), st.floats(0, 1e3))
def test_measure_properties(values, target):
    f = np.array(values)
    g = metrics.g_f(f, target)
    assert 0 <= g <= len(f)
    assert (g == len(f)) == (f.max() < target)
    assert metrics.f_a(f, target) >= 0
    assert metrics.f_c(f) <= f.max() + 1e-9 and metrics.f_c(f) >= f.min() - 1e-9
