"""swarmkit: distributed embodied evolution of robot swarms.

The public namespace: run and load experiments, and everything a plugin
author needs (the hook marker, the component base classes, parameter
helpers). See docs/ for the user guide and the plugin guide.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .components import (
    Actuator,
    Aggregate,
    Births,
    Body,
    Communication,
    Component,
    Controller,
    Evaluations,
    Marker,
    NoParams,
    Observer,
    Selection,
    Sensor,
    Strategy,
    StrategyEvents,
    Task,
    Variation,
)
from .errors import (
    OutputError,
    PluginError,
    RunFailed,
    RunFileError,
    RunInterrupted,
    RunStopped,
    ScenarioError,
    SwarmkitError,
)
from .params import ComponentSpec, at_least, between, component, param
from .plugins import hookimpl
from .world import ItemLayer, World

try:
    __version__ = version("swarmkit")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"


def run(scenario, *, seed=None, out=None, overrides=None, steps=None, **options):
    """Run one scenario; return the path of its HDF5 run file.

    :param scenario: a path to a TOML file, or a dict with the same layout.
    :param seed: root seed (default: `scenario.seed`).
    :param out: output folder (default: `runs/<scenario name>`).
    :param overrides: dotted key -> value, or a list of "key=value".
    :param steps: run length override (default: `scenario.steps`).
    :param options: `overwrite=True` to replace a different run in the way,
        `observers=[...]` extra observer objects for this run.
    """
    from .runner import run_scenario

    return run_scenario(
        scenario, seed=seed, out=out, overrides=overrides, steps=steps, **options
    )


def load(path):
    """Open a run file; return a `swarmkit.store.RunData`."""
    from .store import RunData

    return RunData(path)


def load_experiment(path):
    """Open an experiment folder; return a `swarmkit.report.Experiment`."""
    from .report import Experiment

    return Experiment(path)


__all__ = [
    "Actuator",
    "Aggregate",
    "Births",
    "Body",
    "Communication",
    "Component",
    "ComponentSpec",
    "Controller",
    "Evaluations",
    "ItemLayer",
    "Marker",
    "NoParams",
    "Observer",
    "OutputError",
    "PluginError",
    "RunFailed",
    "RunFileError",
    "RunInterrupted",
    "RunStopped",
    "ScenarioError",
    "Selection",
    "Sensor",
    "Strategy",
    "StrategyEvents",
    "SwarmkitError",
    "Task",
    "Variation",
    "World",
    "__version__",
    "at_least",
    "between",
    "component",
    "hookimpl",
    "load",
    "load_experiment",
    "param",
    "run",
]
