"""Energy tasks and the energy sensor of odNEAT (thesis §7.4, notes §3.3, §3.8).

A task's reward is the step's energy change Δe; the odNEAT strategy
integrates it (clamped to [0, e_max]) and writes the result to
`world.robot_state["energy"]`, which the `energy` sensor reads.

- `energy-navigation` (eq. 7.2, the code's `updateEnergyNavigation`):
  from the controller's (v_t, v_r) in [-1, 1], wheels
  v_R = (v_t - v_r/2)/1.5 and v_L = (v_t + v_r/2)/1.5,
  V = |v_R/2 + 1/2| + |v_L/2 + 1/2|, Δv = sqrt|v_R - v_L|, m = the smallest
  ray distance over range (1: nothing in sight), and
  Δe = 2 V (1 - Δv) m - 1. The thesis writes (1 - d) with d a normalised
  proximity, which is the code's m; the speed term can reach 2, so Δe lies
  in [-1, 3], not [-1, 1] (notes §3.3).
- `energy-collection` (eq. 7.3): Δe = -0.1 each step and +10 for each item
  whose footprint holds the robot's centre (the item is consumed and
  respawns; the lowest robot index wins a shared item).
"""

from __future__ import annotations

import attrs
import numba
import numpy as np

from swarmkit import Kernel, Sensor, Task, at_least, hookimpl, param


class EnergyNavigation(Task):
    """Δe from speed, straightness and distance to obstacles (eq. 7.2)."""

    name = "energy-navigation"
    transient = frozenset({"_kernel"})

    def setup(self, world) -> None:
        if world.max_speed <= 0 or world.max_turn <= 0:
            raise ValueError(
                "energy-navigation needs a drive actuator (max speed, turn)"
            )
        self._delta = np.zeros(world.n)

    def step(self, world, active) -> np.ndarray:
        _navigation_energy(*self._inputs(world), active, self._delta)
        return self._delta

    def step_kernel(self, world) -> Kernel:
        """`step` for fused steps: eq. 7.2 written into the rewards."""
        inputs = self._inputs(world)
        cached = getattr(self, "_kernel", None)
        if cached is None or not all(
            a is b for a, b in zip(cached.args, inputs, strict=True)
        ):
            cached = self._kernel = Kernel(_navigation_step, inputs)
        return cached

    @staticmethod
    def _inputs(world) -> tuple:
        return (world.command_speed, world.command_turn, world.max_speed,
                world.max_turn, world.ray_first_dist, world.ray_range)  # fmt: skip


@numba.njit(cache=True)
def _navigation_step(active, rewards, speed, turn, max_speed, max_turn, first, reach):
    """The task's step kernel: `_navigation_energy` into the rewards."""
    _navigation_energy(speed, turn, max_speed, max_turn, first, reach, active, rewards)
    return True


@numba.njit(cache=True)
def _navigation_energy(speed, turn, max_speed, max_turn, first, reach, active, out):
    """Eq. 7.2 per robot (the operations of the module docstring, in order);
    0 for a robot not being evaluated."""
    for i in range(out.shape[0]):
        if not active[i]:
            out[i] = 0.0
            continue
        vt = speed[i] / max_speed
        vr = turn[i] / max_turn
        right = (vt - vr / 2) / 1.5
        left = (vt + vr / 2) / 1.5
        v = abs(right / 2 + 0.5) + abs(left / 2 + 0.5)
        straight = 1.0 - np.sqrt(abs(right - left))
        nearest = first[i, 0]
        for j in range(1, first.shape[1]):
            nearest = min(nearest, first[i, j])
        out[i] = 2.0 * v * straight * (nearest / reach) - 1.0


@attrs.frozen
class CollectionParams:
    """Parameters of `energy-collection`."""

    cost: float = param(0.1, help="energy spent every step", validator=at_least(0))
    gain: float = param(10.0, help="energy of one item", validator=at_least(0))


class EnergyCollection(Task):
    """Δe = -cost each step, +gain per item consumed (eq. 7.3)."""

    name = "energy-collection"
    measure_meanings = {
        "items_collected": ("items collected since the previous sample", "items"),
    }
    Params = CollectionParams

    def setup(self, world) -> None:
        if len(world.item_pos) == 0:
            raise ValueError("energy-collection needs world.items.count > 0")
        self._delta = np.zeros(world.n)
        self.total = 0
        self._since = 0

    def step(self, world, active) -> np.ndarray:
        self._delta[:] = -self.params.cost
        self._delta[~active] = 0.0  # only robots being evaluated spend
        robots, items = world.item_contacts(active)
        if len(items):
            items, first = np.unique(items, return_index=True)
            self._delta[robots[first]] += self.params.gain
            world.remove_items(items)
            self.total += len(items)
            self._since += len(items)
        return self._delta

    def sample(self) -> dict[str, float]:
        out = {"items_collected": float(self._since)}
        self._since = 0
        return out

    def summary(self) -> dict[str, float]:
        return {"items collected": float(self.total)}


@attrs.frozen
class EnergySensorParams:
    """Parameters of `energy`."""

    scale: float = param(200.0, help="reading = energy / scale (e_max)",
                         validator=at_least(1e-9))  # fmt: skip


class EnergySensor(Sensor):
    """The robot's own energy, e / e_max (odNEAT's input, notes §3.8)."""

    name = "energy"
    Params = EnergySensorParams

    def setup(self, world) -> None:
        self.width = 1
        world.robot_state.setdefault("energy", np.zeros(world.n))

    def read(self, world, out) -> None:
        out[:, 0] = world.robot_state["energy"] / self.params.scale

    def kernel(self, world) -> Kernel:
        # the strategy writes robot_state["energy"] in place each step
        energy = world.robot_state["energy"]
        return Kernel(_energy_robot, (energy, self.params.scale), concurrent=True)


@numba.njit(cache=True)
def _energy_robot(i, out, energy, scale):
    """Robot i's energy reading."""
    out[0] = energy[i] / scale


@hookimpl
def swarmkit_register_components():
    return [EnergyNavigation, EnergyCollection, EnergySensor]
