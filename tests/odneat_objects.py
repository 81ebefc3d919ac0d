"""odNEAT's local populations as per-robot Python objects, the layout
swarmkit used before the arrays of `odneat_populations`. Kept as the
oracle the arrays are tested against: after the same receptions and
births, every robot must hold the same population (ids, fitness, times
heard, in order), species, tabu list and broadcast probability."""

from __future__ import annotations

import numpy as np

from swarmkit_plugins import neat


class ObjectPopulations:
    """Population dicts (insertion order), species lists, tabu lists."""

    def __init__(self, ids, fitness: float, params, store) -> None:
        self.p, self.store = params, store
        self.ids = [int(g) for g in ids]
        self.population = [{g: [fitness, 1.0]} for g in self.ids]
        self.species = [[[g]] for g in self.ids]
        self.tabu: list[list[list[int]]] = [[] for _ in self.ids]

    def distance(self, a: int, b: int) -> float:
        p = self.p
        return neat.distance(self.store[a], self.store[b], p.c_excess,
                             p.c_disjoint, p.c_weight, p.weight_term)  # fmt: skip

    def deliver(self, senders, receivers, energy) -> set[int]:
        """Each message in order; returns the robots whose P changed."""
        changed = set()
        for s, r in zip(senders, receivers, strict=True):
            gid = self.ids[s]
            if self.tabu_approves(r, gid) and self.accepts(r, energy[s]):
                self.insert(r, gid, energy[s])
                changed.add(r)
        return changed

    def tabu_approves(self, r: int, gid: int) -> bool:
        approved, kept = True, []
        for entry in self.tabu[r]:
            if self.distance(entry[0], gid) < self.p.tabu_threshold:
                approved = False
                entry[1] = self.p.tabu_timeout
            else:
                entry[1] -= 1
            if entry[1] > 0:
                kept.append(entry)
        self.tabu[r] = kept
        return approved

    def accepts(self, r: int, energy: float) -> bool:
        pop = self.population[r]
        if len(pop) < self.p.population_size:
            return True
        return any(f < energy for g, (f, _) in pop.items() if g != self.ids[r])

    def insert(self, r: int, gid: int, energy: float) -> None:
        pop = self.population[r]
        if gid in pop:
            entry = pop[gid]
            if self.p.received_fitness == "latest":
                entry[0] = energy
            else:
                entry[1] += 1
                entry[0] += (energy - entry[0]) / entry[1]
            return
        if len(pop) >= self.p.population_size:
            others = (g for g in pop if g != self.ids[r])
            worst = min(others, key=lambda g: pop[g][0])
            if not pop[worst][0] < energy:
                return
            del pop[worst]
            self.to_tabu(r, worst)
        pop[gid] = [energy, 1.0]
        self.speciate(r)

    def to_tabu(self, r: int, gid: int) -> None:
        for entry in self.tabu[r]:
            if entry[0] == gid:
                entry[1] = self.p.tabu_timeout
                return
        self.tabu[r].append([gid, self.p.tabu_timeout])

    def speciate(self, r: int) -> None:
        species: list[list[int]] = []
        for gid in self.population[r]:
            for members in species:
                if self.distance(members[0], gid) < self.p.compatibility:
                    members.append(gid)
                    break
            else:
                species.append([gid])
        self.species[r] = species

    def birth(self, r: int, child: int) -> None:
        """The active genome to tabu; the child enters, evicting the least fit."""
        self.to_tabu(r, self.ids[r])
        self.ids[r] = child
        pop = self.population[r]
        if len(pop) >= self.p.population_size:
            worst = min(pop, key=lambda g: pop[g][0])
            del pop[worst]
            self.to_tabu(r, worst)
        pop[child] = [self.p.energy_init, 1.0]
        self.speciate(r)

    def set_active_fitness(self, fitness) -> None:
        for r, g in enumerate(self.ids):
            self.population[r][g][0] = float(fitness[r])

    def broadcast_probability(self, r: int) -> float:
        pop, shared = self.population[r], self.p.species_fitness == "shared"
        out = []
        for members in self.species[r]:
            total = 0.0
            for g in members:
                total += pop[g][0]
            k = len(members)
            out.append(total / (k * k) if shared else total / k)
        fitness = np.array(out)
        if fitness.sum() <= 0:
            return 0.0
        k = next(i for i, m in enumerate(self.species[r]) if self.ids[r] in m)
        return float(fitness[k] / fitness.sum())
