"""Who can send a genome to whom (notes §0, "Genome exchange").

- `ray-contact` (Roborobo with gCommunicationBySensors, the default for
  reproductions): a robot sends to every robot that one of its rays hits
  first, i.e. within sensor range on a ray line and not behind a wall or
  item. One-directional per step; robots between two rays are missed.
- `disc`: every robot within `radius` (centre to centre), both ways.
"""

from __future__ import annotations

import attrs
import numpy as np

from swarmkit import Communication, Kernel, NoParams, at_least, hookimpl, param


class RayContact(Communication):
    """Sender = ray owner, receiver = the robot its ray hits first."""

    robot_rows = frozenset()

    name = "ray-contact"
    Params = NoParams

    def pairs(self, world) -> tuple[np.ndarray, np.ndarray]:
        return world.ray_contacts()

    def kernel(self, world) -> Kernel:
        return world.ray_contact_kernel()


@attrs.frozen
class DiscParams:
    """Parameters of `disc`."""

    radius: float = param(
        40.0,
        help="communication range, centre to centre",
        unit="px",
        validator=at_least(0, strict=True),
    )


class Disc(Communication):
    """Every ordered pair of robots closer than `radius`."""

    robot_rows = frozenset()

    name = "disc"
    Params = DiscParams

    def pairs(self, world) -> tuple[np.ndarray, np.ndarray]:
        return world.robot_pairs(self.params.radius)


@hookimpl
def swarmkit_register_components():
    return [RayContact, Disc]
