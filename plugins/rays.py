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
import numpy as np

from swarmkit import Sensor, hookimpl, param
from swarmkit.geometry import LAYER_ITEMS, LAYER_ROBOTS, LAYER_WALLS


@attrs.frozen
class RayParams:
    """Parameters of the ray sensors."""

    encoding: Literal["proximity", "distance"] = param(
        "proximity", help="proximity: 1 - d/range (0 = nothing); distance: d/range"
    )


class _RaySensor(Sensor):
    Params = RayParams
    layers: tuple[int, ...] = ()

    def setup(self, world) -> None:
        self.width = world.n_rays

    def read(self, world) -> np.ndarray:
        mine = world.ray_dist[list(self.layers)].min(axis=0)
        others = [k for k in (LAYER_WALLS, LAYER_ROBOTS, LAYER_ITEMS) if k not in self.layers]
        seen = mine < world.ray_range
        if others:
            seen &= mine <= world.ray_dist[others].min(axis=0)
        d = np.where(seen, mine, world.ray_range) / world.ray_range
        return 1.0 - d if self.params.encoding == "proximity" else d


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
