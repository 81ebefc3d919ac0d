"""Ray sensors: obstacle (walls and robots) and item proximity (notes §1.5).

Each ray sees the first thing it hits. The obstacle channel reports walls
and robots ("robots perceive other robots as obstacles", thesis §5.3) and
reads 0 when an item is nearer; the item channel reports items and reads 0
when a wall or robot is nearer. Two encodings (notes §7.4):

- `proximity` (Ch.5/6): 1 - d/range, 0 when nothing is seen;
- `distance` (Ch.7): d/range, 1 when nothing is seen.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Sensor, hookimpl, param
from swarmkit.geometry import LAYER_ITEMS, LAYER_ROBOTS, LAYER_WALLS  # noqa: F401


@attrs.frozen
class RayParams:
    """Parameters of the ray sensors."""

    encoding: Literal["proximity", "distance"] = param(
        "proximity", help="proximity: 1 - d/range (0 = nothing); distance: d/range"
    )


class _RaySensor(Sensor):
    Params = RayParams
    #: the layers this sensor reports
    layers: tuple[int, ...] = ()

    def setup(self, world) -> None:
        self.width = world.n_rays
        self._lut = np.zeros(3, np.bool_)
        self._lut[list(self.layers)] = True

    def read(self, world, out) -> None:
        _read(
            world.ray_first_dist,
            world.ray_first_layer,
            self._lut,
            1.0 / world.ray_range,
            self.params.encoding == "proximity",
            out,
        )


@numba.njit(cache=True)
def _read(first_dist, first_layer, layers, scale, proximity, out):
    """Encode each ray's first hit if it belongs to one of `layers`.

    A ray sees only the first thing it hits: it reads "nothing" when that is
    another layer's object, or when nothing is within range.
    """
    n, n_rays = first_dist.shape
    for i in range(n):
        for k in range(n_rays):
            layer = first_layer[i, k]
            seen = layer >= 0 and layers[layer]
            d = first_dist[i, k] * scale if seen else 1.0
            out[i, k] = 1.0 - d if proximity else d


class ObstacleRays(_RaySensor):
    """One reading per ray for the nearest wall or robot."""

    name = "obstacle-rays"
    layers = (LAYER_WALLS, LAYER_ROBOTS)


class ItemRays(_RaySensor):
    """One reading per ray for the nearest item."""

    name = "item-rays"
    layers = (LAYER_ITEMS,)


@hookimpl
def swarmkit_register_components():
    return [ObstacleRays, ItemRays]
