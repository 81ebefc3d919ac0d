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
import numba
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
from swarmkit_plugins.local_lists import (
    LocalLists,
    deliver_quietly,
)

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
    transient = frozenset({"_quiet", "_ended", "_log", "_ev", "_ev_fitness", "_bo",
                           "_bo_fitness", "_bo_genomes", "_bo_selections",
                           "_children"})  # fmt: skip
    #: per robot: the phase and its deadline, the generation, the fitness
    #: of this evaluation and the last, the genome and its id, the masks
    #: (`broadcasting` is `active`); the local lists follow in
    #: `renumber_robots`
    robot_rows = frozenset(
        {"phase", "deadline", "generation", "fitness", "last_fitness", "genomes",
         "ids", "active", "broadcasting", "storing"}
    )  # fmt: skip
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
        # one array: a compiled birth rewrites a robot's row in place
        self.genomes = np.array(self.controller.random_genomes(n))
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
        births = Births.founders(self.ids, self.genomes.copy())  # rows change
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
        # in place: the step kernel that gives birth updates `active` too
        evaluating = np.equal(self.phase, EVALUATING, out=self.active)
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
        self.lists.flush()  # before any genome changes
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
        end — and, when the run defers events (`Run.defer_events`) and the
        selection, variation and controller have kernels, at which
        listening phases end in births (`_medea_step`). `kernel_events`
        reports what it did. Who broadcasts and stores follows from
        `phase` (as `_set_masks`), so the kernel's arrays stay the same
        from one step to the next."""
        cached = getattr(self, "_quiet", None)  # the same objects: cheap to compare
        key = (self.params, self.selection.params, self.variation.params,
               bool(getattr(self.run, "defer_events", False)))  # fmt: skip
        if cached is None or not all(a is b or a == b for a, b in
                                     zip(cached[0], key, strict=True)):  # fmt: skip
            cached = self._quiet = (key, self._build_kernel(defer=key[-1]))
        return cached[1]

    def _build_kernel(self, defer: bool) -> Kernel:
        p = self.params
        store = ("evaluation", "listening", "always").index(p.store_during)
        self._ended = np.zeros(self.n + 1, np.int64)
        self._log = None
        quiet = self.lists.step_kernel(self.phase, self.deadline, store, self.ids,
                                        self.fitness, self.genomes,
                                        p.listening_steps, self._ended)  # fmt: skip
        pieces = self._birth_kernels() if defer else None
        if pieces is None:
            return quiet
        return Kernel(_medea_step, (*quiet.args, *self._birth_args(*pieces)))

    def _birth_kernels(self) -> tuple[Kernel, Kernel, Kernel] | None:
        """The selection's, variation's and controller's kernels when a
        birth at the end of a listening phase (or, without one, of an
        evaluation) can be compiled too (no lineage histories), else None."""
        p = self.params
        if p.history_probability > 0:
            return None
        if self.genomes.dtype != np.float64:
            return None
        pieces = (self.selection.select_kernel(), self.variation.mutate_kernel(),
                  self.controller.load_kernel())  # fmt: skip
        return None if any(k is None for k in pieces) else pieces

    def _birth_args(self, select: Kernel, mutate: Kernel, load: Kernel) -> tuple:
        """The arrays `_medea_step` records its events in, and the rest."""
        p, n = self.params, self.n
        rows = _event_rows(n)  # a call with more events ends early (then Python)
        self._log = np.zeros(2, np.int64)  # evaluations, births recorded
        self._ev = np.zeros((rows, 4), np.int64)  # robot, generation, genome, step
        self._ev_fitness = np.zeros(rows)
        self._bo = np.zeros((rows, 4), np.int64)  # robot, genome, parent, step
        self._bo_fitness = np.zeros(rows)  # the parent entry's fitness
        self._bo_genomes = np.zeros((rows, self.genomes.shape[1]))
        self._bo_selections = np.zeros((rows, len(SELECTION_COLUMNS)), np.int64)
        self._children = np.zeros_like(self.genomes)  # scratch
        lists = self.lists
        return (
            lists.aside, self.last_fitness, self.generation, self.active,
            bool(p.self_insemination), p.evaluation_steps, p.evaluation_jitter,
            self.rng, self.run.genome_counter, self._log, self._ev,
            self._ev_fitness, self._bo, self._bo_fitness, self._bo_genomes,
            self._bo_selections, self._children, select, mutate, load,
        )  # fmt: skip

    def kernel_events(self, step) -> list[tuple[int, StrategyEvents]]:
        """What the step kernel did up to `step`: evaluations that ended
        (those robots now listen) and births, each record covering the
        call's steps (`Births.steps`; the engine splits them by step for
        observers that take no batches)."""
        out: list[tuple[int, StrategyEvents]] = []
        m = int(self._ended[0])
        if m:  # the kernel without births: evaluations at `step`
            ended = self._ended[1 : m + 1].copy()
            self._ended[0] = 0
            out.append(
                (step, StrategyEvents(evaluations=self._end_evaluations(step, ended)))
            )
        if self._log is not None and (self._log[0] or self._log[1]):
            out.append(self._drain())
        if not out:
            return []
        self.generations_completed = int(self.generation.min())
        self._next_due = int(self.deadline.min())
        self._set_masks()
        self.lists.flush()
        return out

    def _drain(self) -> tuple[int, StrategyEvents]:
        """The events `_medea_step` recorded, as one record of births and
        one of evaluations, each row with its step; (last step, events)."""
        ne, nb = int(self._log[0]), int(self._log[1])
        self._log[:] = 0
        evaluations = births = None
        last = 0
        if ne:
            ev = self._ev[:ne]
            steps = ev[:, 3].copy()
            last = int(steps[-1])
            evaluations = Evaluations(
                ev[:, 0].copy(), ev[:, 1].copy(), ev[:, 2].copy(),
                self._ev_fitness[:ne].copy(), last, steps,
            )  # fmt: skip
        if nb:
            bo = self._bo[:nb]
            steps = bo[:, 3].copy()
            last = max(last, int(steps[-1]))
            births = Births(
                bo[:, 1].copy(), bo[:, 0].copy(),
                tuple((p,) for p in bo[:, 2].tolist()),
                tuple(self._bo_genomes[:nb].copy()), int(steps[-1]),
                parent_fitness=self._bo_fitness[:nb].copy(), steps=steps,
            )  # fmt: skip
            self._record_selections(
                [tuple(row) for row in self._bo_selections[:nb].tolist()]
            )
        loaded = births.robots if births is not None else None
        return last, StrategyEvents(
            births=births, evaluations=evaluations, loaded=loaded
        )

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

    def renumber_robots(self, renumbering) -> None:
        """The per-robot arrays and every robot's local list."""
        super().renumber_robots(renumbering)
        self.lists.renumber_robots(renumbering)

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
            ).append(self._by_robot_id(np.array(rows, np.int64)))  # fmt: skip

    def _by_robot_id(self, rows: np.ndarray) -> np.ndarray:
        """Selection rows with each robot's id, not its slot: the file numbers
        robots as placed (`swarmkit.renumbering`)."""
        rows[:, 1] = self.run.world.robot_id[rows[:, 1]]
        return rows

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
            self.lists.flush()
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


@numba.njit(cache=True)
def _medea_step(step, rewards, senders, receivers, phase, deadline, store, listening,
                ended, ids, fitness, sender, gid, fit, fill, count, capacity, pending,
                added, added_rows, added_genomes, genomes, aside, last_fitness,
                generation, active, self_insemination, evaluation_steps, jitter, rng,
                counter, log, ev, ev_fitness, bo, bo_fitness, bo_genomes,
                bo_selections, children, select, select_args, mutate, mutate_args,
                load, load_args):  # fmt: skip
    """mEDEA's step kernel when the run defers events
    (`EmbodiedEvolution.step_kernel`): the quiet delivery
    (`deliver_quietly`), then, as `_transitions` and `_reproduce`, the
    evaluations that end (recorded in `ev`; the robots listen, or without
    a listening phase give birth at once, as vanilla EE's do) and the
    births at the end of listening phases: every selection first (from
    the lists as they are), then, robot by robot, the mutation, the new
    genome id, the next deadline and the controller's load (recorded in
    `bo`). Returns 1, or 0 having written nothing: a birth is left to
    Python when the robot's list is not all in its slots, is empty, or
    holds a genome that is neither a robot's current one nor among the
    entries added since the last `flush`; and a step whose events would
    overfill the record."""
    n = deadline.shape[0]
    ends = 0
    births = 0
    for r in range(n):
        if deadline[r] > step:
            continue
        if phase[r] == 0:
            ends += 1
            if listening > 0:  # it listens from now on
                continue
            # no listening phase (vanilla EE): it gives birth at once
        elif phase[r] != 1:
            return 0
        if aside[r] or fill[r] + self_insemination == 0:
            return 0
        for k in range(fill[r]):
            if (
                ids[sender[r, k]] != gid[r, k]
                and _added(added, added_rows, gid[r, k]) < 0
            ):
                return 0
        births += 1
    if log[0] + ends > ev.shape[0] or log[1] + births > bo.shape[0]:
        return 0
    if not deliver_quietly(rewards, senders, receivers, phase, store, ids, fitness,
                           sender, gid, fit, fill, count, capacity, pending, added,
                           added_rows, added_genomes, genomes):  # fmt: skip
        return 0
    if ends + births == 0:
        return 1
    born = np.empty(births, np.int64)
    b = 0
    for r in range(n):  # robots giving birth, before their deadline moves
        if deadline[r] <= step and (
            phase[r] == 1 or (phase[r] == 0 and listening <= 0)
        ):
            born[b] = r
            b += 1
    for r in range(n):  # `_end_evaluations`, then the robot listens
        if deadline[r] <= step and phase[r] == 0:
            e = log[0]
            ev[e, 0] = r
            ev[e, 1] = generation[r]
            ev[e, 2] = ids[r]
            ev[e, 3] = step
            ev_fitness[e] = fitness[r]
            log[0] = e + 1
            last_fitness[r] = fitness[r]
            generation[r] += 1
            if listening > 0:
                phase[r] = 1
                deadline[r] = step + listening
                active[r] = False
    if births == 0:
        return 1
    # the births (the kernels of the selection, variation and controller
    # are called here, not from a helper: a function passed on as a value
    # would keep numba from caching the fused call)
    order = np.empty(sender.shape[1], np.int64)
    values = np.empty(sender.shape[1] + 1)
    first = log[1]
    for j in range(born.shape[0]):  # the selections (`_reproduce`'s first loop)
        r = born[j]
        m = _by_sender(sender, fill, r, order)
        for i in range(m):
            values[i] = fit[r, order[i]]
        if self_insemination:
            values[m] = last_fitness[r]
        size = m + self_insemination
        pick, entrants = select(values, size, *select_args)
        if pick < m:
            k = order[pick]
            parent = gid[r, k]
            if ids[sender[r, k]] == parent:
                children[j] = genomes[sender[r, k]]
            else:  # the sender has a newer genome: the copy made on adding
                children[j] = added_genomes[_added(added, added_rows, parent)]
        else:
            parent = ids[r]
            children[j] = genomes[r]
        b = first + j
        bo[b, 0] = r
        bo[b, 2] = parent
        bo[b, 3] = step
        bo_fitness[b] = values[pick]
        bo_selections[b, 0] = step
        bo_selections[b, 1] = r
        bo_selections[b, 2] = generation[r]
        bo_selections[b, 3] = size
        bo_selections[b, 4] = entrants
    for j in range(born.shape[0]):  # the lists are emptied (`LocalLists.clear`)
        r = born[j]
        for k in range(fill[r]):
            sender[r, k] = -1
            gid[r, k] = -1
        fill[r] = 0
        count[r] = 0
    for j in range(born.shape[0]):
        mutate(children[j], *mutate_args)
    for j in range(born.shape[0]):
        r = born[j]
        b = first + j
        genomes[r] = children[j]
        bo_genomes[b] = children[j]
        ids[r] = counter[0]
        bo[b, 1] = counter[0]
        counter[0] += 1
        deadline[r] = step + max(1, evaluation_steps - rng.integers(0, jitter + 1))
        phase[r] = 0
        fitness[r] = 0.0
        active[r] = True
        load(r, genomes[r], *load_args)
    log[1] = first + born.shape[0]
    return 1


@numba.njit(cache=True)
def _added(added, added_rows, g):
    """The row of genome g among the entries added since `flush`, or -1."""
    for a in range(added[0]):
        if added_rows[a, 0] == g:
            return a
    return -1


def _event_rows(n: int) -> int:
    """Rows of each record of `_medea_step`'s events (a few per robot)."""
    return 2 * n + 64


@numba.njit(cache=True)
def _by_sender(sender, fill, r, order):
    """Robot r's slots in sender order (`LocalLists._current`), into
    `order`; returns their number."""
    m = fill[r]
    for k in range(m):
        j = k
        while j > 0 and sender[r, order[j - 1]] > sender[r, k]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = k
    return m
