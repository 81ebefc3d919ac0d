"""Distributed embodied evolution: vanilla EE, two-phase mEDEA, original mEDEA.

Every robot runs the same on-board algorithm (thesis Alg. 4.1, notes §1):
it evaluates its active genome for a lifetime while broadcasting
(genome, id, current fitness) to the robots it meets; received genomes go
into a local list keyed by genome id (a known id only has its fitness
refreshed, the latest value wins); at the end of the lifetime it adds its
own genome (self-insemination), selects a parent from the list, mutates it,
empties the list and starts again.

- `vanilla-ee` (Ch.4/6): store while evaluating, no listening phase.
- `two-phase-medea` (Ch.5): an evaluation phase of T_e = 2000 - U{0..500}
  steps (U redrawn per robot per generation, notes §7.1) in which the robot
  broadcasts but does not store, then a listening phase of T_l = 200 steps
  in which it stands still, does not broadcast, and stores what evaluating
  robots send.
- `medea` (Bredeche's original, no task fitness in selection): random
  selection among received genomes, no self-insemination; a robot whose
  list is empty at the end of its lifetime becomes inactive (stands still,
  keeps listening) until it receives a genome.

Evaluations always record the task fitness collected in the evaluation
phase, so every variant yields the swarm fitness of thesis eq. 5.1.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numba
import numpy as np

from swarmkit import (
    Births,
    ComponentSpec,
    Evaluations,
    Strategy,
    StrategyEvents,
    at_least,
    component,
    hookimpl,
    param,
)

EVALUATING, LISTENING, INACTIVE = 0, 1, 2
_NOTHING = StrategyEvents()


Store = Literal["evaluation", "listening", "always"]


@attrs.frozen
class VanillaParams:
    """Parameters of `vanilla-ee` (the other variants change only defaults)."""

    evaluation_steps: int = param(
        800,
        help="T_e, length of the evaluation phase",
        unit="steps",
        validator=at_least(1),
    )
    evaluation_jitter: int = param(
        0,
        help="U: each evaluation lasts T_e - U{0..jitter} steps, redrawn per "
        "robot and generation",
        unit="steps",
        validator=at_least(0),
    )
    listening_steps: int = param(
        0,
        help="T_l, length of the listening phase (0 = none)",
        unit="steps",
        validator=at_least(0),
    )
    store_during: Store = param(
        "evaluation",
        help="when received genomes are stored: evaluation, listening or always",
    )
    self_insemination: bool = param(
        True, help="add the robot's own genome to its list before selection"
    )
    capacity: int = param(
        10_000,
        help="local list capacity; when full a newcomer replaces the least "
        "fit entry if at least as fit",
        validator=at_least(1),
    )
    selection: ComponentSpec = component(
        "selection", "tournament", help="parent selection"
    )
    variation: ComponentSpec = component(
        "variation", "gaussian", help="mutation operator"
    )


@attrs.frozen
class TwoPhaseParams(VanillaParams):
    """Parameters of `two-phase-medea` (thesis Table 5.1 defaults)."""

    evaluation_steps: int = param(
        2000,
        help="T_e, length of the evaluation phase",
        unit="steps",
        validator=at_least(1),
    )
    evaluation_jitter: int = param(
        500,
        help="U: each evaluation lasts T_e - U{0..jitter} steps, redrawn per "
        "robot and generation",
        unit="steps",
        validator=at_least(0),
    )
    listening_steps: int = param(
        200,
        help="T_l, length of the listening phase (0 = none)",
        unit="steps",
        validator=at_least(0),
    )
    store_during: Store = param(
        "listening",
        help="when received genomes are stored: evaluation, listening or always",
    )


@attrs.frozen
class MedeaParams(VanillaParams):
    """Parameters of `medea` (Bredeche's original: no task signal)."""

    store_during: Store = param(
        "always",
        help="when received genomes are stored: evaluation, listening or always",
    )
    self_insemination: bool = param(
        False, help="add the robot's own genome to its list before selection"
    )
    selection: ComponentSpec = component("selection", "random", help="parent selection")


class EmbodiedEvolution(Strategy):
    """Common machinery of the three variants (see the module docstring)."""

    def setup(self, run) -> StrategyEvents:
        p = self.params
        self.run = run
        self.controller = run.controller
        self.selection = run.build(p.selection, "evolution.selection")
        self.variation = run.build(p.variation, "evolution.variation")
        n = run.n_robots
        self.n = n
        self.phase = np.zeros(n, np.int8)
        # a phase ends at its deadline step; checking the earliest deadline
        # keeps the common step (nobody's phase ends) to a comparison
        self.deadline = np.array([self._evaluation_length() for _ in range(n)])
        self._next_due = int(self.deadline.min())
        self.generation = np.zeros(n, np.int64)
        self.fitness = np.zeros(n)
        self.last_fitness = np.zeros(n)
        self.genomes = list(self.controller.random_genomes(n))
        self.ids = run.new_genome_ids(n)
        self.lists: list[dict[int, tuple[float, np.ndarray]]] = [{} for _ in range(n)]
        self.active = np.ones(n, bool)
        self._set_masks()
        self.controller.load(np.arange(n), np.asarray(self.genomes))
        births = Births(
            self.ids.copy(), np.arange(n), ((),) * n, tuple(self.genomes), 0
        )
        return StrategyEvents(births=births, loaded=np.arange(n))

    @property
    def genome_ids(self) -> np.ndarray:
        """The id of the genome each robot carries."""
        return self.ids

    def _evaluation_length(self) -> int:
        p = self.params
        jitter = int(self.rng.integers(0, p.evaluation_jitter + 1))
        return max(1, p.evaluation_steps - jitter)

    def _set_masks(self) -> None:
        evaluating = self.phase == EVALUATING
        self.active = evaluating
        self.broadcasting = evaluating
        store = self.params.store_during
        if store == "evaluation":
            self.storing = evaluating
        elif store == "listening":
            self.storing = self.phase == LISTENING
        else:
            self.storing = np.ones(self.n, bool)

    def step(self, step, rewards, senders, receivers) -> StrategyEvents:
        # the task rewards active (evaluating) robots only
        self.fitness += rewards
        if len(senders):
            ok = _deliverable(senders, receivers, self.broadcasting, self.storing)
            if len(ok):
                sent = senders[ok]
                for s, r, gid, f in zip(
                    sent.tolist(),
                    receivers[ok].tolist(),
                    self.ids[sent].tolist(),
                    self.fitness[sent].tolist(),
                    strict=True,
                ):
                    self._store(r, gid, f, self.genomes[s])
        if step < self._next_due:
            return _NOTHING
        due = np.flatnonzero(self.deadline <= step)
        events = self._transitions(step, due)
        self._next_due = int(self.deadline.min())
        return events

    def _store(self, robot, gid, fitness, genome) -> None:
        entries = self.lists[robot]
        if gid in entries:
            entries[gid] = (fitness, entries[gid][1])
        elif len(entries) < self.params.capacity:
            entries[gid] = (fitness, genome)
        else:
            worst = min(entries, key=lambda k: entries[k][0])
            if fitness >= entries[worst][0]:
                del entries[worst]
                entries[gid] = (fitness, genome)

    def _transitions(self, step, due) -> StrategyEvents:
        was_evaluating = self.phase[due] == EVALUATING
        ended = due[was_evaluating]
        evaluations = None
        if len(ended):
            evaluations = Evaluations(
                ended,
                self.generation[ended],
                self.ids[ended],
                self.fitness[ended],
                step,
            )  # fancy indexing copies: the arrays are the event's own
            self.last_fitness[ended] = self.fitness[ended]
            self.generation[ended] += 1
        if self.params.listening_steps > 0:
            self.phase[ended] = LISTENING
            self.deadline[ended] = step + self.params.listening_steps
            reproduce = due[~was_evaluating]
        else:
            reproduce = due
        births = self._reproduce(step, reproduce) if len(reproduce) else None
        self._set_masks()
        loaded = births.robots if births is not None else None
        return StrategyEvents(births=births, evaluations=evaluations, loaded=loaded)

    def _reproduce(self, step, robots) -> Births | None:
        chosen, parents = [], []
        for r in robots.tolist():
            entries = self.lists[r]
            if self.params.self_insemination:
                entries[int(self.ids[r])] = (
                    float(self.last_fitness[r]),
                    self.genomes[r],
                )
            if not entries:
                self.phase[r] = INACTIVE  # original mEDEA: wait for a genome
                self.deadline[r] = step + self.params.evaluation_steps
                continue
            keys = list(entries)
            fitness = np.array([entries[k][0] for k in keys])
            pick = keys[self.selection.select(fitness)]
            chosen.append(r)
            parents.append((pick, entries[pick][1]))
            entries.clear()
        if not chosen:
            return None
        chosen = np.array(chosen)
        children = self.variation.mutate(np.stack([g for _, g in parents]))
        ids = self.run.new_genome_ids(len(chosen))
        for i, r in enumerate(chosen.tolist()):
            self.genomes[r] = children[i]
            self.ids[r] = ids[i]
            self.deadline[r] = step + self._evaluation_length()
        self.phase[chosen] = EVALUATING
        self.fitness[chosen] = 0.0
        self.controller.load(chosen, children)
        return Births(
            ids, chosen, tuple((p,) for p, _ in parents), tuple(children), step
        )


@numba.njit(cache=True)
def _deliverable(senders, receivers, broadcasting, storing):
    """Indices of the pairs whose sender broadcasts and receiver stores."""
    ok = np.empty(senders.shape[0], np.int64)
    m = 0
    for p in range(senders.shape[0]):
        if broadcasting[senders[p]] and storing[receivers[p]]:
            ok[m] = p
            m += 1
    return ok[:m]


class VanillaEE(EmbodiedEvolution):
    """Vanilla distributed EE (thesis Alg. 4.1): store while evaluating."""

    name = "vanilla-ee"
    Params = VanillaParams


class TwoPhaseMedea(EmbodiedEvolution):
    """Ch.5 mEDEA: evaluation phase that broadcasts, listening phase that stores."""

    name = "two-phase-medea"
    Params = TwoPhaseParams


class Medea(EmbodiedEvolution):
    """Original mEDEA: random selection among received genomes, no task signal."""

    name = "medea"
    Params = MedeaParams


@hookimpl
def swarmkit_register_components():
    return [VanillaEE, TwoPhaseMedea, Medea]
