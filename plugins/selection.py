"""Parent selection from a robot's local population (thesis §5.2.2, notes §1.3).

`tournament` with pressure theta in [0, 1]: shuffle the list, look at the
first max(1, floor(theta * |l|)) entries (sampling without replacement) and
return the fittest, the earliest in shuffled order on ties. theta = 0 is
uniform random selection, theta = 1 the best with random tie-breaks.
`rounding` = "ceil" or "round" (halves up) instead of "floor" is a
documented variant beyond the thesis, which writes floor: with the short
lists of chapter 5 (|l| of 1.5 on average) floor makes weak pressures a
random pick: it compares two or more entries only when theta * |l| >= 2,
ceil as soon as theta * |l| > 1 (theta = 0.5 from |l| = 3, theta = 0.25
from |l| = 5).
`roulette` is fitness-proportionate (FAEA, thesis Alg. 8.1); its
`transform` = "rank" (weights 1..n by rank, ties averaged) or "power"
(f^exponent) is a documented variant beyond the thesis, for fitness values
so close together that the plain wheel is nearly uniform (2 - error in
chapter 8 lies in about [1.2, 2]).
"""

from __future__ import annotations

import math
from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Kernel, NoParams, Selection, between, hookimpl, param

#: theta * |l| within this of an integer counts as that integer (0.29 * 100
#: is 28.999999999999996 in floating point) for "ceil" and "round"
_EPS = 1e-9


@attrs.frozen
class TournamentParams:
    """Parameters of `tournament`."""

    pressure: float = param(
        1.0,
        help="selection pressure theta_sp: tournament size floor(theta*|l|), >= 1",
        validator=between(0, 1),
    )
    rounding: Literal["floor", "ceil", "round"] = param(
        "floor",
        help="how theta*|l| becomes the tournament size: floor (the thesis), "
        "ceil or round (halves up); beyond the thesis",
    )


def tournament_size(pressure: float, n: int, rounding: str = "floor") -> int:
    """max(1, rounding(pressure * n)), at most n."""
    x = pressure * n
    if rounding == "floor":
        size = int(x)  # as the thesis's code: no tolerance, runs stay as they were
    elif rounding == "ceil":
        size = math.ceil(x - _EPS)
    else:
        size = math.floor(x + 0.5 + _EPS)
    return min(n, max(1, size))


class Tournament(Selection):
    """Tournament of size max(1, floor(theta * |l|)) without replacement."""

    robot_rows = frozenset()

    name = "tournament"
    Params = TournamentParams
    live_params = frozenset({"pressure"})

    def select(self, fitness: np.ndarray) -> int:
        n = len(fitness)
        if n == 1:  # (a permutation of one element draws nothing)
            return 0
        size = self.entrants(n)
        entrants = self.rng.permutation(n)[:size]
        return int(entrants[np.argmax(fitness[entrants])])

    def entrants(self, n: int) -> int:
        """The tournament's size for a list of n."""
        return tournament_size(self.params.pressure, n, self.params.rounding)

    def select_kernel(self) -> Kernel:
        """`select` and `entrants` in compiled code, with the same draws."""
        rounding = ("floor", "ceil", "round").index(self.params.rounding)
        return Kernel(_tournament, (self.rng, float(self.params.pressure), rounding))


@numba.njit(cache=True)
def _tournament(fitness, m, rng, pressure, rounding):
    """(`Tournament.select`, `entrants`) of fitness[:m]: the first of the
    largest (a NaN first, as np.argmax) among the first `size` of a
    permutation."""
    x = pressure * m
    if rounding == 0:
        size = int(x)
    elif rounding == 1:
        size = math.ceil(x - _EPS)
    else:
        size = math.floor(x + 0.5 + _EPS)
    size = min(m, max(1, size))
    if m == 1:
        return 0, size
    order = rng.permutation(m)
    best = order[0]
    for j in range(1, size):
        if np.isnan(fitness[best]):
            break
        e = order[j]
        if np.isnan(fitness[e]) or fitness[e] > fitness[best]:
            best = e
    return best, size


class Best(Selection):
    """The fittest entry; ties broken uniformly at random."""

    robot_rows = frozenset()

    name = "best"
    Params = NoParams

    def select(self, fitness: np.ndarray) -> int:
        best = np.flatnonzero(fitness == np.max(fitness))
        return int(best[self.rng.integers(len(best))])

    def select_kernel(self) -> Kernel:
        """`select` and `entrants` in compiled code, with the same draw."""
        return Kernel(_best_pick, (self.rng,))


@numba.njit(cache=True)
def _best_pick(fitness, m, rng):
    """(`Best.select`, m) of fitness[:m]: one of the entries equal to the
    largest, drawn as ``rng.integers(ties)``. A NaN makes the largest NaN
    and no entry equal to it, and the draw fails there as in Python."""
    top = fitness[0]
    for j in range(1, m):
        if np.isnan(top):
            break
        if np.isnan(fitness[j]) or fitness[j] > top:
            top = fitness[j]
    ties = 0
    for j in range(m):
        if fitness[j] == top:
            ties += 1
    if ties == 0:
        raise ValueError("best selection: a fitness is NaN")
    k = rng.integers(0, ties)
    for j in range(m):
        if fitness[j] == top:
            if k == 0:
                return j, m
            k -= 1
    return -1, m


class Random(Selection):
    """A uniformly random entry (fitness is ignored)."""

    robot_rows = frozenset()

    name = "random"
    Params = NoParams

    def select(self, fitness: np.ndarray) -> int:
        return int(self.rng.integers(len(fitness)))

    def entrants(self, n: int) -> int:
        """One: the pick ignores fitness."""
        return 1

    def select_kernel(self) -> Kernel:
        """`select` and `entrants` in compiled code, with the same draw."""
        return Kernel(_random_pick, (self.rng,))


@numba.njit(cache=True)
def _random_pick(fitness, m, rng):
    """(`Random.select`, 1) of fitness[:m]."""
    return rng.integers(0, m), 1


@attrs.frozen
class RouletteParams:
    """Parameters of `roulette`."""

    transform: Literal["none", "rank", "power"] = param(
        "none",
        help="what the wheel is proportional to: none = fitness (the thesis); "
        "rank = 1 for the worst .. n for the best (ties averaged); power = "
        "fitness ** exponent",
    )
    exponent: float = param(
        2.0,
        help="the exponent of transform = 'power'",
        validator=lambda i, a, v: _positive_exponent(v),
    )


def _positive_exponent(value) -> None:
    if not value > 0:
        from swarmkit.params import InvalidParam

        raise InvalidParam("exponent", f"must be > 0; got {value!r}")


class Roulette(Selection):
    """Fitness-proportionate: entry i with probability max(w_i, 0) / sum,
    w = the fitness (or its rank, or a power of it: `transform`).

    Negative fitness counts as 0; when no entry is positive the choice is
    uniform.
    """

    robot_rows = frozenset()

    name = "roulette"
    Params = RouletteParams

    def weights(self, fitness: np.ndarray) -> np.ndarray:
        """The wheel's sectors for `fitness` (before normalising)."""
        f = np.nan_to_num(np.asarray(fitness, float), nan=0.0)
        transform = self.params.transform
        if transform == "rank":
            from scipy.stats import rankdata

            return rankdata(f)  # 1 = the worst; ties get their mean rank
        w = np.maximum(f, 0.0)
        return w**self.params.exponent if transform == "power" else w

    def select(self, fitness: np.ndarray) -> int:
        w = self.weights(fitness)
        total = w.sum()
        if total <= 0:
            return int(self.rng.integers(len(w)))
        marble = self.rng.random() * total  # one draw on [0, sum of the wheel)
        return int(min(np.searchsorted(np.cumsum(w), marble, side="right"), len(w) - 1))


@hookimpl
def swarmkit_register_components():
    return [Tournament, Best, Random, Roulette]
