"""The step loop: sense, control, act, physics, task, communicate, evolve, record.

`Run` builds every component of a validated scenario with its own random
generator, then steps the whole swarm at once. Run events go to the plugin
manager's hooks (`swarmkit.hookspecs`); the engine knows nothing of files
or displays — the HDF5 store and the progress bar are observers.
"""

from __future__ import annotations

import os
import time
import zlib
from collections.abc import Iterable

import attrs
import numpy as np

from .components import StrategyEvents, batched, by_step
from .feasibility import component_specs
from .interrupts import InterruptState, deferred_signals
from .kernels import ControlStep
from .params import ComponentSpec
from .plugins import register_observer
from .renumbering import interval as renumber_interval
from .renumbering import renumber
from .scenario import Scenario
from .schedule import Scheduler, evolve_path
from .state import CheckpointError, check_tree, expand
from .steps import FusedSteps, steps_enabled, steps_if_compiled, steps_per_call


class ComponentFailed(Exception):
    """A component raised during a run (wraps the original exception)."""

    def __init__(self, component: str, exc: BaseException, role: str | None = None):
        self.component = component
        self.original = exc
        self.role = role  # the scenario table ("task", "sensors[0]"), if known
        super().__init__(f"{component}: {type(exc).__name__}: {exc}")


def _label(spec: ComponentSpec, role: str) -> str:
    plugin = f", plugin '{spec.plugin}'" if spec.plugin else ""
    return f"{role} '{spec.type}'{plugin}"


class Run:
    """One run of a scenario: the components, the swarm, the event hooks.

    Attributes a component or observer may use: `scenario` (the validated
    `Scenario`), `seed`, `steps` (planned), `step` (completed so far),
    `n_robots`, `world`, `sensors`, `actuators`, `controller`, `task`,
    `strategy`, `path` (the run
    file, or None), `wall_time` (seconds spent stepping, over every
    resumption), `resumed_from` (the step a resumed run started from, or
    None), `output` (the run file's route for observers' own datasets, a
    `swarmkit.store.output.RunOutput`, set when the run has a run file;
    None otherwise).

    Services for observers: `call_every(steps, fn)` calls `fn(run, step)`
    at the end of every `steps`-th step (after the sample and the schedule,
    before a checkpoint) — the way to record something periodically
    without a hook that fires every step.

    :param resume: a `swarmkit.store.checkpoint.Checkpoint` to resume from:
        the run is set up as usual, then every component's state and the
        engine's counters are restored, and stepping goes on from there.
    """

    _not_state = True  # components holding the run do not save it

    def __init__(
        self,
        scenario: Scenario,
        *,
        path=None,
        observers: Iterable[object] = (),
        resume=None,
    ):
        self.scenario = scenario
        self.seed = scenario.meta.seed
        self.steps = scenario.meta.steps
        self.sample_every = scenario.meta.sample_every
        self.checkpoint_every = scenario.meta.checkpoint_every
        self.path = path
        self.step = 0
        self.wall_time = 0.0
        self._wall_before = 0.0
        self._resume = resume
        self.resumed_from: int | None = None
        self.output = None
        self._periodic: list[list] = []  # [next step, every, fn]
        self.genomes_born = 0
        self.status = "created"
        self.pm = scenario.registry.pm
        #: the next genome id, as a (1,) int64 array a step kernel that
        #: gives birth takes its ids from (and advances)
        self.genome_counter = np.zeros(1, np.int64)
        #: whether a strategy's step kernel may do steps with births and
        #: evaluations and go on, its events emitted after the call, each
        #: with `step` at its step but the world some steps later: set when
        #: fused steps start, true when every observer of those events
        #: accepts that (see `Strategy.step_kernel`)
        self.defer_events = False
        #: whether those events come as one batch per fused call (records
        #: with per-row `steps`, `step` the call's last): when events are
        #: deferred and every observer of them says it takes batches
        #: (`accepts_event_batches`) and ``SWARMKIT_BATCH_EVENTS`` is not 0
        self.batch_events = False
        self._observers = list(observers)
        setup = scenario.setup
        self.body = setup.robot.params
        self.n_robots = int(self.body.count)
        #: robots sit in other slots than their ids (`swarmkit.renumbering`)
        self._renumbered = False
        self._labels: dict[str, str] = {}
        #: every component built so far, by role ("task", "sensors[0]", ...)
        self.components: dict[str, object] = {}
        self._interrupt = InterruptState()  # Ctrl-C: stop at the next step

    # -- services for components -----------------------------------------------
    def rng(self, role: str) -> np.random.Generator:
        """The generator of the component at `role` (e.g. "evolution.selection").

        Derived from the root seed and the role's name, so adding a component
        never changes the random stream of another.
        """
        key = zlib.crc32(role.encode())
        return np.random.default_rng(
            np.random.SeedSequence(self.seed, spawn_key=(key,))
        )

    def build(self, spec: ComponentSpec, role: str):
        """Instantiate the component `spec` for `role` with its own generator."""
        cls = self.scenario.registry.get(spec.kind, spec.type).cls
        self._labels[role] = _label(spec, role)
        built = cls(spec.params, self.rng(role))
        self.components[role] = built
        return built

    def call_every(self, steps: int, fn) -> None:
        """Call `fn(run, step)` at the end of every `steps`-th step.

        Register it in `swarmkit_run_start` (also when a run resumes: the
        calls go on at the same steps). The calls fall on multiples of
        `steps`, counted from step 0.
        """
        steps = int(steps)
        if steps < 1:
            raise ValueError(f"call_every needs steps >= 1; got {steps}")
        first = (self.step // steps + 1) * steps
        self._periodic.append([first, steps, fn])

    def _call_periodic(self) -> None:
        for entry in self._periodic:
            if self.step >= entry[0]:
                entry[2](self, self.step)
                entry[0] += entry[1]

    def new_genome_ids(self, k: int) -> np.ndarray:
        """`k` fresh run-unique genome ids (int64)."""
        first = int(self.genome_counter[0])
        ids = np.arange(first, first + k, dtype=np.int64)
        self.genome_counter[0] = first + k
        return ids

    # -- set-up ---------------------------------------------------------------
    def _setup(self) -> None:
        setup = self.scenario.setup
        for obs in self._observers:  # first, so they see a failing set-up too
            register_observer(self.pm, obs)
        self.world = self._guard("world", self.build, setup.world, "world")
        self._guard("world", self.world.setup, self.n_robots, self.body)
        self.sensors = []
        for i, spec in enumerate(setup.sensors):
            role = f"sensors[{i}]"
            sensor = self.build(spec, role)
            self._guard(role, sensor.setup, self.world)
            self.sensors.append(sensor)
        self.actuators = []
        for i, spec in enumerate(setup.actuators):
            role = f"actuators[{i}]"
            actuator = self.build(spec, role)
            self._guard(role, actuator.setup, self.world)
            self.actuators.append(actuator)
        if self._robots_by_index():
            self.world.numbers_in_grid_order = False
        self._guard("world", self.world.reset)
        self.task = self.build(setup.task, "task")
        self._guard("task", self.task.setup, self.world)
        n_inputs, n_outputs = self._controller_io()
        #: the controller's input and output widths (sensors', actuators' sum)
        self.n_inputs, self.n_outputs = n_inputs, n_outputs
        widths = [s.width for s in self.sensors]
        self._slices = np.cumsum([0, *widths])
        self._inputs = np.zeros((self.n_robots, int(self._slices[-1])))
        self._views = [
            self._inputs[:, a:b]
            for a, b in zip(self._slices[:-1], self._slices[1:], strict=True)
        ]
        self.controller = self.build(setup.controller, "controller")
        self._guard(
            "controller",
            self.controller.setup,
            self.n_robots,
            n_inputs,
            n_outputs,
        )
        edges = np.cumsum([0, *(a.width for a in self.actuators)])
        # one actuator takes the whole output array (no slicing per step)
        self._out_slices = [
            slice(None) if len(self.actuators) == 1 else slice(int(a), int(b))
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        ]
        self.communication = self.build(setup.communication, "communication")
        self._guard("communication", self.communication.setup, self.world)
        self.strategy = self.build(setup.evolution, "evolution")
        specs = [("record", setup.record)]
        specs += [(f"observers[{i}]", s) for i, s in enumerate(setup.observers)]
        for role, spec in specs:
            obs = self.build(spec, role)
            self._observers.append(obs)
            register_observer(self.pm, obs)
        founders = self._guard("evolution", self.strategy.setup, self)
        self._guard("task", self.task.attach, self)
        self._scheduler = self._guard("schedule", self._check_schedule)
        self._schedule_applied: dict[str, list[int]] = {}
        if self.checkpoint_every:
            for role in self.components:
                self._guard(role, self._check_checkpointable, role)
        self._listeners = _evaluation_listeners(self.components.items())
        self._samplers = _samplers(self.components)
        if self._resume is None:
            self._emit(founders)
        else:
            self._restore(self._resume)
        # after any restore: kernels hold the components' current arrays
        self._control = self._guard("control", ControlStep, self.world,
            self.sensors, self.controller, self.actuators, self._inputs,
            self._views, self._out_slices, n_outputs)  # fmt: skip

    def _robots_by_index(self) -> bool:
        """Whether a component of the scenario treats robots by index."""
        registry = self.scenario.registry
        return any(
            registry.get(spec.kind, spec.type).cls.robots_by_index
            for _, spec in component_specs(self.scenario.setup)
        )

    def _check_checkpointable(self, role: str) -> None:
        try:
            check_tree(self.components[role].checkpoint_state(), self._labels[role])
        except CheckpointError as exc:
            raise CheckpointError(
                f"{exc} Or set scenario.checkpoint_every = 0 to run without "
                f"checkpoints."
            ) from None

    # -- checkpoints --------------------------------------------------------------
    def checkpoint_state(self) -> dict:
        """The whole simulation state at the end of the current step.

        `{"engine": counters, "components": {role: state tree}}`; trees hold
        live arrays, so write them out before the next step.
        """
        engine = {
            "step": self.step,
            "next_id": int(self.genome_counter[0]),
            "genomes_born": self.genomes_born,
            "wall_time": float(self.wall_time),
            "schedule_applied": dict(self._schedule_applied),
        }
        if self._scheduler is not None:
            engine["scheduler"] = self._scheduler.state()
        return {
            "engine": engine,
            "components": {
                role: expand(c.checkpoint_state())
                for role, c in self.components.items()
            },
        }

    def _restore(self, checkpoint) -> None:
        state = checkpoint.state
        engine = state["engine"]
        saved = state["components"]
        if set(saved) != set(self.components):
            raise ComponentFailed(
                "checkpoint",
                CheckpointError(
                    f"{checkpoint.path} holds the state of "
                    f"{', '.join(sorted(saved))} but this run has "
                    f"{', '.join(sorted(self.components))}"
                ),
            )
        if self._scheduler is not None:
            self._guard("schedule", self._scheduler.restore, engine["scheduler"])
            entries = self.scenario.schedule
            for key, (i, j, k) in engine["schedule_applied"].items():
                change = entries[i].changes[j]
                self._guard("schedule", self._reconfigure, change, k)
                self._schedule_applied[key] = [i, j, k]
        for role, component in self.components.items():
            self._guard(role, component.restore_state, saved[role])
        ids = self.world.robot_id
        self._renumbered = not np.array_equal(ids, np.arange(len(ids)))
        self.step = int(engine["step"])
        self.genome_counter[0] = int(engine["next_id"])
        self.genomes_born = int(engine["genomes_born"])
        self._wall_before = float(engine["wall_time"])
        self.wall_time = self._wall_before
        self.resumed_from = self.step

    def _checkpoint(self) -> None:
        if self.checkpoint_every:
            self.pm.hook.swarmkit_checkpoint(run=self, step=self.step)

    def io_labels(self) -> tuple[list[str], list[str]]:
        """A label per controller input and output (the sensors' and
        actuators' `labels()`, or generic ones when the task drives the
        controller itself); for drawing networks."""
        n_in, n_out = self._controller_io()
        if self.task.controller_io is not None:
            return [f"input {k}" for k in range(n_in)], [
                f"output {k}" for k in range(n_out)
            ]
        inputs = [label for s in self.sensors for label in s.labels()]
        outputs = [label for a in self.actuators for label in a.labels()]
        return inputs, outputs

    def _controller_io(self) -> tuple[int, int]:
        io = self.task.controller_io
        inputs = sum(s.width for s in self.sensors)
        outputs = sum(a.width for a in self.actuators)
        if io is None:
            return inputs, outputs
        if self.sensors or self.actuators:
            raise ComponentFailed(
                self._labels["task"],
                ValueError(
                    "this task drives the controller itself "
                    f"({io[0]} inputs, {io[1]} outputs): the scenario must have no "
                    "sensors and no actuators (write `sensors = []` and "
                    "`actuators = []` before the first table)"
                ),
            )
        return io

    def _check_schedule(self) -> Scheduler | None:
        entries = self.scenario.schedule
        if not entries:
            return None
        for entry in entries:
            for change in entry.changes:
                if change.role not in self.components:
                    raise ValueError(
                        f"schedule key {change.key}: no component was built "
                        f"for {change.role}"
                    )
        scheduler = Scheduler(entries)
        self._change_index = {
            id(ch): (i, j)
            for i, entry in enumerate(entries)
            for j, ch in enumerate(entry.changes)
        }
        if scheduler.by_generation and self.strategy.generations_completed is None:
            raise ValueError(
                f"strategy '{self.strategy.name}' does not count generations: "
                'use unit = "steps" in [[schedule]]'
            )
        return scheduler

    def _apply_schedule(self) -> None:
        scheduler = self._scheduler
        changes = scheduler.due(self.step, self.strategy.generations_completed)
        if not changes:
            return
        applied = {}
        for change, k in changes:
            self._reconfigure(change, k)
            applied[change.key] = change.raw[k]
            self._schedule_applied[change.key] = [*self._change_index[id(change)], k]
        self.pm.hook.swarmkit_schedule(run=self, step=self.step, changes=applied)

    def _reconfigure(self, change, k: int) -> None:
        component = self.components[change.role]
        component.reconfigure(
            evolve_path(component.params, change.path, change.values[k])
        )

    def _guard(self, role: str, fn, *args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (KeyboardInterrupt, ComponentFailed):
            raise
        except Exception as exc:
            raise ComponentFailed(self._labels.get(role, role), exc, role) from exc

    def _events_deferrable(self, by_generation: bool) -> bool:
        """Whether fused steps may record births and evaluations and emit
        them after the call (`defer_events`): every observer of them
        accepts that (`accepts_deferred_events`), no component listens
        to evaluations, no change waits for a generation count, and
        ``SWARMKIT_DEFER_EVENTS`` is not 0."""
        if self._listeners or by_generation:
            return False
        return self._observers_take("accepts_deferred_events", "SWARMKIT_DEFER_EVENTS")

    def _observers_take(self, flag: str, variable: str) -> bool:
        """Whether every observer of births and evaluations sets `flag`
        (and the environment `variable` is not 0)."""
        if os.environ.get(variable, "") == "0":
            return False
        hooks = (self.pm.hook.swarmkit_births, self.pm.hook.swarmkit_evaluations)
        return all(
            getattr(impl.plugin, flag, False)
            for hook in hooks
            for impl in hook.get_hookimpls()
        )

    def _emit(self, events: StrategyEvents) -> None:
        # observers see robot ids, components slots (swarmkit.renumbering)
        ids = self.world.robot_id if self._renumbered else None
        if events.births is not None and len(events.births.ids):
            self.genomes_born += len(events.births.ids)
            births = events.births
            if ids is not None:
                births = attrs.evolve(births, robots=ids[births.robots])
            self.pm.hook.swarmkit_births(run=self, births=births)
        ended = events.evaluations
        if ended is not None and len(ended.robots):
            seen = ended
            if ids is not None:
                seen = attrs.evolve(ended, robots=ids[ended.robots])
            self.pm.hook.swarmkit_evaluations(run=self, evaluations=seen)
        if not self._listeners:
            return
        started = events.started
        if started is None and events.births is not None:
            started = events.births.robots
        for role, component in self._listeners:
            if ended is not None and len(ended.robots):
                self._guard(role, component.evaluation_ended, ended)
            if started is not None and len(started):
                self._guard(role, component.evaluation_started, started, self.step)

    # -- the loop -------------------------------------------------------------
    def execute(self) -> str:
        """Run to the end; return the status ("complete", "failed", "interrupted").

        A component that raises ends the run with status "failed" (the
        exception is re-raised as `ComponentFailed` after the observers have
        closed); Ctrl-C, SIGTERM or SIGHUP end it with "interrupted" at the
        end of a step, after a checkpoint, and re-raise KeyboardInterrupt.
        `swarmkit_run_end` always fires once the run started.
        """
        started = False
        error = None
        with deferred_signals() as interrupt:
            self._interrupt = interrupt
            interrupt.immediate = True  # during set-up, Ctrl-C stops at once
            try:
                self._setup()
                interrupt.immediate = False
                self.status = "running"
                self._start_fired = True
                self._guard("observers", self.pm.hook.swarmkit_run_start, run=self)
                started = True
                self._loop()
                self.status = "complete"
            except KeyboardInterrupt:
                self.status = "interrupted"
                raise
            except ComponentFailed as exc:
                self.status = "failed"
                error = str(exc)
                raise
            finally:
                if started or self.status in ("failed", "interrupted"):
                    self._end(error, started)
        return self.status

    def _end(self, error, started) -> None:
        if not started and not getattr(self, "_start_fired", False):
            # set-up failed: observers still get a start, to record the failure
            self.pm.hook.swarmkit_run_start(run=self)
        try:
            self.pm.hook.swarmkit_run_end(run=self, status=self.status, error=error)
        finally:
            for obs in self._observers:
                if self.pm.is_registered(obs):
                    self.pm.unregister(obs)

    def _loop(self) -> None:
        world, control = self.world, self._control
        task, comm, strategy = self.task, self.communication, self.strategy
        respawn = world.item_respawn_delay > 0
        scheduler = self._scheduler
        by_generation = scheduler is not None and scheduler.by_generation
        next_change = scheduler.next_step if scheduler is not None else float("inf")
        generations = strategy.generations_completed
        role = "world"
        every = self.checkpoint_every
        # not after the last step: the run completes there
        next_checkpoint = (self.step // every + 1) * every if every else self.steps
        periodic = self._periodic
        next_call = min((e[0] for e in periodic), default=float("inf"))
        # robots renumbered in grid order (a large grid), after a step's
        # observers and before its checkpoint, so a resumed run has them;
        # not after the last step (nothing follows it)
        renumber_every = renumber_interval(self)
        world.robots_renumbered(bool(renumber_every))
        next_renumber = (
            (self.step // renumber_every + 1) * renumber_every
            if renumber_every
            else float("inf")
        )
        sample_every = self.sample_every
        # quiet steps run many per call (swarmkit.steps); a step on which
        # the engine acts (sample, change, call, checkpoint) ends a call
        fused = None
        left = self.steps - self.step
        if not respawn and (steps_enabled(left) or steps_if_compiled(left)):
            self.defer_events = self._events_deferrable(by_generation)
            self.batch_events = self.defer_events and self._observers_take(
                "accepts_event_batches", "SWARMKIT_BATCH_EVENTS"
            )
            fused = FusedSteps(world, control, task, comm, strategy, self._labels,
                               compile_new=steps_enabled(left))  # fmt: skip
            per_call = steps_per_call(self.n_robots)
        t0 = time.perf_counter() - self._wall_before
        t = self.step
        try:
            while t < self.steps:
                if self._interrupt.requested:
                    role = "observers"
                    self.wall_time = time.perf_counter() - t0
                    self._checkpoint()  # the last step is whole: resume here
                    raise KeyboardInterrupt
                role = "world"
                if respawn:
                    world.respawn_items()
                active = strategy.active  # inactive robots stand still
                moved = False  # the pass and move of step t + 1 are done
                # the mask the sample counts is the one its step began with
                sample_at = min(self.steps, (t // sample_every + 1) * sample_every)
                if t + 1 == sample_at:
                    sampled = active.copy()
                if fused is not None and fused.ready:
                    stop = min(sample_at, next_checkpoint, next_change, next_call,
                               next_renumber)  # fmt: skip
                    k = min(int(stop) - t, per_call)
                    role = "fused"
                    # a sampled step runs alone: a kernel may change `active`
                    # in place, and the sample counts the mask it began with
                    if k > 1 and t + k == sample_at:
                        k -= 1
                    q, moved, rewards, events = fused.run(t, k, active)
                    t += q
                    if events:  # each at its step (the world is at step t)
                        role = "observers"
                        if self.batch_events:  # all at once, at step t
                            self.step = t
                            # one record is a batch already (or one step's)
                            one = len(events) == 1
                            self._emit(events[0][1] if one else batched(events))
                        else:
                            for self.step, ev in by_step(events):
                                self._emit(ev)
                        self.step = t
                        role = "fused"
                        fused.after_step()
                if moved or fused is None or not fused.ready:
                    if not moved:
                        role = "control"  # sensing, control, actuation
                        control.run()
                        role = "world"
                        world.move(active)
                        rewards = None
                    if rewards is None:  # else the task's kernel did the task
                        role = "task"
                        rewards = task.step(world, active)
                    role = "communication"
                    senders, receivers = comm.pairs(world)
                    role = "evolution"
                    events = strategy.step(t + 1, rewards, senders, receivers)
                    t += 1
                    self.step = t
                    role = "observers"
                    if (
                        events.births is not None
                        or events.evaluations is not None
                        or events.started is not None
                    ):
                        self._emit(events)
                    if fused is not None:
                        role = "fused"
                        fused.after_step()
                self.step = t
                role = "observers"
                if t % sample_every == 0 or t == self.steps:
                    self.wall_time = time.perf_counter() - t0
                    self._sample(sampled)
                if t >= next_change or (
                    by_generation and strategy.generations_completed != generations
                ):  # after the sample: it describes the step just taken
                    role = "schedule"
                    self._apply_schedule()
                    control.refresh()  # kernels carry parameters
                    if fused is not None:
                        fused.refresh()
                    next_change = scheduler.next_step
                    generations = strategy.generations_completed
                if t >= next_call:
                    role = "observers"
                    self._call_periodic()
                    next_call = min(e[0] for e in periodic)
                if t >= next_renumber and t < self.steps:  # as the checkpoint
                    role = "renumbering"
                    if renumber(self):
                        self._renumbered = True
                        if fused is not None:
                            fused.refresh()
                    next_renumber += renumber_every
                if t >= next_checkpoint and t < self.steps:
                    role = "observers"
                    self.wall_time = time.perf_counter() - t0
                    self._checkpoint()
                    next_checkpoint += every
        except (KeyboardInterrupt, ComponentFailed):
            raise
        except Exception as exc:
            if role == "control":
                role = control.role
            elif role == "fused":
                role = fused.role
            raise ComponentFailed(self._labels.get(role, role), exc, role) from exc
        finally:
            self.wall_time = time.perf_counter() - t0

    def _sample(self, active) -> None:
        measures = {"active_robots": float(np.count_nonzero(active))}
        sampled_by = {}
        for role, component in self._samplers:
            for name, value in self._guard(role, component.sample).items():
                if name in measures:
                    first = sampled_by.get(name, "the engine")
                    raise ComponentFailed(
                        self._labels.get(role, role),
                        ValueError(
                            f"measure '{name}' is also sampled by {first}; "
                            "measure names must be unique within a run"
                        ),
                        role,
                    )
                measures[name] = value
                sampled_by[name] = self._labels.get(role, role)
        self.pm.hook.swarmkit_sample(run=self, step=self.step, measures=measures)


def _samplers(components: dict) -> list[tuple[str, object]]:
    """The components whose class defines `sample`: the task and the
    strategy first (their measures come first in every sample), then the
    others in scenario order."""
    from .components import Component

    first = [r for r in ("task", "evolution") if r in components]
    roles = first + [r for r in components if r not in first]
    return [
        (role, components[role])
        for role in roles
        if type(components[role]).sample is not Component.sample
    ]


def _evaluation_listeners(components) -> list[tuple[str, object]]:
    """The components that define `evaluation_started` or `evaluation_ended`
    (the others are not called: most components do not care)."""
    from .components import Component

    out = []
    for role, c in components:
        cls = type(c)
        if (
            getattr(cls, "evaluation_started", None) is not Component.evaluation_started
            or getattr(cls, "evaluation_ended", None) is not Component.evaluation_ended
        ):
            out.append((role, c))
    return out
