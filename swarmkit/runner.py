"""One run from a scenario to a file: output folder checks, then the engine.

The run file is `OUT/<scenario name>-seed<seed>.h5` with the resolved
scenario beside it as `.toml`. If that file already exists: a complete run
of the same resolved scenario is kept (and reported as such); an
unfinished run of the same scenario is redone; a run of a different
scenario is refused unless `overwrite=True`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import attrs

from .engine import ComponentFailed, Run
from .errors import OutputError, RunFailed, RunFileError, RunInterrupted
from .scenario import Scenario, load_scenario
from .store import RunData, RunWriter


@attrs.frozen
class RunResult:
    """What `run_scenario` did: the file, and whether it was already there."""

    path: Path
    reused: bool = False


def prepare_scenario(scenario, *, seed=None, steps=None, overrides=None) -> Scenario:
    """Load a scenario with `--set` overrides, seed and steps applied."""
    extra = {}
    if seed is not None:
        extra["scenario.seed"] = int(seed)
    if steps is not None:
        extra["scenario.steps"] = int(steps)
    if isinstance(overrides, dict):
        merged = {**overrides, **extra}
    else:
        from .scenario import parse_override

        merged = dict(parse_override(o) for o in overrides or [])
        merged.update(extra)
    return load_scenario(scenario, merged)


def run_path(scenario: Scenario, out=None) -> Path:
    """Where the run file of `scenario` goes."""
    folder = Path(out) if out is not None else Path("runs") / scenario.meta.name
    return folder / f"{scenario.meta.name}-seed{scenario.meta.seed}.h5"


def check_output(path: Path, scenario: Scenario, overwrite: bool) -> bool:
    """Check the output folder; return True if a finished identical run is there."""
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".swarmkit-write-test"):
            pass
    except OSError as exc:
        raise OutputError(
            f"{folder}: the output folder cannot be written ({exc.strerror or exc}). "
            f"Choose another with --out."
        ) from None
    if overwrite or not path.exists():
        return False
    try:
        old = RunData(path)
    except RunFileError:
        raise OutputError(
            f"{path} already exists and is not a readable swarmkit run file; "
            f"refusing to replace it. Use --overwrite, or another --out folder."
        ) from None
    if old.scenario_toml == scenario.to_toml():
        return old.status == "complete"
    raise OutputError(
        f"{path} holds a different run (its resolved scenario differs from this "
        f"one). Refusing to overwrite it: use --overwrite, or another --out folder."
    )


def run_scenario(
    scenario,
    *,
    seed=None,
    out=None,
    overrides=None,
    steps=None,
    overwrite=False,
    observers=(),
    progress=False,
) -> Path:
    """Run one scenario into its run file; see `swarmkit.run`."""
    return execute(
        prepare_scenario(scenario, seed=seed, steps=steps, overrides=overrides),
        out=out,
        overwrite=overwrite,
        observers=observers,
        progress=progress,
    ).path


def execute(
    scenario: Scenario, *, out=None, overwrite=False, observers=(), progress=False
) -> RunResult:
    """Run an already validated scenario into its default file under `out`."""
    return execute_at(
        scenario,
        run_path(scenario, out),
        overwrite=overwrite,
        observers=observers,
        progress=progress,
    )


def execute_at(
    scenario: Scenario, path: Path, *, overwrite=False, observers=(), progress=False
) -> RunResult:
    """Run an already validated scenario into the run file `path`."""
    if check_output(path, scenario, overwrite):
        return RunResult(path, reused=True)
    path.with_suffix(".toml").write_text(scenario.to_toml(), encoding="utf-8")
    extra = [RunWriter(path), *observers]
    if progress:
        extra.append(_progress_observer(scenario))
    run = Run(scenario, path=path, observers=[o for o in extra if o is not None])
    try:
        run.execute()
    except ComponentFailed as exc:
        raise RunFailed(
            path, exc.component, f"{type(exc.original).__name__}: {exc.original}"
        ) from exc.original
    except KeyboardInterrupt:
        raise RunInterrupted(path, run.step) from None
    return RunResult(path)


def _progress_observer(scenario: Scenario):
    try:
        entry = scenario.registry.get("observer", "progress")
    except KeyError:
        return None  # the progress plugin is blocked or absent: run quietly
    import numpy as np

    return entry.cls(entry.cls.Params(), np.random.default_rng(0))
