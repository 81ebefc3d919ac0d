"""Differential drive commanded by translational and rotational speed.

Controller outputs o in [-1, 1]: v = o_0 * max_speed (backward motion allowed
unless `backward = false`, notes §1.5) and omega = o_1 * max_turn.
Collisions are the world's (Roborobo's retry-slower rule, notes §0).
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from swarmkit import Actuator, at_least, hookimpl, param


@attrs.frozen
class DifferentialDriveParams:
    """Parameters of `differential-drive`."""

    max_speed: float = param(4.0, help="maximum translational speed", unit="px/step",
                             validator=at_least(0, strict=True))  # fmt: skip
    max_turn: float = param(30.0, help="maximum rotational speed", unit="deg/step",
                            validator=at_least(0))  # fmt: skip
    backward: bool = param(True, help="allow negative translational speed")


class DifferentialDrive(Actuator):
    """Two outputs: translational and rotational speed."""

    name = "differential-drive"
    Params = DifferentialDriveParams

    def setup(self, world) -> None:
        self.width = 2
        world.max_speed = max(world.max_speed, self.params.max_speed)
        self._turn = math.radians(self.params.max_turn)

    def apply(self, outputs: np.ndarray, world) -> None:
        v = outputs[:, 0]
        if not self.params.backward:
            v = np.maximum(v, 0.0)
        np.multiply(v, self.params.max_speed, out=world.command_speed)
        np.multiply(outputs[:, 1], self._turn, out=world.command_turn)


@hookimpl
def swarmkit_register_components():
    return [DifferentialDrive]
