"""Fused steps: runs of quiet steps, many per numba call.

At the thesis's swarm size (50 robots) a step's own work is a few
microseconds, and calling its pieces one by one from Python costs more
than the work. Most steps are *quiet*, though: nobody's phase ends, and
what robots tell one another only refreshes what they hold or fills a free
slot of their lists. When
every piece of the assembled scenario can run in compiled code, the
engine runs such steps back to back in one call
(`swarmkit.kernels.compose_steps`): for each step, the fused pass (sensing
to actuation), the world's move (`World.move_kernel`), then

- the task's `step_kernel`: the task's step, rewards included (item
  collection removes and places items in compiled code when the world
  draws placements from a box, `World.placement_box`);
- the communication's `kernel`: the step's (senders, receivers);
- the strategy's `step_kernel`: the strategy's step when it is quiet.

A strategy's step kernel may also do steps with events (evaluations that
end, births) and record them: after the call the engine emits them, each
at its step (`Strategy.kernel_events`). When every observer of those
events accepts them late (`Run.defer_events`) a call runs on through
them; otherwise the kernel ends the call at such a step
(`swarmkit.components.STEP_EVENTS`), so observers see the world of the
event's step, as from Python. A step kernel that declines (it returns
False, having changed nothing) ends the call; the engine finishes that
step in Python from there (the task's `step` or, if only the strategy
declined, `Communication.pairs` and `Strategy.step` with the rewards the
task's kernel wrote) and asks the task and the strategy for their
kernels again, since a Python step may have replaced what they were
given. Calls also end where the engine has
something to do between steps (a sample, a scheduled change, a periodic
call, a checkpoint, the last step) and after `steps_per_call(n)` steps
(1,024 at most, and about `MAX_ROBOT_STEPS` robot-steps), so an interrupt
waits a few tens of milliseconds at most, whatever the swarm's size.

A run fuses steps when it has `MIN_STEPS` to go, or `MIN_CACHED_STEPS`
and the calls are compiled on this machine already (`steps_if_compiled`;
`compiled_for` leaves a marker beside each cached module it compiles).

The run file is the same, bit for bit, whether steps are fused or not: a
fused step runs the same kernels in the same order. A scenario with a
piece that has no kernel (a NumPy component, a world that overrides
`move`, items that respawn after a delay) runs every step from Python.
"""

from __future__ import annotations

import os
from collections.abc import Callable

import numpy as np

from .kernels import SWARM_STAGES, Kernel, Stage, compiled_for, compose_steps

#: steps per call at most (about 15 ms at 50 robots): the interrupt check
MAX_STEPS = 1024
#: robot-steps per call at most, so that a large swarm's call is as short
#: (tens of milliseconds at a few hundred nanoseconds per robot-step)
MAX_ROBOT_STEPS = 65_536
#: a run fuses steps only with at least this many steps to go: composing
#: and compiling the fused steps costs about 5 s once per machine and
#: scenario layout, which a run gains back only at about this length (at 50
#: robots a fused step saves some 10 us); the quickstart's first run on a
#: new machine is not made slower by it
MIN_STEPS = 100_000
#: a shorter run with at least this many steps to go fuses steps that this
#: machine has compiled already (loading them from the cache costs about
#: half a second; a 40,000-step odNEAT run saves two)
MIN_CACHED_STEPS = 30_000


def steps_per_call(n_robots: int) -> int:
    """How many steps one fused call runs at most for `n_robots` robots."""
    return max(1, min(MAX_STEPS, MAX_ROBOT_STEPS // max(1, n_robots)))


def steps_if_compiled(steps_left: int) -> bool:
    """Whether a run with `steps_left` steps, too short for `steps_enabled`,
    fuses the steps this machine has compiled before (from
    `MIN_CACHED_STEPS`; never when ``SWARMKIT_FUSED_STEPS`` is set)."""
    from .kernels import fused_enabled

    if os.environ.get("SWARMKIT_FUSED_STEPS", "") or not fused_enabled():
        return False
    return MIN_CACHED_STEPS <= steps_left < MIN_STEPS


def steps_enabled(steps_left: int) -> bool:
    """Whether a run with `steps_left` steps fuses quiet steps:
    ``SWARMKIT_FUSED_STEPS=1`` always, ``=0`` never, else from `MIN_STEPS`
    (and never with ``SWARMKIT_FUSED=0``)."""
    from .kernels import fused_enabled

    flag = os.environ.get("SWARMKIT_FUSED_STEPS", "")
    if flag == "0" or not fused_enabled():
        return False
    return flag == "1" or steps_left >= MIN_STEPS


class FusedSteps:
    """The quiet steps of one run, run several per call (module docstring).

    `ready` says whether the next step may start fused; `run(t, k,
    active)` runs steps t + 1 ... t + k while they are quiet (see `run`);
    `after_step()` follows each step that ran in Python, and `refresh()`
    a scheduled change or anything else that may have replaced a kernel's
    arrays.
    """

    def __init__(self, world, control, task, communication, strategy,
                 labels: dict[str, str], compile_new: bool = True):  # fmt: skip
        self.world, self.control, self.task = world, control, task
        #: False: use only fused steps compiled before (`steps_if_compiled`)
        self.compile_new = compile_new
        self.communication, self.strategy = communication, strategy
        names = ", ".join(
            labels.get(r, r) for r in ("world", "task", "communication", "evolution")
        )
        #: names every component of a fused call, for error messages
        self.role = f"the fused steps of the pass and {names}"
        self._compiled: dict[Callable, Callable | None] = {}
        #: the rewards the task's kernel writes each step
        self.rewards = np.zeros(control.n)
        self._stages = self._pieces = None  # what the steps were composed of
        #: whether those steps have a compiled function (False: not
        #: compiled on this machine, and `compile_new` is False)
        self._usable = False
        self.ready = False
        self.refresh()

    def refresh(self) -> None:
        """Ask every piece for its kernel again and compose the steps."""
        world = self.world
        self._move = world.move_kernel()
        self._pairs = self.communication.kernel(world)
        self._ask()

    def after_step(self) -> None:
        """After a step in Python: the task's and the strategy's kernels
        may have changed (a reward to clear, new masks, a new deadline)."""
        self._ask()

    def _ask(self) -> None:
        task = self.task.step_kernel(self.world)
        strategy = self.strategy.step_kernel()
        pieces = (self._move, task, self._pairs, strategy)
        stages = self.control.stages
        self.ready = stages is not None and all(p is not None for p in pieces)
        if not self.ready:
            return
        if stages is self._stages and _same(pieces, self._pieces):
            # the common case after a Python step: nothing replaced, and
            # composing again (half a millisecond) would give the same
            self.ready = self._usable
            return
        swarm = [Stage(kind, (0, 0), k) for kind, k in zip(SWARM_STAGES, pieces,
                                                            strict=True)]  # fmt: skip
        fn, args = compose_steps([*stages, *swarm], self.control.n)
        compiled = self._compiled.get(fn)
        if compiled is None and fn not in self._compiled:
            call = (1, 0, self.strategy.active, self.rewards, *self._head(), *args)
            compiled = self._compiled[fn] = compiled_for(fn, call, self.compile_new)
        self._pieces, self._stages = pieces, stages
        self._usable = self.ready = compiled is not None
        if compiled is None:  # not compiled on this machine: Python steps
            return
        self._fn = compiled
        self._args = (self.rewards, *self._head(), *args)

    def _head(self) -> tuple:
        return self.control.n, self.control.inputs, self.control.outputs

    def run(self, t: int, k: int, active: np.ndarray) -> tuple[int, bool, object, list]:
        """Steps t + 1 ... t + k while they are quiet. Returns (q, partial,
        rewards, events): q steps ran whole; if `partial`, step t + q + 1
        ran its pass and move, and `rewards` is None when its task step is
        left to Python, or the task's rewards when only its pairs and
        strategy step are left; `events` are the (step, StrategyEvents)
        the strategy's kernel recorded (`Strategy.kernel_events`)."""
        if self.control._stale():  # a component replaced an array
            self.control.refresh()
            self.refresh()
            if not self.ready:  # the pass and move from Python
                self.control.run()
                self.world.move(active)
                return 0, True, None, []
        self.world.top_up()
        r = self._fn(k, t, active, *self._args)
        if r <= k:
            q, partial, rewards = r, r < k, None
        elif r <= 2 * k:
            q, partial, rewards = r - k - 1, True, self.rewards.copy()
        else:  # steps t + 1 ... t + q, the last with events
            q, partial, rewards = r - 2 * k, False, None
        events = self.strategy.kernel_events(t + q) if q else []
        return q, partial, rewards, events


def _same(a: tuple[Kernel, ...], b: tuple[Kernel, ...]) -> bool:
    """The same functions, arrays (by identity) and scalars (by value)."""
    for x, y in zip(a, b, strict=True):
        if x is y:
            continue
        if x.function is not y.function or not _same_args(x.args, y.args):
            return False
    return True


def _same_args(a: tuple, b: tuple) -> bool:
    """Arrays and other objects by identity, numbers and text by value,
    tuples item by item."""
    if len(a) != len(b):
        return False
    for u, v in zip(a, b, strict=True):
        if type(u) is not type(v):
            return False
        if isinstance(u, tuple):
            if not _same_args(u, v):
                return False
        elif isinstance(u, Kernel):
            if u.function is not v.function or not _same_args(u.args, v.args):
                return False
        elif isinstance(u, (bool, int, float, str, np.number, np.bool_)):
            if u != v:
                return False
        elif u is not v:
            return False
    return True
