"""Multiple-comparison corrections and the Vargha–Delaney effect size."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarmkit import metrics

pvalues = st.lists(st.floats(0, 1), min_size=1, max_size=30)
samples = st.lists(st.integers(-20, 20), min_size=1, max_size=15)


def test_holm_and_bh_on_a_worked_example():
    p = [0.01, 0.04, 0.03, 0.005]
    # Holm: sorted 0.005*4, 0.01*3, 0.03*2, 0.04*1 -> 0.02, 0.03, 0.06, 0.06
    np.testing.assert_allclose(
        metrics.adjust_pvalues(p, "holm"), [0.03, 0.06, 0.06, 0.02]
    )
    # BH: 0.005*4/1, 0.01*4/2, 0.03*4/3, 0.04*4/4 -> 0.02, 0.02, 0.04, 0.04
    np.testing.assert_allclose(
        metrics.adjust_pvalues(p, "bh"), [0.02, 0.04, 0.04, 0.02]
    )
    assert np.isnan(metrics.adjust_pvalues([np.nan, 0.1])[0])
    with pytest.raises(ValueError, match="unknown correction"):
        metrics.adjust_pvalues(p, "bonferroni-ish")


@given(pvalues, st.sampled_from(["holm", "bh"]))
def test_adjusted_pvalues_are_valid_and_keep_the_order(p, method):
    adj = metrics.adjust_pvalues(p, method)
    raw = np.asarray(p)
    assert (adj >= raw - 1e-12).all() and (adj <= 1).all()
    order = np.argsort(raw, kind="stable")
    assert (np.diff(adj[order]) >= -1e-12).all()  # monotone in the raw p
    # Holm is never less strict than BH
    assert (
        metrics.adjust_pvalues(p, "holm") >= metrics.adjust_pvalues(p, "bh") - 1e-12
    ).all()


@given(samples, samples)
def test_a12_is_a_probability_antisymmetric_and_rank_based(x, y):
    a = metrics.a12(x, y)
    assert 0 <= a <= 1
    assert a + metrics.a12(y, x) == pytest.approx(1.0)
    # only the order matters: a monotone transform changes nothing
    assert metrics.a12(
        np.exp(np.array(x) / 10), np.exp(np.array(y) / 10)
    ) == pytest.approx(a)


def test_a12_labels():
    assert metrics.a12([3, 4, 5], [0, 1, 2]) == 1.0
    assert metrics.a12([1, 2], [1, 2]) == 0.5
    assert metrics.a12_magnitude(0.5) == "negligible"
    assert metrics.a12_magnitude(0.6) == "small"
    assert metrics.a12_magnitude(0.3) == "medium"
    assert metrics.a12_magnitude(0.05) == "large"
