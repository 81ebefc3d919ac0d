"""Compiled draws from a NumPy generator (`swarmkit.draws`): the same
numbers as the `Generator` methods, and the generator left in the same
state."""

from __future__ import annotations

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmkit import draws


@numba.njit
def _draw(src, kind, low, high):
    if kind == 0:
        return draws.random(src), -1.0
    if kind == 1:
        return float(draws.integers(src, low, high)), -1.0
    a, b = draws.two_of(src, high)
    return float(a), float(b)


def _numpy_draw(rng, kind, low, high):
    if kind == 0:
        return rng.random(), -1.0
    if kind == 1:
        return float(rng.integers(low, high)), -1.0
    a, b = rng.choice(high, 2, replace=False)
    return float(a), float(b)


@settings(max_examples=300, deadline=None)
@given(
    st.integers(0, 2**63 - 1),
    st.lists(st.integers(0, 2), min_size=1, max_size=40),
    st.integers(-50, 50),
    st.integers(1, 12) | st.integers(1, 2**32 - 1),
    st.integers(0, 3),
    st.sampled_from(["PCG64", "MT19937", "Philox", "SFC64"]),
)
def test_compiled_draws_are_the_generators_draws(seed, kinds, low, width, warm, bits):
    """random, integers and a pair without replacement, in any order, after
    any number of earlier 32-bit draws (a bit generator may keep half a
    64-bit draw for the next one), from any of NumPy's bit generators."""
    kind = getattr(np.random, bits)
    mine, theirs = (np.random.Generator(kind(seed)) for _ in range(2))
    for rng in (mine, theirs):
        rng.integers(0, 10, size=warm)
    src = draws.source(mine)
    for kind in kinds:
        if kind == 2:  # a pair among 2 .. 13
            low_, high_ = 0, 1 + min(width, 12)
        else:
            low_, high_ = low, low + width
        assert _draw(src, kind, low_, high_) == _numpy_draw(theirs, kind, low_, high_)
    assert _same_state(mine.bit_generator.state, theirs.bit_generator.state)


def _same_state(a, b) -> bool:
    """Bit generator states (dicts that may hold arrays) equal."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    return bool(np.array_equal(a, b))


def test_a_source_stays_valid_when_the_state_is_set():
    rng = np.random.default_rng(3)
    src = draws.source(rng)
    saved = rng.bit_generator.state
    first = [_draw(src, 0, 0, 2) for _ in range(5)]
    rng.bit_generator.state = saved
    assert [_draw(src, 0, 0, 2) for _ in range(5)] == first
