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

Distributed FAEA (thesis §8.4, proposed there, built here): with
`history_probability` p > 0 every genome carries its lineage history (its
ancestors' fitness when each was selected) along with its broadcasts. At
selection, with probability p the parent is drawn by `history_selection`
(roulette) on `aggregate`(history) over the local list and copied without
mutation; otherwise the usual selection and mutation apply. A child's
history is its parent's plus the fitness the parent's entry had. Histories
are immutable per genome, so the simulation keeps one table keyed by genome
id instead of copying them into every message. p = 0 is plain mEDEA, with
the same random draws as without the option.

The local lists (`swarmkit_plugins.local_lists`) take O(N) memory: a few
fixed slots per robot, and a dictionary for a robot that hears more.
"""

from __future__ import annotations

from typing import Literal

import attrs
import numpy as np

from swarmkit import (
    Births,
    ComponentSpec,
    Evaluations,
    Kernel,
    Strategy,
    StrategyEvents,
    at_least,
    component,
    hookimpl,
    param,
)
from swarmkit_plugins.faea import aggregated, history_probability
from swarmkit_plugins.local_lists import LocalLists

EVALUATING, LISTENING, INACTIVE = 0, 1, 2
_NOTHING = StrategyEvents()


Store = Literal["evaluation", "listening", "always"]


# One declaration per parameter; the variants below differ only in defaults.
def _evaluation_steps(default: int):
    return param(default, help="T_e, length of the evaluation phase", unit="steps",
                 validator=at_least(1))  # fmt: skip


def _evaluation_jitter(default: int):
    return param(default, help="U: each evaluation lasts T_e - U{0..jitter} steps, "
                 "redrawn per robot and generation", unit="steps",
                 validator=at_least(0))  # fmt: skip


def _listening_steps(default: int):
    return param(default, help="T_l, length of the listening phase (0 = none)",
                 unit="steps", validator=at_least(0))  # fmt: skip


def _store_during(default: str):
    return param(default, help="when received genomes are stored: evaluation, "
                 "listening or always")  # fmt: skip


def _self_insemination(default: bool):
    return param(default, help="add the robot's own genome to its list before "
                 "selection")  # fmt: skip


def _selection(default: str):
    return component("selection", default, help="parent selection")


@attrs.frozen
class VanillaParams:
    """Parameters of `vanilla-ee` (the other variants change only defaults)."""

    evaluation_steps: int = _evaluation_steps(800)
    evaluation_jitter: int = _evaluation_jitter(0)
    listening_steps: int = _listening_steps(0)
    store_during: Store = _store_during("evaluation")
    self_insemination: bool = _self_insemination(True)
    capacity: int = param(
        10_000,
        help="local list capacity; when full a newcomer replaces the least "
        "fit entry if at least as fit",
        validator=at_least(1),
    )
    selection: ComponentSpec = _selection("tournament")
    variation: ComponentSpec = component(
        "variation", "gaussian", help="mutation operator"
    )
    history_probability: float = history_probability(0.0)
    history_selection: ComponentSpec = component(
        "selection", "roulette", help="FAEA: selection on the aggregated history"
    )
    aggregate: ComponentSpec = component(
        "aggregate", "mean", help="FAEA: history -> one value"
    )


@attrs.frozen
class TwoPhaseParams(VanillaParams):
    """Parameters of `two-phase-medea` (thesis Table 5.1 defaults)."""

    evaluation_steps: int = _evaluation_steps(2000)
    evaluation_jitter: int = _evaluation_jitter(500)
    listening_steps: int = _listening_steps(200)
    store_during: Store = _store_during("listening")


@attrs.frozen
class MedeaParams(VanillaParams):
    """Parameters of `medea` (Bredeche's original: no task signal)."""

    store_during: Store = _store_during("always")
    self_insemination: bool = _self_insemination(False)
    selection: ComponentSpec = _selection("random")


#: the run-file group (`run.output`) of the selections' record
OUTPUT_GROUP = "medea"
#: columns of /plugins/medea/selections, one row per selection
SELECTION_COLUMNS = ("step", "robot", "generation", "list_size", "entrants")


class EmbodiedEvolution(Strategy):
    """Common machinery of the three variants (see the module docstring).

    Every selection is recorded (thesis ch. 5: how large are the local lists
    the tournament draws from?): a row of /plugins/medea/selections per
    selection — the step, the robot, the generation that just ended, the
    size of the list selection saw (the robot's own genome included with
    self-insemination) and how many entries it compared (a tournament's
    size; 1 = a random pick) — and two sample measures over the selections
    since the last sample.
    """

    #: the step kernel and its record of ended evaluations, rebuilt when
    #: asked again (not saved)
    transient = frozenset({"_quiet", "_ended"})
    measure_meanings = {
        "selection_list_size": (
            "mean local-list size at the selections since the previous sample",
            "genomes",
        ),
        "selection_two_or_more": (
            "share of those selections comparing two or more entries",
            "fraction",
        ),
    }

    def setup(self, run) -> StrategyEvents:
        p = self.params
        self.run = run
        self.controller = run.controller
        self.selection = run.build(p.selection, "evolution.selection")
        self.variation = run.build(p.variation, "evolution.variation")
        self.history_selection = run.build(
            p.history_selection, "evolution.history_selection"
        )
        self.aggregate = run.build(p.aggregate, "evolution.aggregate")
        self._branch_rng = run.rng("evolution.history_branch")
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
        self.lists = LocalLists(n, p.capacity)
        self.histories = (
            {int(g): np.zeros(0) for g in self.ids}
            if p.history_probability > 0
            else None
        )
        self.generations_completed = 0
        self._selected = self._selected_sizes = self._selected_two = 0
        self.active = np.ones(n, bool)
        self._set_masks()
        self.controller.load(np.arange(n), np.asarray(self.genomes))
        births = Births.founders(self.ids, self.genomes)
        return StrategyEvents(births=births, loaded=np.arange(n))

    @property
    def genome_ids(self) -> np.ndarray:
        """The id of the genome each robot carries."""
        return self.ids

    @property
    def current_fitness(self) -> np.ndarray:
        """Task fitness collected so far in the current evaluation."""
        return self.fitness

    @classmethod
    def memory_estimate(cls, params, n_robots: int) -> int:
        """The local lists' slot arrays (linear in N)."""
        return LocalLists.memory_estimate(n_robots)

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
        self.lists.flush(self.genomes)  # before any genome changes
        if len(senders):
            self.lists.deliver(senders, receivers, self.broadcasting, self.storing,
                               self.ids, self.fitness, self.genomes)  # fmt: skip
        if step < self._next_due:
            return _NOTHING
        due = np.flatnonzero(self.deadline <= step)
        events = self._transitions(step, due)
        self._next_due = int(self.deadline.min())
        return events

    def step_kernel(self) -> Kernel:
        """A step whose deliveries only refresh entries the lists hold or
        add entries to free slots (`LocalLists.step_kernel`), before every
        robot's deadline or, with a listening phase, at which evaluations
        end (`kernel_events` reports them). Who broadcasts and stores
        follows from `phase` (as `_set_masks`), so the kernel's arrays stay
        the same from one step to the next."""
        cached = getattr(self, "_quiet", None)  # the same object: cheap to compare
        if cached is not None and cached[0] is self.params:
            return cached[1]
        p = self.params
        store = ("evaluation", "listening", "always").index(p.store_during)
        self._ended = np.zeros(self.n + 1, np.int64)
        kernel = self.lists.step_kernel(self.phase, self.deadline, store, self.ids,
                                         self.fitness, self.genomes,
                                         p.listening_steps, self._ended)  # fmt: skip
        self._quiet = (p, kernel)
        return kernel

    def kernel_events(self, step) -> StrategyEvents:
        """The evaluations that ended at `step` in the step kernel (their
        robots now listen)."""
        m = int(self._ended[0])
        ended = self._ended[1 : m + 1].copy()
        self._ended[0] = 0
        evaluations = self._end_evaluations(step, ended)
        self._next_due = int(self.deadline.min())
        self._set_masks()
        return StrategyEvents(evaluations=evaluations)

    def _transitions(self, step, due) -> StrategyEvents:
        was_evaluating = self.phase[due] == EVALUATING
        ended = due[was_evaluating]
        evaluations = self._end_evaluations(step, ended) if len(ended) else None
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

    def _end_evaluations(self, step, ended) -> Evaluations:
        """The bookkeeping of the evaluations of `ended` that end at `step`."""
        evaluations = Evaluations(
            ended,
            self.generation[ended],
            self.ids[ended],
            self.fitness[ended],
            step,
        )  # fancy indexing copies: the arrays are the event's own
        self.last_fitness[ended] = self.fitness[ended]
        self.generation[ended] += 1
        self.generations_completed = int(self.generation.min())
        return evaluations

    def _reproduce(self, step, robots) -> Births | None:
        chosen, parents, copied, seen = [], [], [], []
        for r in robots.tolist():
            gids, fitness, genomes = self.lists.entries(r)
            if self.params.self_insemination:
                gids.append(int(self.ids[r]))
                fitness.append(float(self.last_fitness[r]))
                genomes.append(self.genomes[r])
            if not gids:
                self.phase[r] = INACTIVE  # original mEDEA: wait for a genome
                self.deadline[r] = step + self.params.evaluation_steps
                continue
            fitness = np.array(fitness)
            on_history = self._on_history()
            if on_history:
                values = aggregated(
                    self.aggregate, [self.histories[g] for g in gids], fitness
                )
                pick = self.history_selection.select(values)
                entrants = self.history_selection.entrants(len(gids))
            else:
                pick = self.selection.select(fitness)
                entrants = self.selection.entrants(len(gids))
            seen.append((step, r, int(self.generation[r]), len(gids), entrants))
            chosen.append(r)
            parents.append((gids[pick], genomes[pick], float(fitness[pick])))
            copied.append(on_history)
            self.lists.clear(r)
        self._record_selections(seen)
        if not chosen:
            return None
        chosen = np.array(chosen)
        children = np.stack([g for _, g, _ in parents])
        if not any(copied):  # the common case: every child is mutated
            children = self.variation.mutate(children)
        elif not all(copied):
            mutate = ~np.array(copied)
            children[mutate] = self.variation.mutate(children[mutate])
        ids = self.run.new_genome_ids(len(chosen))
        parent_fitness = np.array([f for _, _, f in parents])
        for i, r in enumerate(chosen.tolist()):
            self.genomes[r] = children[i]
            self.ids[r] = ids[i]
            self.deadline[r] = step + self._evaluation_length()
        if self.histories is not None:
            self._record_histories(ids, parents)
        self.phase[chosen] = EVALUATING
        self.fitness[chosen] = 0.0
        self.controller.load(chosen, children)
        return Births(
            ids,
            chosen,
            tuple((p,) for p, _, _ in parents),
            tuple(children),
            step,
            parent_fitness=parent_fitness,
        )

    def _record_selections(self, rows: list[tuple]) -> None:
        if not rows:
            return
        self._selected += len(rows)
        self._selected_sizes += sum(row[3] for row in rows)
        self._selected_two += sum(row[4] >= 2 for row in rows)
        output = getattr(self.run, "output", None)
        if output is not None:  # a run with a file
            output.group(OUTPUT_GROUP).series(
                "selections", np.int64, (len(SELECTION_COLUMNS),),
                meaning=_SELECTION_MEANING,
                unit="step, index, generation, genomes, entries",
            ).append(np.array(rows, np.int64))  # fmt: skip

    def sample(self) -> dict[str, float]:
        """The local-list size at the selections since the last sample."""
        n = self._selected
        out = {
            "selection_list_size": self._selected_sizes / n if n else float("nan"),
            "selection_two_or_more": self._selected_two / n if n else float("nan"),
        }
        self._selected = self._selected_sizes = self._selected_two = 0
        return out

    @classmethod
    def run_measures(cls, run) -> dict[str, float]:
        """Mean local-list size at selection, and the share of selections
        that compared at least two entries, over the whole run."""
        rows = _selections(run)
        if rows is None or len(rows) == 0:
            return {}
        return {
            "list_size_at_selection": float(rows[:, 3].mean()),
            "selections_two_or_more": float(np.mean(rows[:, 4] >= 2)),
        }

    @classmethod
    def report_figures(cls, experiment, measures, out) -> list:
        """The local-list size at selection per condition: the share of
        selections at each size, all runs of a condition pooled, with the
        share that compared at least two entries in the legend."""
        import matplotlib.pyplot as plt

        from swarmkit.plots import save_figure

        pooled = {}
        for c in experiment.conditions:
            rows = [_selections(run) for run in experiment.runs[c]]
            rows = [r for r in rows if r is not None and len(r)]
            if rows:
                pooled[c] = np.concatenate(rows)
        if not pooled:
            return []
        top = int(min(max(int(r[:, 3].max()) for r in pooled.values()), 30))
        sizes = np.arange(1, top + 1)
        width = 0.8 / len(pooled)
        fig, ax = plt.subplots(figsize=(7, 3.6))
        for k, (c, r) in enumerate(pooled.items()):
            share = np.bincount(np.minimum(r[:, 3], top), minlength=top + 1)[1:]
            two = float(np.mean(r[:, 4] >= 2))
            label = f"{c}: mean {r[:, 3].mean():.2f}, {two:.0%} with >= 2 entrants"
            ax.bar(sizes + (k - (len(pooled) - 1) / 2) * width, share / len(r),
                   width=width, label=label)  # fmt: skip
        capped = f"; {top} = {top} or more" if top == 30 else ""
        ax.set_xlabel(f"local-list size at selection |l| (genomes{capped})")
        ax.set_ylabel("share of selections")
        ax.set_title("What the selections chose from", fontsize=9)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1), frameon=False)
        ax.grid(alpha=0.3, axis="y")
        return save_figure(fig, out, "list_sizes")

    def _on_history(self) -> bool:
        p = self.params.history_probability
        return p > 0 and bool(self._branch_rng.random() < p)

    def _record_histories(self, ids, parents) -> None:
        h = self.histories
        for child, (parent, _, f) in zip(ids.tolist(), parents, strict=True):
            h[child] = np.append(h[parent], f)
        if len(h) > 4 * self.n + 64:  # keep what robots carry or may select
            self.lists.flush(self.genomes)
            live = set(self.ids.tolist()) | set(self.lists.genome)
            for extra in self.lists.extra:
                live |= set(extra)
            self.histories = {g: v for g, v in h.items() if g in live}


_SELECTION_MEANING = "one row per selection: " + ", ".join(SELECTION_COLUMNS)


def _selections(run) -> np.ndarray | None:
    """A run file's selection record, (k, 5), or None (written before it)."""
    try:
        rows = run.plugin_data(OUTPUT_GROUP)["datasets"]["selections"]
    except KeyError:
        return None
    if rows.ndim != 2 or rows.shape[1] != len(SELECTION_COLUMNS):
        raise ValueError(f"/plugins/{OUTPUT_GROUP}/selections has shape {rows.shape}")
    return rows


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
