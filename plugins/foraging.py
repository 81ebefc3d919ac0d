"""Individual item collection (thesis §5.3, notes §1.5).

A robot whose centre lies strictly inside an item's footprint takes it:
+1 reward, the item vanishes and respawns at a random free position (after
the world's `items.respawn_delay`). If several robots are on one item in the
same step, the lowest robot index takes it (Roborobo updates robots in
index order). Only active robots (evaluating, in two-phase mEDEA) collect.
"""

from __future__ import annotations

import numpy as np

from swarmkit import NoParams, Task, hookimpl


class ItemCollection(Task):
    """Fitness = items collected; one item per robot per footprint contact."""

    name = "item-collection"
    Params = NoParams

    def setup(self, world) -> None:
        if len(world.item_pos) == 0:
            raise ValueError("item-collection needs items: set world.items.count > 0")
        self._rewards = np.zeros(world.n)
        self._rewarded = np.zeros(0, np.int64)
        self.total = 0
        self._since_sample = 0

    def step(self, world, active: np.ndarray) -> np.ndarray:
        self._rewards[self._rewarded] = 0.0  # cheaper than clearing all
        robots, items = world.item_contacts(active)
        if len(items):
            items, first = np.unique(items, return_index=True)
            self._rewarded = robots[first]  # the lowest index on each item
            self._rewards[self._rewarded] = 1.0
            world.remove_items(items)
            self.total += len(items)
            self._since_sample += len(items)
        else:
            self._rewarded = robots
        return self._rewards

    def sample(self) -> dict[str, float]:
        out = {"items_collected": float(self._since_sample)}
        self._since_sample = 0
        return out

    def summary(self) -> dict[str, float]:
        return {"items collected": float(self.total)}


@hookimpl
def swarmkit_register_components():
    return [ItemCollection]
