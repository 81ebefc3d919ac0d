"""Innovation markers: Gene Clocks and timestamps (thesis §7.3.1, notes §4).

- `gene-clocks`: each robot numbers its innovations ⟨robot, counter⟩ with
  two counters (nodes, links, as in the code); every genome message, even
  one the receiver rejects, raises the receiver's counters to the sender's
  (max, no +1: a counter already points at its next free value). Total
  order: counter, then robot. No global information is needed.
- `timestamps`: the odNEAT baseline, a strictly increasing clock shared by
  every robot (in a sequential simulation the code's wall clock is one).
- `drifting-timestamps` (beyond the thesis): each robot reads its own clock
  t_r = offset_r + (1 + drift_r) * step, in ticks of `1 / ticks_per_cycle`
  cycles, and never reuses its own value. Across robots, equal readings
  collide (two different genes look like one) and late innovations can sort
  before early ones: the real-robot failure Gene Clocks avoids. Defaults:
  a 100 ms clock on robots with a 10 ms cycle, offsets of about 5 s
  (500 cycles) and 1 % rate errors.
"""

from __future__ import annotations

import attrs
import numba
import numpy as np

from swarmkit import Kernel, Marker, at_least, hookimpl, param
from swarmkit_plugins.neat import MAX_ROBOTS, ROBOT_BITS, marker


@attrs.frozen
class GeneClockParams:
    """Parameters of `gene-clocks`."""

    update: bool = param(
        True,
        help="max-merge counters on reception (false: the code's 'gcNoUp' ablation)",
    )


class GeneClocks(Marker):
    """⟨robot, counter⟩ markers, counters max-merged on every reception."""

    name = "gene-clocks"
    Params = GeneClockParams

    def setup(self, n_robots, n_initial_nodes, n_initial_links) -> None:
        if n_robots > MAX_ROBOTS:
            raise ValueError(f"gene-clocks supports at most {MAX_ROBOTS} robots")
        self.nodes = np.full(n_robots, n_initial_nodes, np.int64)
        self.links = np.full(n_robots, n_initial_links, np.int64)

    def new_node(self, robot, step) -> int:
        key = marker(self.nodes[robot], robot)
        self.nodes[robot] += 1
        return key

    def new_link(self, robot, step) -> int:
        key = marker(self.links[robot], robot)
        self.links[robot] += 1
        return key

    def receive(self, receivers, senders) -> None:
        if not self.params.update or len(receivers) == 0:
            return
        _merge(self.nodes, self.links, np.asarray(receivers), np.asarray(senders))

    def receive_kernel(self) -> Kernel:
        return Kernel(_receive, (self.nodes, self.links, bool(self.params.update)))


@numba.njit(cache=True)
def _receive(receivers, senders, nodes, links, update):
    """`GeneClocks.receive` for a strategy's step kernel."""
    if update and receivers.shape[0]:
        _merge(nodes, links, receivers, senders)


@numba.njit(cache=True)
def _merge(nodes, links, receivers, senders):
    """Raise each receiver's counters to its senders' values as they were
    before this step's merges (a message relays nothing it was sent)."""
    sent_nodes = nodes[senders]
    sent_links = links[senders]
    for m in range(receivers.shape[0]):
        r = receivers[m]
        nodes[r] = max(nodes[r], sent_nodes[m])
        links[r] = max(links[r], sent_links[m])


class Timestamps(Marker):
    """A global strictly increasing clock (perfectly synchronised robots)."""

    name = "timestamps"

    def setup(self, n_robots, n_initial_nodes, n_initial_links) -> None:
        self.node_clock = n_initial_nodes + 1
        self.link_clock = n_initial_links + 1

    def new_node(self, robot, step) -> int:
        self.node_clock += 1
        return (self.node_clock - 1) << ROBOT_BITS

    def new_link(self, robot, step) -> int:
        self.link_clock += 1
        return (self.link_clock - 1) << ROBOT_BITS


@attrs.frozen
class DriftParams:
    """Parameters of `drifting-timestamps`."""

    offset_sd: float = param(
        500.0, help="standard deviation of each robot's clock offset", unit="cycles",
        validator=at_least(0),
    )  # fmt: skip
    drift_sd: float = param(
        0.01, help="standard deviation of each robot's relative clock rate error",
        validator=at_least(0),
    )  # fmt: skip
    ticks_per_cycle: float = param(
        0.1, help="clock resolution: readings per control cycle (0.1: a 100 ms "
        "clock on a 10 ms control cycle)",
        validator=lambda i, a, v: _positive(v),
    )  # fmt: skip


def _positive(value):
    if not value > 0:
        from swarmkit.params import InvalidParam

        raise InvalidParam("ticks_per_cycle", f"must be > 0; got {value!r}")


class DriftingTimestamps(Marker):
    """Per-robot clocks with offset and drift; readings may collide."""

    name = "drifting-timestamps"
    Params = DriftParams

    def setup(self, n_robots, n_initial_nodes, n_initial_links) -> None:
        p = self.params
        self.offset = self.rng.normal(0.0, p.offset_sd, n_robots)
        self.rate = 1.0 + self.rng.normal(0.0, p.drift_sd, n_robots)
        # readings start above the shared initial markers, whatever the offset
        self.base = int(n_initial_links + n_initial_nodes + 1
                        + np.ceil(6 * p.offset_sd * p.ticks_per_cycle))  # fmt: skip
        self.last_node = np.full(n_robots, -1, np.int64)
        self.last_link = np.full(n_robots, -1, np.int64)

    def _read(self, robot, step, last) -> int:
        p = self.params
        t = (self.offset[robot] + self.rate[robot] * step) * p.ticks_per_cycle
        value = max(self.base + int(np.floor(t)), int(last[robot]) + 1)
        last[robot] = value
        return value << ROBOT_BITS

    def new_node(self, robot, step) -> int:
        return self._read(robot, step, self.last_node)

    def new_link(self, robot, step) -> int:
        return self._read(robot, step, self.last_link)


@hookimpl
def swarmkit_register_components():
    return [GeneClocks, Timestamps, DriftingTimestamps]
