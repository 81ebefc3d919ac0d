"""The kernel contract and the fused pass: the same run file as the batch
methods, components without kernels in between, a third-party kernel."""

from __future__ import annotations

import tomllib
from pathlib import Path

import attrs
import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import literal_unroll

import swarmkit
from swarmkit import kernels, testing
from swarmkit.kernels import Kernel, Stage, compose

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def _shipped(name: str, steps: int, robots: int | None = None) -> dict:
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    data.pop("sweep", None)
    data["scenario"]["steps"] = steps
    if robots is not None:
        data["robot"]["count"] = robots
    return data


def _both_paths(data, tmp_path, monkeypatch, registry=None):
    """The run file's datasets with the fused pass and with batch methods."""
    fused = testing.datasets(testing.run_small(data, tmp_path / "f.h5", registry).path)
    monkeypatch.setenv("SWARMKIT_FUSED", "0")
    batch = testing.datasets(testing.run_small(data, tmp_path / "b.h5", registry).path)
    return fused, batch


def _assert_same(fused: dict, batch: dict) -> None:
    assert set(fused) == set(batch)

    def same(a, b):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and np.array_equal(
            a, b, equal_nan=a.dtype.kind == "f"
        )

    differ = [k for k in fused if not same(fused[k], batch[k])]
    assert not differ, differ


@pytest.mark.parametrize(
    ("name", "steps", "robots"),
    [
        ("selection-pressure", 3000, None),  # every piece has a kernel
        ("collaborative-foraging", 600, 40),  # 35 inputs, LED, colour rule
        ("odneat-navigation", 600, 30),  # NEAT networks, energy sensor
    ],
)
def test_the_fused_pass_writes_the_run_file_the_batch_methods_write(
    name, steps, robots, tmp_path, monkeypatch
):
    data = _shipped(name, steps, robots)
    data["scenario"]["sample_every"] = 100
    _assert_same(*_both_paths(data, tmp_path, monkeypatch))


def _plan(data) -> list[tuple[str, str]]:
    run = testing.build_run(data)
    return [(role, what) for role, what, _, _ in run._control._plan]


def test_consecutive_kernels_share_a_pass_and_numpy_components_split_it():
    ((role, what),) = _plan(_shipped("selection-pressure", 10))
    assert what == "pass"
    assert role == (
        "the fused pass of world 'rectangular-arena', sensors[0] 'obstacle-rays', "
        "sensors[1] 'item-rays', controller 'recurrent-perceptron', "
        "actuators[0] 'differential-drive'"
    )
    assert testing.fused_passes(_shipped("collaborative-foraging", 10, 20)) == [
        ["world", "sensors[0]", "controller", "actuators[0]", "actuators[1]"]
    ]
    assert testing.fused_passes(_shipped("odneat-navigation", 10, 20)) == [
        ["world", "sensors[0]", "sensors[1]", "controller", "actuators[0]"]
    ]


def test_components_without_kernels_split_the_pass(monkeypatch):
    """A NumPy sensor and a NumPy controller (odNEAT's, kernels removed) run
    between passes, the drive after the network."""
    from swarmkit_plugins.energy import EnergySensor
    from swarmkit_plugins.odneat import NeatNetwork

    monkeypatch.setattr(EnergySensor, "kernel", lambda self, world: None)
    monkeypatch.setattr(NeatNetwork, "kernel", lambda self, world: None)
    mixed = _plan(_shipped("odneat-navigation", 10, 20))
    assert [what for _, what in mixed] == ["pass", "read", "forward", "pass"]
    assert mixed[1][0] == "sensors[1]" and mixed[3][0] == "actuators[0]"


def test_without_fused_passes_every_component_runs_its_batch_method(monkeypatch):
    monkeypatch.setenv("SWARMKIT_FUSED", "0")
    assert [what for _, what in _plan(_shipped("selection-pressure", 10))] == [
        "sense", "read", "read", "forward", "apply",
    ]  # fmt: skip


# -- a third-party sensor written to the kernel contract ---------------------


@numba.njit
def _heading_robot(i, out, heading):
    out[0] = np.cos(heading[i])
    out[1] = np.sin(heading[i])


class Compass(swarmkit.Sensor):
    """cos and sin of the heading, batch and per robot."""

    name = "compass"

    def setup(self, world):
        self.width = 2

    def read(self, world, out):
        out[:, 0] = np.cos(world.heading)
        out[:, 1] = np.sin(world.heading)

    def kernel(self, world):
        return Kernel(_heading_robot, (world.heading,))


class NumpyCompass(Compass):
    """The same readings without a kernel."""

    name = "numpy-compass"

    def kernel(self, world):
        return None


class Plugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [Compass, NumpyCompass]


def _with_compass(kind: str) -> dict:
    data = testing.small_scenario()
    data["sensors"] = [*data["sensors"], {"type": kind}]
    data["scenario"]["steps"] = 400
    return data


def test_a_third_party_kernel_joins_the_pass_and_matches_its_numpy_twin(
    tmp_path, monkeypatch
):
    reg = testing.registry(Plugin())
    fused = _with_compass("compass")
    twin = _with_compass("numpy-compass")
    sensors = ["sensors[0]", "sensors[1]", "sensors[2]"]
    assert testing.fused_passes(fused, reg) == [
        ["world", *sensors, "controller", "actuators[0]"]
    ]
    assert testing.fused_passes(twin, reg) == [
        ["world", *sensors[:2]],
        ["controller", "actuators[0]"],
    ]
    a = testing.datasets(testing.run_small(fused, tmp_path / "a.h5", reg).path)
    b = testing.datasets(testing.run_small(twin, tmp_path / "b.h5", reg).path)
    a.pop("scenario", None), b.pop("scenario", None)
    _assert_same({k: v for k, v in a.items() if "plugins" not in k},
                 {k: v for k, v in b.items() if "plugins" not in k})  # fmt: skip
    testing.check_sensor("compass", plugins=[Plugin()])


@attrs.frozen
class GainParams:
    gain: float = swarmkit.param(1.0, help="multiplies the readings")


@numba.njit
def _gain_robot(i, out, heading, gain):
    out[0] = gain * np.cos(heading[i])


class GainCompass(swarmkit.Sensor):
    """A kernel sensor whose parameter a schedule may change."""

    name = "gain-compass"
    Params = GainParams
    live_params = frozenset({"gain"})

    def setup(self, world):
        self.width = 1

    def read(self, world, out):
        out[:, 0] = self.params.gain * np.cos(world.heading)

    def kernel(self, world):
        return Kernel(_gain_robot, (world.heading, self.params.gain))


class GainPlugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [GainCompass]


def test_a_scheduled_parameter_change_reaches_the_kernel(tmp_path, monkeypatch):
    reg = testing.registry(GainPlugin())
    data = testing.small_scenario()
    data["sensors"] = [*data["sensors"], {"type": "gain-compass"}]
    data["scenario"]["steps"] = 300
    data["scenario"]["sample_every"] = 10
    data["schedule"] = [{"at": [100], "set": {"sensors.2.gain": 0.0}}]
    with_change = _both_paths(data, tmp_path, monkeypatch, reg)
    _assert_same(*with_change)
    monkeypatch.delenv("SWARMKIT_FUSED")
    data["schedule"] = []
    without = testing.datasets(testing.run_small(data, tmp_path / "n.h5", reg).path)
    # the robots drive differently once the readings are 0
    poses = "plugins/record/pose"
    assert not np.array_equal(without[poses], with_change[0][poses])
    # the engine asks for the kernel again after the change
    changed = {**data, "schedule": [{"at": [1], "set": {"sensors.2.gain": 0.0}}]}
    run = testing.build_run(changed, reg)
    ((_, _, (_, before), _),) = run._control._plan
    run._reconfigure(run.scenario.schedule[0].changes[0], 0)
    run._control.refresh()
    ((_, _, (_, after), _),) = run._control._plan
    gains = [[a for a in args if type(a) is float] for args in (before, after)]
    assert 1.0 in gains[0] and 0.0 not in gains[0] and 0.0 in gains[1]


def test_a_kernel_defined_in_a_function_compiles_without_the_disk_cache():
    @numba.njit
    def double(i, out, values):
        out[0] = 2.0 * values[i]

    values = np.arange(5.0)
    inputs = np.zeros((5, 1))
    fn, args = compose([Stage("sensor", (0, 1), Kernel(double, (values,)))])
    fn(5, inputs, np.zeros((5, 0)), *args)
    assert inputs[:, 0].tolist() == [0.0, 2.0, 4.0, 6.0, 8.0]


@numba.njit
def _ratio_robot(i, out, num, den):
    out[0] = num[i] / den[i]


def test_a_division_by_zero_in_the_pass_gives_inf_as_in_numpy():
    """The composed pass uses numba's numpy error model (kernels.ERROR_MODEL):
    the kernel on its own raises, inlined in the pass it gives inf and
    nan, and every other quotient is the same."""
    num, den = np.array([1.0, -3.0, 0.0, 7.0]), np.array([0.0, 0.0, 0.0, 3.0])
    with pytest.raises(ZeroDivisionError):
        _ratio_robot(0, np.zeros(1), num, den)
    inputs = np.zeros((4, 1))
    fn, args = compose([Stage("sensor", (0, 1), Kernel(_ratio_robot, (num, den)))])
    fn(4, inputs, np.zeros((4, 0)), *args)
    assert inputs[:2, 0].tolist() == [np.inf, -np.inf]
    assert np.isnan(inputs[2, 0]) and inputs[3, 0] == 7.0 / 3.0


@numba.njit
def _bucket_robot(i, out, cells, width):
    out[0] = cells[i] // width[i]


def test_an_integer_division_by_zero_in_the_pass_gives_zero():
    cells, width = np.array([7, 9]), np.array([0, 4])
    inputs = np.full((2, 1), -1.0)
    fn, args = compose([Stage("sensor", (0, 1), Kernel(_bucket_robot, (cells, width)))])
    fn(2, inputs, np.zeros((2, 0)), *args)
    assert inputs[:, 0].tolist() == [0.0, 2.0]


@numba.njit
def _weighted_robot(i, out, heading, weights):
    # literal_unroll over a mixed tuple: numba cannot inline this function
    total = 0.0
    for w in literal_unroll(weights):
        total += w * heading[i]
    out[0] = total


class Weighted(swarmkit.Sensor):
    """The heading times 1 + 2 + 0.5 (a tuple of an int and floats)."""

    name = "weighted"

    def setup(self, world):
        self.width = 1

    def read(self, world, out):
        for i in range(len(out)):
            _weighted_robot(i, out[i], world.heading, (1, 2.0, 0.5))

    def kernel(self, world):
        return Kernel(_weighted_robot, (world.heading, (1, 2.0, 0.5)))


class WeightedPlugin:
    @swarmkit.hookimpl
    def swarmkit_register_components(self):
        return [Weighted]


def test_a_kernel_numba_cannot_inline_is_called_from_the_pass(tmp_path, monkeypatch):
    from swarmkit.kernels import compiled_for

    heading = np.array([0.5, -1.0, 2.0])
    kernel = Kernel(_weighted_robot, (heading, (1, 2.0, 0.5)))
    fn, args = compose([Stage("sensor", (0, 1), kernel)])
    inputs = np.zeros((3, 1))
    call = (3, inputs, np.zeros((3, 0)), *args)
    chosen = compiled_for(fn, call)
    assert chosen is not fn and chosen.py_func.__name__ == "fused_pass_calls"
    chosen(*call)
    assert inputs[:, 0].tolist() == (3.5 * heading).tolist()
    # in a run: the whole scenario still shares one pass, same file as batch
    reg = testing.registry(WeightedPlugin())
    data = _with_compass("weighted")
    sensors = ["sensors[0]", "sensors[1]", "sensors[2]"]
    assert testing.fused_passes(data, reg) == [
        ["world", *sensors, "controller", "actuators[0]"]
    ]
    _assert_same(*_both_paths(data, tmp_path, monkeypatch, reg))


@numba.njit
def _count_robot(i, out, seen):
    out[0] = i
    seen[i] += 1


def test_a_composed_pass_is_cached_on_disk_under_a_name_that_hashes_its_kernels(
    tmp_path, monkeypatch
):
    from swarmkit import kernels

    monkeypatch.setenv("SWARMKIT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(kernels, "_COMPOSED", {})
    seen = np.zeros(3, np.int64)
    fn, args = compose([Stage("sensor", (0, 1), Kernel(_count_robot, (seen,)))])
    (source,) = (tmp_path / "fused").glob("swarmkit_fused_*.py")
    assert "from test_kernels import _count_robot" in source.read_text()
    inputs = np.zeros((3, 1))
    fn(3, inputs, np.zeros((3, 0)), *args)
    assert inputs[:, 0].tolist() == [0.0, 1.0, 2.0] and seen.tolist() == [1, 1, 1]


def test_per_layer_rays_are_filled_once_a_component_asks_for_them():
    run = testing.build_run(_shipped("selection-pressure", 10))
    world = run.world
    run._control.run()
    assert world.ray_dist.shape == (3, 0, world.n_rays)  # nobody asked
    world.keep_ray_layers()  # as a sensor's setup would; the pass follows
    run._control.run()
    dist, hit = world.ray_dist, world.ray_hit
    assert dist.shape == hit.shape == (3, world.n, world.n_rays)
    nearest = np.where(hit >= 0, dist, np.inf)
    first = world.ray_first_layer
    assert (first >= 0).any()
    assert np.array_equal(
        np.where(first >= 0, world.ray_first_dist, np.inf), nearest.min(axis=0)
    )
    layer = np.maximum(first, 0).astype(np.int64)[None]
    hits = np.where(first >= 0, np.take_along_axis(hit, layer, 0)[0], -1)
    assert np.array_equal(world.ray_first_hit, hits)


@pytest.mark.parametrize(
    ("name", "steps", "robots"),
    [("selection-pressure", 2000, None), ("odneat-collection", 600, 30)],
)
def test_what_a_large_grid_switches_on_writes_the_same_run_file(
    name, steps, robots, tmp_path, monkeypatch
):
    """What a large grid switches on (the cast in grid order, the walls
    read from blocks of cells, the move's prefetches), switched on at the
    thesis's size."""
    from swarmkit import geometry

    data = _shipped(name, steps, robots)
    data["scenario"]["sample_every"] = 100
    assert not testing.build_run(data).world.large_grid
    small = testing.datasets(testing.run_small(data, tmp_path / "s.h5").path)
    monkeypatch.setattr(geometry, "LARGE_GRID_CELLS", 0)
    # robots numbered in grid order get other places: not what is compared
    monkeypatch.setattr(swarmkit.World, "numbers_in_grid_order", False)
    assert testing.build_run(data).world.large_grid
    large = testing.datasets(testing.run_small(data, tmp_path / "l.h5").path)
    _assert_same(small, large)


@numba.njit(cache=True)
def _scaled(x, factor, offset):
    return x * factor + offset


@numba.njit(cache=True)
def _calls_a_kernel(step, values, callee, callee_args):
    total = 0.0
    for v in values:
        total += callee(v, *callee_args)
    return total + step


def test_a_kernel_among_the_args_is_bound_by_name():
    """A step kernel may take another component's kernel: directly it
    gets (function, args) from `call_args`; bound, the function is a
    global of a cached copy and only its args are passed."""
    from swarmkit.kernels import bind

    inner = swarmkit.Kernel(_scaled, (2.0, 1.0))
    outer = swarmkit.Kernel(_calls_a_kernel, (np.arange(3.0), inner))
    assert outer.call_args()[1:] == (_scaled, (2.0, 1.0))
    direct = _calls_a_kernel(5, *outer.call_args())
    assert direct == 5 + (1 + 3 + 5)
    bound = bind(_calls_a_kernel, 1, {1: _scaled})  # after `step`: values, callee
    assert bound(5, np.arange(3.0), (2.0, 1.0)) == direct
    assert "callee" not in bound.py_func.__code__.co_varnames


@numba.njit
def _scaled_robot(i, out, values, thread):
    out[0] = 3.0 * values[i]
    thread[i] = numba.get_thread_id()


@numba.njit
def _offset_robot(i, x, y, offset):
    y[0] = x[0] + offset[i]


@numba.njit
def _counter_robot(i, out, counter):
    # depends on the order robots are visited in: not concurrent
    out[0] = counter[0]
    counter[0] += 1


def _on_threads(n: int, threads: int, *, counted: bool) -> tuple:
    """A pass of a concurrent sensor and controller (and, if `counted`, a
    sensor that is not concurrent) over n robots on `threads` threads."""
    values, offset = np.arange(n) * 0.5, np.arange(n) * 2.0
    thread = np.full(n, -1)
    stages = [
        Stage(
            "sensor", (0, 1), Kernel(_scaled_robot, (values, thread), concurrent=True)
        ),
        Stage("controller", (0, 1), Kernel(_offset_robot, (offset,), concurrent=True)),
    ]
    if counted:
        stages.insert(
            1, Stage("sensor", (1, 2), Kernel(_counter_robot, (np.zeros(1),)))
        )
    inputs, outputs = np.zeros((n, 2)), np.zeros((n, 1))
    fn, args = compose(stages, n)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(threads)
        fn(n, inputs, outputs, *args)
    finally:
        numba.set_num_threads(before)
    return inputs, outputs, thread


@settings(max_examples=3, deadline=None)
@given(
    st.integers(
        kernels.ROBOT_THREADS_FROM, kernels.ROBOT_THREADS_FROM + 3 * kernels.ROBOT_CHUNK
    )
)
def test_concurrent_kernels_run_the_robots_on_threads_with_one_threads_results(n):
    expected = np.arange(n) * 1.5 + np.arange(n) * 2.0
    runs = [_on_threads(n, t, counted=False) for t in (1, numba.get_num_threads())]
    for _, outputs, _ in runs:
        assert np.array_equal(outputs[:, 0], expected)  # every robot, once
    assert set(np.unique(runs[0][2])) == {0}
    assert len(np.unique(runs[1][2])) == numba.get_num_threads()


def test_a_kernel_not_declared_concurrent_keeps_its_pass_on_one_thread():
    n = kernels.ROBOT_THREADS_FROM + kernels.ROBOT_CHUNK + 1
    inputs, outputs, thread = _on_threads(n, numba.get_num_threads(), counted=True)
    assert np.array_equal(inputs[:, 1], np.arange(n))  # in index order
    assert set(np.unique(thread)) == {0}
    small = kernels.ROBOT_THREADS_FROM - 1  # below the threshold: one thread
    assert set(np.unique(_on_threads(small, 2, counted=False)[2])) == {0}


def test_concurrent_kernels_defined_in_a_function_run_on_threads_too():
    @numba.njit
    def tripled(i, out, values, thread):
        out[0] = 3.0 * values[i]
        thread[i] = numba.get_thread_id()

    n = kernels.ROBOT_THREADS_FROM + 7
    values, thread = np.arange(n) * 1.0, np.full(n, -1)
    inputs = np.zeros((n, 1))
    kernel = Kernel(tripled, (values, thread), concurrent=True)
    fn, args = compose([Stage("sensor", (0, 1), kernel)], n)
    fn(n, inputs, np.zeros((n, 0)), *args)
    assert np.array_equal(inputs[:, 0], 3.0 * values)
    assert len(np.unique(thread)) == numba.get_num_threads()
