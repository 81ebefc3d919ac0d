"""One deliberately broken component per kind, each breaking one thing its
conformance check is there to catch (see test_conformance)."""

from __future__ import annotations

import attrs
import numba
import numpy as np

import swarmkit
from swarmkit import param
from swarmkit_plugins.aggregate import Mean
from swarmkit_plugins.arena import RectangularArena
from swarmkit_plugins.communication import Disc
from swarmkit_plugins.drive import DifferentialDrive
from swarmkit_plugins.foraging import ItemCollection
from swarmkit_plugins.markers import Timestamps
from swarmkit_plugins.medea import TwoPhaseMedea
from swarmkit_plugins.mutation import Gaussian
from swarmkit_plugins.perceptron import RecurrentPerceptron, _forward_robot
from swarmkit_plugins.rays import ObstacleRays, _read_robot


class LeavesNaN(swarmkit.Sensor):
    """Writes its reading for every robot but the last."""

    name = "leaves-nan"
    Params = swarmkit.NoParams

    def setup(self, world):
        self.width = 1

    def read(self, world, out):
        out[:-1, 0] = 0.5


class Overshoot(swarmkit.Actuator):
    """Commands twice the speed the world allows."""

    name = "overshoot"
    Params = swarmkit.NoParams

    def setup(self, world):
        self.width = 1
        world.max_speed = max(world.max_speed, 1.0)

    def apply(self, outputs, world):
        world.command_speed[:] = 2 * world.max_speed


class Loud(RecurrentPerceptron):
    """Outputs outside [-1, 1]."""

    name = "loud"

    def forward(self, inputs):
        return 3.0 * super().forward(inputs)


class Impure(swarmkit.Selection):
    """Draws from NumPy's global generator instead of its own."""

    name = "impure"
    Params = swarmkit.NoParams

    def select(self, fitness):
        return int(np.random.randint(len(fitness)))


class InPlace(Gaussian):
    """Mutates the parents it is given instead of a copy."""

    name = "in-place"

    def mutate(self, genomes):
        genomes += self.rng.normal(0.0, 0.1, genomes.shape)
        return genomes


class Generous(swarmkit.Task):
    """Rewards every robot, evaluated or not."""

    name = "generous"
    Params = swarmkit.NoParams

    def step(self, world, active):
        return np.ones(world.n)


class SharedIds(TwoPhaseMedea):
    """Reports one genome id for every robot."""

    name = "shared-ids"

    @property
    def genome_ids(self):
        return np.zeros(len(self.ids), np.int64)


class Forgetful(swarmkit.Observer):
    """Counts samples into its run-file group, but leaves the count out of
    its checkpoint, so a resumed run writes other numbers."""

    name = "forgetful"
    Params = swarmkit.NoParams
    transient = frozenset({"count", "series"})

    @swarmkit.hookimpl
    def swarmkit_run_start(self, run):
        self.count = 0
        self.series = run.output.group("forgetful").series("count", np.int64)

    @swarmkit.hookimpl
    def swarmkit_sample(self, run, step, measures):
        self.count += 1
        self.series.append(np.array([self.count]))


class TooSmall(RectangularArena):
    """Reports bounds a quarter of the arena it places robots in."""

    name = "too-small"

    def bounds(self):
        xmin, ymin, xmax, ymax = super().bounds()
        return xmin, ymin, xmin + (xmax - xmin) / 2, ymin + (ymax - ymin) / 2


@attrs.frozen
class OddBodyParams:
    """A body whose rays need not be even."""

    count: int = param(12, help="robots")
    radius: float = param(6.0, help="radius", unit="px")
    rays: int = param(7, help="rays")
    ray_range: float = param(20.0, help="ray range", unit="px")


class OddBody(swarmkit.Body):
    """Seven rays."""

    name = "odd-body"
    Params = OddBodyParams


class Backwards(Timestamps):
    """A clock that counts down."""

    name = "backwards"

    def new_node(self, robot, step):
        return -super().new_node(robot, step)


class ZeroForNothing(Mean):
    """0 for an empty history, where the contract says NaN."""

    name = "zero-for-nothing"

    def aggregate(self, histories):
        return np.nan_to_num(super().aggregate(histories))


class TalksToItself(Disc):
    """Adds every robot to its own receivers."""

    name = "talks-to-itself"

    def pairs(self, world):
        senders, receivers = super().pairs(world)
        everyone = np.arange(world.n)
        return np.r_[senders, everyone], np.r_[receivers, everyone]


class KernelDisagrees(ObstacleRays):
    """Its kernel reads 0.5 on one robot's first ray; its batch method does not."""

    name = "kernel-disagrees"

    def kernel(self, world):
        return swarmkit.Kernel(_half_first_ray, super().kernel(world).args)


@numba.njit
def _half_first_ray(i, out, first_dist, first_layer, layers, scale, proximity):
    _read_robot(i, out, first_dist, first_layer, layers, scale, proximity)
    if i == 1:
        out[0] = 0.5


@numba.njit
def _forward_doubled(n, x, y, bias, recurrent, prev, weights):
    _forward_robot(n, x, y, bias, recurrent, prev, weights)
    y[0] = 0.5 * y[0]


class KernelHalves(RecurrentPerceptron):
    """Its kernel halves the first output; `forward` does not."""

    name = "kernel-halves"

    def kernel(self, world):
        return swarmkit.Kernel(_forward_doubled, super().kernel(world).args)


@numba.njit
def _no_turn(i, o, max_speed, max_turn, backward, wheels, speed, turn):
    speed[i] = o[0] * max_speed
    turn[i] = 0.0


class KernelForgetsTurning(DifferentialDrive):
    """Its kernel never turns; `apply` does."""

    name = "kernel-forgets-turning"

    def kernel(self, world):
        return swarmkit.Kernel(_no_turn, super().kernel(world).args)


@numba.njit
def _the_previous_robots(i, out, first_dist, first_layer, layers, scale, proximity,
                         last):  # fmt: skip
    _read_robot(i, out, first_dist, first_layer, layers, scale, proximity)
    for k in range(out.shape[0]):  # hand on this robot's row, take the last
        own = out[k]
        if i > 0:
            out[k] = last[k]
        last[k] = own


@numba.njit
def _read_in_order(n, out, args):
    for i in range(n):
        _the_previous_robots(i, out[i], *args)


class ReadsThePreviousRobot(ObstacleRays):
    """Its kernel gives robot i the readings of the robot visited before it,
    through an array that every call writes: the same as its batch method
    in index order, not in another (and it claims `concurrent`)."""

    name = "reads-the-previous-robot"

    def kernel(self, world):
        last = np.zeros(self.width)
        args = (*super().kernel(world).args, last)
        return swarmkit.Kernel(_the_previous_robots, args, concurrent=True)

    def read(self, world, out):
        _read_in_order(len(out), out, self.kernel(world).args)


class ForgetsItsRobots(ItemCollection):
    """Counts each robot's rewards in an array it leaves out of
    `robot_rows`: the counts stay in their slots when robots are renumbered."""

    name = "forgets-its-robots"
    robot_rows = frozenset()

    def setup(self, world):
        super().setup(world)
        self.tally = np.zeros(world.n)

    def step(self, world, active):
        rewards = super().step(world, active)
        self.tally += rewards + 1.0  # + 1: every robot's count differs
        self.tally[0] += 0.5
        return rewards


#: components whose kernel depends on the order robots are visited in
ORDER_DEPENDENT = {"sensor": "reads-the-previous-robot"}

#: components whose kernel disagrees with their batch method, by kind
KERNEL_DISAGREES = {
    "sensor": "kernel-disagrees",
    "controller": "kernel-halves",
    "actuator": "kernel-forgets-turning",
}

BROKEN = [
    KernelDisagrees, KernelHalves, KernelForgetsTurning, ReadsThePreviousRobot,
    LeavesNaN, Overshoot, Loud, Impure, InPlace, Generous, SharedIds,
    Forgetful, TooSmall, OddBody, Backwards, ZeroForNothing, TalksToItself,
    ForgetsItsRobots,
]  # fmt: skip


class Plugin:
    """Registers them all."""

    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return BROKEN
