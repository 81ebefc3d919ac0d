"""Online performance measures of evolution (thesis §4.1, notes §6) and statistics.

All functions take swarm fitness per generation, `F[g]` (one run) or
`F[run, g]` (several runs of equal length), and return plain numbers or
arrays. With G generations and `b = floor(budget * G)`:

- **f_c**, average accumulated swarm fitness: mean of `F[b:]`;
- **f_b**, fixed-budget swarm fitness: `F[b]`, the first generation of f_c's
  window ("at 90 % of evolution" for budget = 0.9);
- **g_f**, time to reach the target: first g with `F[g] >= target`, or G if
  it is never reached (the research code's convention; the thesis says "the
  last generation");
- **f_a**, accumulated fitness above the target: the sum over g with
  `F[g] >= target` of the *excess* `F[g] - target` (the research code; the
  thesis text says "the sum of the values", which contradicts its own
  "almost zero when the target is not reached").

The target is `target_frac * max_F`, with max_F the maximum over **all runs
of all conditions** of the comparison (thesis: "maximum ever reached over
all the runs of a set of experiments"). Ch. 5 uses budget 0.9 and target
0.75; ch. 7 0.9 and 0.8.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping

import numpy as np
from scipy.stats import mannwhitneyu

MEASURES = ("f_c", "f_b", "g_f", "f_a")
SIGNIFICANCE = 0.05


def budget_index(generations: int, budget: float) -> int:
    """b = floor(budget * G), the first generation of the final window."""
    if not 0 < budget < 1:
        raise ValueError(f"budget must be in (0, 1); got {budget}")
    if generations < 1:
        raise ValueError("need at least one generation")
    return min(int(math.floor(budget * generations)), generations - 1)


def f_c(fitness: np.ndarray, budget: float = 0.9) -> np.ndarray:
    """Average accumulated swarm fitness: mean of F[b:] (per run)."""
    fitness = np.asarray(fitness, float)
    b = budget_index(fitness.shape[-1], budget)
    return fitness[..., b:].mean(axis=-1)


def f_b(fitness: np.ndarray, budget: float = 0.9) -> np.ndarray:
    """Fixed-budget swarm fitness: F[b] (per run)."""
    fitness = np.asarray(fitness, float)
    return fitness[..., budget_index(fitness.shape[-1], budget)]


def g_f(fitness: np.ndarray, target: float) -> np.ndarray:
    """First generation with F >= target; G where it is never reached."""
    fitness = np.asarray(fitness, float)
    reached = fitness >= target
    first = np.argmax(reached, axis=-1)
    return np.where(reached.any(axis=-1), first, fitness.shape[-1])


def f_a(fitness: np.ndarray, target: float) -> np.ndarray:
    """Sum of the excess F - target over generations with F >= target."""
    fitness = np.asarray(fitness, float)
    return np.where(fitness >= target, fitness - target, 0.0).sum(axis=-1)


def online_measures(
    fitness: np.ndarray, target: float, budget: float = 0.9
) -> dict[str, np.ndarray]:
    """The four measures for each row of `fitness` (runs x generations)."""
    fitness = np.atleast_2d(np.asarray(fitness, float))
    return {
        "f_c": f_c(fitness, budget),
        "f_b": f_b(fitness, budget),
        "g_f": g_f(fitness, target).astype(float),
        "f_a": f_a(fitness, target),
    }


def target_of(groups: Mapping[str, np.ndarray], target_frac: float) -> float:
    """target_frac times the maximum over every run of every condition."""
    if not 0 < target_frac <= 1:
        raise ValueError(f"target fraction must be in (0, 1]; got {target_frac}")
    return target_frac * max(float(np.max(f)) for f in groups.values() if np.size(f))


def quartiles(values: np.ndarray) -> tuple[float, float, float]:
    """(first quartile, median, third quartile); NaN for no values."""
    values = np.asarray(values, float)
    if values.size == 0:
        return math.nan, math.nan, math.nan
    q1, med, q3 = np.percentile(values, [25, 50, 75])
    return float(q1), float(med), float(q3)


def pairwise_mann_whitney(
    samples: Mapping[str, np.ndarray],
) -> list[tuple[str, str, float, float]]:
    """Two-sided Mann–Whitney U between every pair: (a, b, U, p).

    Identical samples (e.g. all zero) give p = 1 instead of an error.
    """
    out = []
    for a, b in itertools.combinations(samples, 2):
        x, y = np.asarray(samples[a], float), np.asarray(samples[b], float)
        if len(x) == 0 or len(y) == 0:
            out.append((a, b, math.nan, math.nan))
            continue
        if np.unique(np.concatenate([x, y])).size == 1:
            out.append((a, b, len(x) * len(y) / 2, 1.0))
            continue
        res = mannwhitneyu(x, y, alternative="two-sided")
        out.append((a, b, float(res.statistic), float(res.pvalue)))
    return out


# -- corrections for multiple comparisons and effect sizes --------------------

#: the corrections `swarmkit report --correction` offers
CORRECTIONS = ("holm", "bh", "none")


def adjust_pvalues(pvalues, method: str = "holm") -> np.ndarray:
    """p-values adjusted for multiple comparisons within one family.

    `holm`: Holm–Bonferroni step-down (controls the family-wise error);
    `bh`: Benjamini–Hochberg step-up (controls the false discovery rate);
    `none`: unchanged. NaN p-values stay NaN and do not count.
    """
    p = np.asarray(pvalues, float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if method == "none" or m == 0:
        out[ok] = p[ok]
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    ranked = p[order]
    if method == "holm":
        steps = np.maximum.accumulate((m - np.arange(m)) * ranked)
    elif method == "bh":
        scaled = ranked * m / np.arange(1, m + 1)
        steps = np.minimum.accumulate(scaled[::-1])[::-1]
    else:
        raise ValueError(f"unknown correction {method!r}; use one of {CORRECTIONS}")
    out[order] = np.minimum(steps, 1.0)
    return out


def a12(x, y) -> float:
    """Vargha–Delaney A: the probability that a value of `x` is larger than
    one of `y`, ties counting half (0.5: no effect; NaN if either is empty)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) == 0 or len(y) == 0:
        return math.nan
    greater = (x[:, None] > y[None, :]).sum()
    ties = (x[:, None] == y[None, :]).sum()
    return float((greater + 0.5 * ties) / (len(x) * len(y)))


def a12_magnitude(a: float) -> str:
    """Vargha and Delaney's (2000) labels: |A - 0.5| below 0.06 negligible,
    0.14 small, 0.21 medium, else large."""
    if not math.isfinite(a):
        return ""
    d = abs(a - 0.5)
    if d < 0.06:
        return "negligible"
    if d < 0.14:
        return "small"
    if d < 0.21:
        return "medium"
    return "large"


def median_ci(values, level: float = 0.95, resamples: int = 2000, seed: int = 0):
    """Bootstrap (percentile) confidence interval of the median, (low, high);
    NaN for fewer than two values. Seeded: the same data, the same interval."""
    from scipy import stats

    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if len(values) < 2 or np.unique(values).size == 1:
        v = (
            float(values[0])
            if len(values) and np.unique(values).size == 1
            else math.nan
        )
        return (v, v) if len(values) >= 2 else (math.nan, math.nan)
    res = stats.bootstrap(
        (values,), np.median, confidence_level=level, n_resamples=resamples,
        method="percentile", random_state=np.random.default_rng(seed),
    )  # fmt: skip
    return float(res.confidence_interval.low), float(res.confidence_interval.high)
