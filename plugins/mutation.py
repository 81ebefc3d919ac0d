"""Gaussian mutation of every gene, with optional bounds (notes §1.4).

w <- w + N(0, sigma^2) for every weight. Roborobo keeps weights in [-5, 5]
by reflecting ("bouncing") off the bounds; the thesis never mentions bounds
(notes §7.3), so `boundary` may also be `clip` or `none`.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Kernel, Variation, at_least, hookimpl, param


@attrs.frozen
class GaussianParams:
    """Parameters of `gaussian`."""

    sigma: float = param(
        0.5, help="standard deviation of the Gaussian step", validator=at_least(0)
    )
    bounds: tuple[float, float] = param((-5.0, 5.0), help="weight range [low, high]")
    boundary: Literal["reflect", "clip", "none"] = param(
        "reflect", help="what happens past a bound: reflect (Roborobo), clip, none"
    )

    def __attrs_post_init__(self):
        if not self.bounds[0] < self.bounds[1]:
            from swarmkit.params import InvalidParam

            raise InvalidParam(
                "bounds",
                f"must be [low, high] with low < high; got {list(self.bounds)}",
            )


def reflect(w: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Fold values back into [lo, hi] by mirroring at the bounds."""
    span = hi - lo
    o = np.mod(w - lo, 2 * span)
    return np.where(o <= span, lo + o, hi - (o - span))


class Gaussian(Variation):
    """Adds N(0, sigma^2) to every gene."""

    robot_rows = frozenset()

    name = "gaussian"
    Params = GaussianParams
    live_params = frozenset({"sigma"})

    def mutate(self, genomes: np.ndarray) -> np.ndarray:
        child = genomes + self.rng.normal(0.0, self.params.sigma, genomes.shape)
        lo, hi = self.params.bounds
        if self.params.boundary == "reflect":
            return reflect(child, lo, hi)
        if self.params.boundary == "clip":
            return np.clip(child, lo, hi)
        return child

    def mutate_kernel(self) -> Kernel:
        """`mutate` of one genome, in place, with the same draws."""
        p = self.params
        boundary = ("reflect", "clip", "none").index(p.boundary)
        return Kernel(_mutate_one, (self.rng, p.sigma, *p.bounds, boundary))


@numba.njit(cache=True)
def _mutate_one(genome, rng, sigma, lo, hi, boundary):
    """genome + N(0, sigma^2) per gene, then reflected (0), clipped (1) or
    left (2), value for value as `Gaussian.mutate` and `reflect`."""
    span = hi - lo
    for i in range(genome.shape[0]):
        w = genome[i] + rng.normal(0.0, sigma)
        if boundary == 0:
            o = np.mod(w - lo, 2 * span)
            w = lo + o if o <= span else hi - (o - span)
        elif boundary == 1:
            w = min(max(w, lo), hi)
        genome[i] = w


@hookimpl
def swarmkit_register_components():
    return [Gaussian]
