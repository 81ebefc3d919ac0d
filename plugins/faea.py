"""Centralised FAEA, forgetting avoidance by lineage (thesis Alg. 8.1, notes §5.1).

A generational EA over the whole population (one robot = one individual,
one step = one generation; the task's reward of the step is the fitness).
Each individual carries its history H: its ancestors' fitness, oldest first.
For each of the N children, with probability p a parent is drawn by
`history_selection` (roulette) on A = aggregate(H) and copied without
mutation; otherwise a parent is drawn by `selection` (roulette) on the
current fitness and mutated. The child's history is the parent's plus the
parent's current fitness. A founder's empty history aggregates to its
current fitness (the code's first generation).

Departures from the research code, all on purpose (notes §5.2): no NEAT
speciation, p = 0.5 (the code's 0.4), roulette on A with total sum(A) (the
code spins the marble over sum(F), a bug), sigma 0.2, no clipping. The
code's other choices are options, off by default because Alg. 8.1 does
not have them: `elite = k` (the k best by current fitness are cloned
unmutated, like the code's species champions), `survival_fraction` (only
the best share of the population may be a parent, in both branches: the
code's NEAT survival threshold, 0.2), `p_mutate` (a child selected on
current fitness is mutated with this probability, else an exact clone: the
code's 0.6) and the roulette's `transform` (rank or power, for the
selection components).
"""

from __future__ import annotations

import math

import attrs
import numpy as np

from swarmkit import (
    Births,
    ComponentSpec,
    Evaluations,
    Strategy,
    StrategyEvents,
    at_least,
    between,
    component,
    hookimpl,
    param,
)


def history_probability(default: float):
    """The FAEA `p` parameter (shared with the mEDEA strategies)."""
    return param(
        default,
        help="FAEA p: probability that a parent is chosen on its aggregated "
        "lineage history and copied unmutated (0: a plain EA)",
        validator=between(0, 1),
    )


@attrs.frozen
class FaeaParams:
    """Parameters of `faea` (thesis values)."""

    history_probability: float = history_probability(0.5)
    selection: ComponentSpec = component(
        "selection", "roulette", help="parent selection on current fitness"
    )
    history_selection: ComponentSpec = component(
        "selection", "roulette", help="parent selection on the aggregated history"
    )
    aggregate: ComponentSpec = component(
        "aggregate", "mean", help="history -> one value (mean of ancestors' fitness)"
    )
    variation: ComponentSpec = component(
        "variation",
        {"type": "gaussian", "sigma": 0.2, "boundary": "none"},
        help="mutation of children selected on current fitness",
    )
    elite: int = param(
        0,
        help="the k best individuals by current fitness are cloned unmutated "
        "into the next generation (0: none, Alg. 8.1; the code clones each "
        "large species' champion)",
        validator=at_least(0),
    )
    survival_fraction: float = param(
        1.0,
        help="share of the population, best first by current fitness, that may "
        "be a parent in either branch (1: all, Alg. 8.1; the code's NEAT: 0.2)",
        validator=lambda i, a, v: _share(v),
    )
    p_mutate: float = param(
        1.0,
        help="probability that a child selected on current fitness is mutated; "
        "otherwise it is an exact clone (1: always, the thesis; the code: 0.6)",
        validator=between(0, 1),
    )


def _share(value) -> None:
    if not 0 < value <= 1:
        from swarmkit.params import InvalidParam

        raise InvalidParam("survival_fraction", f"must be in (0, 1]; got {value!r}")


def extend_histories(histories, parents, parent_fitness) -> list[np.ndarray]:
    """Children's histories: each parent's history plus its fitness."""
    return [
        np.append(histories[p], f)
        for p, f in zip(parents.tolist(), parent_fitness.tolist(), strict=True)
    ]


def aggregated(aggregate, histories, fitness) -> np.ndarray:
    """aggregate(H), the current fitness where a history is empty."""
    values = aggregate.aggregate(histories)
    return np.where(np.isnan(values), fitness, values)


class Faea(Strategy):
    """Generational FAEA over the population (thesis Alg. 8.1)."""

    name = "faea"
    Params = FaeaParams
    live_params = frozenset({"history_probability"})

    def setup(self, run) -> StrategyEvents:
        p = self.params
        self.run = run
        self.controller = run.controller
        self.selection = run.build(p.selection, "evolution.selection")
        self.history_selection = run.build(
            p.history_selection, "evolution.history_selection"
        )
        self.aggregate = run.build(p.aggregate, "evolution.aggregate")
        self.variation = run.build(p.variation, "evolution.variation")
        n = run.n_robots
        self.n = n
        self.genomes = self.controller.random_genomes(n)
        self.ids = run.new_genome_ids(n)
        self.histories = [np.zeros(0) for _ in range(n)]
        self.active = np.ones(n, bool)
        self.generations_completed = 0
        self.controller.load(np.arange(n), self.genomes)
        births = Births.founders(self.ids, self.genomes)
        return StrategyEvents(births=births, loaded=np.arange(n))

    @property
    def genome_ids(self) -> np.ndarray:
        """The id of each individual of the current population."""
        return self.ids

    def step(self, step, rewards, senders, receivers) -> StrategyEvents:
        n = self.n
        fitness = np.array(rewards, float)
        evaluations = Evaluations(
            np.arange(n),
            np.full(n, self.generations_completed),
            self.ids.copy(),
            fitness.copy(),
            step,
        )
        p = self.params
        on_history = self.rng.random(n) < p.history_probability
        pool = self._pool(fitness)
        parents = self._parents(fitness, on_history, pool)
        mutate = ~on_history
        if p.elite:
            k = min(p.elite, n)
            parents[:k] = np.argsort(-fitness, kind="stable")[:k]
            mutate[:k] = False  # champions are cloned unmutated
        if p.p_mutate < 1:
            mutate &= self.rng.random(n) < p.p_mutate
        children = self.genomes[parents].copy()
        if mutate.any():
            children[mutate] = self.variation.mutate(children[mutate])
        parent_fitness = fitness[parents]
        self.histories = extend_histories(self.histories, parents, parent_fitness)
        parent_ids = self.ids[parents]
        self.ids = self.run.new_genome_ids(n)
        self.genomes = children
        self.controller.load(np.arange(n), children)
        self.generations_completed += 1
        births = Births(
            self.ids.copy(),
            np.arange(n),
            tuple((int(g),) for g in parent_ids),
            tuple(children),
            step,
            parent_fitness=parent_fitness,
        )
        return StrategyEvents(
            births=births, evaluations=evaluations, loaded=np.arange(n)
        )

    def _pool(self, fitness) -> np.ndarray | None:
        """The individuals that may be parents (None: all of them), in index
        order: the best `survival_fraction` by current fitness."""
        share = self.params.survival_fraction
        if share >= 1:
            return None
        keep = max(1, math.ceil(share * self.n - 1e-9))
        return np.sort(np.argsort(-fitness, kind="stable")[:keep])

    def _parents(self, fitness, on_history, pool) -> np.ndarray:
        parents = np.empty(self.n, np.int64)
        chosen = np.arange(self.n) if pool is None else pool
        if on_history.any():
            values = aggregated(self.aggregate, self.histories, fitness)[chosen]
            for i in np.flatnonzero(on_history).tolist():
                parents[i] = chosen[self.history_selection.select(values)]
        current = fitness[chosen]
        for i in np.flatnonzero(~on_history).tolist():
            parents[i] = chosen[self.selection.select(current)]
        return parents


@hookimpl
def swarmkit_register_components():
    return [Faea]
