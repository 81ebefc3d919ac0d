"""The LED colour effector (thesis ch. 6, notes §2.3).

Each robot displays one of K colours (K = 8 in the thesis); the colour
index goes to `world.robot_state["led"]`, where the collaborative task reads
it. Colour index k has the value c = 2k/K - 1 (for K = 8: k/4 - 1, the
items' grid).

- `tanh-bins` (the thesis): one tanh output o in [-1, 1], k = floor((o + 1)
  K / 2). At o = +1 exactly (tanh saturates in double precision) k = K: the
  research code then shows a "null" colour matching no item
  (`legacy_null_colour = true`); by default k is clamped to K - 1.
- `argmax` (beyond the thesis; its perspectives suggest it would remove the
  bias towards the end colours): K outputs, the colour is the largest, ties
  (saturated outputs) broken at random.
"""

from __future__ import annotations

import math
from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Actuator, Kernel, at_least, hookimpl, param

NULL_COLOUR = -1


@attrs.frozen
class LedParams:
    """Parameters of `led-colour`."""

    colours: int = param(8, help="number of colours K", validator=at_least(2))
    encoding: Literal["tanh-bins", "argmax"] = param(
        "tanh-bins",
        help="tanh-bins: one output cut into K bins (thesis); argmax: K outputs",
    )
    legacy_null_colour: bool = param(
        False,
        help="at o = +1 exactly show a colour matching nothing, as the research "
        "code does (default: clamp to the top bin)",
    )


class LedColour(Actuator):
    """Sets the colour each robot displays (`robot_state["led"]`)."""

    robot_rows = frozenset()  # the colours are world.robot_state's

    name = "led-colour"
    Params = LedParams

    def setup(self, world) -> None:
        k = self.params.colours
        self.width = 1 if self.params.encoding == "tanh-bins" else k
        # Roborobo's initial LED (128, 128, 0) is c = 0, the middle bin
        world.robot_state["led"] = np.full(world.n, k // 2, np.int64)

    def kernel(self, world) -> Kernel | None:
        """Per robot for `tanh-bins`; argmax draws tie-breaks from the
        component's generator for the whole swarm, so it stays a batch."""
        if self.params.encoding != "tanh-bins":
            return None
        p = self.params
        top = NULL_COLOUR if p.legacy_null_colour else p.colours - 1
        led = world.robot_state["led"]
        return Kernel(_bin_robot, (p.colours, top, led), concurrent=True)

    def apply(self, outputs: np.ndarray, world) -> None:
        world.robot_state["led"][:] = colour_index(
            outputs,
            self.params.colours,
            self.params.encoding,
            self.params.legacy_null_colour,
            self.rng,
        )


def colour_index(outputs, colours, encoding="tanh-bins", legacy_null=False, rng=None):
    """Colour index per robot from its LED outputs, (N, width) -> (N,).

    With argmax, ties (common: tanh saturates to exactly 1.0) are broken at
    random with `rng`, not towards colour 0.
    """
    if encoding == "argmax":
        if rng is None:
            return np.argmax(outputs, axis=1)
        top = outputs == outputs.max(axis=1, keepdims=True)
        noise = rng.random(outputs.shape)
        return np.argmax(np.where(top, noise, -1.0), axis=1)
    k = np.floor((outputs[:, 0] + 1.0) * (colours / 2)).astype(np.int64)
    top = NULL_COLOUR if legacy_null else colours - 1
    return np.where(k >= colours, top, np.maximum(k, 0))


@numba.njit(cache=True)
def _bin_robot(i, o, colours, top, led):
    """Robot i's colour index from its tanh output (as `colour_index`)."""
    k = math.floor((o[0] + 1.0) * (colours / 2))
    led[i] = top if k >= colours else max(k, 0)


def colour_value(index, colours):
    """c = 2k/K - 1, the value a colour index stands for."""
    return 2.0 * np.asarray(index) / colours - 1.0


@hookimpl
def swarmkit_register_components():
    return [LedColour]
