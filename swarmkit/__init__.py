"""swarmkit: distributed embodied evolution of robot swarms.

The public namespace: run and load experiments, and everything a plugin
author needs (the hook marker, the component base classes, parameter
helpers). See docs/ for the user guide and the plugin guide.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

# first: importing it refreshes numba's cache of swarmkit's own modules,
# before any module below loads a compiled function from it
from . import numba_cache  # noqa: F401
from .components import (
    STEP_EVENTS,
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
    ExperimentFailed,
    OutputError,
    PluginError,
    RunFailed,
    RunFileError,
    RunInterrupted,
    RunStopped,
    ScenarioError,
    SwarmkitError,
)
from .kernels import Kernel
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

    A scenario whose `[sweep]` has axes that `overrides` leaves open is an
    experiment: `run` refuses it (ScenarioError) and `run_experiment` runs
    it. The scenario's `replicates` are for `run_experiment` too.
    """
    from .runner import run_scenario

    return run_scenario(
        scenario, seed=seed, out=out, overrides=overrides, steps=steps, **options
    )


def run_experiment(
    scenario,
    *,
    out=None,
    seed=None,
    steps=None,
    replicates=None,
    axes=None,
    overrides=None,
    jobs=1,
    executor="local",
    scheduler=None,
    overwrite=False,
    progress=None,
):
    """Run an experiment (every sweep condition x replicate) like `swarmkit
    run`; return its `swarmkit.report.Experiment` (as `load_experiment`).

    :param scenario: a path to a TOML file, or a dict with the same layout.
    :param out: the experiment folder (default: `runs/<scenario name>`).
    :param seed: root seed; each run's seed derives from it and its position.
    :param steps: run length override.
    :param replicates: runs per condition (default: `scenario.replicates`).
    :param axes: sweep key -> the values to run (like `--axis`).
    :param overrides: dotted key -> value, or "key=value" strings (like
        `--set`); an overridden sweep key is fixed to that value.
    :param jobs: runs at a time; `executor` "local" (processes) or "dask"
        (`scheduler` "tcp://host:port", or a local cluster).
    :param progress: True for the live display `swarmkit run` draws (on
        stderr, or in a notebook), or a callable receiving snapshot dicts
        (done, failed, running, total, eta_s, and runs: file, step, steps,
        steps_per_s of each running run) as runs start, go and end.

    Running it again keeps complete runs and redoes the others. Runs that
    fail do not stop the rest; if any failed, `ExperimentFailed` is raised
    after all have run, with the experiment and the errors attached.
    """
    from .experiment import run_experiment as _run
    from .runner import override_keys, prepare_scenario

    sc = prepare_scenario(scenario, seed=seed, steps=steps, overrides=overrides)
    display = None
    if progress is True:
        from .display import ExperimentDisplay

        display = progress = ExperimentDisplay()
    try:
        result = _run(
            sc, out=out, fixed=override_keys(overrides), axes=axes,
            replicates=replicates, executor=executor, jobs=jobs,
            scheduler=scheduler, overwrite=overwrite, progress=progress or None,
        )  # fmt: skip
    finally:
        if display is not None:
            display.close()
    experiment = load_experiment(result.folder)
    if result.failed:
        raise ExperimentFailed(experiment, result.errors, result.total)
    return experiment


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
    "Kernel",
    "Marker",
    "NoParams",
    "Observer",
    "ExperimentFailed",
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
    "STEP_EVENTS",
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
    "run_experiment",
]
