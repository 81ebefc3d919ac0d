"""One run from a scenario to a file: the lock, what is already there, the engine.

The run file is `OUT/<scenario name>-seed<seed>.h5` with the resolved
scenario beside it as `.toml`. One process at a time writes it (a lock
beside it, `swarmkit.locks`). What happens depends on what is there:

- a complete run of the same resolved scenario is kept (and reported);
- a checkpoint of the same run (`NAME.h5.ckpt`, left by a run that was
  interrupted, killed or stopped by a full disk) is resumed from;
- a run of a different scenario — complete or not — is refused unless
  `overwrite=True`, and even then replaced only when the new one completes;
- otherwise the run starts from step 0.

`scenario.checkpoint_every` does not make two runs different: a run may be
resumed with another checkpoint interval.
"""

from __future__ import annotations

import gc
from collections.abc import Callable
from pathlib import Path

import attrs

from .engine import ComponentFailed, Run
from .errors import (
    OutputError,
    RunFailed,
    RunFileError,
    RunInterrupted,
    RunStopped,
    ScenarioError,
)
from .locks import FileLock, describe_holder
from .scenario import Scenario, load_scenario, run_identity
from .store import RunFiles, RunWriter
from .store.checkpoint import (
    Checkpoint,
    checkpoint_step,
    read_checkpoint,
    rebuild_part,
)
from .store.checkpoint import software_versions as _software
from .store.reader import peek
from .store.safety import resource_problem, write_text_atomically


@attrs.frozen
class RunResult:
    """What `run_scenario` did: the file, and whether it was already there."""

    path: Path
    reused: bool = False
    resumed_from: int | None = None  # the checkpoint step it resumed from


@attrs.frozen
class RunPlan:
    """What `execute_at` will do with the files already there."""

    reuse: bool = False
    checkpoint: Checkpoint | None = None
    note: str = ""  # said to the user before the run (e.g. why it restarts)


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


def override_keys(overrides) -> list[str]:
    """The dotted keys of `overrides` (a dict, or "key=value" strings)."""
    if isinstance(overrides, dict):
        return list(overrides)
    return [o.split("=", 1)[0].strip() for o in overrides or []]


def refuse_open_axes(scenario: Scenario, fixed) -> None:
    """A single run of a scenario whose sweep has open axes is refused: it
    would silently run one condition of an experiment."""
    open_axes = [k for k in scenario.sweep if k not in fixed]
    if open_axes:
        example = open_axes[0]
        raise ScenarioError(
            scenario.source,
            "sweep",
            f"open axes {', '.join(open_axes)}: this scenario is an experiment. "
            f"Run it with swarmkit.run_experiment(...), or run one condition by "
            f"giving every axis a value, e.g. overrides={{'{example}': "
            f"{scenario.sweep[example][0]!r}}}.",
        )


def check_assembly(scenario: Scenario) -> None:
    """Set up every component of `scenario` without stepping, so components
    that do not fit together fail here, naming the table that raised, and
    not at step 0 of a run (what `swarmkit validate` does)."""
    run = Run(scenario)
    try:
        run._setup()
    except ComponentFailed as exc:
        original = exc.original
        raise ScenarioError(
            scenario.source,
            exc.role,
            f"the components cannot be set up together: {exc.component} raised "
            f"{type(original).__name__}: {original}",
        ) from None


def run_path(scenario: Scenario, out=None) -> Path:
    """Where the run file of `scenario` goes (always inside `out`)."""
    folder = Path(out) if out is not None else Path("runs") / scenario.meta.name
    return folder / f"{scenario.meta.name}-seed{scenario.meta.seed}.h5"


def prepare_folder(folder: Path) -> None:
    """Create the output folder and check it can be written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".swarmkit-write-test-{id(folder)}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise OutputError(
            f"{folder}: the output folder cannot be written ({exc.strerror or exc}). "
            f"Choose another with --out."
        ) from None


def plan_run(
    files: RunFiles, scenario: Scenario, overwrite: bool, replace: bool = False
) -> RunPlan:
    """Decide from the files already there: keep, resume, or start afresh.

    :param overwrite: replace a complete run of this scenario (run it again)
        and anything in the way that is not this run; a checkpoint of this
        run is still resumed, so the same command resumes after a kill.
    :param replace: files in the way that are not this run (unreadable, or
        another scenario's) are replaced instead of refused — an experiment
        owns its folder.
    """
    mine = run_identity(scenario.to_toml(), scenario.registry)
    replace = replace or overwrite
    if files.final.exists():
        try:
            old_attrs, old_toml, _ = peek(files.final)
        except RunFileError:
            if not replace:
                raise OutputError(
                    f"{files.final} already exists and is not a readable swarmkit "
                    f"run file; refusing to replace it. Use --overwrite, or another "
                    f"--out folder."
                ) from None
            old_attrs, old_toml = {}, ""
        same = run_identity(old_toml, scenario.registry) == mine
        if old_toml and not same and not replace:
            raise OutputError(
                f"{files.final} holds a different run (its resolved scenario "
                f"differs from this one). Refusing to overwrite it: use "
                f"--overwrite, or another --out folder."
            )
        if same and old_attrs.get("status") == "complete":
            return RunPlan() if overwrite else RunPlan(reuse=True)
    return _plan_unfinished(files, scenario, mine, replace)


def _plan_unfinished(files, scenario, mine: str, replace: bool) -> RunPlan:
    if files.checkpoint.exists():
        return _plan_from_checkpoint(files, scenario, mine, replace)
    if files.part.exists():
        try:
            old_attrs, old_toml, _ = peek(files.part)
        except RunFileError:
            return RunPlan()  # killed before its first checkpoint: nothing kept
        if run_identity(old_toml, scenario.registry) != mine and not replace:
            raise _different_unfinished(files.part, old_attrs)
    return RunPlan()


def _plan_from_checkpoint(files, scenario, mine: str, replace: bool) -> RunPlan:
    try:
        old_attrs, old_toml, _ = peek(files.checkpoint)
        checkpoint = read_checkpoint(files.checkpoint)
    except RunFileError as exc:
        return RunPlan(note=f"note: {exc} Starting the run again from step 0.")
    if run_identity(old_toml, scenario.registry) != mine:
        if replace:
            return RunPlan()
        raise _different_unfinished(files.checkpoint, old_attrs)
    now = _software(scenario.registry.pm)
    if checkpoint.software != now:
        return RunPlan(
            note=f"note: {files.checkpoint} was written by {checkpoint.software}; "
            f"this is {now}. Resuming could mix two versions' behaviour in one "
            f"run, so it starts again from step 0."
        )
    return RunPlan(checkpoint=checkpoint)


def _different_unfinished(path: Path, attrs: dict) -> OutputError:
    return OutputError(
        f"{path} holds an unfinished run of a different scenario (status "
        f"{attrs['status']}, {attrs['steps_done']} steps); refusing to discard it. "
        f"Use --overwrite, or another --out folder."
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
    notify=None,
) -> Path:
    """Run one scenario into its run file; see `swarmkit.run`."""
    sc = prepare_scenario(scenario, seed=seed, steps=steps, overrides=overrides)
    refuse_open_axes(sc, override_keys(overrides))
    return execute(
        sc,
        out=out,
        overwrite=overwrite,
        observers=observers,
        progress=progress,
        notify=notify,
    ).path


def execute(
    scenario: Scenario,
    *,
    out=None,
    overwrite=False,
    observers=(),
    progress=False,
    notify=None,
) -> RunResult:
    """Run an already validated scenario into its default file under `out`."""
    return execute_at(
        scenario,
        run_path(scenario, out),
        overwrite=overwrite,
        observers=observers,
        progress=progress,
        notify=notify,
    )


#: A finished run of this many robots is collected at once (`_execute`):
#: at N = 100,000 a world holds about 400 MiB; a full collection costs
#: 10-100 ms, too much to pay after every small run.
COLLECT_FROM = 10_000


def execute_at(
    scenario: Scenario,
    path: Path,
    *,
    overwrite=False,
    observers=(),
    progress=False,
    notify: Callable[[str], None] | None = None,
    replace=False,
) -> RunResult:
    """Run an already validated scenario into the run file `path`.

    :param notify: receives one-line notes for the user (resuming, why a
        run starts again).
    :param replace: replace files in the way that are not this run (see
        `plan_run`); experiments use it for the files of their own folder.
    """
    files = RunFiles.of(path)
    prepare_folder(files.final.parent)
    lock = FileLock(files.lock, f"run file {files.final}").acquire()
    try:
        plan = plan_run(files, scenario, overwrite, replace)
        if plan.reuse:
            return RunResult(files.final, reused=True)
        say = notify or (lambda text: None)
        if plan.note:
            say(plan.note)
        write_text_atomically(files.final.with_suffix(".toml"), scenario.to_toml())
        checkpoint = plan.checkpoint
        if checkpoint is not None:
            rebuild_part(files, checkpoint)
            gone = (
                f"; the process that was writing it ({describe_holder(lock.previous)}) "
                f"is gone"
                if lock.previous
                else ""
            )
            say(
                f"resuming {files.final} from step {checkpoint.step} (checkpoint of "
                f"{checkpoint.created}){gone}"
            )
        else:
            files.checkpoint.unlink(missing_ok=True)  # not this run's, or stale
        return _execute(scenario, files, lock, checkpoint, observers, progress)
    finally:
        lock.release()


def _execute(scenario, files, lock, checkpoint, observers, progress) -> RunResult:
    writer = RunWriter(files.final, lock=lock)
    extra = [writer, *observers]
    if progress:
        extra.append(_progress_observer(scenario))
    run = Run(
        scenario,
        path=files.final,
        observers=[o for o in extra if o is not None],
        resume=checkpoint,
    )
    try:
        run.execute()
    except ComponentFailed as exc:
        raise _failure(scenario, files, run, writer, exc) from exc.original
    except KeyboardInterrupt:
        step = _checkpoint_step(files)
        raise RunInterrupted(
            files.part, run.step, checkpoint=step is not None and step == run.step
        ) from None
    result = RunResult(files.final, resumed_from=run.resumed_from)
    if run.n_robots >= COLLECT_FROM:
        # a run is a reference cycle (a strategy holds its run): without a
        # full collection now its world stays until the collector's next
        # one, and the next run of a loop builds its own beside it
        del run
        gc.collect()
    return result


def _failure(scenario, files, run, writer, exc: ComponentFailed) -> RunFailed:
    original = exc.original
    cause = resource_problem(original)
    if cause is not None:
        step = _checkpoint_step(files)
        kept = None if step is None else (files.checkpoint, step)
        where = files.part
        if writer.broken is not None:
            where = f"{files.part} (damaged by the failed write; do not use it)"
        return RunStopped(where, cause, run.step, kept, detail=str(original)[:300])
    files.checkpoint.unlink(missing_ok=True)  # a failed run starts again
    where = scenario.source + (f": {exc.role}" if exc.role else "")
    return RunFailed(
        files.part,
        exc.component,
        f"{type(original).__name__}: {original}",
        where=where,
    )


def _checkpoint_step(files: RunFiles) -> int | None:
    return checkpoint_step(files.checkpoint) if files.checkpoint.exists() else None


def _progress_observer(scenario: Scenario):
    try:
        entry = scenario.registry.get("observer", "progress")
    except KeyError:
        return None  # the progress plugin is blocked or absent: run quietly
    import numpy as np

    return entry.cls(entry.cls.Params(), np.random.default_rng(0))
