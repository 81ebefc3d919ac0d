"""Ray sensors: obstacle (walls and robots) and item proximity (notes §1.5).

Each ray sees the first thing it hits. The obstacle channel reports walls
and robots ("robots perceive other robots as obstacles", thesis §5.3) and
reads 0 when an item is nearer; the item channel reports items and reads 0
when a wall or robot is nearer. Two encodings (notes §7.4):

- `proximity` (Ch.5/6): 1 - d/range, 0 when nothing is seen;
- `distance` (Ch.7): d/range, 1 when nothing is seen.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import Kernel, Sensor, hookimpl, param
from swarmkit.geometry import LAYER_ITEMS, LAYER_ROBOTS, LAYER_WALLS


@attrs.frozen
class RayParams:
    """Parameters of the ray sensors."""

    encoding: Literal["proximity", "distance"] = param(
        "proximity", help="proximity: 1 - d/range (0 = nothing); distance: d/range"
    )


class _RaySensor(Sensor):
    robot_rows = frozenset()
    Params = RayParams
    #: the layers this sensor reports
    layers: tuple[int, ...] = ()

    def setup(self, world) -> None:
        self.width = world.n_rays
        self._lut = np.zeros(3, np.bool_)
        self._lut[list(self.layers)] = True

    def read(self, world, out) -> None:
        _read(*self.kernel(world).args, out)

    def kernel(self, world) -> Kernel:
        return Kernel(
            _read_robot,
            (
                world.ray_first_dist,
                world.ray_first_layer,
                self._lut,
                1.0 / world.ray_range,
                self.params.encoding == "proximity",
            ),
            concurrent=True,
        )


@numba.njit(cache=True)
def _read_robot(i, out, first_dist, first_layer, layers, scale, proximity):
    """Encode each of robot i's rays if its first hit is one of `layers`.

    A ray sees only the first thing it hits: it reads "nothing" when that is
    another layer's object, or when nothing is within range.
    """
    for k in range(first_dist.shape[1]):
        layer = first_layer[i, k]
        seen = layer >= 0 and layers[layer]
        d = first_dist[i, k] * scale if seen else 1.0
        out[k] = 1.0 - d if proximity else d


@numba.njit(cache=True)
def _read(first_dist, first_layer, layers, scale, proximity, out):
    for i in range(first_dist.shape[0]):
        _read_robot(i, out[i], first_dist, first_layer, layers, scale, proximity)


class ObstacleRays(_RaySensor):
    """One reading per ray for the nearest wall or robot."""

    name = "obstacle-rays"
    layers = (LAYER_WALLS, LAYER_ROBOTS)


class ItemRays(_RaySensor):
    """One reading per ray for the nearest item."""

    name = "item-rays"
    layers = (LAYER_ITEMS,)


class WallRays(_RaySensor):
    """One reading per ray for the nearest wall (ch. 6's obstacle channel)."""

    name = "wall-rays"
    layers = (LAYER_WALLS,)


class RobotRays(_RaySensor):
    """One reading per ray for the nearest robot."""

    name = "robot-rays"
    layers = (LAYER_ROBOTS,)


@attrs.frozen
class ColourParams:
    """Parameters of `item-colour-rays`."""

    none_value: float = param(
        0.0,
        help="reading of a ray that sees no item (0 is also the value of the "
        "middle colour, as in the research code)",
    )


class ItemColourRays(Sensor):
    """Per ray, the colour value 2k/K - 1 of the item it sees first (ch. 6)."""

    robot_rows = frozenset()

    name = "item-colour-rays"
    Params = ColourParams

    def setup(self, world) -> None:
        self.width = world.n_rays
        self._values = 2.0 * np.arange(world.item_colours) / world.item_colours - 1.0

    def read(self, world, out) -> None:
        seen = world.ray_first_layer == LAYER_ITEMS
        item = world.ray_first_hit
        out[:] = self.params.none_value
        out[seen] = self._values[world.item_colour[item[seen]]]


@attrs.frozen
class ForagingInputsParams:
    """Parameters of `foraging-inputs`."""

    legacy_layout: bool = param(
        False,
        help="reproduce the research code's input bug: the colour slot is "
        "skipped when a ray sees no item, shifting every later input",
    )


class ForagingInputs(Sensor):
    """The 35 inputs of thesis ch. 6 (notes §2.2), in the research code's order.

    Per ray: wall proximity, item proximity, item colour value, robot
    proximity (8 x 4 = 32); then a bias of 1; then the previous left and
    right wheel commands, L = v/v_max + w/w_max and R = v/v_max - w/w_max
    from the last step's actual speed and commanded turn. Use it with a
    `recurrent-perceptron` with `bias = false` and `recurrent = false`:
    35 x 3 outputs = 105 weights.
    """

    robot_rows = frozenset()

    name = "foraging-inputs"
    Params = ForagingInputsParams

    def setup(self, world) -> None:
        self.width = 4 * world.n_rays + 3
        self._values = 2.0 * np.arange(world.item_colours) / world.item_colours - 1.0

    def kernel(self, world) -> Kernel:
        return Kernel(
            _foraging_robot,
            (world.ray_first_dist, world.ray_first_layer, world.ray_first_hit,
             world.item_colour, self._values, world.ray_range, world.speed,
             world.command_turn, max(world.max_speed, 1e-12),
             max(world.max_turn, 1e-12), self.params.legacy_layout),
            concurrent=True,
        )  # fmt: skip

    def read(self, world, out) -> None:
        _foraging_inputs(out, *self.kernel(world).args)


@numba.njit(cache=True)
def _foraging_robot(i, out, first_dist, first_layer, first_hit, item_colour, values,
                    ray_range, speed, turn, max_speed, max_turn, legacy):  # fmt: skip
    """Robot i's 35 inputs (see `ForagingInputs`)."""
    if legacy or item_colour.shape[0] == 0:
        m = _foraging_shifted(i, out, first_dist, first_layer, first_hit,
                              item_colour, values, ray_range, legacy)  # fmt: skip
    else:
        # four inputs per ray at fixed places, each chosen without a branch
        # (the ray's layer is as good as random: branches on it mispredict)
        for k in range(first_dist.shape[1]):
            layer = first_layer[i, k]
            p = 1.0 - first_dist[i, k] / ray_range
            item = layer == LAYER_ITEMS
            colour = values[item_colour[first_hit[i, k] if item else 0]]
            out[4 * k] = p if layer == LAYER_WALLS else 0.0
            out[4 * k + 1] = p if item else 0.0
            out[4 * k + 2] = colour if item else 0.0
            out[4 * k + 3] = p if layer == LAYER_ROBOTS else 0.0
        m = 4 * first_dist.shape[1]
    v = speed[i] / max_speed
    w = turn[i] / max_turn
    out[m] = 1.0
    out[m + 1] = v + w
    out[m + 2] = v - w


@numba.njit(cache=True)
def _foraging_shifted(i, out, first_dist, first_layer, first_hit, item_colour,
                      values, ray_range, legacy):  # fmt: skip
    """The rays' inputs written one after another: the research code's
    layout when `legacy` (no colour slot for a ray that sees no item, and
    zeros after the last), and any layout in a world without items.
    Returns where the last three inputs go."""
    for j in range(out.shape[0]):
        out[j] = 0.0
    m = 0
    for k in range(first_dist.shape[1]):
        layer = first_layer[i, k]
        p = 1.0 - first_dist[i, k] / ray_range
        out[m] = p if layer == LAYER_WALLS else 0.0
        out[m + 1] = p if layer == LAYER_ITEMS else 0.0
        m += 2
        if layer == LAYER_ITEMS:
            out[m] = values[item_colour[first_hit[i, k]]]
            m += 1
        elif not legacy:
            out[m] = 0.0
            m += 1
        out[m] = p if layer == LAYER_ROBOTS else 0.0
        m += 1
    return m


@numba.njit(cache=True)
def _foraging_inputs(out, first_dist, first_layer, first_hit, item_colour, values,
                     ray_range, speed, turn, max_speed, max_turn, legacy):  # fmt: skip
    for i in range(out.shape[0]):
        _foraging_robot(i, out[i], first_dist, first_layer, first_hit, item_colour,
                        values, ray_range, speed, turn, max_speed, max_turn,
                        legacy)  # fmt: skip


@hookimpl
def swarmkit_register_components():
    return [ObstacleRays, ItemRays, WallRays, RobotRays, ItemColourRays, ForagingInputs]
