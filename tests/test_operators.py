"""Selection and mutation operators (thesis §5.2.2, notes §1.3-1.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from swarmkit.params import ScenarioError, build_params
from swarmkit_plugins.mutation import Gaussian, GaussianParams, reflect
from swarmkit_plugins.selection import Best, Random, Tournament, TournamentParams

fitness_lists = st.lists(
    st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=40
).map(np.array)


def tournament(theta, seed=0):
    return Tournament(TournamentParams(pressure=theta), np.random.default_rng(seed))


@settings(max_examples=200)
@given(fitness_lists, st.integers(0, 2**32 - 1))
def test_full_pressure_is_the_argmax(fitness, seed):
    pick = tournament(1.0, seed).select(fitness)
    assert fitness[pick] == fitness.max()


@settings(max_examples=200)
@given(fitness_lists, st.floats(0, 1), st.integers(0, 2**32 - 1))
def test_never_picks_from_the_worst_size_minus_one(fitness, theta, seed):
    # sampling without replacement: the winner beats size - 1 other entrants
    size = max(1, int(theta * len(fitness)))
    pick = tournament(theta, seed).select(fitness)
    assert np.sum(fitness > fitness[pick]) <= len(fitness) - size


def test_zero_pressure_is_uniform():
    fitness = np.arange(6.0)
    sel = tournament(0.0, 1)
    counts = np.bincount([sel.select(fitness) for _ in range(6000)], minlength=6)
    assert stats.chisquare(counts).pvalue > 0.001


def test_half_pressure_matches_the_tournament_distribution():
    # |l| = 4, theta = 0.5 -> size 2 without replacement: the entry of rank r
    # (0 = worst) wins when it is drawn with one of the r worse entries
    fitness = np.array([3.0, 0.0, 2.0, 1.0])
    sel = tournament(0.5, 2)
    counts = np.bincount([sel.select(fitness) for _ in range(12000)], minlength=4)
    ranks = np.argsort(np.argsort(fitness))
    expected = np.array([r / math.comb(4, 2) for r in ranks]) * 12000
    assert counts[1] == 0  # the worst never wins a tournament of two
    keep = expected > 0
    assert stats.chisquare(counts[keep], expected[keep]).pvalue > 0.001


def test_ties_are_broken_at_random():
    fitness = np.array([1.0, 5.0, 5.0, 5.0])
    picks = {tournament(1.0, s).select(fitness) for s in range(60)}
    assert picks == {1, 2, 3}
    best = Best(None, np.random.default_rng(0))
    assert {best.select(fitness) for _ in range(60)} == {1, 2, 3}


def test_random_ignores_fitness():
    rnd = Random(None, np.random.default_rng(0))
    counts = np.bincount([rnd.select(np.array([0, 0, 100.0])) for _ in range(3000)])
    assert stats.chisquare(counts).pvalue > 0.001


def test_pressure_outside_unit_interval_is_rejected():
    with pytest.raises(ScenarioError, match=r"pressure: must be a number in \[0, 1\]"):
        build_params(
            TournamentParams, {"pressure": 1.5}, "evolution.selection", "f", None
        )


@settings(max_examples=300)
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_reflection_stays_in_bounds_and_matches_the_notes(w):
    lo, hi = -5.0, 5.0
    out = float(reflect(np.array([w]), lo, hi)[0])
    assert lo - 1e-9 <= out <= hi + 1e-9
    # notes §1.4, written out case by case
    span = hi - lo
    if w < lo:
        o = (lo - w) % (2 * span)
        ref = lo + o if o < span else hi - (o - span)
    elif w > hi:
        o = (w - hi) % (2 * span)
        ref = hi - o if o < span else lo + (o - span)
    else:
        ref = w
    assert math.isclose(out, ref, abs_tol=1e-7)


def test_mutation_statistics_and_bounds():
    g = Gaussian(GaussianParams(sigma=0.5), np.random.default_rng(0))
    parents = np.zeros((200, 38))
    child = g.mutate(parents)
    assert abs(child.std() - 0.5) < 0.02 and abs(child.mean()) < 0.02
    assert not parents.any()  # the parents are untouched
    wide = Gaussian(GaussianParams(sigma=20.0), np.random.default_rng(1)).mutate(
        parents
    )
    assert wide.min() >= -5 and wide.max() <= 5
    free = Gaussian(
        GaussianParams(sigma=20.0, boundary="none"), np.random.default_rng(1)
    )
    assert np.abs(free.mutate(parents)).max() > 5


@settings(max_examples=100)
@given(st.lists(fitness_lists, min_size=1, max_size=6), st.floats(0, 1),
       st.integers(0, 2**32 - 1))  # fmt: skip
def test_a_tournament_draws_as_a_permutation_of_the_list_would(lists, theta, seed):
    """Picks and generator state equal the plain rule (a permutation of the
    list, its first entrants, the fittest of them), lists of one included."""
    t = tournament(theta, seed)
    rng = np.random.default_rng(seed)
    for fitness in lists:
        entrants = rng.permutation(len(fitness))[: t.entrants(len(fitness))]
        assert t.select(fitness) == int(entrants[np.argmax(fitness[entrants])])
    assert t.rng.bit_generator.state == rng.bit_generator.state
