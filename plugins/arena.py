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

    def placement_area(self, clearance: float) -> float:
        """The rectangle less the border band a disc cannot enter."""
        keep = max(self.params.margin, clearance)
        w, h = self.params.width - 2 * keep, self.params.height - 2 * keep
        return max(w, 0.0) * max(h, 0.0)


@attrs.frozen
class CircularArenaParams:
    """Parameters of `circular-arena`."""

    size: float = param(
        1000.0,
        help="side of the square image holding the disc",
        unit="px",
        validator=at_least(1, strict=True),
    )
    radius: float = param(
        479.0,
        help="radius of the free disc, centred in the square",
        unit="px",
        validator=at_least(1, strict=True),
    )
    segments: int = param(
        256,
        help="the circular wall is a regular polygon of this many sides",
        validator=at_least(8),
    )
    margin: float = param(
        10.0,
        help="placement keeps this far from the wall",
        unit="px",
        validator=at_least(0),
    )
    items: ItemLayer = param(ItemLayer(), help="the item layer ([world.items])")

    def __attrs_post_init__(self):
        if 2 * self.radius > self.size:
            from swarmkit.params import InvalidParam

            raise InvalidParam(
                "radius", f"must be at most size / 2 = {self.size / 2:g}"
            )


class CircularArena(World):
    """A disc-shaped arena (thesis ch. 6: radius about 479 in 1000 x 1000 px).

    The wall is a regular polygon inscribed in the circle: with 256 sides
    its chords are within 0.07 px of the circle.
    """

    name = "circular-arena"
    Params = CircularArenaParams

    def segments(self) -> np.ndarray:
        """The polygon's sides."""
        p = self.params
        c = p.size / 2
        a = 2 * np.pi * np.arange(p.segments + 1) / p.segments
        x, y = c + p.radius * np.cos(a), c + p.radius * np.sin(a)
        return np.stack([x[:-1], y[:-1], x[1:], y[1:]], axis=1)

    def bounds(self) -> tuple[float, float, float, float]:
        """The square holding the disc."""
        return 0.0, 0.0, self.params.size, self.params.size

    def sample_points(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform in the disc shrunk by `margin` (and inside the polygon)."""
        p = self.params
        inner = p.radius * np.cos(np.pi / p.segments) - p.margin
        r = inner * np.sqrt(rng.random(k))
        a = rng.uniform(0, 2 * np.pi, k)
        c = p.size / 2
        return np.stack([c + r * np.cos(a), c + r * np.sin(a)], axis=1)

    def placement_area(self, clearance: float) -> float:
        """The inscribed disc less the band a disc cannot enter."""
        p = self.params
        inner = p.radius * np.cos(np.pi / p.segments) - max(p.margin, clearance)
        return float(np.pi * inner**2) if inner > 0 else 0.0


@hookimpl
def swarmkit_register_components():
    return [RectangularArena, CircularArena]
