"""Differential drive commanded by translational and rotational speed.

Controller outputs o in [-1, 1]: v = o_0 * max_speed (backward motion allowed
unless `backward = false`, notes §1.5) and omega = o_1 * max_turn.
Collisions are the world's (Roborobo's retry-slower rule, notes §0).
"""

from __future__ import annotations

import math

import attrs
import numba
import numpy as np

from swarmkit import Actuator, at_least, hookimpl, param


@attrs.frozen
class DifferentialDriveParams:
    """Parameters of `differential-drive`."""

    max_speed: float = param(
        4.0,
        help="maximum translational speed",
        unit="px/step",
        validator=at_least(0, strict=True),
    )
    max_turn: float = param(
        30.0, help="maximum rotational speed", unit="deg/step", validator=at_least(0)
    )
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
        _commands(
            outputs,
            self.params.max_speed,
            self._turn,
            self.params.backward,
            world.command_speed,
            world.command_turn,
        )


@numba.njit(cache=True)
def _commands(outputs, max_speed, max_turn, backward, speed, turn):
    for i in range(outputs.shape[0]):
        v = outputs[i, 0]
        speed[i] = (v if backward or v > 0.0 else 0.0) * max_speed
        turn[i] = outputs[i, 1] * max_turn


@hookimpl
def swarmkit_register_components():
    return [DifferentialDrive]
