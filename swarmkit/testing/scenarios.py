"""Small scenarios and runs for tests: the starting point of every check."""

from __future__ import annotations

import copy
from importlib.metadata import entry_points
from pathlib import Path

from ..engine import Run
from ..plugins import ENTRY_POINT_GROUP, Registry, build_registry, make_manager
from ..scenario import load_scenario, set_dotted
from ..store import RunData, RunWriter

#: a tiny mEDEA assembly (perceptron, rays, item collection): what
#: `small_scenario()` copies and changes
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


#: a tiny odNEAT assembly (NEAT networks, energy navigation), for markers
SMALL_ODNEAT = {
    "scenario": {"name": "small-odneat", "seed": 3, "steps": 400, "sample_every": 50},
    "world": {"type": "rectangular-arena", "width": 200.0, "height": 200.0},
    "robot": {"type": "circular", "count": 10, "radius": 5.0, "ray_range": 30.0},
    "sensors": [{"type": "obstacle-rays", "encoding": "distance"}, {"type": "energy"}],
    "actuators": [{"type": "differential-drive", "max_speed": 2.0}],
    "controller": {"type": "neat-network"},
    "task": {"type": "energy-navigation"},
    "evolution": {"type": "odneat", "preset": "odNForTune"},
}


def registry(*plugins, autoload: bool = False) -> Registry:
    """Built-ins plus `plugins` (modules or objects with hook implementations).

    Each is registered under the name that is the first part of its
    components' qualified names: a module's entry point name when an
    installed package points the `swarmkit.plugins` group at it (so
    `"example:rank"` means the same in a test as in `swarmkit run`), else
    its module name; an object's class name in lower case.
    """
    pm = make_manager(autoload=autoload)
    for plugin in plugins:
        pm.register(plugin, name=_plugin_name(plugin))
    return build_registry(pm)


def _plugin_name(plugin) -> str:
    module = getattr(plugin, "__name__", None)
    if module is None:
        return type(plugin).__name__.lower()
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.value == module:
            return ep.name
    return module


def small_scenario(**changes) -> dict:
    """A tiny valid scenario; `changes` maps dotted keys (with '__' for '.')."""
    return _changed(SMALL, changes, "small_scenario")


def _changed(base: dict, changes: dict, where: str) -> dict:
    data = copy.deepcopy(base)
    for key, value in changes.items():
        set_dotted(data, key.replace("__", "."), value, where)
    return data


def build_run(scenario: dict, registry: Registry | None = None, observers=()) -> Run:
    """A `Run` of `scenario` with every component set up, not yet stepped."""
    run = Run(load_scenario(scenario, registry=registry), observers=observers)
    run._setup()
    return run


def fused_passes(scenario: dict, registry: Registry | None = None) -> list[list[str]]:
    """The roles (``"world"``, ``"sensors[0]"``, ``"controller"``, ...) that
    each fused pass of `scenario` runs, in step order: a component whose
    kernel joined a pass is listed in it; one running its batch method is
    in none."""
    return build_run(scenario, registry)._control.passes


def run_small(scenario: dict, path, registry: Registry | None = None) -> RunData:
    """Run `scenario` into the HDF5 file `path`; return its `RunData`."""
    path = Path(path)
    Run(
        load_scenario(scenario, registry=registry), observers=[RunWriter(path)]
    ).execute()
    return RunData(path)


def small_odneat_scenario(**changes) -> dict:
    """A tiny odNEAT scenario (NEAT genomes); `changes` as `small_scenario`."""
    return _changed(SMALL_ODNEAT, changes, "small_odneat_scenario")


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
