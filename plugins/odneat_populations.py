"""odNEAT's per-robot state in arrays: local populations, species, tabu lists.

A robot's local population P is a row of at most |P| genomes in insertion
order (id, fitness, times heard); its species are an index per member,
numbered in the order they were founded, so a species' representative
(its oldest member) is its first member in the row. The tabu list is a
row of (genome id, timeout) in insertion order that grows when needed.
The link genes the genotypic distance reads (markers, weights, enable
flags) are mirrored by `GenomeStore` in padded arrays. Together these let
reception (tabu check, acceptance, insertion, speciation), the species
fitness and the broadcast probability run as numba loops over the
messages of a step, with no Python per message; a birth's bookkeeping is
one call (`settle`), its selection and variation stay in Python.

Every rule is the one odNEAT's docstring states, in the same order, with
the same floating-point operations: a run gives the same file as the
former per-robot Python objects did.
"""

from __future__ import annotations

from collections.abc import Iterator, MutableMapping

import numba
import numpy as np

from swarmkit import draws
from swarmkit.borrowed import borrow
from swarmkit_plugins import neat

#: a freshly allocated tabu row's capacity (rows grow by doubling)
_TABU_START = 8
#: entries of the distance cache (a power of two)
_CACHE_SIZE = 1 << 14


class GenomeStore(MutableMapping):
    """Genome id -> `neat.Genome`, with each genome's link genes mirrored
    in padded arrays (`arrays()`) for the numba distance.

    Ids index `slot_of` directly: run-unique ids are small and dense. The
    rows are as wide as the longest genome stored (doubling as needed).
    """

    def __init__(self) -> None:
        self._genomes: dict[int, neat.Genome] = {}
        self.slot_of = np.full(64, -1, np.int64)
        self.keys = np.zeros((64, 32), np.int64)
        self.weights = np.zeros((64, 32))
        self.enabled = np.zeros((64, 32), np.bool_)
        self.length = np.zeros(64, np.int64)
        self._free: list[int] = list(range(63, -1, -1))
        # distances already computed, direct-mapped by the pair of ids: a
        # genome never changes under its id, so an entry stays true
        self.cached_pair = np.full((_CACHE_SIZE, 2), -1, np.int64)
        self.cached_distance = np.zeros(_CACHE_SIZE)

    def arrays(self) -> tuple:
        """(slot_of, keys, weights, enabled, length, cached_pair,
        cached_distance), for the kernels."""
        return (self.slot_of, self.keys, self.weights, self.enabled,
                self.length, self.cached_pair, self.cached_distance)  # fmt: skip

    def __getitem__(self, gid: int) -> neat.Genome:
        return self._genomes[gid]

    def __setitem__(self, gid: int, genome: neat.Genome) -> None:
        gid = int(gid)
        if gid >= len(self.slot_of):
            grown = np.full(max(2 * len(self.slot_of), gid + 1), -1, np.int64)
            grown[: len(self.slot_of)] = self.slot_of
            self.slot_of = grown
        slot = int(self.slot_of[gid])
        if slot >= 0:  # an id given another genome (tests do): forget its pairs
            self.cached_pair[:] = -1
        else:
            if not self._free:
                self._grow_slots()
            slot = self._free.pop()
            self.slot_of[gid] = slot
        m = len(genome.link_key)
        if m > self.keys.shape[1]:
            self._grow_links(max(m, 2 * self.keys.shape[1]))
        self.keys[slot, :m] = genome.link_key
        self.weights[slot, :m] = genome.weight
        self.enabled[slot, :m] = genome.enabled
        self.length[slot] = m
        self._genomes[gid] = genome

    def __delitem__(self, gid: int) -> None:
        del self._genomes[gid]
        self._free.append(int(self.slot_of[gid]))
        self.slot_of[gid] = -1

    def __iter__(self) -> Iterator[int]:
        return iter(self._genomes)

    def __len__(self) -> int:
        return len(self._genomes)

    def keep_only(self, live: set[int]) -> None:
        """Forget every genome whose id is not in `live`."""
        for gid in [g for g in self._genomes if g not in live]:
            del self[gid]

    def _grow_slots(self) -> None:
        old = len(self.length)
        self.keys = _grown_rows(self.keys, 2 * old)
        self.weights = _grown_rows(self.weights, 2 * old)
        self.enabled = _grown_rows(self.enabled, 2 * old)
        self.length = np.r_[self.length, np.zeros(old, np.int64)]
        self._free.extend(range(2 * old - 1, old - 1, -1))

    def _grow_links(self, width: int) -> None:
        for name in ("keys", "weights", "enabled"):
            old = getattr(self, name)
            new = np.zeros((old.shape[0], width), old.dtype)
            new[:, : old.shape[1]] = old
            setattr(self, name, new)


def _grown_rows(a: np.ndarray, rows: int) -> np.ndarray:
    new = np.zeros((rows, *a.shape[1:]), a.dtype)
    new[: len(a)] = a
    return new


class LocalPopulations:
    """Every robot's population, species and tabu list (see the module).

    `settings` is the tuple the kernels read: (c_excess, c_disjoint,
    c_weight, mean weight term, compatibility, tabu threshold, tabu
    timeout, shared species fitness, latest received fitness, |P|).
    """

    def __init__(self, n: int, capacity: int, settings: tuple) -> None:
        self.gid = np.full((n, capacity), -1, np.int64)
        self.fitness = np.zeros((n, capacity))
        self.heard = np.zeros((n, capacity))
        self.size = np.zeros(n, np.int64)
        self.species = np.zeros((n, capacity), np.int64)
        self.n_species = np.zeros(n, np.int64)
        self.tabu_gid = np.zeros((n, _TABU_START), np.int64)
        self.tabu_timeout = np.zeros((n, _TABU_START), np.int64)
        self.tabu_size = np.zeros(n, np.int64)
        self.settings = settings

    def found(self, ids: np.ndarray, fitness: float) -> None:
        """Each robot's P holds its founder `ids[r]` alone, heard once."""
        self.gid[:, 0], self.fitness[:, 0], self.heard[:, 0] = ids, fitness, 1.0
        self.size[:] = 1
        self.species[:, 0] = 0
        self.n_species[:] = 1

    def arrays(self) -> tuple:
        """The state tuple the kernels take (arrays, changed in place)."""
        return (self.gid, self.fitness, self.heard, self.size, self.species,
                self.n_species, self.tabu_gid, self.tabu_timeout,
                self.tabu_size)  # fmt: skip

    def state(self) -> dict[str, np.ndarray]:
        """The arrays by name, for a checkpoint."""
        names = ("gid", "fitness", "heard", "size", "species", "n_species",
                 "tabu_gid", "tabu_timeout", "tabu_size")  # fmt: skip
        return {k: getattr(self, k) for k in names}

    def restore(self, state: dict) -> None:
        """Put back `state()`'s arrays (copies)."""
        for k, v in state.items():
            setattr(self, k, np.array(v, dtype=getattr(self, k).dtype))

    def make_room(self, receivers: np.ndarray) -> None:
        """Grow the tabu rows so each receiver can take one entry per message
        (an insertion evicts at most one genome)."""
        width = self.tabu_gid.shape[1]
        if int(self.tabu_size.max()) + len(receivers) <= width:
            return  # the common case, without counting per robot
        counts = np.bincount(receivers, minlength=len(self.tabu_size))
        self.widen(int((self.tabu_size + counts).max()))

    def widen(self, need: int) -> None:
        """Grow the tabu rows to hold at least `need` entries."""
        width = self.tabu_gid.shape[1]
        if need <= width:
            return
        width = max(need, 2 * width)
        for name in ("tabu_gid", "tabu_timeout"):
            old = getattr(self, name)
            new = np.zeros((old.shape[0], width), np.int64)
            new[:, : old.shape[1]] = old
            setattr(self, name, new)

    # -- views as plain data (tests, checkpoints of older versions) ------------
    def population(self, r: int) -> dict[int, list[float]]:
        """Robot r's population: id -> [fitness, times heard], in order."""
        k = int(self.size[r])
        rows = zip(self.gid[r, :k].tolist(), self.fitness[r, :k].tolist(),
                   self.heard[r, :k].tolist(), strict=True)  # fmt: skip
        return {g: [f, h] for g, f, h in rows}

    def species_of(self, r: int) -> list[list[int]]:
        """Robot r's species as lists of ids, in order."""
        out: list[list[int]] = [[] for _ in range(int(self.n_species[r]))]
        k = int(self.size[r])
        for s, g in zip(self.species[r, :k].tolist(), self.gid[r, :k].tolist(),
                        strict=True):  # fmt: skip
            out[s].append(g)
        return out

    def tabu(self, r: int) -> list[list[int]]:
        """Robot r's tabu list: [id, timeout] entries, in order."""
        k = int(self.tabu_size[r])
        pairs = zip(self.tabu_gid[r, :k], self.tabu_timeout[r, :k], strict=True)
        return [[int(g), int(t)] for g, t in pairs]

    def load_lists(self, r: int, population: dict, species: list, tabu: list) -> None:
        """Set robot r from plain lists (a checkpoint of the former layout)."""
        self.size[r] = len(population)
        for i, (g, (f, h)) in enumerate(population.items()):
            self.gid[r, i], self.fitness[r, i], self.heard[r, i] = int(g), f, h
        where = {int(g): k for k, members in enumerate(species) for g in members}
        for i in range(len(population)):
            self.species[r, i] = where[int(self.gid[r, i])]
        self.n_species[r] = len(species)
        self.widen(len(tabu))
        self.tabu_size[r] = len(tabu)
        for i, (g, t) in enumerate(tabu):
            self.tabu_gid[r, i], self.tabu_timeout[r, i] = int(g), int(t)


# -- kernels -------------------------------------------------------------------
# pool = GenomeStore.arrays(); pops = LocalPopulations.arrays();
# cfg = LocalPopulations.settings.


@numba.njit(cache=True, inline="always")
def distance(pool, cfg, a, b):
    """`neat.distance` of genomes a and b (ids), through the store's cache."""
    pair, value = pool[5], pool[6]
    lo, hi = min(a, b), max(a, b)
    h = ((lo * 2654435761) ^ (hi * 40503)) & (pair.shape[0] - 1)
    if pair[h, 0] == lo and pair[h, 1] == hi:
        return value[h]
    d = _distance(pool, cfg, lo, hi)
    pair[h, 0], pair[h, 1], value[h] = lo, hi, d
    return d


@numba.njit(cache=True, inline="always")
def _distance(pool, cfg, a, b):
    """`neat.distance` of genomes a and b (ids), from the store's arrays.

    The marker walk of `neat._align`, written out on the rows (no slices)
    and summing |dw| in the same order. Symmetric bit for bit.
    """
    slot_of, keys, weights, enabled, length = pool[:5]
    sa, sb = slot_of[a], slot_of[b]
    la, lb = length[sa], length[sb]
    n = max(la, lb)
    if n == 0:
        return 0.0
    i = j = 0
    disjoint = 0
    w_sum = 0.0
    w_count = 0
    while i < la and j < lb:
        ka, kb = keys[sa, i], keys[sb, j]
        if ka == kb:
            if enabled[sa, i] and enabled[sb, j]:
                w_sum += abs(weights[sa, i] - weights[sb, j])
                w_count += 1
            i += 1
            j += 1
        elif ka < kb:
            disjoint += 1
            i += 1
        else:
            disjoint += 1
            j += 1
    excess = (la - i) + (lb - j)
    w = w_sum
    if cfg[3]:  # the mean of |dw|
        w = w_sum / w_count if w_count else 0.0
    return cfg[0] * excess / n + cfg[1] * disjoint / n + cfg[2] * w


@numba.njit(cache=True, inline="always")
def tabu_approves(pops, pool, cfg, r, gid):
    """No tabu entry within the threshold of `gid`. Close entries get their
    timeout reset, the others lose one unit; entries at 0 expire."""
    tabu_gid, tabu_timeout, tabu_size = pops[6], pops[7], pops[8]
    threshold, timeout = cfg[5], cfg[6]
    approved = True
    kept = 0
    for i in range(tabu_size[r]):
        a = tabu_gid[r, i]
        left = tabu_timeout[r, i]
        if distance(pool, cfg, a, gid) < threshold:
            approved = False
            left = timeout
        else:
            left -= 1
        if left > 0:
            tabu_gid[r, kept] = a
            tabu_timeout[r, kept] = left
            kept += 1
    tabu_size[r] = kept
    return approved


@numba.njit(cache=True, inline="always")
def to_tabu(pops, cfg, r, gid):
    """Put `gid` on robot r's tabu list, or reset its timeout there."""
    tabu_gid, tabu_timeout, tabu_size = pops[6], pops[7], pops[8]
    for i in range(tabu_size[r]):
        if tabu_gid[r, i] == gid:
            tabu_timeout[r, i] = cfg[6]
            return
    k = tabu_size[r]
    tabu_gid[r, k] = gid
    tabu_timeout[r, k] = cfg[6]
    tabu_size[r] = k + 1


@numba.njit(cache=True, inline="always")
def accepts(pops, cfg, active, r, energy):
    """Room in P, or a member other than the active genome less fit."""
    gid, fitness, size = pops[0], pops[1], pops[3]
    if size[r] < cfg[9]:
        return True
    for i in range(size[r]):  # noqa: SIM110 (numba compiles no generators)
        if gid[r, i] != active and fitness[r, i] < energy:
            return True
    return False


@numba.njit(cache=True, inline="always")
def evict(pops, cfg, r, i):
    """Remove member i of robot r's population to its tabu list."""
    gid, fitness, heard, size = pops[0], pops[1], pops[2], pops[3]
    gone = gid[r, i]
    for j in range(i, size[r] - 1):
        gid[r, j] = gid[r, j + 1]
        fitness[r, j] = fitness[r, j + 1]
        heard[r, j] = heard[r, j + 1]
    size[r] -= 1
    to_tabu(pops, cfg, r, gone)


@numba.njit(cache=True, inline="always")
def least_fit(pops, r, skip):
    """Index of the first least fit member of robot r other than id `skip`."""
    gid, fitness, size = pops[0], pops[1], pops[3]
    worst = -1
    for i in range(size[r]):
        if gid[r, i] != skip and (worst < 0 or fitness[r, i] < fitness[r, worst]):
            worst = i
    return worst


@numba.njit(cache=True, inline="always")
def append(pops, r, gid_new, fitness_new):
    """Add a genome heard once at the end of robot r's population."""
    k = pops[3][r]
    pops[0][r, k] = gid_new
    pops[1][r, k] = fitness_new
    pops[2][r, k] = 1.0
    pops[3][r] = k + 1


@numba.njit(cache=True, inline="always")
def speciate(pops, pool, cfg, r):
    """Walk P in order; join the first species whose representative is
    within the compatibility threshold, or found a new one."""
    gid, size, species, n_species = pops[0], pops[3], pops[4], pops[5]
    founders = np.empty(size[r], np.int64)  # species k's representative
    count = 0
    for i in range(size[r]):
        g = gid[r, i]
        k = 0
        while k < count:
            if distance(pool, cfg, founders[k], g) < cfg[4]:
                break
            k += 1
        if k == count:
            founders[count] = g
            count += 1
        species[r, i] = k
    n_species[r] = count


@numba.njit(cache=True, inline="always")
def insert(pops, pool, cfg, active, r, gid_new, energy):
    """A received genome enters robot r's population (see odNEAT)."""
    gid, fitness, heard, size = pops[0], pops[1], pops[2], pops[3]
    for i in range(size[r]):
        if gid[r, i] == gid_new:  # heard again
            if cfg[8]:
                fitness[r, i] = energy
            else:
                heard[r, i] += 1
                fitness[r, i] += (energy - fitness[r, i]) / heard[r, i]
            return
    if size[r] >= cfg[9]:
        worst = least_fit(pops, r, active)
        if not fitness[r, worst] < energy:
            return
        evict(pops, cfg, r, worst)
    append(pops, r, gid_new, energy)
    speciate(pops, pool, cfg, r)


@numba.njit(cache=True)
def settle(pops, pool, cfg, r, parent, child, energy):
    """Robot r's end of life: the active genome `parent` goes to the tabu
    list, the `child` enters P with fitness `energy` (evicting the least
    fit member when P is full) and P is re-speciated; returns the robot's
    new broadcast probability."""
    pops = borrow(pops)
    pool = borrow(pool)
    to_tabu(pops, cfg, r, parent)
    if pops[3][r] >= cfg[9]:
        evict(pops, cfg, r, least_fit(pops, r, -1))
    append(pops, r, child, energy)
    speciate(pops, pool, cfg, r)
    scratch = np.empty(pops[0].shape[1])
    return broadcast_probability(pops, cfg, child, r, scratch)


@numba.njit(cache=True)
def settle_all(pops, pool, cfg, robots, parents, children, energy, broadcast_p):
    """`settle` for each robot in turn (a step's births, in one call): robot
    k's active genome parents[k] gives way to children[k]; each robot's
    broadcast probability is written to `broadcast_p`."""
    pops = borrow(pops)
    pool = borrow(pool)
    for k in range(robots.shape[0]):
        broadcast_p[robots[k]] = settle(
            pops, pool, cfg, robots[k], parents[k], children[k], energy
        )


@numba.njit(cache=True, inline="always")
def _block_sum(a, start, n):
    """numpy's pairwise sum of a[start:start + n] for n <= 128."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += a[i]
        return res
    r = a[start : start + 8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += a[start + i + j]
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@numba.njit(cache=True)
def _numpy_sum(a, n):
    """`np.sum(a[:n])` in numpy's pairwise order, bit for bit. Longer runs
    split in halves (a multiple of 8 first); the split tree is walked with
    a stack because numba cannot load a cached recursive function."""
    if n <= 128:
        return _block_sum(a, 0, n)
    starts = np.empty(128, np.int64)
    sizes = np.empty(128, np.int64)
    split = np.zeros(128, np.bool_)
    sums = np.empty(128)
    top, done = 1, 0
    starts[0], sizes[0] = 0, n
    while top:
        top -= 1
        s, m = starts[top], sizes[top]
        if m <= 128:
            sums[done] = _block_sum(a, s, m)
            done += 1
        elif split[top]:  # both halves are summed: combine them
            sums[done - 2] = sums[done - 2] + sums[done - 1]
            done -= 1
        else:
            half = m // 2
            half -= half % 8
            split[top] = True  # revisit after the halves
            top += 1
            starts[top], sizes[top], split[top] = s + half, m - half, False
            top += 1
            starts[top], sizes[top], split[top] = s, half, False
            top += 1
    return sums[0]


@numba.njit(cache=True, inline="always")
def species_fitness(pops, cfg, r, out):
    """F(S) of robot r's species into out[:n_species]: mean(f)/|S| (shared)
    or mean(f); members summed in population order."""
    fitness, size, species, n_species = pops[1], pops[3], pops[4], pops[5]
    k = n_species[r]
    members = np.zeros(k, np.int64)
    for s in range(k):
        out[s] = 0.0
    for i in range(size[r]):
        s = species[r, i]
        out[s] += fitness[r, i]
        members[s] += 1
    for s in range(k):
        m = members[s]
        out[s] = out[s] / (m * m) if cfg[7] else out[s] / m
    return k


@numba.njit(cache=True, inline="always")
def broadcast_probability(pops, cfg, active, r, scratch):
    """F(S_active) / sum of F(S) over robot r's species (0 if not positive)."""
    k = species_fitness(pops, cfg, r, scratch)
    total = _numpy_sum(scratch, k)
    if total <= 0:
        return 0.0
    gid, size, species = pops[0], pops[3], pops[4]
    for i in range(size[r]):
        if gid[r, i] == active:
            return scratch[species[r, i]] / total
    return 0.0


@numba.njit(cache=True)
def deliver(pops, pool, cfg, ids, senders, receivers, energy, broadcast_p):
    """Each message in order: tabu check, acceptance, insertion; then the
    broadcast probability of every robot whose population changed."""
    pops = borrow(pops)
    pool = borrow(pool)
    n = ids.shape[0]
    changed = np.zeros(n, np.bool_)
    for m in range(senders.shape[0]):
        s, r = senders[m], receivers[m]
        g = ids[s]
        if tabu_approves(pops, pool, cfg, r, g) and accepts(
            pops, cfg, ids[r], r, energy[s]
        ):
            insert(pops, pool, cfg, ids[r], r, g, energy[s])
            changed[r] = True
    scratch = np.empty(pops[0].shape[1])
    for r in range(n):
        if changed[r]:
            broadcast_p[r] = broadcast_probability(pops, cfg, ids[r], r, scratch)


@numba.njit(cache=True)
def set_active_fitness(pops, cfg, ids, fitness, broadcast_p):
    """Each robot's active genome takes its fitness f; every robot's
    broadcast probability is recomputed."""
    pops = borrow(pops)
    gid, fit, size = pops[0], pops[1], pops[3]
    scratch = np.empty(gid.shape[1])
    for r in range(ids.shape[0]):
        for i in range(size[r]):
            if gid[r, i] == ids[r]:
                fit[r, i] = fitness[r]
                break
        broadcast_p[r] = broadcast_probability(pops, cfg, ids[r], r, scratch)


# -- a birth's parents ---------------------------------------------------------
# The same draws, from the same generator (through `swarmkit.draws`), as
# `rng.choice(k, p=F / F.sum())` for the species and `rng.choice(m, 2,
# replace=False)` for each binary tournament; tests hold them equal, with
# the generator's state after.


@numba.njit(cache=True, inline="always")
def _species_roulette(src, fitness, k):
    """A species drawn in proportion to F(S) (numpy's cumulative sum,
    normalised, searched from the right), or uniformly when no F(S) is
    positive."""
    total = _numpy_sum(fitness, k)
    if not total > 0:
        return draws.integers(src, 0, k)
    cdf = np.empty(k)
    running = 0.0
    for s in range(k):
        running += fitness[s] / total
        cdf[s] = running
    last = cdf[k - 1]
    for s in range(k):
        cdf[s] /= last
    u = draws.random(src)
    lo, hi = 0, k
    while lo < hi:
        mid = lo + ((hi - lo) >> 1)
        if cdf[mid] <= u:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, inline="always")
def _tournament(src, fitness, r, members, m):
    """The fitter of two distinct members (the first on a tie); a species
    of one wins alone, with no draw."""
    if m == 1:
        return members[0]
    i, j = draws.two_of(src, m)
    a, b = members[i], members[j]
    return a if fitness[r, a] >= fitness[r, b] else b


@numba.njit(cache=True)
def pick_parents(src, pops, cfg, r):
    """Robot r's species roulette and two binary tournaments in it, drawn
    from `src` (`swarmkit.draws.source`): the parents' ids and their
    fitness in P."""
    pops = borrow(pops)
    gid, fitness, size, species = pops[0], pops[1], pops[3], pops[4]
    scratch = np.empty(gid.shape[1])
    k = species_fitness(pops, cfg, r, scratch)
    chosen = _species_roulette(src, scratch, k)
    members = np.empty(size[r], np.int64)  # places in P, in order
    m = 0
    for i in range(size[r]):
        if species[r, i] == chosen:
            members[m] = i
            m += 1
    first = _tournament(src, fitness, r, members, m)
    second = _tournament(src, fitness, r, members, m)
    return gid[r, first], gid[r, second], fitness[r, first], fitness[r, second]
