"""An example swarmkit plugin: a rank-based selection and a light sensor.

Everything here uses only `swarmkit`'s public namespace; swarmkit finds the
module through the `swarmkit.plugins` entry point in pyproject.toml. The
light sensor is written to the kernel contract (`swarmkit.Kernel`): it
joins the engine's fused pass, and its batch `read` runs the same kernel.
"""

from __future__ import annotations

import math

import attrs
import numba
import numpy as np

import swarmkit
from swarmkit import Selection, Sensor, at_least, between, param


@attrs.frozen
class RankParams:
    """Parameters of `rank`."""

    pressure: float = param(
        1.5,
        help="s in [1, 2]: 1 = uniform, 2 = the best is twice the median's chance",
        validator=between(1, 2),
    )


class RankSelection(Selection):
    """Linear rank-based selection (Baker 1985); ties ranked at random."""

    name = "rank"
    Params = RankParams
    robot_rows = frozenset()

    def probabilities(self, n: int) -> np.ndarray:
        """Probability of each rank, 0 = worst, for a list of n entries."""
        if n == 1:
            return np.ones(1)
        s = self.params.pressure
        ranks = np.arange(n)
        return (2 - s) / n + 2 * ranks * (s - 1) / (n * (n - 1))

    def select(self, fitness: np.ndarray) -> int:
        n = len(fitness)
        # a random permutation first, so equal fitness values get random ranks
        shuffled = self.rng.permutation(n)
        order = shuffled[np.argsort(fitness[shuffled], kind="stable")]
        rank = self.rng.choice(n, p=self.probabilities(n))
        return int(order[rank])


@attrs.frozen
class LightParams:
    """Parameters of `light`."""

    x: float = param(512.0, help="light source x", unit="px")
    y: float = param(512.0, help="light source y", unit="px")
    scale: float = param(
        200.0,
        help="distance at which the intensity halves",
        unit="px",
        validator=at_least(0, strict=True),
    )
    bearing: bool = param(True, help="also report cos and sin of the bearing")


class LightSensor(Sensor):
    """Intensity of a point light source (and its bearing), no occlusion."""

    name = "light"
    Params = LightParams
    # no per-robot state: a large swarm's robots may be renumbered
    robot_rows = frozenset()

    def setup(self, world) -> None:
        self.width = 3 if self.params.bearing else 1

    def kernel(self, world) -> swarmkit.Kernel:
        # the world's arrays are updated in place, so holding them is safe
        p = self.params
        return swarmkit.Kernel(
            _light_robot,
            (world.pos, world.heading, p.x, p.y, p.scale, p.bearing),
            concurrent=True,  # robot i reads its own pose, writes its own readings
        )

    def read(self, world, out) -> None:
        _light(out, *self.kernel(world).args)


@numba.njit(cache=True)
def _light_robot(i, out, pos, heading, x, y, scale, bearing):
    """Robot i's readings: intensity, then cos and sin of the bearing."""
    dx = x - pos[i, 0]
    dy = y - pos[i, 1]
    out[0] = 1.0 / (1.0 + (dx * dx + dy * dy) / (scale * scale))
    if bearing:
        angle = math.atan2(dy, dx) - heading[i]
        out[1] = math.cos(angle)
        out[2] = math.sin(angle)


@numba.njit(cache=True)
def _light(out, pos, heading, x, y, scale, bearing):
    for i in range(pos.shape[0]):
        _light_robot(i, out[i], pos, heading, x, y, scale, bearing)


@swarmkit.hookimpl
def swarmkit_register_components():
    """Register the two components."""
    return [RankSelection, LightSensor]


__all__ = ["LightSensor", "RankSelection"]
