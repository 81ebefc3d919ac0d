"""One check per component kind, for a plugin author's own tests.

Each `check_<kind>(name, params=None, plugins=(), scenario=None,
steps=120)` puts the
component into a small scenario (`scenario`, default `small_scenario()`;
give one when the component needs a particular assembly, e.g. a task that
needs coloured items) and checks, raising AssertionError with the reason:

- its parameters: an unknown one is refused with a message naming it;
- its contract: shapes, dtypes and ranges of what it returns, where the
  kind has any (see each function);
- batching: it works for a swarm of one robot as for many;
- a kernel (sensor, controller, actuator): it computes what the batch
  method computes, and the same when the robots are visited in reverse
  order (the contract: no robot's call reads what another's writes);
- purity and determinism: two runs from the same seed write the same run
  file (a component drawing from anything but its own generator fails);
- its run state: a run stopped part-way and resumed from its checkpoint
  writes the same file as one that was not (`check_resume`);
- when it declares its per-robot state (`robot_rows`), that state follows
  its robots when they are renumbered (`check_renumbering`).
"""

from __future__ import annotations

import copy
import tempfile
from collections.abc import Iterable
from pathlib import Path

import h5py
import numba
import numpy as np

from ..errors import ScenarioError
from ..kernels import Stage, compose
from ..params import build_params
from ..runner import execute_at
from ..scenario import load_scenario
from .renumbering import check_renumbering
from .resume import check_resume
from .scenarios import (
    build_run,
    datasets,
    registry,
    run_small,
    small_odneat_scenario,
    small_scenario,
)

#: the parameter no component has, to see it refused
UNKNOWN = "no_such_parameter"
#: steps of the runs a check makes (short: there are four of them)
STEPS = 120


def _slot(data: dict, kind: str, name: str = "") -> dict:
    """The table of `data` the component of `kind` goes into: for a list
    (sensors, actuators, observers) the entry of that type if there is
    one, else a new one; made if needed."""
    evolution = data.setdefault("evolution", {"type": "two-phase-medea"})
    nested = {"selection", "variation", "marker", "aggregate"}
    if kind in nested:
        return evolution.setdefault(kind, {})
    if kind in ("sensor", "actuator", "observer"):
        many = data.setdefault(f"{kind}s", [])
        same = [t for t in many if t.get("type") == name]
        if same:
            return same[0]
        many.append({})
        return many[-1]
    table = {"strategy": "evolution", "body": "robot"}.get(kind, kind)
    return data.setdefault(table, {})


def _assembly(kind, name, params, scenario, steps) -> dict:
    data = copy.deepcopy(scenario) if scenario is not None else small_scenario()
    if kind == "aggregate":
        data["evolution"]["history_probability"] = 0.5  # FAEA: aggregates used
    table = _slot(data, kind, name)
    keep = {"world": "items", "body": "count"}.get(kind)  # what the rest needs
    kept = {keep: table[keep]} if keep in table else {}
    table.clear()
    table.update({"type": name, **kept, **(params or {})})  # the task may need items
    data["scenario"]["steps"] = steps
    data["scenario"]["sample_every"] = max(1, steps // 8)
    data.pop("sweep", None)
    return data


def _check_unknown_parameter(kind, name, data, reg) -> None:
    bad = copy.deepcopy(data)
    _slot_of_type(bad, kind, name)[UNKNOWN] = 1
    try:
        load_scenario(bad, registry=reg)
    except ScenarioError as exc:
        assert UNKNOWN in str(exc), (
            f"{kind} {name}: the error for an unknown parameter does not name it: {exc}"
        )
        return
    raise AssertionError(f"{kind} {name}: an unknown parameter was accepted")


def _slot_of_type(data, kind, name) -> dict:
    """The table holding the component under check (found by its type)."""
    candidates = [data.get(kind, {}), data.get("evolution", {}), data.get("robot", {})]
    candidates += data.get(f"{kind}s", [])
    candidates += [v for v in data.get("evolution", {}).values() if isinstance(v, dict)]
    for table in candidates:
        if isinstance(table, dict) and table.get("type") == name:
            return table
    raise AssertionError(f"{kind} {name}: not found in the scenario under check")


def _check_runs(kind, name, data, reg) -> None:
    """Same seed, same file; one robot works; a stop and resume change nothing."""
    sc = load_scenario(data, registry=reg)
    with tempfile.TemporaryDirectory(prefix="swarmkit-check-") as tmp:
        folder = Path(tmp)
        first = execute_at(sc, folder / "a.h5").path
        (folder / "resume").mkdir()
        try:
            check_resume(data, folder / "resume", registry=reg)  # runs it again, too
        except AssertionError as exc:
            raise AssertionError(f"{kind} {name}: {exc}") from None
        a, b = datasets(first), datasets(folder / "resume" / "plain.h5")
        # the resumed run's scenario text names its checkpoint interval
        differ = [k for k in a if k != "scenario" and not _same(a, b, k)]
        assert not differ, (
            f"{kind} {name}: two runs from the same seed differ in {differ[:5]}: it "
            f"draws random numbers from outside its own generator, or depends on "
            f"something else that changes between runs"
        )
        one = copy.deepcopy(data)
        one["robot"]["count"] = 1
        execute_at(load_scenario(one, registry=reg), folder / "one.h5")
    _check_renumbering(kind, name, data, reg)


#: robots of the renumbering check: a count no other axis of the small
#: scenarios has (8 rays, 12 items), so that rows per robot are told apart
RENUMBERED_ROBOTS = 11


def _check_renumbering(kind, name, data, reg) -> None:
    """A component that declares its per-robot state (`robot_rows`) moves
    it with its robots, checked after the run's steps."""
    from ..engine import Run

    if reg.get(kind, name).cls.robot_rows is None:
        return
    data = copy.deepcopy(data)
    data["robot"]["count"] = RENUMBERED_ROBOTS
    run = Run(load_scenario(data, registry=reg))
    run.execute()
    if any(type(c).robot_rows is None for c in run.components.values()):
        return  # another component of the scenario does not take part
    try:
        check_renumbering(run)
    except AssertionError as exc:
        raise AssertionError(f"{kind} {name}: {exc}") from None


def _built(components, cls):
    """The component of class `cls` among those a run built (the name under
    check may be short or qualified: the class is what it stands for)."""
    return next(x for x in components if type(x) is cls)


def _same(a: dict, b: dict, key: str) -> bool:
    if key not in b:
        return False
    x, y = np.asarray(a[key]), np.asarray(b[key])
    return x.shape == y.shape and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")


def _check(kind, name, params, plugins, scenario, steps=STEPS) -> tuple[dict, object]:
    reg = registry(*plugins)
    reg.get(kind, name)  # a clear KeyError for a name that is not registered
    data = _assembly(kind, name, params, scenario, steps)
    _check_unknown_parameter(kind, name, data, reg)
    _check_runs(kind, name, data, reg)
    return data, reg


def check_sensor(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a sensor: finite `(N, width)` readings, deterministic, runs."""
    data, reg = _check("sensor", name, params, plugins, scenario, steps)
    readings = []
    for _ in range(2):
        run = build_run(data, reg)
        run.world.sense()
        sensor = _built(run.sensors, reg.get("sensor", name).cls)
        assert sensor.width >= 1, f"sensor {name}: width must be >= 1"
        out = np.full((run.n_robots, sensor.width), np.nan)
        sensor.read(run.world, out)
        assert np.isfinite(out).all(), f"sensor {name}: left NaN or inf in its output"
        readings.append(out)
    assert np.array_equal(*readings), f"sensor {name}: same seed, different readings"
    run = build_run(data, reg)
    run.world.sense()
    sensor = _built(run.sensors, reg.get("sensor", name).cls)
    kernel = sensor.kernel(run.world)
    if kernel is not None:
        inputs = np.full((run.n_robots, sensor.width), np.nan)
        _run_pass(Stage("sensor", (0, sensor.width), kernel), inputs, np.zeros((0, 0)))
        _kernel_agrees(f"sensor {name}", "readings", readings[0], inputs)
        runs = [build_run(data, reg) for _ in range(2)]
        for each in runs:
            each.world.sense()
        kernels = [_built(r.sensors, type(sensor)).kernel(r.world) for r in runs]
        _order_free(f"sensor {name}", kernels, [(inputs.copy(),), (inputs.copy(),)])


def _run_pass(stage: Stage, inputs: np.ndarray, outputs: np.ndarray) -> None:
    """One fused pass of `stage` alone over every robot."""
    fn, args = compose([stage])
    fn(len(inputs) or len(outputs), inputs, outputs, *args)


@numba.njit
def _visit(order, function, rows, args):
    for i in order:
        function(i, rows[i], *args)


@numba.njit
def _visit_two(order, function, inputs, outputs, args):
    for i in order:
        function(i, inputs[i], outputs[i], *args)


def _arrays_in(args: tuple) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for a in args:
        if isinstance(a, np.ndarray):
            out.append(a)
        elif isinstance(a, tuple):
            out += _arrays_in(a)
    return out


def _order_free(label: str, kernels: list, rows: list[tuple]) -> None:
    """Two kernels of runs built alike, one visiting the robots in index
    order and one in reverse, each over its own `rows` (one or two row
    arrays), must leave the same rows and the same arrays in their args."""
    n = len(rows[0][0])
    forward = np.arange(n)
    orders = (forward, forward[::-1].copy())
    after = []
    for kernel, arrays, order in zip(kernels, rows, orders, strict=True):
        args = kernel.call_args()
        if len(arrays) == 1:
            _visit(order, kernel.function, arrays[0], args)
        else:
            _visit_two(order, kernel.function, *arrays, args)
        after.append(list(arrays) + _arrays_in(args))
    differ = [
        k
        for k, (a, b) in enumerate(zip(*after, strict=True))
        if not np.array_equal(a, b, equal_nan=True)
    ]
    what = "rows" if differ and differ[0] < len(rows[0]) else "arrays it is given"
    assert not differ, (
        f"{label}: its kernel's results change when the robots are visited in "
        f"reverse order (the {what}); a kernel must not depend on the order, "
        "and robot i's call must not read what another robot's call writes in "
        "the same pass"
    )


def _kernel_agrees(label: str, what: str, batch: np.ndarray, fused: np.ndarray) -> None:
    assert np.array_equal(batch, fused, equal_nan=True), (
        f"{label}: its kernel's {what} differ from its batch method's (robots "
        f"{np.flatnonzero((batch != fused).reshape(len(batch), -1).any(1))[:5]}"
        "); a kernel must compute for robot i what the batch method computes"
    )


def check_actuator(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check an actuator: outputs in [-1, 1] become finite commands within
    the world's limits, and named per-robot arrays of shape (N,)."""
    data, reg = _check("actuator", name, params, plugins, scenario, steps)
    run = build_run(data, reg)
    world = run.world
    actuator = _built(run.actuators, reg.get("actuator", name).cls)
    assert actuator.width >= 1, f"actuator {name}: width must be >= 1"
    outputs = np.random.default_rng(0).uniform(-1, 1, (run.n_robots, actuator.width))
    before = outputs.copy()
    actuator.apply(outputs, world)
    assert np.array_equal(outputs, before), f"actuator {name}: modified its input"
    for what in ("command_speed", "command_turn"):
        values = getattr(world, what)
        assert np.isfinite(values).all(), f"actuator {name}: {what} not finite"
    limit = world.max_speed + 1e-9
    assert (np.abs(world.command_speed) <= limit).all(), (
        f"actuator {name}: a speed above world.max_speed ({world.max_speed:g})"
    )
    for key, values in world.robot_state.items():
        assert np.shape(values) == (run.n_robots,), (
            f"actuator {name}: robot_state[{key!r}] is not one value per robot"
        )
    run = build_run(data, reg)
    actuator = _built(run.actuators, reg.get("actuator", name).cls)
    kernel = actuator.kernel(run.world)
    if kernel is not None:
        _run_pass(Stage("actuator", (0, actuator.width), kernel),
                  np.zeros((run.n_robots, 0)), outputs)  # fmt: skip
        for what, value in _world_arrays(world).items():
            _kernel_agrees(
                f"actuator {name}", what, value, _world_arrays(run.world)[what]
            )
        runs = [build_run(data, reg) for _ in range(2)]
        kernels = [_built(r.actuators, type(actuator)).kernel(r.world) for r in runs]
        _order_free(f"actuator {name}", kernels, [(before.copy(),), (before.copy(),)])


def _world_arrays(world) -> dict[str, np.ndarray]:
    arrays = {k: v for k, v in vars(world).items() if isinstance(v, np.ndarray)}
    arrays.update({f"robot_state[{k!r}]": v for k, v in world.robot_state.items()})
    return arrays


def check_controller(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a controller: genomes for every robot, outputs `(N, n_outputs)`
    finite and in [-1, 1], the same outputs for the same genomes."""
    data, reg = _check("controller", name, params, plugins, scenario, steps)
    outs = []
    for _ in range(2):
        run = build_run(data, reg)
        controller = run.controller
        inputs = np.random.default_rng(1).uniform(-1, 1, (run.n_robots, run.n_inputs))
        out = controller.forward(inputs)
        assert np.shape(out) == (run.n_robots, run.n_outputs), (
            f"controller {name}: forward returned shape {np.shape(out)}, not "
            f"{(run.n_robots, run.n_outputs)}"
        )
        assert np.isfinite(out).all() and (np.abs(out) <= 1 + 1e-9).all(), (
            f"controller {name}: outputs must be finite and in [-1, 1]"
        )
        outs.append(np.array(out))
    assert np.array_equal(*outs), f"controller {name}: same genomes, other outputs"
    # the kernel, twice from the same state as the batch method (recurrence)
    batch = build_run(data, reg)
    fused = build_run(data, reg)
    kernel = fused.controller.kernel(fused.world)
    if kernel is not None:
        stage = Stage("controller", (0, fused.n_outputs), kernel)
        for _ in range(2):
            expected = np.array(batch.controller.forward(inputs))
            got = np.full((fused.n_robots, fused.n_outputs), np.nan)
            _run_pass(stage, np.ascontiguousarray(inputs), got)
            _kernel_agrees(f"controller {name}", "outputs", expected, got)
        runs = [build_run(data, reg) for _ in range(2)]
        kernels = [r.controller.kernel(r.world) for r in runs]
        rows = [(np.ascontiguousarray(inputs), np.full_like(got, np.nan)) for _ in runs]
        _order_free(f"controller {name}", kernels, rows)


def check_task(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a task: `(N,)` finite rewards for any active mask, none for an
    inactive robot, finite samples."""
    data, reg = _check("task", name, params, plugins, scenario, steps)
    run = build_run(data, reg)
    active = np.zeros(run.n_robots, bool)
    active[::2] = True
    run.world.sense()
    rewards = np.asarray(run.task.step(run.world, active))
    assert rewards.shape == (run.n_robots,), (
        f"task {name}: step returned shape {rewards.shape}, not ({run.n_robots},)"
    )
    assert np.isfinite(rewards).all(), f"task {name}: rewards not finite"
    assert not rewards[~active].any(), (
        f"task {name}: rewarded robots that are not active (robots "
        f"{np.flatnonzero(rewards * ~active)[:5].tolist()}); the strategies add "
        "rewards as given, so a task rewards only robots with active[i]"
    )
    assert all(np.isfinite(v) or np.isnan(v) for v in run.task.sample().values())


def check_strategy(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a strategy: founders for every robot with distinct genome ids,
    an `active` mask and `genome_ids` of shape (N,)."""
    data, reg = _check("strategy", name, params, plugins, scenario, steps)
    run = build_run(data, reg)
    strategy = run.strategy
    ids = np.asarray(strategy.genome_ids)
    assert ids.shape == (run.n_robots,) and len(set(ids.tolist())) == run.n_robots, (
        f"strategy {name}: genome_ids must be one distinct id per robot"
    )
    assert np.shape(strategy.active) == (run.n_robots,), (
        f"strategy {name}: active must be an (N,) mask"
    )
    assert run.genomes_born == run.n_robots, (
        f"strategy {name}: setup must report one founder per robot"
    )


def check_observer(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check an observer: runs with a run file, and what it wrote (if
    anything) reads back through `plugin_data`."""
    data, reg = _check("observer", name, params, plugins, scenario, steps)
    from ..store.output import GROUP

    with tempfile.TemporaryDirectory(prefix="swarmkit-check-") as tmp:
        run = run_small(data, Path(tmp) / "run.h5", reg)
        with h5py.File(run.path, "r") as f:
            groups = list(f[GROUP]) if GROUP in f else []
        for group in groups:
            try:
                written = run.plugin_data(group)
            except Exception as exc:  # noqa: BLE001 - reported as the failure
                raise AssertionError(
                    f"observer {name}: /{GROUP}/{group} does not read back "
                    f"through plugin_data: {exc}"
                ) from exc
            for key, values in written["datasets"].items():
                assert np.asarray(values).dtype.kind in "biuf", (
                    f"observer {name}: /{GROUP}/{group}/{key} is not numeric"
                )


def check_world(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a world: robots placed apart, inside the bounds, clear of the
    walls; after stepping still clear of the walls and apart."""
    data, reg = _check("world", name, params, plugins, scenario, steps)
    from ..geometry import point_segment_distance

    run = build_run(data, reg)
    world = run.world
    for step in range(2):
        pos, r = world.pos, world.radius
        xmin, ymin, xmax, ymax = world.bounds()
        inside = (pos >= [xmin, ymin]).all() and (pos <= [xmax, ymax]).all()
        assert inside, f"world {name}: a robot outside bounds() (step {step})"
        d = np.hypot(*(pos[:, None] - pos[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() >= 2 * r - 1e-6, f"world {name}: robots overlap (step {step})"
        walls = np.asarray(world.segments()).reshape(-1, 4)
        near = min(
            (point_segment_distance(pos, s).min() for s in walls), default=np.inf
        )
        assert near >= r - 1e-6, f"world {name}: a robot overlaps a wall (step {step})"
        world.command_speed[:] = world.max_speed or 1.0
        world.command_turn[:] = 0.1
        for _ in range(20):
            world.sense()
            world.move()


def check_body(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a robot body: a positive radius and ray range, an even number
    of rays (opposite rays share a projection), and runs."""
    data, reg = _check("body", name, params, plugins, scenario, steps)
    world = build_run(data, reg).world
    assert world.radius > 0 and world.ray_range > 0, (
        f"body {name}: radius and ray range must be positive"
    )
    assert world.n_rays >= 2 and world.n_rays % 2 == 0, (
        f"body {name}: the number of rays must be even"
    )


def check_marker(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check an innovation marker in an odNEAT run: integer markers, in
    innovation order for each robot (a later gene never gets a smaller
    marker), and runs."""
    data, reg = _check(
        "marker", name, params, plugins, scenario or small_odneat_scenario(), steps
    )
    run = build_run(data, reg)
    marker = _built(run.components.values(), reg.get("marker", name).cls)
    for robot in range(min(run.n_robots, 3)):
        for issue in (marker.new_node, marker.new_link):
            keys = [issue(robot, step) for step in (10, 20, 30)]
            assert all(isinstance(k, int | np.integer) for k in keys), (
                f"marker {name}: {issue.__name__} returned {keys!r}, not integers"
            )
            assert keys == sorted(keys), (
                f"marker {name}: {issue.__name__} of robot {robot} went back in "
                f"innovation order: {keys}"
            )


def check_aggregate(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a lineage aggregate: NaN for an empty history, one finite value
    per non-empty history, and runs inside distributed FAEA."""
    _check("aggregate", name, params, plugins, scenario, steps)
    reg = registry(*plugins)
    entry = reg.get("aggregate", name)
    p = build_params(entry.cls.Params, params or {}, "aggregate", "check", None)
    agg = entry.cls(p, np.random.default_rng(0))
    values = agg.aggregate([np.zeros(0), np.array([1.0, 2.0]), np.array([3.0])])
    assert np.shape(values) == (3,), f"aggregate {name}: one value per history"
    assert np.isnan(values[0]) and np.isfinite(values[1:]).all(), (
        f"aggregate {name}: NaN for an empty history, finite values otherwise"
    )


def check_selection(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a selection: a valid index for any non-empty list, the same for
    the same generator, `entrants(n)` in [1, n]; and runs. The picks come
    first: a selection drawing from another generator picks otherwise
    for one of these lists all but surely, where the runs' few selections
    from short lists may agree by chance (one time in eight for the
    default scenario)."""
    entry = registry(*plugins).get("selection", name)
    p = build_params(entry.cls.Params, params or {}, "selection", "check", None)
    for n in (1, 2, 5, 50, 1000):
        fitness = np.random.default_rng(n).normal(size=n)
        picks = [
            entry.cls(p, np.random.default_rng(3)).select(fitness) for _ in range(2)
        ]
        assert picks[0] == picks[1], f"selection {name}: not deterministic"
        assert isinstance(picks[0], int) and 0 <= picks[0] < n, (
            f"selection {name}: returned {picks[0]!r} for a list of {n}"
        )
        entrants = entry.cls(p, np.random.default_rng(3)).entrants(n)
        assert 1 <= entrants <= n, f"selection {name}: entrants({n}) = {entrants}"
    _check("selection", name, params, plugins, scenario, steps)


def check_variation(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a variation: same shape, finite, does not modify its input; and runs."""
    _check("variation", name, params, plugins, scenario, steps)
    entry = registry(*plugins).get("variation", name)
    p = build_params(entry.cls.Params, params or {}, "variation", "check", None)
    parents = np.random.default_rng(0).uniform(-1, 1, (4, 38))
    before = parents.copy()
    child = entry.cls(p, np.random.default_rng(1)).mutate(parents)
    assert child.shape == parents.shape, f"variation {name}: shape changed"
    assert np.isfinite(child).all(), f"variation {name}: produced NaN or inf"
    assert np.array_equal(parents, before), f"variation {name}: modified its input"


def check_communication(
    name: str, params=None, plugins: Iterable = (), scenario=None, steps: int = STEPS
):
    """Check a communication rule: int pairs of robot indices, no robot to itself."""
    data, reg = _check("communication", name, params, plugins, scenario, steps)
    run = build_run(data, reg)
    run.world.sense()
    senders, receivers = run.communication.pairs(run.world)
    senders, receivers = np.asarray(senders), np.asarray(receivers)
    assert senders.shape == receivers.shape and senders.dtype.kind == "i", (
        f"communication {name}: pairs must be two int arrays of one length"
    )
    ok = (senders >= 0).all() and (senders < run.n_robots).all()
    assert ok and (senders != receivers).all(), (
        f"communication {name}: a pair names no robot, or a robot and itself"
    )
