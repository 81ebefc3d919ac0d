"""Rectangular arena with border walls and extra wall segments (thesis §5.3).

The Ch.5 arena is 1024 x 1024 px with a border and about twenty diagonal
walls (thesis Fig. 5.1; notes §1.5). Items appear uniformly in
[margin, W - margin) x [margin, H - margin), as in Roborobo.
"""

from __future__ import annotations

import attrs
import numpy as np

from swarmkit import ItemLayer, World, at_least, hookimpl, param


@attrs.frozen
class RectangularArenaParams:
    """Parameters of `rectangular-arena`."""

    width: float = param(
        1024.0, help="arena width", unit="px", validator=at_least(1, strict=True)
    )
    height: float = param(
        1024.0, help="arena height", unit="px", validator=at_least(1, strict=True)
    )
    walls: tuple[tuple[float, float, float, float], ...] = param(
        (), help="extra wall segments [x0, y0, x1, y1] inside the arena", unit="px"
    )
    margin: float = param(
        10.0,
        help="placement keeps this far from the border",
        unit="px",
        validator=at_least(0),
    )
    items: ItemLayer = param(ItemLayer(), help="the item layer ([world.items])")


class RectangularArena(World):
    """A W x H rectangle with border walls, wall segments and an item layer."""

    name = "rectangular-arena"
    Params = RectangularArenaParams

    def segments(self) -> np.ndarray:
        """The four borders, then the scenario's wall segments."""
        w, h = self.params.width, self.params.height
        border = [(0, 0, w, 0), (w, 0, w, h), (w, h, 0, h), (0, h, 0, 0)]
        return np.array(border + [tuple(s) for s in self.params.walls], np.float64)

    def bounds(self) -> tuple[float, float, float, float]:
        """The rectangle itself."""
        return 0.0, 0.0, self.params.width, self.params.height

    def sample_points(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform in the rectangle shrunk by `margin`."""
        m = self.params.margin
        lo = np.array([m, m])
        hi = np.array([self.params.width - m, self.params.height - m])
        return lo + rng.random((k, 2)) * (hi - lo)


@hookimpl
def swarmkit_register_components():
    return [RectangularArena]
