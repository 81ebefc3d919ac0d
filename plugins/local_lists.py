"""The local lists of the mEDEA family: every robot's received genomes.

A list is keyed by genome id (notes §1.1). Each robot holds at most one
*current* entry per sender (the latest genome heard from it, refreshed
with the latest fitness) and keeps older genomes of a sender that has
since changed genome aside, in `extra`. Memory is O(N): each robot has
`slots` fixed slots for current entries (arrays of sender, genome id and
fitness), and a robot that hears more senders than that keeps the rest in
a per-robot dictionary (`overflow`), which costs Python time but never
more memory than the entries themselves.

The number of slots grows with the swarm as far as a fixed budget of
memory allows (`default_slots`): in a swarm of up to 1,182 robots every
sender has a slot in every list; beyond, the slots fall with N, to the
minimum, `SLOTS`, from 43,690 robots on. A robot that hears more senders
than its slots is the case that costs Python time, so the slots are as
many as memory allows rather than as few as the thesis's short lists
need.

Hearing again a genome a robot already holds is the common case: a whole
step's refreshes of slot entries are one numba pass. Only the rest goes
through Python: a new entry, the capacity rule, an older genome moved
aside, an entry in `overflow` — except in fused steps (`step_kernel`),
where a new entry that takes a free slot under the capacity is added in
compiled code too, its genome copied from the sender's row into a record
that `flush` stores (the sender may change genome before that).

Selection sees a list in a fixed order, the same as the earlier N x N
layout gave: current entries by sender index, then the older genomes in
the order they were set aside.
"""

from __future__ import annotations

import numba
import numpy as np

from swarmkit import STEP_EVENTS, Kernel

#: the fewest current entries per robot held in arrays; more go to
#: `overflow` (lists are short in ch. 5: 1.5 genomes on average; in ch. 6,
#: with Best selection, a robot hears 60 senders or more in a generation)
SLOTS = 32
#: bytes the slot arrays may take (24 per slot) before lists hold fewer
#: slots than senders: 32 MiB, every sender at N = 1,000, 32 slots at
#: N = 100,000 (77 MiB)
SLOT_BUDGET = 32 * 2**20


#: bytes the step kernel's record of added entries may take beyond two
#: rows per robot: between two flushes (a fused call of up to 1,024 steps)
#: a chapter 6 swarm adds more than 2 N entries, and each step that finds
#: the record full runs in Python (2,186 of a 1.6x10^5-step run; 566 with
#: 8 N rows)
ADDED_BUDGET = 8 * 2**20


def added_rows(n: int, genome_length: int) -> int:
    """Rows of the step kernel's record of added entries: 8 per robot as
    far as `ADDED_BUDGET` allows, never fewer than 2 per robot (or 64)."""
    fit = ADDED_BUDGET // (8 * (genome_length + 2))
    return max(64, 2 * n, min(8 * n, fit))


def default_slots(n: int) -> int:
    """Slots per robot for a swarm of n: one per sender while the budget
    allows, never fewer than `SLOTS`."""
    return max(1, min(n, max(SLOTS, SLOT_BUDGET // (24 * max(n, 1)))))


def _slots(n: int, slots: int | None) -> int:
    """The slots per robot `LocalLists(n, slots=slots)` has."""
    return default_slots(n) if slots is None else max(1, min(slots, n))


class LocalLists:
    """Every robot's local population, refreshed in bulk (design.md)."""

    #: holds robot indices (`swarmkit.renumbering`)
    robot_values = frozenset({"sender"})

    def __init__(self, n: int, capacity: int, slots: int | None = None):
        k = _slots(n, slots)
        self.sender = np.full((n, k), -1, np.int64)
        self.gid = np.full((n, k), -1, np.int64)
        self.fitness = np.zeros((n, k))
        self.fill = np.zeros(n, np.int64)  # slots in use, packed at the front
        self.count = np.zeros(n, np.int64)  # the capacity rule's count
        # sender -> [genome id, fitness] of current entries beyond the slots
        self.overflow: list[dict[int, list]] = [{} for _ in range(n)]
        self.extra: list[dict[int, tuple[float, np.ndarray]]] = [{} for _ in range(n)]
        self.genome: dict[int, np.ndarray] = {}  # genomes of current entries
        #: per robot, how many entries `overflow` and `extra` hold (a
        #: compiled birth takes a list held in the slots alone)
        self.aside = np.zeros(n, np.int64)
        self.capacity = capacity
        self._new_r = np.empty(0, np.int64)  # `deliver`'s scratch
        self._new_s = np.empty(0, np.int64)
        #: entries the step kernel added, whose genomes `flush` stores:
        #: (genome id, sender) for the first `_added[0]` rows
        self._added = np.zeros(1, np.int64)
        self._added_rows = np.zeros((max(64, 2 * n), 2), np.int64)
        self._pending = np.zeros(n, np.int64)  # the step kernel's scratch
        #: the genomes of those entries, copied when they were added (the
        #: sender's row may change before `flush`)
        self._added_genomes = np.zeros((len(self._added_rows), 0))

    def receive(self, receivers, senders, gids, fitness, genomes) -> None:
        """Store (gid, fitness) sent by `senders` to `receivers` (arrays)."""
        new = _refresh(
            self.sender, self.gid, self.fitness, self.fill,
            receivers, senders, gids, fitness,
        )  # fmt: skip
        self._receive_new(receivers[new], senders[new], gids[new], fitness[new],
                          genomes)  # fmt: skip

    def deliver(self, senders, receivers, broadcasting, storing, ids, fitness,
                genomes) -> None:  # fmt: skip
        """`receive` of what each broadcasting sender's genome (`ids`,
        `fitness`, `genomes` per robot) tells each storing receiver: one
        pass filters the pairs and refreshes the entries already held, so a
        step where robots only hear again what they hold costs one call."""
        self.flush()
        n = senders.shape[0]
        if len(self._new_r) < n:
            self._new_r = np.empty(2 * n, np.int64)
            self._new_s = np.empty(2 * n, np.int64)
        m = _deliver(
            senders, receivers, broadcasting, storing, ids, fitness,
            self.sender, self.gid, self.fitness, self.fill, self._new_r, self._new_s,
        )  # fmt: skip
        if m:
            sent = self._new_s[:m]
            self._receive_new(self._new_r[:m], sent, ids[sent], fitness[sent],
                              genomes)  # fmt: skip

    def step_kernel(self, phase, deadline, store: int, ids, fitness, genomes: list,
                    listening: int = 0, ended=None) -> Kernel:  # fmt: skip
        """A step of the mEDEA family as a kernel (`Strategy.step_kernel`)
        when `deliver` would only refresh slot entries or add entries to
        free slots under the capacity, and the step comes before every
        robot's `deadline`: ``function(step, rewards, senders, receivers,
        *args)`` adds the rewards to `fitness`, delivers and returns 1. A
        robot broadcasts while evaluating (`phase` 0) and stores while
        evaluating (`store` 0), listening (phase 1, `store` 1) or always
        (`store` 2). The genomes of added entries are copied from
        `genomes[sender]` (`genomes` an (N, L) float array) as they are
        added, and stored by `flush`.

        With `listening` > 0, a step at which only evaluations end (each
        robot at its deadline has phase 0) is done too, after the
        delivery: those robots listen from then on (phase 1, deadline
        step + `listening`), `ended` (an (N + 1,) int64 array) gets their
        number and then their indices in order, and the kernel returns
        `STEP_EVENTS` (the strategy reports the evaluations)."""
        if self._added_genomes.shape[1] != genomes.shape[1]:
            rows = added_rows(len(self.count), genomes.shape[1])
            self._added_rows = np.zeros((rows, 2), np.int64)
            self._added_genomes = np.zeros((rows, genomes.shape[1]))
        if ended is None:
            ended = np.zeros(1, np.int64)
        args = (phase, deadline, store, listening, ended, ids, fitness, self.sender,
                self.gid, self.fitness, self.fill, self.count, self.capacity,
                self._pending, self._added, self._added_rows, self._added_genomes,
                genomes)  # fmt: skip
        return Kernel(function=_quiet_deliver, args=args)

    def flush(self) -> None:
        """Store the genomes of the entries the step kernel added. Called
        before anything reads the lists (the strategy's step, a
        checkpoint) and whenever the record may be full."""
        m = int(self._added[0])
        if not m:
            return
        # one copy of the block, its rows the genomes (views): a row each
        # cost more than the rest of a ch. 6 run's Python; a block lives
        # until no list holds any of its rows (lists empty at every birth)
        rows = self._added_genomes[:m].copy()
        self.genome.update(zip(self._added_rows[:m, 0].tolist(), rows, strict=True))
        self._added[0] = 0
        self._collect()

    def _collect(self) -> None:
        """Forget genomes no list holds once there are many."""
        if len(self.genome) > 4 * len(self.count) + 64:
            live = self._current_gids()
            self.genome = {g: v for g, v in self.genome.items() if g in live}

    def _receive_new(self, receivers, senders, gids, fitness, genomes) -> None:
        """The pairs the slot pass did not refresh, in order: refreshes of
        overflow entries, then new entries (the capacity rule applies)."""
        rest = []
        for m in range(len(receivers)):
            r, s = int(receivers[m]), int(senders[m])
            held = self.overflow[r].get(s)
            if held is not None and held[0] == gids[m]:
                held[1] = float(fitness[m])
            else:
                rest.append(m)
        for m in rest:
            r, s, g = int(receivers[m]), int(senders[m]), int(gids[m])
            self._receive_one(r, s, g, float(fitness[m]), genomes[s])
        for r in {int(receivers[m]) for m in rest}:
            self.aside[r] = len(self.overflow[r]) + len(self.extra[r])
        self._collect()

    def _current_gids(self) -> set[int]:
        live = set(self.gid[self.gid >= 0].tolist())
        for entries in self.overflow:
            live.update(g for g, _ in entries.values())
        return live

    def _find(self, r: int, s: int) -> int:
        """The slot of sender s's current entry in robot r's list, or -1."""
        return _slot_of(self.sender, self.fill, r, s)

    def _receive_one(self, r, s, gid, fitness, genome) -> None:
        k = self._find(r, s)
        if k >= 0:
            old = int(self.gid[r, k])
        elif s in self.overflow[r]:
            old = self.overflow[r][s][0]
        else:
            old = -1
        if old == gid:  # an overflow entry, or one added earlier this step
            self._set(r, s, k, gid, fitness)
            return
        if old >= 0:  # the sender has a newer genome: keep the old entry aside
            old_fitness = self.fitness[r, k] if k >= 0 else self.overflow[r][s][1]
            self.extra[r][old] = (float(old_fitness), self.genome[old])
        elif self.count[r] >= self.capacity and not self._drop_worst(r, fitness):
            return
        else:
            self.count[r] += 1
        self._set(r, s, self._find(r, s), gid, fitness)
        self.genome[gid] = np.array(genome)  # a copy: rows are rewritten

    def _set(self, r, s, k, gid, fitness) -> None:
        """Make (gid, fitness) sender s's current entry (slot k, or a new one)."""
        if k < 0 and s not in self.overflow[r] and self.fill[r] < self.gid.shape[1]:
            k = int(self.fill[r])
            self.fill[r] += 1
            self.sender[r, k] = s
        if k >= 0:
            self.gid[r, k] = gid
            self.fitness[r, k] = fitness
        else:
            self.overflow[r][s] = [gid, fitness]

    def _current(self, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot r's current entries (senders, gids, fitness) by sender."""
        f = self.fill[r]
        senders = self.sender[r, :f]
        gids, fitness = self.gid[r, :f], self.fitness[r, :f]
        if f <= 1 and not self.overflow[r]:  # the common case: in order already
            return senders.copy(), gids.copy(), fitness.copy()
        if self.overflow[r]:
            more = self.overflow[r]
            senders = np.concatenate([senders, np.fromiter(more, np.int64)])
            gids = np.concatenate([gids, [v[0] for v in more.values()]])
            fitness = np.concatenate([fitness, [v[1] for v in more.values()]])
        order = np.argsort(senders, kind="stable")
        return senders[order], gids[order].astype(np.int64), fitness[order]

    def _drop_worst(self, r, fitness) -> bool:
        """Full list: drop the least fit entry if the newcomer is as fit."""
        senders, _, current = self._current(r)
        worst = int(np.argmin(current)) if len(current) else None
        worst_extra = min(
            self.extra[r], key=lambda g: self.extra[r][g][0], default=None
        )
        f_slot = current[worst] if worst is not None else np.inf
        f_extra = self.extra[r][worst_extra][0] if worst_extra is not None else np.inf
        if fitness < min(f_slot, f_extra):
            return False
        if f_slot <= f_extra:
            self._remove(r, int(senders[worst]))
        else:
            del self.extra[r][worst_extra]
        return True

    def _remove(self, r, s) -> None:
        """Drop sender s's current entry; an overflow entry takes its slot."""
        if self.overflow[r].pop(s, None) is not None:
            return
        k, last = self._find(r, s), int(self.fill[r]) - 1
        rows = (self.sender[r], self.gid[r], self.fitness[r])
        for row in rows:
            row[k] = row[last]
        if self.overflow[r]:
            moved = next(iter(self.overflow[r]))
            gid, fit = self.overflow[r].pop(moved)
            self.sender[r, last], self.gid[r, last] = moved, gid
            self.fitness[r, last] = fit
        else:
            self.sender[r, last] = self.gid[r, last] = -1
            self.fill[r] = last

    def entries(self, r) -> tuple[list[int], list[float], list[np.ndarray]]:
        """Robot r's list as (genome ids, fitness values, genomes)."""
        self.flush()
        _, gids, fitness = self._current(r)
        gids, fitness = gids.tolist(), fitness.tolist()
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
        self.sender[r] = self.gid[r] = -1
        self.fill[r] = 0
        self.overflow[r].clear()
        self.extra[r].clear()
        self.count[r] = 0
        self.aside[r] = 0

    def checkpoint_state(self) -> dict:
        """Everything the lists hold, as plain data (for checkpoints); the
        slot arrays only as wide as the longest list (the slots a run has
        depend on N, a checkpoint's columns do not)."""
        self.flush()
        overflow = [{s: tuple(v) for s, v in o.items()} for o in self.overflow]
        used = max(1, int(self.fill.max(initial=0)))
        return {
            "sender": self.sender[:, :used],
            "gid": self.gid[:, :used],
            "fitness": self.fitness[:, :used],
            "fill": self.fill,
            "count": self.count,
            "overflow": overflow,
            "extra": self.extra,
            "genome": self.genome,
        }

    def restore_state(self, state: dict) -> None:
        """Take back a `checkpoint_state()` (the capacity comes from the
        parameters); a checkpoint of the earlier N x N layout is read too."""
        self.clear_all()
        if "sender" not in state:  # N x N: slot [r, s] held sender s's entry
            gid, fitness = np.asarray(state["gid"]), np.asarray(state["fitness"])
            for r, s in zip(*np.nonzero(gid >= 0), strict=True):
                self._set(int(r), int(s), -1, int(gid[r, s]), float(fitness[r, s]))
        else:
            self._restore_slots(state)
        self.count[...] = state["count"]
        self.extra = [dict(e) for e in state["extra"]]
        self.genome = dict(state["genome"])
        for r in range(len(self.count)):
            self.aside[r] = len(self.overflow[r]) + len(self.extra[r])

    def _restore_slots(self, state: dict) -> None:
        """The slot arrays and overflow of a checkpoint, whatever number
        of slots it was written with."""
        sender = np.asarray(state["sender"], np.int64)
        gid, fitness = np.asarray(state["gid"]), np.asarray(state["fitness"])
        fill = np.asarray(state["fill"], np.int64)
        overflow = [{int(s): list(v) for s, v in o.items()} for o in state["overflow"]]
        if len(fill) and fill.max(initial=0) > self.sender.shape[1]:
            # fewer slots here: each entry in its order, the rest overflow
            for r in range(len(fill)):
                for k in range(int(fill[r])):
                    self._set(r, int(sender[r, k]), -1, int(gid[r, k]),
                              float(fitness[r, k]))  # fmt: skip
                for s, (g, f) in overflow[r].items():
                    self._set(r, s, -1, int(g), float(f))
            return
        w = min(sender.shape[1], self.sender.shape[1])  # columns past fill: empty
        self.sender[:, :w] = sender[:, :w]
        self.gid[:, :w] = gid[:, :w]
        self.fitness[:, :w] = fitness[:, :w]
        self.fill[...] = fill
        self.overflow = overflow

    def renumber_robots(self, renumbering) -> None:
        """Each robot's list to its new slot (`swarmkit.renumbering`), and
        every sender to its new number."""
        self.flush()
        renumbering.rows(self.sender, self.gid, self.fitness, self.fill,
                         self.count, self.aside, self._pending)  # fmt: skip
        renumbering.values(self.sender)
        # most per-robot dicts are empty: only the others move, each to its
        # robot's new slot (senders renamed), the slots they leave emptied
        rank = renumbering.rank
        for lists, rename in ((self.extra, False), (self.overflow, True)):
            sizes = np.fromiter(map(len, lists), np.int64, len(lists))
            held = [(r, lists[r]) for r in np.flatnonzero(sizes).tolist()]
            for r, _ in held:
                lists[r] = {}
            for r, d in held:
                if rename:
                    d = {renumbering.index(s): v for s, v in d.items()}
                lists[int(rank[r])] = d

    def clear_all(self) -> None:
        """Empty every list."""
        self._added[0] = 0
        for r in range(len(self.count)):
            self.clear(r)

    @staticmethod
    def memory_estimate(n_robots: int, slots: int | None = None) -> int:
        """Bytes of the slot arrays (sender, genome id, fitness)."""
        return 24 * n_robots * _slots(n_robots, slots)


@numba.njit(cache=True)
def _slot_of(sender, fill, r, s):
    for k in range(fill[r]):
        if sender[r, k] == s:
            return k
    return -1


@numba.njit(cache=True, inline="always")
def _refresh_held(sender, gid, fit, fill, r, s, g, f):
    """If robot r's slots hold sender s's genome g, set its fitness to f
    and return True; False when s is not in the slots or sent another
    genome (Python then decides)."""
    for k in range(fill[r]):
        if sender[r, k] == s:
            if gid[r, k] == g:
                fit[r, k] = f
                return True
            return False
    return False


@numba.njit(cache=True)
def _deliver(senders, receivers, broadcasting, storing, ids, fitness, sender, gid,
             fit, fill, new_r, new_s):  # fmt: skip
    """The pairs whose sender broadcasts and receiver stores, refreshed in
    the slots when held (as `_refresh`); the others go to new_r/new_s, in
    order, and their number is returned."""
    m = 0
    for p in range(senders.shape[0]):
        s = senders[p]
        r = receivers[p]
        if not (broadcasting[s] and storing[r]):
            continue
        if not _refresh_held(sender, gid, fit, fill, r, s, ids[s], fitness[s]):
            new_r[m] = r
            new_s[m] = s
            m += 1
    return m


@numba.njit(cache=True)
def _quiet_deliver(step, rewards, senders, receivers, phase, deadline, store,
                   listening, ended, ids, fitness, sender, gid, fit, fill, count,
                   capacity, pending, added, added_rows, added_genomes,
                   genomes):  # fmt: skip
    """``fitness += rewards`` and `deliver` in a step before every
    deadline (1), or at which only evaluations end, with `listening` > 0
    (`STEP_EVENTS`, the transitions done: `LocalLists.step_kernel`), if
    every pair it keeps refreshes a slot entry held or adds one to a free
    slot under the capacity (noted in `added_rows`); else 0, nothing
    written. `pending` is zero between calls."""
    due = 0
    for r in range(deadline.shape[0]):
        if deadline[r] <= step:
            if phase[r] != 0 or listening <= 0:
                return 0
            due += 1
    if not deliver_quietly(rewards, senders, receivers, phase, store, ids, fitness,
                           sender, gid, fit, fill, count, capacity, pending, added,
                           added_rows, added_genomes, genomes):  # fmt: skip
        return 0
    if due == 0:
        return 1
    end_evaluations(step, phase, deadline, listening, ended)
    return STEP_EVENTS


@numba.njit(cache=True)
def deliver_quietly(rewards, senders, receivers, phase, store, ids, fitness, sender,
                    gid, fit, fill, count, capacity, pending, added, added_rows,
                    added_genomes, genomes):  # fmt: skip
    """``fitness += rewards`` and `deliver` (True) if every pair it keeps
    refreshes a slot entry held or adds one to a free slot under the
    capacity (noted in `added_rows`); else False, nothing written. For a
    strategy's own step kernel (`_quiet_deliver` is two-phase mEDEA's)."""
    held = np.empty(senders.shape[0], np.int64)
    if not _fits(senders, receivers, phase, store, ids, sender, gid, fill, count,
                 capacity, pending, added, added_rows, held):  # fmt: skip
        return False
    for r in range(fitness.shape[0]):
        fitness[r] += rewards[r]
    for p in range(senders.shape[0]):
        k = held[p]
        if k == NOT_KEPT:
            continue
        s = senders[p]
        r = receivers[p]
        if k >= 0:  # the slot `_fits` found (new entries only ever append)
            fit[r, k] = fitness[s]
        elif not _refresh_held(sender, gid, fit, fill, r, s, ids[s], fitness[s]):
            # a new entry (`LocalLists._receive_one` with room: a free slot)
            k = fill[r]
            fill[r] = k + 1
            sender[r, k] = s
            gid[r, k] = ids[s]
            fit[r, k] = fitness[s]
            count[r] += 1
            a = added[0]
            added_rows[a, 0] = ids[s]
            added_rows[a, 1] = s
            added_genomes[a] = genomes[s]
            added[0] = a + 1
    return True


@numba.njit(cache=True)
def end_evaluations(step, phase, deadline, listening, ended):
    """The robots evaluating at their deadline listen from now on (phase
    1 for `listening` steps, as `MEDEA._transitions`): ended[0] = their
    number, then their indices."""
    m = 0
    for r in range(deadline.shape[0]):
        if deadline[r] <= step and phase[r] == 0:
            m += 1
            ended[m] = r
            phase[r] = 1
            deadline[r] = step + listening
    ended[0] = m


#: `_fits`' mark of a pair its receiver does not keep
NOT_KEPT = -2


@numba.njit(cache=True)
def _fits(senders, receivers, phase, store, ids, sender, gid, fill, count,
          capacity, pending, added, added_rows, held):  # fmt: skip
    """Whether every kept pair refreshes a slot entry (the same genome) or
    can add one: a free slot (so no `overflow`), room under the capacity
    and in `added_rows`, counting each new pair as a new entry (a pair
    repeated in the step is counted twice: the test errs towards Python).
    `held[p]` gets pair p's slot when it refreshes one, -1 when it is new
    and NOT_KEPT when it is not kept (so the delivery scans no slots
    twice; at chapter 6's density the scans were most of the strategy's
    step)."""
    fits = True
    new = 0
    for p in range(senders.shape[0]):
        s = senders[p]
        r = receivers[p]
        if not _keeps(phase, store, s, r):
            held[p] = NOT_KEPT
            continue
        k = _slot_of(sender, fill, r, s)
        held[p] = k
        if k >= 0:
            if gid[r, k] != ids[s]:  # a newer genome: the older goes aside
                fits = False
                break
            continue
        pending[r] += 1
        new += 1
        if (fill[r] + pending[r] > sender.shape[1]
                or count[r] + pending[r] > capacity
                or added[0] + new > added_rows.shape[0]):  # fmt: skip
            fits = False
            break
    for p in range(senders.shape[0]):
        pending[receivers[p]] = 0
    return fits


@numba.njit(cache=True, inline="always")
def _keeps(phase, store, s, r):
    """Sender s broadcasts (evaluates) and receiver r stores (`step_kernel`)."""
    if phase[s] != 0:
        return False
    if store == 2:
        return True
    return phase[r] == store


@numba.njit(cache=True)
def _refresh(sender, gid, fit, fill, receivers, senders, gids, fitness):
    """Refresh the fitness of slot entries already held; return the other pairs."""
    new = np.empty(receivers.shape[0], np.int64)
    m = 0
    for p in range(receivers.shape[0]):
        r = receivers[p]
        if not _refresh_held(sender, gid, fit, fill, r, senders[p], gids[p],
                             fitness[p]):  # fmt: skip
            new[m] = p
            m += 1
    return new[:m]
