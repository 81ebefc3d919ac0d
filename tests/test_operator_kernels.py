"""The compiled selection, mutation and controller-load kernels that a
strategy's step kernel calls to give birth (`Selection.select_kernel`,
`Variation.mutate_kernel`, `Controller.load_kernel`): each computes what
its Python method computes, with the same random draws."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit_plugins.mutation import Gaussian, GaussianParams
from swarmkit_plugins.perceptron import PerceptronParams, RecurrentPerceptron
from swarmkit_plugins.selection import (
    Best,
    Random,
    Tournament,
    TournamentParams,
)

fitness_values = st.lists(
    st.sampled_from([0.0, 1.0, 2.5, -1.0, float("nan")]) | st.floats(-10, 10),
    min_size=1,
    max_size=12,
)


def _twins(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    return np.random.default_rng(seed), np.random.default_rng(seed)


@settings(max_examples=200, deadline=None)
@given(
    fitness=fitness_values,
    pressure=st.floats(0, 1),
    rounding=st.sampled_from(["floor", "ceil", "round"]),
    seed=st.integers(0, 2**32),
)
def test_the_tournament_kernel_is_the_tournament(fitness, pressure, rounding, seed):
    a, b = _twins(seed)
    params = TournamentParams(pressure=pressure, rounding=rounding)
    python = Tournament(params, a)
    kernel = Tournament(params, b).select_kernel()
    f = np.array(fitness)
    padded = np.concatenate([f, np.full(3, 99.0)])  # the kernel reads f[:m] only
    pick, entrants = kernel.function(padded, len(f), *kernel.args)
    assert pick == python.select(f)
    assert entrants == python.entrants(len(f))
    assert a.random() == b.random()  # the same draws


@settings(max_examples=100, deadline=None)
@given(fitness=fitness_values, seed=st.integers(0, 2**32))
def test_the_random_pick_kernel_is_the_random_pick(fitness, seed):
    a, b = _twins(seed)
    kernel = Random(Random.Params(), b).select_kernel()
    f = np.array(fitness)
    pick, entrants = kernel.function(f, len(f), *kernel.args)
    assert (pick, entrants) == (Random(Random.Params(), a).select(f), 1)
    assert a.random() == b.random()


@settings(max_examples=200, deadline=None)
@given(
    fitness=st.lists(
        st.sampled_from([0.0, 1.0, 2.5, -1.0]) | st.floats(-10, 10),
        min_size=1,
        max_size=12,
    ),
    seed=st.integers(0, 2**32),
)
def test_the_best_kernel_is_the_best_pick(fitness, seed):
    """Ties (often: few distinct values) broken by the same draw."""
    a, b = _twins(seed)
    kernel = Best(Best.Params(), b).select_kernel()
    f = np.array(fitness)
    padded = np.concatenate([f, np.full(3, 99.0)])  # the kernel reads f[:m] only
    pick, entrants = kernel.function(padded, len(f), *kernel.args)
    assert (pick, entrants) == (Best(Best.Params(), a).select(f), len(f))
    assert a.random() == b.random()


def test_a_nan_fitness_fails_the_best_pick_in_both():
    f = np.array([1.0, np.nan, 3.0])
    a, b = _twins(0)
    kernel = Best(Best.Params(), b).select_kernel()
    with pytest.raises(ValueError):
        Best(Best.Params(), a).select(f)
    with pytest.raises(ValueError):
        kernel.function(f, 3, *kernel.args)


@settings(max_examples=200, deadline=None)
@given(
    genomes=st.lists(
        st.lists(st.floats(-20, 20), min_size=1, max_size=8), min_size=1, max_size=3
    ),
    sigma=st.floats(0, 4),
    low=st.floats(-6, 0),
    width=st.floats(0.5, 10),
    boundary=st.sampled_from(["reflect", "clip", "none"]),
    seed=st.integers(0, 2**32),
)
def test_the_mutation_kernel_is_the_mutation(genomes, sigma, low, width, boundary,
                                             seed):  # fmt: skip
    """Row after row, in place, as `mutate` of all the rows at once."""
    length = len(genomes[0])
    g = np.array([row[:length] + [0.0] * (length - len(row)) for row in genomes])
    a, b = _twins(seed)
    params = GaussianParams(sigma=sigma, bounds=(low, low + width), boundary=boundary)
    expected = Gaussian(params, a).mutate(g)
    kernel = Gaussian(params, b).mutate_kernel()
    got = g.copy()
    for row in got:
        kernel.function(row, *kernel.args)
    assert np.array_equal(got, expected)
    assert a.random() == b.random()


@settings(max_examples=50, deadline=None)
@given(
    inputs=st.integers(1, 6),
    outputs=st.integers(1, 3),
    robot=st.integers(0, 3),
    seed=st.integers(0, 2**32),
)
def test_the_load_kernel_is_load(inputs, outputs, robot, seed):
    """A robot's weights and recurrent outputs, the other robots' left."""
    controllers = []
    for _ in range(2):
        c = RecurrentPerceptron(PerceptronParams(), np.random.default_rng(seed))
        c.setup(4, inputs, outputs)
        c.load(np.arange(4), c.random_genomes(4))
        c._prev[...] = 0.5  # recurrent outputs from earlier steps
        controllers.append(c)
    python, compiled = controllers
    genome = np.random.default_rng(seed + 1).uniform(-1, 1, python.genome_size)
    python.load(np.array([robot]), genome[None])
    kernel = compiled.load_kernel()
    kernel.function(robot, genome, *kernel.args)
    assert np.array_equal(compiled.weights, python.weights)
    assert np.array_equal(compiled._prev, python._prev)
