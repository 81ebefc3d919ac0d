"""The N x N local lists swarmkit used before the O(N) layout: slot
[receiver, sender] held the sender's current entry (16 bytes per pair,
N^2 in all). Kept here as the oracle the O(N) layout is tested against:
both must give every robot the same list, in the same order."""

from __future__ import annotations

import numpy as np


def _refresh(gid, fit, receivers, senders, gids, fitness):
    new = []
    for p in range(receivers.shape[0]):
        r, s = receivers[p], senders[p]
        if gid[r, s] == gids[p]:
            fit[r, s] = fitness[p]
        else:
            new.append(p)
    return np.array(new, np.int64)


class NxNLocalLists:
    """The earlier layout (see the module docstring).

    Hearing again a genome a robot already holds is the common case: the
    entry lives in slot [receiver, sender] of the `gid` and `fitness`
    matrices, so a whole step's refreshes are one fancy-indexed assignment
    (the latest fitness wins). Only genuinely new genomes go through Python:
    a new slot, the capacity rule, or an older genome of the same sender
    moved aside into `extra` (the list is keyed by genome id, notes §1.1).
    """

    def __init__(self, n: int, capacity: int):
        self.gid = np.full((n, n), -1, np.int64)
        self.fitness = np.zeros((n, n))
        self.count = np.zeros(n, np.int64)
        self.extra: list[dict[int, tuple[float, np.ndarray]]] = [{} for _ in range(n)]
        self.genome: dict[int, np.ndarray] = {}  # genomes held in slots, by id
        self.capacity = capacity

    def receive(self, receivers, senders, gids, fitness, genomes) -> None:
        """Store (gid, fitness) sent by `senders` to `receivers` (arrays)."""
        new = _refresh(self.gid, self.fitness, receivers, senders, gids, fitness)
        for m in new.tolist():
            r, s, g = int(receivers[m]), int(senders[m]), int(gids[m])
            if self.gid[r, s] == g:  # added earlier in this step
                self.fitness[r, s] = fitness[m]
            else:
                self._add(r, s, g, float(fitness[m]), genomes[s])
        if len(self.genome) > 4 * len(self.count) + 64:
            live = set(np.unique(self.gid[self.gid >= 0]).tolist())
            self.genome = {g: v for g, v in self.genome.items() if g in live}

    def _add(self, r, s, gid, fitness, genome) -> None:
        old = int(self.gid[r, s])
        if old >= 0:  # the sender has a newer genome: keep the old entry aside
            self.extra[r][old] = (float(self.fitness[r, s]), self.genome[old])
        elif self.count[r] >= self.capacity and not self._drop_worst(r, fitness):
            return
        else:
            self.count[r] += 1
        self.gid[r, s] = gid
        self.fitness[r, s] = fitness
        self.genome[gid] = genome

    def _drop_worst(self, r, fitness) -> bool:
        """Full list: drop the least fit entry if the newcomer is as fit."""
        slots = np.flatnonzero(self.gid[r] >= 0)
        worst_slot = slots[np.argmin(self.fitness[r, slots])] if len(slots) else None
        worst_extra = min(
            self.extra[r], key=lambda g: self.extra[r][g][0], default=None
        )
        f_slot = self.fitness[r, worst_slot] if worst_slot is not None else np.inf
        f_extra = self.extra[r][worst_extra][0] if worst_extra is not None else np.inf
        if fitness < min(f_slot, f_extra):
            return False
        if f_slot <= f_extra:
            self.gid[r, worst_slot] = -1
        else:
            del self.extra[r][worst_extra]
        return True

    def checkpoint_state(self) -> dict:
        """Everything the lists hold, as plain data (for checkpoints)."""
        return {
            "gid": self.gid,
            "fitness": self.fitness,
            "count": self.count,
            "extra": self.extra,
            "genome": self.genome,
        }

    def restore_state(self, state: dict) -> None:
        """Take back a `checkpoint_state()` (the capacity comes from the parameters)."""
        self.gid[...] = state["gid"]
        self.fitness[...] = state["fitness"]
        self.count[...] = state["count"]
        self.extra = [dict(e) for e in state["extra"]]
        self.genome = dict(state["genome"])

    def entries(self, r) -> tuple[list[int], list[float], list[np.ndarray]]:
        """Robot r's list as (genome ids, fitness values, genomes)."""
        slots = np.flatnonzero(self.gid[r] >= 0)
        gids = self.gid[r, slots].tolist()
        fitness = self.fitness[r, slots].tolist()
        genomes = [self.genome[g] for g in gids]
        for g, (f, genome) in self.extra[r].items():
            gids.append(g)
            fitness.append(f)
            genomes.append(genome)
        return gids, fitness, genomes

    def as_dict(self, r) -> dict[int, tuple[float, np.ndarray]]:
        """Robot r's list as {genome id: (fitness, genome)}."""
        gids, fitness, genomes = self.entries(r)
        return {g: (f, x) for g, f, x in zip(gids, fitness, genomes, strict=True)}

    def clear(self, r) -> None:
        """Empty robot r's list (after selection, notes §1.1)."""
        self.gid[r] = -1
        self.extra[r].clear()
        self.count[r] = 0
