"""Multiple-comparison corrections and the Vargha–Delaney effect size."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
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


def test_the_median_confidence_interval_covers_the_median_and_is_seeded():
    rng = np.random.default_rng(5)
    values = rng.normal(10, 2, 40)
    lo, hi = metrics.median_ci(values)
    assert lo < np.median(values) < hi and hi - lo < 3
    assert metrics.median_ci(values) == (lo, hi)  # the same data, the same CI
    assert np.isnan(metrics.median_ci([1.0])).all()
    assert metrics.median_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)


def test_a_factorial_sweep_reports_each_factor_with_the_others_pooled(tmp_path):
    import csv

    import swarmkit
    from swarmkit import testing
    from swarmkit.report import write_report

    data = testing.small_scenario(scenario__steps=300)
    data["sweep"] = {"evolution.selection.pressure": [0.0, 1.0], "robot.count": [6, 8]}
    exp = swarmkit.run_experiment(data, out=tmp_path / "fx", replicates=2)
    text, out = write_report(exp.folder, plots=False)
    assert "per factor (its levels compared, the other factors pooled" in text
    with (out / "factors.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["factor"] for r in rows} == {
        "evolution.selection.pressure",
        "robot.count",
    }
    per_condition, _ = exp.measures()
    # robot.count = 6 pools both pressures' runs of that count
    row = next(
        r for r in rows if r["factor"] == "robot.count" and r["measure"] == "f_c"
    )
    pooled = np.concatenate(
        [per_condition[c]["f_c"] for c in exp.conditions if c.endswith("count=6")]
    )
    assert int(row["runs_a"]) == 4 and float(row["median_a"]) == pytest.approx(
        np.median(pooled)
    )
    with (out / "summary.csv").open() as f:
        summary = list(csv.DictReader(f))
    assert all(
        float(r["median_ci95_low"])
        <= float(r["median"])
        <= float(r["median_ci95_high"])
        for r in summary
    )


@settings(deadline=None)  # the first example imports matplotlib
@given(
    st.lists(
        st.tuples(st.integers(1, 8), st.integers(1, 8)).filter(lambda t: t[0] < t[1]),
        max_size=20,
    )
)
def test_significance_brackets_at_one_level_never_meet(spans):
    from swarmkit.plots import bracket_levels

    levels = bracket_levels(spans)

    def meet(i, j):
        (a, b), (c, d) = spans[i], spans[j]
        return not (b < c or a > d)

    for i, level in enumerate(levels):
        same = [j for j, other in enumerate(levels) if other == level and j != i]
        assert not any(meet(i, j) for j in same)
        for lower in range(level):  # each lower level is taken where i would be
            assert any(meet(i, j) for j, other in enumerate(levels) if other == lower)
