"""Check that a run's components follow their robots when they are renumbered."""

from __future__ import annotations

import numpy as np

from ..components import Component
from ..renumbering import Renumbering

#: the world's arrays that are not rows to move: what the next ray cast
#: writes again (robot, item and wall indices mixed; the world maps its
#: robots' entries itself) and the robot grid (built again from the
#: positions)
REBUILT = frozenset({"ray_first_hit", "ray_hit", "_near_ids", "_r_order", "_r_cells"})
#: the world's item arrays (as long as the robots' when there are as many
#: items): items keep their numbers
ITEMS = ("item_", "_i_", "_placed")


def _arrays(owner, n: int, skip: frozenset, run) -> dict[str, tuple[np.ndarray, bool]]:
    """name -> (array, holds robot indices) of the arrays with `n` rows in
    `owner`'s attributes and in the plain objects it holds (one level)."""
    found = {}
    values = getattr(type(owner), "robot_values", frozenset())
    for name, value in vars(owner).items():
        if name in skip or value is run or name.startswith(ITEMS):
            continue
        if isinstance(value, np.ndarray):
            if value.ndim and value.shape[0] == n and value.flags.writeable:
                found[name] = (value, name in values)
        elif isinstance(value, dict) and name == "robot_state":
            for key, array in value.items():
                found[f"robot_state[{key!r}]"] = (array, False)
        elif hasattr(value, "__dict__") and not isinstance(
            value, Component | np.random.Generator | type
        ):
            inner = getattr(type(value), "robot_values", frozenset())
            for sub, array in vars(value).items():
                if isinstance(array, np.ndarray) and array.ndim and array.shape[0] == n:
                    found[f"{name}.{sub}"] = (array, sub in inner)
    return found


def check_renumbering(run, seed: int = 0) -> None:
    """Renumber the robots of `run` (set up, stepped or not) in a random
    order and assert that every component's per-robot state followed.

    Every array attribute with a row per robot — of each component, of
    the plain objects it holds, and the world's `robot_state` — other than
    its `transient` ones must hold its old rows in the new order, and an
    array named in its class's `robot_values` the robots' new slots. An
    array that did not move shows a declaration missing from `robot_rows`.
    Raises AssertionError naming the component and the array. Give the
    run a robot count no other axis has (not the rays' or the items'
    count): an array is taken for per-robot by its length.
    """
    n = run.world.n
    order = np.random.default_rng(seed).permutation(n)
    before = {}
    for role, c in run.components.items():
        if type(c).robot_rows is None:
            raise AssertionError(
                f"{role} ({type(c).__name__}) does not declare robot_rows: its "
                "runs are never renumbered"
            )
        skip = frozenset(getattr(c, "transient", ())) | REBUILT
        before[role] = {
            k: (a.copy(), v) for k, (a, v) in _arrays(c, n, skip, run).items()
        }
    renumbering = Renumbering(order)
    for c in run.components.values():
        c.renumber_robots(renumbering)
    for role, c in run.components.items():
        skip = frozenset(getattr(c, "transient", ())) | REBUILT
        now = _arrays(c, n, skip, run)
        for name, (old, robot_values) in before[role].items():
            want = old[order]
            if robot_values:
                want = np.where(want >= 0, renumbering.rank[np.maximum(want, 0)], want)
            if name == "robot_slot":  # the inverse: robot r's new slot
                want = renumbering.rank[old]
            if not np.array_equal(now[name][0], want, equal_nan=want.dtype.kind == "f"):
                raise AssertionError(
                    f"{role} ({type(c).__name__}): {name} did not follow the robots "
                    "when they were renumbered; name it in robot_rows (or "
                    "robot_values, for robot indices), or move it in "
                    "renumber_robots"
                )
