"""The circular robot body: size and ray-sensor geometry (notes §0).

Thesis Ch.5/6 robots are 13 x 13 px (radius about 6), with 8 rays evenly
spaced at 45 degrees starting at the body edge.
"""

from __future__ import annotations

import attrs

from swarmkit import Body, at_least, hookimpl, param
from swarmkit.params import InvalidParam


@attrs.frozen
class CircularBodyParams:
    """Parameters of the `circular` body."""

    count: int = param(50, help="number of robots", validator=at_least(1))
    radius: float = param(
        6.0, help="body radius", unit="px", validator=at_least(0, strict=True)
    )
    rays: int = param(
        8,
        help="number of sensor rays (even), evenly spaced from the heading",
        validator=at_least(2),
    )
    ray_range: float = param(
        20.0,
        help="ray length from the body edge",
        unit="px",
        validator=at_least(0, strict=True),
    )

    def __attrs_post_init__(self):
        if self.rays % 2:
            raise InvalidParam(
                "rays",
                f"must be even (opposite rays share one "
                f"projection in the ray kernel); got {self.rays}",
            )


class CircularBody(Body):
    """A disc-shaped differential-drive robot with a ring of rays."""

    name = "circular"
    Params = CircularBodyParams


@hookimpl
def swarmkit_register_components():
    return [CircularBody]
