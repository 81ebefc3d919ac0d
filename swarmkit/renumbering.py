"""Robots renumbered in grid order during a run, every component following.

On a large grid (`geometry.large_grid`) the robots' rows, read and written
in the order the grid visits them, are scattered over memory far larger
than the cache when robots are numbered at random; numbered along the
grid, each robot's neighbours sit in nearby rows. The world numbers the
robots it places in grid order (`World.reset`), and as robots move the
engine renumbers them again every `EVERY` steps: slot `s` then holds the
robot that was in slot `order[s]`, and every component moves its
per-robot state along (`Component.renumber_robots`).

A robot keeps its identity through this: `World.robot_id[s]` is the robot
in slot `s` (its number in the run file, and in every event and frame
observers see), `World.robot_slot[r]` the slot of robot `r`. Components
work in slots; the engine hands observers robot ids.

A run is renumbered only when every component declares its per-robot
state (`Component.robot_rows` is not None) and every observer says it
reads per-robot arrays through `robot_slot` or not at all
(`follows_robot_ids = True`): a third-party component or observer that
does not say keeps its run numbered as placed, at its own cost.
"""

from __future__ import annotations

import os

import numba
import numpy as np

#: steps between renumberings: at N = 100,000 one costs 60-100 ms, a step
#: 30-40 ms, and the order it makes loses a third of what it saves the ray
#: cast in about 1,000 steps (docs/benchmarks.md)
EVERY = 200
#: the hooks through which observers see a run as it goes
RUN_HOOKS = (
    "swarmkit_run_start",
    "swarmkit_sample",
    "swarmkit_births",
    "swarmkit_evaluations",
    "swarmkit_schedule",
    "swarmkit_checkpoint",
    "swarmkit_run_end",
)


class Renumbering:
    """New robot numbers: slot `s` now holds the robot that was in slot
    `order[s]`; `rank[old]` is the new slot of the robot that was in slot
    `old`.

    Components move their state with `rows` (arrays whose first axis is
    the robot) and `values` (arrays holding robot indices, -1 for none).
    An array shared by several components (the same memory) is moved
    once, however many of them pass it.
    """

    def __init__(self, order: np.ndarray):
        self.order = np.asarray(order, np.int64)
        self.n = len(self.order)
        self.rank = np.empty(self.n, np.int64)
        self.rank[self.order] = np.arange(self.n)
        self._rows: dict[tuple, np.ndarray] = {}
        self._values: set[tuple] = set()
        self._scratch = np.empty(0, np.uint64)

    def rows(self, *arrays: np.ndarray | None) -> None:
        """Move each array's rows to the new slots, in place (None: skipped)."""
        for a in arrays:
            if a is None:
                continue
            if a.ndim == 0 or a.shape[0] != self.n:
                raise ValueError(
                    f"a per-robot array must have the {self.n} robots on its first "
                    f"axis; got shape {a.shape}"
                )
            key = _key(a)
            if key in self._rows:
                continue
            for other in self._rows.values():
                if np.may_share_memory(a, other) and np.shares_memory(a, other):
                    raise ValueError(
                        "two per-robot arrays declared for renumbering overlap "
                        "without being the same array; declare the array once"
                    )
            self._rows[key] = a
            self._move(a)

    def _move(self, a: np.ndarray) -> None:
        """`a[...] = a[order]`, for a contiguous array through a scratch
        buffer reused for every array (at N = 100,000 the per-robot arrays
        are about 170 MB, and a fresh copy of each took longer)."""
        if not a.flags.c_contiguous or a.nbytes == 0:
            a[...] = a[self.order]
            return
        width = a.nbytes // self.n
        word = np.uint64 if width % 8 == 0 else np.uint8
        rows = a.reshape(self.n, -1).view(word)
        if self._scratch.nbytes < a.nbytes:
            self._scratch = np.empty(a.nbytes // 8 + 1, np.uint64)
        out = self._scratch.view(np.uint8)[: a.nbytes].view(word).reshape(rows.shape)
        _gather(rows, self.order, out)
        _copy(out, rows)

    def values(self, *arrays: np.ndarray | None) -> None:
        """Map each robot index held in the arrays (>= 0) to its new slot."""
        for a in arrays:
            if a is None or _key(a) in self._values:
                continue
            self._values.add(_key(a))
            held = a >= 0
            a[held] = self.rank[a[held]]

    def index(self, robot: int) -> int:
        """The new slot of the robot that was in slot `robot` (-1 stays -1)."""
        return int(self.rank[robot]) if robot >= 0 else -1


@numba.njit(cache=True, parallel=True)
def _gather(rows, order, out):
    for s in numba.prange(rows.shape[0]):
        out[s, :] = rows[order[s], :]


@numba.njit(cache=True, parallel=True)
def _copy(source, target):
    for s in numba.prange(source.shape[0]):
        target[s, :] = source[s, :]


def _key(a: np.ndarray) -> tuple:
    return (a.__array_interface__["data"][0], a.shape, a.strides, a.dtype.str)


def interval(run) -> int:
    """Steps between renumberings of `run`, or 0 when it is not renumbered."""
    world = run.world
    if os.environ.get("SWARMKIT_RENUMBER", "") == "0" or EVERY <= 0:
        return 0
    if not world.numbers_in_grid_order or not world.large_grid:
        return 0
    if any(type(c).robot_rows is None for c in run.components.values()):
        return 0
    for name in RUN_HOOKS:
        for impl in getattr(run.pm.hook, name).get_hookimpls():
            if not getattr(impl.plugin, "follows_robot_ids", False):
                return 0
    return EVERY


def renumber(run) -> bool:
    """Renumber `run`'s robots in the grid's order now; False if they are
    in that order already."""
    order = run.world.grid_order()
    if np.array_equal(order, np.arange(len(order))):
        return False
    renumbering = Renumbering(order)
    for component in run.components.values():
        component.renumber_robots(renumbering)
    return True
