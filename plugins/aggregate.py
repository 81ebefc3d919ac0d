"""Aggregate functions of lineage histories for FAEA (thesis ch. 8, notes §5).

A history lists the fitness of a genome's ancestors at the time each was
selected, oldest first. FAEA selects on one number per history: the mean
(the thesis's and the code's choice), the maximum, or a recency-weighted
mean that lets old tasks fade. An empty history (a founder) gives NaN; the
strategies then use the genome's current fitness (notes §5.2).
"""

from __future__ import annotations

import attrs
import numpy as np

from swarmkit import Aggregate, NoParams, hookimpl, param


def _each(histories, fn) -> np.ndarray:
    return np.array([fn(h) if len(h) else np.nan for h in histories], float)


class Mean(Aggregate):
    """Mean of the ancestors' fitness (thesis Alg. 8.1)."""

    robot_rows = frozenset()

    name = "mean"
    Params = NoParams

    def aggregate(self, histories):
        return _each(histories, np.mean)


class Max(Aggregate):
    """Best fitness any ancestor had."""

    robot_rows = frozenset()

    name = "max"
    Params = NoParams

    def aggregate(self, histories):
        return _each(histories, np.max)


@attrs.frozen
class RecencyParams:
    """Parameters of `recency-weighted`."""

    decay: float = param(
        0.9,
        help="weight of an entry relative to the next newer one (1 = plain mean)",
        validator=lambda inst, attr, v: _check_decay(v),
    )


def _check_decay(value):
    if not 0 < value <= 1:
        from swarmkit.params import InvalidParam

        raise InvalidParam("decay", f"must be in (0, 1]; got {value!r}")


class RecencyWeighted(Aggregate):
    """Weighted mean; the entry k generations back weighs decay**k."""

    robot_rows = frozenset()

    name = "recency-weighted"
    Params = RecencyParams

    def aggregate(self, histories):
        decay = self.params.decay

        def weighted(h):
            w = decay ** np.arange(len(h) - 1, -1, -1, dtype=float)
            return float(np.dot(w, h) / w.sum())

        return _each(histories, weighted)


@hookimpl
def swarmkit_register_components():
    return [Mean, Max, RecencyWeighted]
