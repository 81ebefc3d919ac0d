"""Differential drive commanded by translational and rotational speed.

Controller outputs o in [-1, 1]: v = o_0 * max_speed (backward motion allowed
unless `backward = false`, notes §1.5) and omega = o_1 * max_turn; or, with
`command = "wheels"` (thesis ch. 6, notes §2.2), left and right wheel
commands L, R with v = (L + R)/2 * max_speed and omega = (L - R)/2 * max_turn.
Collisions are the world's (Roborobo's retry-slower rule, notes §0).
"""

from __future__ import annotations

import math
from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Actuator, Kernel, at_least, hookimpl, param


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
    command: Literal["speeds", "wheels"] = param(
        "speeds",
        help="speeds: outputs are (v, omega) / max; wheels: outputs are left and "
        "right wheel commands L, R with v = (L+R)/2 and omega = (L-R)/2 (thesis ch. 6)",
    )


class DifferentialDrive(Actuator):
    """Two outputs: translational and rotational speed."""

    robot_rows = frozenset()

    name = "differential-drive"
    Params = DifferentialDriveParams

    def setup(self, world) -> None:
        self.width = 2
        world.max_speed = max(world.max_speed, self.params.max_speed)
        self._turn = math.radians(self.params.max_turn)
        world.max_turn = max(world.max_turn, self._turn)

    def apply(self, outputs: np.ndarray, world) -> None:
        _commands(outputs, *self.kernel(world).args)

    def kernel(self, world) -> Kernel:
        p = self.params
        return Kernel(
            _command_robot,
            (p.max_speed, self._turn, p.backward, p.command == "wheels",
             world.command_speed, world.command_turn),
            concurrent=True,
        )  # fmt: skip


@numba.njit(cache=True)
def _command_robot(i, o, max_speed, max_turn, backward, wheels, speed, turn):
    """Robot i's speed and turn commands from its two outputs `o`."""
    a = o[0]
    b = o[1]
    v, w = ((a + b) / 2.0, (a - b) / 2.0) if wheels else (a, b)
    speed[i] = (v if backward or v > 0.0 else 0.0) * max_speed
    turn[i] = w * max_turn


@numba.njit(cache=True)
def _commands(outputs, max_speed, max_turn, backward, wheels, speed, turn):
    for i in range(outputs.shape[0]):
        # fmt: off
        _command_robot(i, outputs[i], max_speed, max_turn, backward, wheels,
                       speed, turn)
        # fmt: on


@hookimpl
def swarmkit_register_components():
    return [DifferentialDrive]
