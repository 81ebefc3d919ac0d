"""The conformance kit: what swarmkit's own tests and plugin authors use.

- `registry(*plugins)`: a fresh registry of swarmkit's built-ins plus the
  given plugin modules or objects (no other installed plugin leaks in);
- `small_scenario(**changes)`: a tiny valid scenario dict (dotted keys
  change values), quick enough for any test;
- `run_small(scenario, path, registry=None)`: run it into `path`, return
  the `RunData`;
- `check_sensor`, `check_selection`, `check_variation`: run a component
  through its contract (shapes, ranges, determinism) and raise
  AssertionError with a reason if it breaks it;
- `datasets(path)`: every dataset of a run file, to compare two runs;
- `check_resume(scenario, folder)`: stop a run part-way (as Ctrl-C would),
  resume it, and assert the file equals an uninterrupted run's — every
  component's `checkpoint_state()` / `restore_state()` at work.

Example, in a plugin's own test suite::

    from swarmkit import testing
    import my_plugin

    def test_my_sensor_conforms():
        testing.check_sensor("my-sensor", plugins=[my_plugin])
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from .engine import Run
from .interrupts import clear_stop, request_stop
from .plugins import Registry, build_registry, hookimpl, make_manager
from .scenario import load_scenario, set_dotted
from .store import RunData, RunWriter

SMALL = {
    "scenario": {"name": "small", "seed": 1, "steps": 400, "sample_every": 50},
    "world": {
        "type": "rectangular-arena",
        "width": 200.0,
        "height": 200.0,
        "items": {"count": 12},
    },
    "robot": {"type": "circular", "count": 8},
    "sensors": [{"type": "obstacle-rays"}, {"type": "item-rays"}],
    "task": {"type": "item-collection"},
    "evolution": {
        "type": "two-phase-medea",
        "evaluation_steps": 100,
        "evaluation_jitter": 20,
        "listening_steps": 20,
    },
}


def registry(*plugins, autoload: bool = False) -> Registry:
    """Built-ins plus `plugins` (modules or objects with hook implementations),
    each registered under its module's name (a module) or its class's name
    in lower case (an object): the first part of its components' qualified
    names."""
    pm = make_manager(autoload=autoload)
    for plugin in plugins:
        name = getattr(plugin, "__name__", None) or type(plugin).__name__.lower()
        pm.register(plugin, name=name)
    return build_registry(pm)


def small_scenario(**changes) -> dict:
    """A tiny valid scenario; `changes` maps dotted keys (with '__' for '.')."""
    data = copy.deepcopy(SMALL)
    for key, value in changes.items():
        set_dotted(data, key.replace("__", "."), value, "small_scenario")
    return data


def build_run(scenario: dict, registry: Registry | None = None, observers=()) -> Run:
    """A `Run` of `scenario` with every component set up, not yet stepped."""
    run = Run(load_scenario(scenario, registry=registry), observers=observers)
    run._setup()
    return run


def run_small(scenario: dict, path, registry: Registry | None = None) -> RunData:
    """Run `scenario` into the HDF5 file `path`; return its `RunData`."""
    path = Path(path)
    Run(
        load_scenario(scenario, registry=registry), observers=[RunWriter(path)]
    ).execute()
    return RunData(path)


def check_sensor(name: str, params: dict | None = None, plugins: Iterable = ()) -> None:
    """Check a sensor: finite `(N, width)` readings, deterministic, no aliasing."""
    scenario = small_scenario()
    scenario["sensors"] = [{"type": name, **(params or {})}]
    reg = registry(*plugins)
    readings = []
    for _ in range(2):
        run = build_run(scenario, reg)
        run.world.sense()
        out = np.full((run.n_robots, run.sensors[0].width), np.nan)
        run.sensors[0].read(run.world, out)
        assert run.sensors[0].width >= 1, f"sensor {name}: width must be >= 1"
        assert np.isfinite(out).all(), f"sensor {name}: left NaN or inf in its output"
        readings.append(out)
    assert np.array_equal(*readings), f"sensor {name}: same seed, different readings"


def check_selection(name: str, params: dict | None = None, plugins: Iterable = ()):
    """Check a selection: a valid index for any non-empty list, deterministic."""
    reg = registry(*plugins)
    entry = reg.get("selection", name)
    from .params import build_params

    p = build_params(entry.cls.Params, params or {}, "selection", "check", None)
    for n in (1, 2, 5, 50):
        fitness = np.random.default_rng(n).normal(size=n)
        picks = [
            entry.cls(p, np.random.default_rng(3)).select(fitness) for _ in range(2)
        ]
        assert picks[0] == picks[1], f"selection {name}: not deterministic"
        assert isinstance(picks[0], int) and 0 <= picks[0] < n, (
            f"selection {name}: returned {picks[0]!r} for a list of {n}"
        )


def check_variation(name: str, params: dict | None = None, plugins: Iterable = ()):
    """Check a variation: same shape, finite, does not modify its input."""
    reg = registry(*plugins)
    entry = reg.get("variation", name)
    from .params import build_params

    p = build_params(entry.cls.Params, params or {}, "variation", "check", None)
    parents = np.random.default_rng(0).uniform(-1, 1, (4, 38))
    before = parents.copy()
    child = entry.cls(p, np.random.default_rng(1)).mutate(parents)
    assert child.shape == parents.shape, f"variation {name}: shape changed"
    assert np.isfinite(child).all(), f"variation {name}: produced NaN or inf"
    assert np.array_equal(parents, before), f"variation {name}: modified its input"


class _StopAt:
    """Asks the run to stop (like Ctrl-C) at the first sample at or after `step`."""

    def __init__(self, step: int):
        self.step = step

    @hookimpl
    def swarmkit_sample(self, run, step, measures):
        if step >= self.step:
            request_stop()


def check_resume(
    scenario: dict,
    folder,
    registry: Registry | None = None,
    stops: Iterable[float] = (0.3, 0.7),
) -> None:
    """Assert that stopping and resuming a run changes nothing in its file.

    Runs `scenario` once without a stop, then again, stopping at each
    fraction of its steps in `stops` and resuming from the checkpoint the
    stop wrote; every dataset of the two files must be equal. Stops fall
    on samples, so use a `sample_every` well below the run length.
    """
    from .errors import RunInterrupted
    from .runner import execute_at

    data = copy.deepcopy(scenario)
    steps = int(data.get("scenario", {}).get("steps", 10_000))
    data.setdefault("scenario", {})["checkpoint_every"] = max(1, steps // 3)
    sc = load_scenario(data, registry=registry)
    folder = Path(folder)
    plain = execute_at(sc, folder / "plain.h5").path
    stopped = folder / "stopped.h5"
    for frac in stops:
        try:
            execute_at(sc, stopped, observers=[_StopAt(int(frac * steps))])
        except RunInterrupted:
            pass
        finally:
            clear_stop()
    result = execute_at(sc, stopped)
    assert result.path.exists(), "the resumed run did not complete"
    assert result.resumed_from is not None, "the run did not resume from a checkpoint"
    a, b = datasets(plain), datasets(result.path)
    assert a.keys() == b.keys(), f"datasets differ: {sorted(set(a) ^ set(b))}"
    for key in a:
        x, y = np.asarray(a[key]), np.asarray(b[key])
        same = x.shape == y.shape and np.array_equal(
            x, y, equal_nan=x.dtype.kind == "f"
        )
        assert same, (
            f"{key} differs after a stop and resume: some component's state is "
            f"missing from its checkpoint_state() (plugin guide, 'Run state')"
        )


def datasets(path) -> dict:
    """Every dataset of an HDF5 file by path, read into memory."""
    import h5py

    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):  # returns None: a value would stop the visit
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]

        f.visititems(visit)
    return out
