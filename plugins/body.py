"""The circular robot body: size and ray-sensor geometry (notes §0).

Thesis Ch.5/6 robots are 13 x 13 px (radius about 6), with 8 rays evenly
spaced at 45 degrees starting at the body edge.
"""

from __future__ import annotations

import attrs

from swarmkit import Body, at_least, hookimpl, param


@attrs.frozen
class CircularBodyParams:
    """Parameters of the `circular` body."""

    count: int = param(50, help="number of robots", validator=at_least(1))
    radius: float = param(6.0, help="body radius", unit="px",
                          validator=at_least(0, strict=True))  # fmt: skip
    rays: int = param(8, help="number of sensor rays, evenly spaced from the heading",
                      validator=at_least(1))  # fmt: skip
    ray_range: float = param(20.0, help="ray length from the body edge", unit="px",
                             validator=at_least(0, strict=True))  # fmt: skip


class CircularBody(Body):
    """A disc-shaped differential-drive robot with a ring of rays."""

    name = "circular"
    Params = CircularBodyParams


@hookimpl
def swarmkit_register_components():
    return [CircularBody]
