"""Rectangular arena with border walls and extra wall segments (thesis §5.3).

The Ch.5 arena is 1024 x 1024 px with a border and about twenty diagonal
walls (thesis Fig. 5.1; notes §1.5). Items appear uniformly in
[margin, W - margin) x [margin, H - margin), as in Roborobo.

`layout = "little-environment"` adds the walls of Roborobo's 512 x 512
`littleEnvironment` obstacle image, which the author's chapter 5 research
configurations use: 18 interior walls of varied lengths and its 6 px border
frame, measured from the image (public roborobo2 repository,
data/littleEnvironment.png), scaled by width / 512 and height / 512 (x 2 in
the thesis's 1024² arena). A drawn wall is a line 7-8 px wide: each becomes
the outline of that rectangle, so robots and rays meet its thickness. The
coordinates are the image's (y down), as Roborobo uses them; drawn with y
up, the layout appears mirrored.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numpy as np

from swarmkit import ItemLayer, World, at_least, geometry, hookimpl, param

#: Roborobo's littleEnvironment: centreline x1, y1, x2, y2 and width, px of
#: the 512 x 512 image (measured from the image; see the module docstring)
LITTLE_ENVIRONMENT = (
    (52.0, 64.0, 84.0, 32.0, 8), (186.7, 38.3, 219.3, 70.7, 7),
    (276.3, 108.3, 340.7, 43.7, 7), (422.7, 42.3, 455.3, 74.7, 7),
    (42.0, 121.0, 74.0, 153.0, 8), (114.0, 81.0, 209.5, 176.5, 8),
    (266.5, 193.5, 298.5, 161.5, 8), (332.3, 226.3, 428.3, 130.3, 7),
    (52.5, 238.5, 116.5, 174.5, 8), (198.3, 249.7, 262.7, 314.3, 7),
    (405.7, 276.7, 470.3, 212.3, 7), (346.5, 306.5, 378.5, 338.5, 8),
    (130.5, 341.5, 162.5, 309.5, 8), (57.7, 347.3, 153.7, 443.3, 7),
    (231.7, 386.3, 296.3, 450.7, 7), (369.0, 434.0, 464.5, 338.5, 8),
    (52.3, 436.7, 84.7, 469.3, 7), (431.5, 470.5, 463.5, 438.5, 8),
)  # fmt: skip
#: the image's border frame: the free interior is 6..506 px
LITTLE_ENVIRONMENT_FRAME = 6.0


def thick_wall(x1, y1, x2, y2, width) -> list[tuple[float, float, float, float]]:
    """The four sides of the rectangle a line `width` wide covers."""
    d = np.array([x2 - x1, y2 - y1], float)
    n = np.array([-d[1], d[0]]) / np.hypot(*d) * (width / 2)
    a, b = np.array([x1, y1], float), np.array([x2, y2], float)
    corners = [a + n, b + n, b - n, a - n]
    return [(*corners[k], *corners[(k + 1) % 4]) for k in range(4)]


def little_environment(width: float, height: float) -> np.ndarray:
    """The layout's wall segments scaled to a width x height arena."""
    sx, sy = width / 512, height / 512
    f = LITTLE_ENVIRONMENT_FRAME
    x_lo, x_hi, y_lo, y_hi = f * sx, (512 - f) * sx, f * sy, (512 - f) * sy
    segments = [
        (x_lo, y_lo, x_hi, y_lo), (x_hi, y_lo, x_hi, y_hi),
        (x_hi, y_hi, x_lo, y_hi), (x_lo, y_hi, x_lo, y_lo),
    ]  # fmt: skip
    for x1, y1, x2, y2, w in LITTLE_ENVIRONMENT:
        # the width scales with the arena (by the mean factor if it is not square)
        segments += thick_wall(x1 * sx, y1 * sy, x2 * sx, y2 * sy, w * (sx + sy) / 2)
    return np.array(segments, np.float64)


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
    layout: Literal["none", "little-environment"] = param(
        "none",
        help="walls of a known layout added to `walls`: little-environment is "
        "Roborobo's 512 x 512 image, scaled to the arena",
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
    transient = frozenset({"_placement_box"})

    def segments(self) -> np.ndarray:
        """The four borders, then the scenario's wall segments."""
        w, h = self.params.width, self.params.height
        border = [(0, 0, w, 0), (w, 0, w, h), (w, h, 0, h), (0, h, 0, 0)]
        walls = np.array(border + [tuple(s) for s in self.params.walls], np.float64)
        if self.params.layout == "little-environment":
            walls = np.concatenate([walls, little_environment(w, h)])
        return walls

    def bounds(self) -> tuple[float, float, float, float]:
        """The rectangle itself."""
        return 0.0, 0.0, self.params.width, self.params.height

    def sample_points(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform in the rectangle shrunk by `margin`."""
        lo, span = self._box()
        points = rng.random((k, 2))
        points *= span
        points += lo  # lo + u * (hi - lo), as two in-place operations
        return points

    def placement_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The placement rectangle: `sample_points` is uniform in it (None
        for a subclass that draws its points otherwise)."""
        if type(self).sample_points is not RectangularArena.sample_points:
            return None
        return self._box()

    def _box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi - lo) of the placement rectangle (kept: called per item)."""
        box = self.__dict__.get("_placement_box")
        if box is None:
            m = self.params.margin
            lo = np.array([m, m])
            hi = np.array([self.params.width - m, self.params.height - m])
            box = self._placement_box = (lo, hi - lo)
        return box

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
        """Uniform in the disc shrunk by `margin` (and inside the polygon):
        `geometry.disc_points` of 2k uniforms, in compiled code in either
        path so that placement from Python and from fused steps agree."""
        centre, radius = self._disc()
        points = np.empty((k, 2))
        geometry.disc_points(rng.random(2 * k), centre[0], centre[1], radius, points)
        return points

    def placement_disc(self) -> tuple[np.ndarray, float] | None:
        """The placement disc: `sample_points` is uniform in it (None for a
        subclass that draws its points otherwise)."""
        if type(self).sample_points is not CircularArena.sample_points:
            return None
        return self._disc()

    def _disc(self) -> tuple[np.ndarray, float]:
        """(centre, radius): the polygon's inscribed disc less `margin`."""
        p = self.params
        c = p.size / 2
        return np.array([c, c]), p.radius * np.cos(np.pi / p.segments) - p.margin

    def placement_area(self, clearance: float) -> float:
        """The inscribed disc less the band a disc cannot enter."""
        p = self.params
        inner = p.radius * np.cos(np.pi / p.segments) - max(p.margin, clearance)
        return float(np.pi * inner**2) if inner > 0 else 0.0


@hookimpl
def swarmkit_register_components():
    return [RectangularArena, CircularArena]
