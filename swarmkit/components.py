"""The component kinds and the contract each one fulfils.

A component is a class with three class attributes — `kind`, `name` and
`Params` (a frozen attrs class, see `swarmkit.params`) — and the methods of
its kind's base class below. Plugins return component classes from the
`swarmkit_register_components` hook. The engine builds each one as
`cls(params, rng)`, where `rng` is the component's own
`numpy.random.Generator`, then calls `setup(...)` once the world exists.

Every per-step method works on the whole swarm at once: arrays whose first
axis is the robot index. Per-robot Python belongs only in evolutionary
events (a robot ends an evaluation, a genome is accepted).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import attrs
import numba
import numpy as np

if TYPE_CHECKING:
    from .engine import Run
    from .kernels import Kernel
    from .world import World

#: Every kind, with the scenario table that configures it.
KINDS: dict[str, str] = {
    "world": "arena geometry, item layers, placement and collisions",
    "body": "robot body: count, radius, ray sensor geometry",
    "sensor": "reads the world into an (N, k) array",
    "actuator": "turns (N, k) controller outputs into robot commands",
    "controller": "genome family and its batched phenotype",
    "strategy": "the on-board evolutionary algorithm of every robot",
    "selection": "picks a parent from a local population",
    "variation": "mutates (or recombines) genomes",
    "task": "per-step rewards and task rules (e.g. item collection)",
    "communication": "which robots can send a genome to which, per step",
    "observer": "sees run events (start, samples, births, end)",
    "aggregate": "one number from a genome's lineage history of fitness values",
    "marker": "innovation markers for new genes (gene clocks, timestamps)",
}


@attrs.frozen
class NoParams:
    """Parameter class of a component without parameters."""


class Component:
    """Base of every component: a kind, a registered name and its parameters."""

    kind: ClassVar[str] = ""
    name: ClassVar[str] = ""
    Params: ClassVar[type] = NoParams
    #: Parameters a `[[schedule]]` may change during a run (top-level names).
    live_params: ClassVar[frozenset[str]] = frozenset()
    #: Attributes left out of checkpoints: what `setup` rebuilds identically
    #: and no step changes (static structures, caches whose contents never
    #: change a result).
    transient: ClassVar[frozenset[str]] = frozenset()
    #: What the measures this component samples mean: name -> (meaning,
    #: unit), written as the `meaning` and `unit` attributes of
    #: /samples/<name> (a measure without an entry gets a generic meaning).
    measure_meanings: ClassVar[dict[str, tuple[str, str]]] = {}
    #: Raised by a component that had to replace an array its `kernel()`
    #: passes (to grow it, say): the engine asks for its kernel again
    #: before the next step's pass.
    kernel_epoch: int = 0
    #: True for a component that treats robots differently by their index
    #: (roles or groups by index range). On a large grid the world numbers
    #: the robots it places in grid order (neighbours then sit near each
    #: other in memory), so robot 0 starts in the grid's first row; a run
    #: with a component that says True keeps the order the places were
    #: drawn in instead.
    robots_by_index: ClassVar[bool] = False
    #: The attributes holding this component's per-robot state (arrays whose
    #: first axis is the robot), which follow the robots when the engine
    #: renumbers them in grid order (`swarmkit.renumbering`; on a large
    #: grid). An empty set: no per-robot state. None (the default): not
    #: declared, and a run with this component is never renumbered.
    robot_rows: ClassVar[frozenset[str] | None] = None
    #: attributes whose values are robot indices (-1: none), mapped to the
    #: new numbers (a local list's senders, say)
    robot_values: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, params: Any, rng: np.random.Generator):
        self.params = params
        self.rng = rng

    def sample(self) -> dict[str, float]:
        """Measures to log with every sample (name -> value).

        Any component may sample measures: the engine asks every component
        whose class defines `sample` (the task and the strategy first, then
        the others in scenario order) and logs them as /samples/<name>.
        Names must be unique within a run; say what each means in
        `measure_meanings`.
        """
        return {}

    def checkpoint_state(self) -> dict[str, Any]:
        """The component's run state, as a tree of plain data (`swarmkit.state`).

        A checkpoint saves it at the end of a step; resuming calls
        `restore_state` on a freshly set-up component. The default is every
        attribute the class's code assigns (`swarmkit.state.assigned_names`)
        — arrays, numbers, text, generators (`self.rng` included), lists,
        tuples and dicts of these — except references (other components,
        the run, parameters, functions) and the names in `transient`. A
        component holding other objects overrides both methods (or gives
        those objects `checkpoint_state()` and `restore_state()`).
        """
        from .state import default_state

        return default_state(self, self.label())

    def restore_state(self, state: dict[str, Any]) -> None:
        """Put back a tree saved by `checkpoint_state()` (after `setup`).

        The default assigns each saved attribute, copying into the live
        arrays, dicts and lists in place so arrays shared with other
        components stay shared, and restoring generators' states.
        """
        from .state import default_restore

        default_restore(self, state, self.label())

    def renumber_robots(self, renumbering) -> None:
        """Move this component's per-robot state to the robots' new slots:
        the attributes named in `robot_rows` row by row, and the robot
        indices held in those named in `robot_values`
        (`swarmkit.renumbering.Renumbering`). Called between steps. A
        component with per-robot state elsewhere (in a helper object, in a
        list or dict by robot) extends this."""
        renumbering.rows(
            *(getattr(self, n, None) for n in sorted(self.robot_rows or ()))
        )
        renumbering.values(*(getattr(self, n, None) for n in sorted(self.robot_values)))

    def evaluation_started(self, robots: np.ndarray, step: int) -> None:
        """The evaluations of `robots` began at `step` (of the genome each now
        carries: the founders at step 0, then whenever the strategy says so —
        by default the robots born). Called for every component of the run
        that defines it, after the strategy's step; a task can reset what it
        counts per evaluation here."""

    def evaluation_ended(self, evaluations: Evaluations) -> None:
        """Evaluations that ended this step, as the strategy reports them
        (robots, generations, genome ids, fitness, step); called before the
        `evaluation_started` of the same step."""

    @classmethod
    def run_measures(cls, run) -> dict[str, float]:
        """This component's own per-run measures for `swarmkit report`
        (tasks and strategies of the scenario are asked).

        :param run: a `swarmkit.store.RunData` of a complete run.
        :return: name -> value; reported per condition (median, IQR) and
            compared with Mann–Whitney like the online measures.
        """
        return {}

    @classmethod
    def report_figures(cls, experiment, measures: dict, out) -> list:
        """Extra figures for `swarmkit report` (tasks and strategies are
        asked; matplotlib is installed).

        :param experiment: the `swarmkit.report.Experiment`.
        :param measures: condition -> measure name -> per-run values.
        :param out: the report folder; return the files written.
        """
        return []

    @classmethod
    def memory_estimate(cls, params: Any, n_robots: int) -> int:
        """Bytes this component will hold for `n_robots` robots (0: small).

        `swarmkit validate` adds these to the world's arrays and refuses a
        scenario that would not fit in memory; declare what grows fast (a
        strategy's N x N tables, say).
        """
        return 0

    def label(self) -> str:
        """How messages name this component: "task 'item-collection'"."""
        return f"{self.kind} '{self.name}'"

    def reconfigure(self, params: Any) -> None:
        """Take new parameters during a run (a `[[schedule]]` change).

        Only fields named in `live_params` ever differ from the current
        ones. The default stores them; a component that caches something
        derived from a live parameter overrides this to refresh it.
        """
        self.params = params

    @classmethod
    def describe(cls) -> str:
        """First line of the component's docstring."""
        doc = (cls.__doc__ or "").strip()
        return doc.splitlines()[0] if doc else ""


class Body(Component):
    """Robot body: `params` must have `count`, `radius`, `rays`, `ray_range`."""

    kind = "body"


class Sensor(Component):
    """Reads the world into `(N, width)` float readings each step.

    `setup(world)` is called once; afterwards `width` holds the number of
    columns. `read(world, out)` writes the current step's readings into
    `out`, an `(N, width)` view of the controller's input array (sensors
    appear in scenario order), so no per-step allocation is needed.
    """

    kind = "sensor"
    width: int = 0

    def setup(self, world: World) -> None:
        """Prepare for `world`; set `width`."""

    def labels(self) -> list[str]:
        """A short name per column, for network drawings (after `setup`)."""
        return [f"{self.name} {k}" for k in range(self.width)]

    def read(self, world: World, out: np.ndarray) -> None:
        """Write the `(N, width)` readings for the current step into `out`."""
        raise NotImplementedError

    def kernel(self, world: World) -> Kernel | None:
        """`read` for one robot, to join the fused pass (`swarmkit.Kernel`),
        or None (the default) to run `read` on the whole swarm."""
        return None


class Actuator(Component):
    """Applies `(N, width)` controller outputs (in [-1, 1]) to the robots."""

    kind = "actuator"
    width: int = 0

    def setup(self, world: World) -> None:
        """Prepare for `world`; set `width`."""

    def labels(self) -> list[str]:
        """A short name per output column, for network drawings."""
        return [f"{self.name} {k}" for k in range(self.width)]

    def apply(self, outputs: np.ndarray, world: World) -> None:
        """Write commands for this step (e.g. `world.command_speed`)."""
        raise NotImplementedError

    def kernel(self, world: World) -> Kernel | None:
        """`apply` for one robot, to join the fused pass (`swarmkit.Kernel`),
        or None (the default) to run `apply` on the whole swarm."""
        return None


class Controller(Component):
    """A genome family and its batched phenotype.

    After `setup`, `genome_size` is the genome length. `load(robots, genomes)`
    installs new genomes for some robots; `forward(inputs)` maps the whole
    swarm's `(N, n_inputs)` sensor readings to `(N, n_outputs)` in [-1, 1].
    """

    kind = "controller"
    genome_size: int = 0
    #: What its genomes are: "vector" (fixed-length float arrays,
    #: `random_genomes` returns `(n, genome_size)`; what mEDEA and FAEA
    #: vary) or "neat" (NEAT genomes, odNEAT). A strategy lists the
    #: families it accepts in `Strategy.genome_families`.
    genome_family: ClassVar[str] = "vector"

    def setup(self, n_robots: int, n_inputs: int, n_outputs: int) -> None:
        """Size the phenotype for the swarm; set `genome_size`."""
        raise NotImplementedError

    def random_genomes(self, n: int) -> np.ndarray:
        """`n` initial genomes, `(n, genome_size)`, drawn from `self.rng`."""
        raise NotImplementedError

    def load(self, robots: np.ndarray, genomes: np.ndarray) -> None:
        """Install `genomes[i]` as the controller of robot `robots[i]`."""
        raise NotImplementedError

    def load_kernel(self) -> Kernel | None:
        """`load` of one robot in compiled code, for a strategy's step
        kernel that gives birth (`Strategy.step_kernel`):
        ``function(robot, genome, *args)`` does what ``load([robot],
        genome[None])`` does (`genome` a 1-D float64 array). None (the
        default): births need Python."""
        return None

    def forward(self, inputs: np.ndarray) -> np.ndarray:
        """One control step for every robot."""
        raise NotImplementedError

    def kernel(self, world: World) -> Kernel | None:
        """`forward` for one robot, to join the fused pass
        (`swarmkit.Kernel`), or None (the default) to run `forward` on the
        whole swarm."""
        return None

    @classmethod
    def genome_graph(cls, values: np.ndarray, *, inputs=None, outputs=None,
                     params=None):  # fmt: skip
        """A stored genome (its run-file values) as a `networkx.DiGraph`.

        Nodes carry `kind` (bias, input, output, hidden) and `label`; edges
        `weight`, `enabled`, `recurrent`. `swarmkit network` and the viewer
        draw it. `inputs` and `outputs` are the run's sensor and actuator
        column labels (None for older run files), `params` the controller's
        parameters (None if they cannot be rebuilt); an implementation may
        take only `values`. Optional; the default says the family cannot be
        drawn.
        """
        raise NotImplementedError(
            f"controller '{cls.name}' does not describe its genomes as networks"
        )

    def evaluate(self, inputs: np.ndarray) -> np.ndarray:
        """Stateless outputs of every robot's network for a batch of inputs.

        `inputs` is `(N, S, n_inputs)`: S input vectors per robot, each
        evaluated from a fresh network state; returns `(N, S, n_outputs)`.
        Non-embodied tasks (regression) use it; optional for controllers.
        """
        raise NotImplementedError(
            f"controller '{self.name}' cannot evaluate input batches"
        )


class Selection(Component):
    """Chooses one entry of a local population from its fitness values."""

    kind = "selection"

    def select(self, fitness: np.ndarray) -> int:
        """Return the index of the selected entry (`fitness` is non-empty)."""
        raise NotImplementedError

    def entrants(self, n: int) -> int:
        """How many of `n` entries `select` compares by fitness (a
        tournament's size; 1 for a random pick). Strategies report the share
        of selections with at least two: below that, selection is random.
        The default, `n`, suits operators that look at every entry."""
        return n

    def select_kernel(self) -> Kernel | None:
        """`select` in compiled code, for a strategy's step kernel that
        gives birth (`Strategy.step_kernel`): ``function(fitness, m,
        *args)`` returns ``(select(fitness[:m]), entrants(m))``, drawing
        what `select` draws from the same generator (numba's
        `np.random.Generator` methods draw as NumPy's do). None (the
        default): births need Python."""
        return None


class Variation(Component):
    """Produces offspring genomes from parent genomes."""

    kind = "variation"

    def mutate(self, genomes: np.ndarray) -> np.ndarray:
        """Return mutated copies of the `(k, L)` parent genomes."""
        raise NotImplementedError

    def mutate_kernel(self) -> Kernel | None:
        """`mutate` of one genome in compiled code, for a strategy's step
        kernel that gives birth (`Strategy.step_kernel`):
        ``function(genome, *args)`` changes the 1-D float64 `genome` in
        place into what ``mutate(genome[None])[0]`` returns, with the same
        draws (genome after genome, as `mutate` of several rows draws).
        None (the default): births need Python."""
        return None


class Task(Component):
    """Per-step rewards and the task's rules.

    `step(world, active)` returns an `(N,)` float array of rewards; only
    robots with `active[i]` may act on the task (collect, ...). `sample()`
    returns the task's measures to log every `sample_every` steps, and
    `summary()` a few numbers for the end-of-run summary. The class methods
    `run_measures(run)` and `condition_measures(runs)` add the task's own
    measures to `swarmkit report`.
    """

    kind = "task"
    #: A non-embodied task (regression) sets the controller's (inputs,
    #: outputs) itself; the scenario then has no sensors and no actuators.
    controller_io: tuple[int, int] | None = None

    def setup(self, world: World) -> None:
        """Prepare for `world` (e.g. check it has an item layer)."""

    def attach(self, run: Run) -> None:
        """Called once every component exists (e.g. to use `run.controller`)."""

    def step(self, world: World, active: np.ndarray) -> np.ndarray:
        """Rewards of this step for every robot."""
        raise NotImplementedError

    def step_kernel(self, world: World) -> Kernel | None:
        """`step` for fused steps (`swarmkit.steps`): ``function(active,
        rewards, *args)`` does what `step(world, active)` does, writing
        every robot's reward into the (N,) array `rewards`, and returns
        True; or returns False having changed nothing, and the engine calls
        `step`. Asked at the start of fused steps and again after each step
        `step` ran (return the same object while nothing changed: it is
        compared by identity first); None (the default) means every step
        needs `step`."""
        return None

    def sample(self) -> dict[str, float]:
        """Measures logged at each sample (name -> value)."""
        return {}

    def summary(self) -> dict[str, float]:
        """Measures for the end-of-run summary (name -> value)."""
        return {}

    @classmethod
    def condition_measures(cls, runs: list) -> dict[str, float]:
        """Measures over all runs of one condition (e.g. between-run similarity)."""
        return {}


class Communication(Component):
    """Who can send a genome to whom this step, as `(senders, receivers)`."""

    kind = "communication"

    def setup(self, world: World) -> None:
        """Prepare for `world`."""

    def pairs(self, world: World) -> tuple[np.ndarray, np.ndarray]:
        """Two int arrays of equal length: sender and receiver indices."""
        raise NotImplementedError

    def kernel(self, world: World) -> Kernel | None:
        """`pairs(world)` for fused steps (`swarmkit.steps`):
        ``function(*args)`` returns the same (senders, receivers) arrays,
        from the state after the step's move. None (the default): pairs
        come from `pairs` only, and steps are not fused."""
        return None


@attrs.frozen
class Births:
    """Genomes born in one step (reported by a strategy), or in several
    (`steps`: a fused call's births, for an observer that takes batches)."""

    ids: np.ndarray  # (k,) int64 run-unique genome ids
    robots: np.ndarray  # (k,) int robot that created each genome
    parents: tuple[tuple[int, ...], ...]  # parent ids per genome ((), founders)
    genomes: tuple[np.ndarray, ...]  # the genomes, as numeric arrays
    step: int
    # fitness each first parent had when it was selected (NaN: founders); a
    # FAEA history is this value along the line of first parents
    parent_fitness: np.ndarray | None = None
    #: each genome's birth step, for births of several steps (rows in step
    #: order, `step` the last; see `by_step`); None: all at `step`
    steps: np.ndarray | None = None

    @classmethod
    def founders(cls, ids: np.ndarray, genomes) -> Births:
        """The births of a founding population: robot i gets genome i."""
        n = len(ids)
        return cls(np.array(ids, copy=True), np.arange(n), ((),) * n, tuple(genomes), 0)


@attrs.frozen
class Evaluations:
    """Evaluations that ended in one step (reported by a strategy), or in
    several (`steps`, as `Births`)."""

    robots: np.ndarray  # (k,) int
    generations: np.ndarray  # (k,) int, 0-based per robot
    genome_ids: np.ndarray  # (k,) int64
    fitness: np.ndarray  # (k,) float
    step: int
    #: each evaluation's end step when they span several (as `Births.steps`)
    steps: np.ndarray | None = None


#: what a strategy's step kernel returns for a step it did that has events
#: (`Strategy.step_kernel`)
STEP_EVENTS = 2


@attrs.frozen
class StrategyEvents:
    """What a strategy step changed: births, evaluations, new controllers."""

    births: Births | None = None
    evaluations: Evaluations | None = None
    loaded: np.ndarray | None = None  # robots whose genome changed
    #: robots whose evaluation began this step; None: the robots born (a
    #: strategy that evaluates a genome again without a birth says so here)
    started: np.ndarray | None = None


def _runs(steps: np.ndarray) -> list[tuple[int, int, int]]:
    """(step, start, end) of each run of one value in `steps` (sorted)."""
    if not len(steps):
        return []
    cut = np.flatnonzero(np.diff(steps)) + 1
    starts = [0, *cut.tolist()]
    ends = [*cut.tolist(), len(steps)]
    return [(int(steps[a]), a, b) for a, b in zip(starts, ends, strict=True)]


def _cut(record, rows, step: int, steps: np.ndarray | None):
    """`record` (Births or Evaluations) with only `rows` (a slice or an
    index array) of each field, at `step`, with `steps`."""

    def cut(value):
        if value is None:
            return None
        if isinstance(value, tuple):
            return (
                value[rows]
                if isinstance(rows, slice)
                else tuple(value[j] for j in rows)
            )
        return value[rows]

    fields = {
        f.name: cut(getattr(record, f.name))
        for f in attrs.fields(type(record))
        if f.name not in ("step", "steps")
    }
    return type(record)(**fields, step=step, steps=steps)


def _joined(pairs: list, last: int):
    """The (step, record) `pairs` (all Births or all Evaluations) as one
    record at `last`, each row with its step, rows sorted by step."""
    kind = type(pairs[0][1])
    sizes = [len(getattr(r, attrs.fields(kind)[0].name)) for _, r in pairs]
    fields = {}
    for f in attrs.fields(kind):
        if f.name in ("step", "steps"):
            continue
        values = [getattr(r, f.name) for _, r in pairs]
        if all(v is None for v in values):
            fields[f.name] = None
        elif isinstance(values[0], tuple):
            fields[f.name] = sum((tuple(v) for v in values), ())
        else:  # an optional array some records lack (parent fitness): NaN
            fields[f.name] = np.concatenate([
                np.full(n, np.nan) if v is None else np.asarray(v)
                for v, n in zip(values, sizes, strict=True)
            ])  # fmt: skip
    steps = np.concatenate([
        r.steps if r.steps is not None else np.full(n, t, np.int64)
        for (t, r), n in zip(pairs, sizes, strict=True)
    ])  # fmt: skip
    joined = kind(**fields, step=last, steps=steps)
    if np.any(np.diff(steps) < 0):
        k = np.argsort(steps, kind="stable")
        joined = _cut(joined, k, last, steps[k])
    return joined


def by_step(
    events: list[tuple[int, StrategyEvents]],
) -> list[tuple[int, StrategyEvents]]:
    """`events` with each of several steps (`Births.steps`,
    `Evaluations.steps`) split into one per step, all in step order: what
    an observer that takes no batches is given."""
    out: list[tuple[int, StrategyEvents]] = []
    for step, ev in events:
        records = {"births": ev.births, "evaluations": ev.evaluations}
        if all(r is None or r.steps is None for r in records.values()):
            out.append((step, ev))
            continue
        parts: dict[int, dict] = {}
        for name, r in records.items():
            if r is None:
                continue
            rows = len(getattr(r, attrs.fields(type(r))[0].name))
            runs = _runs(r.steps) if r.steps is not None else [(step, 0, rows)]
            for t, a, z in runs:
                parts.setdefault(t, {})[name] = _cut(r, slice(a, z), t, None)
        for t in sorted(parts):
            births = parts[t].get("births")
            out.append((t, StrategyEvents(
                births=births, evaluations=parts[t].get("evaluations"),
                loaded=None if births is None else births.robots,
            )))  # fmt: skip
    out.sort(key=lambda pair: pair[0])  # stable: a step's events keep their order
    return out


def batched(events: list[tuple[int, StrategyEvents]]) -> StrategyEvents:
    """One record of births and one of evaluations for all of `events`
    (rows in step order, each with its step in `steps`): what an observer
    that takes batches is given (`Run.batch_events`)."""
    last = max((t for t, _ in events), default=0)
    births = [(t, ev.births) for t, ev in events
              if ev.births is not None and len(ev.births.ids)]  # fmt: skip
    ended = [(t, ev.evaluations) for t, ev in events
             if ev.evaluations is not None and len(ev.evaluations.robots)]  # fmt: skip
    b = _joined(births, last) if births else None
    e = _joined(ended, last) if ended else None
    return StrategyEvents(
        births=b, evaluations=e, loaded=None if b is None else b.robots
    )


class Strategy(Component):
    """The on-board evolutionary algorithm of every robot.

    `setup(run)` receives the run (world, controller, selection, variation,
    genome-id allocator) and returns the founders' births. Each step,
    `step(step, rewards, senders, receivers)` gets the task rewards and the
    communication pairs; it decides who transmits and who stores, and
    returns a `StrategyEvents`. `active` is the `(N,)` mask of robots whose
    controller drives them this step (others stand still and do not act on
    the task); `genome_ids` the `(N,)` ids of the genomes the robots carry
    (the final population, at the end of a run).
    """

    kind = "strategy"
    #: The controller genome families this strategy can evolve (see
    #: `Controller.genome_family`); `validate` refuses other controllers.
    genome_families: ClassVar[frozenset[str]] = frozenset({"vector"})
    active: np.ndarray
    genome_ids: np.ndarray
    #: Generations every robot has completed (None: the strategy has no
    #: generations); `[[schedule]]` entries with unit "generations" use it.
    generations_completed: int | None = None

    @property
    def current_fitness(self) -> np.ndarray | None:
        """`(N,)` each robot's fitness so far in its current evaluation
        (what a recording shows), or None if the strategy has no such
        value."""
        return None

    def setup(self, run: Run) -> StrategyEvents:
        """Create the founders; return their births."""
        raise NotImplementedError

    def step(
        self,
        step: int,
        rewards: np.ndarray,
        senders: np.ndarray,
        receivers: np.ndarray,
    ) -> StrategyEvents:
        """Advance every robot's algorithm by one step."""
        raise NotImplementedError

    def step_kernel(self) -> Kernel | None:
        """`step`, for fused steps (`swarmkit.steps`): ``function(step,
        rewards, senders, receivers, *args)`` does what `step(step,
        rewards, senders, receivers)` does and returns

        - 1 (or True) when the step is done and the next may follow in the
          call: a step without events (no births, evaluations or loads;
          `active` unchanged), or, when the run defers events
          (`Run.defer_events`), one whose events it recorded, `active`
          updated in place (robots that start or stop evaluating move or
          stand still from the next step on);
        - `STEP_EVENTS` (2) when the step is done, had events it recorded,
          and the run does not defer them: the call ends after this step;
        - 0 (or False) having changed nothing: the engine calls `step`.

        After every call the engine emits what `kernel_events` returns, as
        it would emit `step`'s events. The kernel is asked for at the
        start of fused steps and again after each step that ran in Python
        or had events (return the same object while nothing changed); None
        (the default) means every step needs `step`."""
        return None

    def kernel_events(self, step: int) -> list[tuple[int, StrategyEvents]]:
        """The events the step kernel recorded since the last call, as
        (step, events) in step order; `step` is the last step the call did.
        A record may hold the rows of several steps (`Births.steps`,
        `Evaluations.steps`, rows in step order; its pair's step the last):
        the engine splits it by step (`by_step`) for observers that take
        no batches. Bring the Python side (masks, counters) up to date
        here. The default: none."""
        return []

    def sample(self) -> dict[str, float]:
        """Strategy measures logged with every sample (name -> value).

        A `swarm_fitness` measure replaces the per-generation sum of
        evaluations as the run's swarm fitness (odNEAT: eq. 7.4, the mean
        over robots of their current fitness).
        """
        return {}


class Observer(Component):
    """Sees run events: an object whose methods are `@hookimpl` hooks.

    The engine registers each scenario observer with the run's plugin
    manager, so it receives every hook of `swarmkit.hookspecs` it marks
    `@swarmkit.hookimpl` (`swarmkit_run_start`, `swarmkit_sample`,
    `swarmkit_births`, `swarmkit_evaluations`, `swarmkit_schedule`,
    `swarmkit_checkpoint`, `swarmkit_run_end`). It writes its own datasets
    through `run.output` and may add sample measures with `sample()`, as
    any component.
    """

    kind = "observer"


class Aggregate(Component):
    """Turns lineage histories (ancestors' fitness, oldest first) into values.

    `aggregate(histories)` gets a list of 1-D arrays (possibly empty) and
    returns one float per history; an empty history gives NaN (the
    strategy then uses the current fitness, notes §5.2).
    """

    kind = "aggregate"

    def aggregate(self, histories: list[np.ndarray]) -> np.ndarray:
        """One value per history; NaN for an empty one."""
        raise NotImplementedError


class Marker(Component):
    """Issues innovation markers for new genes (NEAT, odNEAT; notes §4).

    A marker is an int64 whose order is the innovation order; equal markers
    mean the same gene. `setup(n_robots, n_initial_nodes, n_initial_links)`
    is called once (the shared initial genes use markers 1..n with robot
    -1); `new_node(robot, step)` and `new_link(robot, step)` issue one
    marker each; `receive(receivers, senders)` is called for every genome
    message of a step, accepted or not (Gene Clocks merge counters there).
    """

    kind = "marker"

    def setup(self, n_robots: int, n_initial_nodes: int, n_initial_links: int):
        """Prepare the clocks of `n_robots` robots."""

    def new_node(self, robot: int, step: int) -> int:
        """A marker for a node gene created by `robot` at `step`."""
        raise NotImplementedError

    def new_link(self, robot: int, step: int) -> int:
        """A marker for a link gene created by `robot` at `step`."""
        raise NotImplementedError

    def receive(self, receivers: np.ndarray, senders: np.ndarray) -> None:
        """Messages from `senders[i]` reached `receivers[i]` this step."""

    def receive_kernel(self) -> Kernel | None:
        """`receive` for a strategy's step kernel (`swarmkit.steps`):
        ``function(receivers, senders, *args)`` does what `receive` does.
        The default: a kernel that does nothing for a marker that keeps
        `receive` as it is (nothing to do), else None (a strategy then
        runs every step that delivers a message in Python)."""
        if type(self).receive is not Marker.receive:
            return None
        from .kernels import Kernel

        return Kernel(_receive_nothing, ())


@numba.njit(cache=True)
def _receive_nothing(receivers, senders):
    """The receive kernel of a marker with nothing to do on reception."""


BASES: dict[str, type[Component]] = {
    "world": Component,
    "body": Body,
    "sensor": Sensor,
    "actuator": Actuator,
    "controller": Controller,
    "strategy": Strategy,
    "selection": Selection,
    "variation": Variation,
    "task": Task,
    "communication": Communication,
    "observer": Observer,
    "aggregate": Aggregate,
    "marker": Marker,
}
