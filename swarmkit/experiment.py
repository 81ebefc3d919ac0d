"""Experiments: every sweep condition x every replicate, into one folder.

A scenario whose `[sweep]` has axes left open (not fixed with `--set`), or
that asks for more than one replicate, is an *experiment*. Its folder holds

    OUT/experiment.toml        the resolved scenario with its [sweep] table
    OUT/index.csv              one row per run: condition, replicate, seed,
                               axis values, file, status, error
    OUT/<condition>/rep-NNN.h5 one run file per (condition, replicate), with
                               its resolved single-run scenario beside it

One process at a time runs an experiment in a folder (`experiment.lock`);
the index is rewritten atomically under its own short lock, so that a pool
worker whose parent died can still record how its run ended, and the index
always says what the files say (`planned`, `running`, `complete`, `failed`,
`interrupted`, `stale`).

Conditions are named from the axis values (`pressure=0.5`). The seed of a
run comes from the scenario seed and the run's position in the grid — the
index of each axis value in the scenario's `[sweep]` lists and the
replicate number — through `numpy.random.SeedSequence`, never from the
worker that runs it, so any executor gives identical files. Re-running the
command keeps complete runs and redoes the rest; narrowing the axes or the
replicates runs a subset of the same grid.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import itertools
import re
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import attrs
import numpy as np
import tomli_w

from .errors import OutputError, ScenarioError
from .progress import ExperimentProgress
from .scenario import Scenario, set_dotted

INDEX_COLUMNS = (
    "condition",
    "position",
    "replicate",
    "seed",
    "file",
    "status",
    "error",
)


@attrs.frozen
class PlannedRun:
    """One (condition, replicate) of an experiment."""

    condition: str
    values: tuple[tuple[str, Any], ...]  # (dotted key, value) per axis
    position: tuple[int, ...]  # index of each value in the scenario's [sweep]
    replicate: int
    seed: int
    file: str  # relative to the experiment folder
    scenario: dict = attrs.field(eq=False, repr=False)  # resolved, single run


def condition_label(values: Sequence[tuple[str, Any]]) -> str:
    """`pressure=0.5,sigma=0.1` from the axis values (short keys if unique).

    A safe folder name: letters, digits and `.,=+-_` only, never `.` or
    `..`, and at most 120 characters (longer ones end in a hash).
    """
    if not values:
        return "base"
    short = [key.rsplit(".", 1)[-1] for key, _ in values]
    keys = short if len(set(short)) == len(short) else [key for key, _ in values]
    text = ",".join(f"{k}={_fmt(v)}" for k, (_, v) in zip(keys, values, strict=True))
    label = re.sub(r"[^A-Za-z0-9.,=+_-]", "_", text)
    if len(label) > 120:
        digest = hashlib.sha256(label.encode()).hexdigest()[:12]
        label = f"{label[:100]}-{digest}"
    return label if label.strip(".") else f"_{label}"


def _fmt(value) -> str:
    if isinstance(value, float) and value.is_integer():
        return f"{value:.1f}"
    return str(value)


def run_seed(seed: int, position: Sequence[int], replicate: int) -> int:
    """The seed of the run at `position` in the grid (non-negative, 63-bit)."""
    seq = np.random.SeedSequence(seed, spawn_key=(*position, replicate))
    return int(seq.generate_state(1, np.uint64)[0] >> np.uint64(1))


def is_experiment(
    scenario: Scenario, fixed: Sequence[str] = (), replicates: int | None = None
) -> bool:
    """True if the scenario has open sweep axes or several replicates
    (`replicates`, when given, replaces the scenario's)."""
    open_axes = [k for k in scenario.sweep if k not in fixed]
    n = scenario.meta.replicates if replicates is None else replicates
    return bool(open_axes) or n > 1


def plan(
    scenario: Scenario,
    *,
    fixed: Sequence[str] = (),
    axes: dict[str, list] | None = None,
    replicates: int | None = None,
) -> list[PlannedRun]:
    """Every run of the experiment, in grid order.

    :param fixed: sweep keys fixed by overrides (their base value is used,
        and must be one of the axis values).
    :param axes: narrowed axes, key -> subset of the scenario's values.
    :param replicates: replicate count (default: `scenario.replicates`).
    """
    base = scenario.to_dict()
    sweep = {k: list(v) for k, v in scenario.sweep.items()}
    chosen: dict[str, list[int]] = {k: list(range(len(v))) for k, v in sweep.items()}
    for key in fixed:
        if key in sweep:
            value = _get(base, key)
            chosen[key] = [_position(sweep, key, value, "--set")]
    for key, values in (axes or {}).items():
        if key not in sweep:
            raise ScenarioError(
                scenario.source,
                f"sweep.{key}",
                f"is not a sweep axis; axes: {', '.join(sweep) or '(none)'}",
            )
        chosen[key] = [_position(sweep, key, v, "--axis") for v in values]
    n_rep = scenario.meta.replicates if replicates is None else replicates
    base.pop("sweep", None)
    keys = list(sweep)
    runs = []
    for position in itertools.product(*(chosen[k] for k in keys)):
        values = tuple((k, sweep[k][i]) for k, i in zip(keys, position, strict=True))
        label = condition_label(values)
        for rep in range(n_rep):
            seed = run_seed(scenario.meta.seed, position, rep)
            data = copy.deepcopy(base)
            for key, value in values:
                set_dotted(data, key, value, scenario.source)
            data["scenario"]["seed"] = seed
            data["scenario"]["replicates"] = 1
            file = f"{label}/rep-{rep:03d}.h5"
            runs.append(PlannedRun(label, values, position, rep, seed, file, data))
    return runs


def _get(data: dict, key: str):
    node = data
    for part in key.split("."):
        node = node[part]
    return node


def _position(sweep: dict, key: str, value, option: str) -> int:
    values = sweep[key]
    for i, v in enumerate(values):
        if v == value:
            return i
    raise ScenarioError(
        option,
        key,
        f"{value!r} is not one of the sweep values {values}; a run's seed comes "
        f"from its position in the grid, so narrow to those values",
    )


def identity(scenario: Scenario) -> str:
    """What makes two experiments the same: the resolved scenario without
    the replicate count and without the base values of the sweep axes."""
    data = scenario.to_dict()
    data["scenario"].pop("replicates", None)
    for key in scenario.sweep:
        parent = _get(data, key.rsplit(".", 1)[0]) if "." in key else data
        parent.pop(key.rsplit(".", 1)[-1], None)
    return tomli_w.dumps(data)


def check_folder(folder: Path, scenario: Scenario, overwrite: bool) -> None:
    """Refuse a folder that holds another experiment (reads only)."""
    marker = folder / "experiment.toml"
    if overwrite or not folder.exists():
        return
    if not marker.exists():
        # single runs of the scenario (its default folder is the same) sit at
        # the top level and never collide with the condition folders
        stray = [p for p in folder.rglob("*.h5") if p.parent != folder]
        if stray:
            raise OutputError(
                f"{folder} already holds run files that are not part of an "
                f"experiment (such as {stray[0]}); use another --out folder, "
                f"or --overwrite."
            )
        return
    from .scenario import load_scenario

    try:
        theirs = identity(load_scenario(marker, registry=scenario.registry))
    except ScenarioError as exc:
        raise OutputError(
            f"{folder} holds an experiment whose scenario no longer loads "
            f"({exc}); use another --out folder, or --overwrite."
        ) from None
    mine = identity(scenario)
    if theirs != mine:
        raise OutputError(
            f"{folder} holds another experiment "
            f"({_first_difference(theirs, mine)}); refusing to mix its runs "
            f"with these. Use another --out folder, or --overwrite to start "
            f"this experiment there."
        )


def create_folder(folder: Path, scenario: Scenario) -> None:
    """Create the folder (checking it is writable) and write experiment.toml."""
    from .store.safety import write_text_atomically

    try:
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomically(folder / "experiment.toml", scenario.to_toml())
    except OSError as exc:
        raise OutputError(
            f"{folder}: the output folder cannot be written "
            f"({exc.strerror or exc}). Choose another with --out."
        ) from None


def _first_difference(theirs: str, mine: str) -> str:
    a, b = _flat(tomllib.loads(theirs)), _flat(tomllib.loads(mine))
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            return f"{key} is {a.get(key)!r} there, {b.get(key)!r} here"
    return "it differs"


def _flat(data, prefix=""):
    out = {}
    if isinstance(data, dict):
        for k, v in data.items():
            out.update(_flat(v, f"{prefix}{k}."))
    elif isinstance(data, list) and data and isinstance(data[0], dict):
        for i, v in enumerate(data):
            out.update(_flat(v, f"{prefix[:-1]}[{i}]."))
    else:
        out[prefix[:-1]] = data
    return out


def _index_lock(folder: Path):
    from .locks import FileLock

    return FileLock(folder / "index.csv.lock", f"the index of {folder}")


def write_index(folder: Path, runs: list[PlannedRun], status: dict[str, tuple]) -> None:
    """Rewrite index.csv (atomically): every planned run and its status."""
    with _index_lock(folder).acquire(wait=10):
        _write_index(folder, runs, status)


def _write_index(folder: Path, runs: list[PlannedRun], status: dict[str, tuple]):
    axes = [k for k, _ in runs[0].values] if runs else []
    planned = {r.file for r in runs}
    # runs of this experiment outside this (narrowed) plan are kept
    rows = [row for row in read_index(folder) if row["file"] not in planned]
    for r in runs:
        st, err = status.get(r.file, ("planned", ""))
        row = {
            "condition": r.condition,
            "position": "-".join(map(str, r.position)),
            "replicate": r.replicate,
            "seed": r.seed,
            "file": r.file,
            "status": st,
            "error": err,
        }
        row.update({k: v for k, v in r.values})
        rows.append(row)
    rows.sort(key=_grid_order)
    _save_rows(folder, rows, [*INDEX_COLUMNS, *axes])


def _save_rows(folder: Path, rows: list[dict], fields: list[str]) -> None:
    tmp = folder / ".index.csv.tmp"
    with tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(folder / "index.csv")


def record_outcome(folder, file: str, status: str, error: str = "") -> None:
    """Set one run's status in index.csv (a worker whose parent is gone)."""
    folder = Path(folder)
    with _index_lock(folder).acquire(wait=10):
        path = folder / "index.csv"
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            fields = list(reader.fieldnames or INDEX_COLUMNS)
            rows = list(reader)
        for row in rows:
            if row.get("file") == file:
                row["status"], row["error"] = status, error
        _save_rows(folder, rows, fields)


def _grid_order(row: dict) -> tuple:
    try:
        position = tuple(int(p) for p in str(row.get("position", "")).split("-") if p)
        return position, int(row["replicate"])
    except (TypeError, ValueError):
        return (), 0


def read_index(folder: Path) -> list[dict]:
    """The rows of index.csv ([] if there is none)."""
    path = Path(folder) / "index.csv"
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8", errors="replace") as f:
        return [row for row in csv.DictReader(f) if isinstance(row.get("file"), str)]


def index_entry_path(folder: Path, file: str) -> Path | None:
    """The run file an index entry names, or None if it is not a relative path
    inside the experiment folder (an entry may never point elsewhere)."""
    if not file or "\x00" in file:
        return None
    rel = Path(file)
    if rel.is_absolute() or ".." in rel.parts or rel.suffix != ".h5":
        return None
    full = (folder / rel).resolve()
    root = folder.resolve()
    if root not in full.parents:
        return None
    return folder / rel


@attrs.frozen
class ExperimentResult:
    """What `run_experiment` did.

    `complete` counts every complete run of the plan (`completed` of them in
    this invocation, `skipped` already complete before it); `resumed` runs
    went on from a checkpoint, `retried` ones lost a worker once.
    """

    folder: Path
    total: int
    complete: int
    failed: int
    interrupted: int
    skipped: int  # complete before this invocation, kept
    errors: tuple[tuple[str, str], ...] = ()  # (file, error) of failed runs
    completed: int = 0
    resumed: int = 0
    retried: int = 0


def run_experiment(
    scenario: Scenario,
    *,
    out=None,
    fixed: Sequence[str] = (),
    axes: dict[str, list] | None = None,
    replicates: int | None = None,
    executor: str = "local",
    jobs: int = 1,
    scheduler: str | None = None,
    overwrite: bool = False,
    progress=None,
) -> ExperimentResult:
    """Run every planned run not yet complete; see the module docstring.

    :param progress: optional callable receiving a snapshot dict (done,
        failed, running, total, eta_s, and runs: file, step, steps and
        steps_per_s of each running run) as runs start, go and end.
    """
    from .locks import FileLock

    folder = Path(out) if out is not None else Path("runs") / scenario.meta.name
    runs = plan(scenario, fixed=fixed, axes=axes, replicates=replicates)
    created = not folder.exists()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"{folder}: the output folder cannot be written "
            f"({exc.strerror or exc}). Choose another with --out."
        ) from None
    lock = FileLock(folder / "experiment.lock", f"experiment folder {folder}")
    lock.acquire()
    ex = None
    try:
        check_folder(folder, scenario, overwrite)
        status, todo = _todo(folder, runs, scenario, overwrite)
        # start the executor before writing anything: a scheduler that does not
        # answer leaves no half-made folder behind
        from .executors import make_executor

        ex = make_executor(executor, jobs, scheduler) if todo else None
        create_folder(folder, scenario)
        return _run(folder, runs, status, todo, ex, progress)
    finally:
        if ex is not None:
            ex.close()
        lock.release()
        if created and not any(folder.iterdir()):
            folder.rmdir()  # nothing was run: leave nothing behind


def _todo(folder, runs, scenario, overwrite):
    """The statuses the files show now, and the tasks of the runs to do."""
    from .errors import RunFileError
    from .scenario import load_scenario, run_identity
    from .store.reader import peek

    status: dict[str, tuple[str, str]] = {}
    todo = []
    for r in runs:
        path = folder / r.file
        loaded = load_scenario(r.scenario, registry=scenario.registry)
        resolved = loaded.to_toml()
        try:
            attrs, text, _ = peek(path)
        except RunFileError:
            attrs = None
        if attrs is not None and not overwrite:
            reg = scenario.registry
            same = run_identity(text, reg) == run_identity(resolved, reg)
            if same and attrs["status"] == "complete" and path.exists():
                status[r.file] = ("complete", "")
                continue
            status[r.file] = (attrs["status"], attrs.get("error", ""))
        todo.append(
            {
                "scenario": r.scenario,
                "path": str(path),
                "overwrite": overwrite,
                "index": {"folder": str(folder), "file": r.file},
                "steps": int(loaded.meta.steps),
            }
        )
    return status, todo


def _run(folder, runs, status, todo, ex, progress) -> ExperimentResult:
    skipped = len(runs) - len(todo)
    by_path = {str(folder / r.file): r.file for r in runs}
    counts = {"complete": 0, "failed": 0, "interrupted": 0}
    errors = []
    resumed = retried = 0
    tracker = ExperimentProgress(
        len(runs),
        skipped,
        {by_path[t["path"]]: t["steps"] for t in todo},
        ex.workers if ex else 1,
    )
    tell = (lambda: progress(tracker.snapshot())) if progress else (lambda: None)

    def report(path, step, steps, rate):
        tracker.advanced(by_path[path], step, steps, rate)
        tell()

    write_index(folder, runs, status)
    for outcome in ex.results(todo, report if progress else None) if ex else ():
        file = by_path[outcome["path"]]
        state = outcome["status"]
        status[file] = (state, outcome.get("error", "") if state != "running" else "")
        write_index(folder, runs, status)
        if state == "running":
            tracker.started(file)
            tell()
            continue
        counts[state] = counts.get(state, 0) + 1
        if state == "failed":
            errors.append((file, outcome.get("error", "")))
        resumed += outcome.get("resumed_from") is not None
        retried += outcome.get("attempts", 1) > 1
        tracker.finished(file, state, outcome.get("wall_s", 0.0))
        tell()
    return ExperimentResult(
        folder,
        len(runs),
        skipped + counts["complete"],
        counts["failed"],
        counts["interrupted"],
        skipped,
        tuple(errors),
        completed=counts["complete"],
        resumed=resumed,
        retried=retried,
    )
