"""Scenarios: TOML -> validated attrs objects, overrides, the resolved dump.

A scenario file has a `[scenario]` table (name, seed, steps, ...), one table
per component (`[world]`, `[robot]`, `[[sensors]]`, `[[actuators]]`,
`[controller]`, `[task]`, `[communication]`, `[evolution]`, `[[observers]]`),
each with a `type` naming a registered component and that component's
parameters, and an optional `[sweep]` table of dotted keys -> lists of values.

Everything is checked before a run starts; every error names the file and
the dotted key. The resolved scenario (all defaults filled in) is written
back with tomli-w into every run file, so a run can be repeated from its log.
"""

from __future__ import annotations

import contextlib
import copy
import os
import re
import stat
import tomllib
from pathlib import Path
from typing import Any

import attrs
import tomli_w

from .errors import PluginError, ScenarioError, closest
from .params import (
    ComponentSpec,
    InvalidParam,
    at_least,
    between,
    build_params,
    component,
    dotted_items,
    param,
    params_to_dict,
    spec_to_dict,
)
from .plugins import Registry, build_registry, make_manager
from .schedule import ScheduleEntry, check_schedule

#: what a scenario name may be: it names files and folders under --out
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def _safe_name(instance, attribute, value):
    if not SAFE_NAME.fullmatch(value) or value.endswith(".") or ".." in value:
        raise InvalidParam(
            attribute.name,
            f"must be a file name of 1 to 100 characters: letters, digits, '.', "
            f"'_' and '-', starting with a letter or digit, without '..'; got "
            f"{value!r}",
        )


@attrs.frozen
class ScenarioMeta:
    """The `[scenario]` table: what the run is and how long it lasts."""

    name: str = param(
        "unnamed",
        help="name of the scenario (used in file names: letters, digits, '.', "
        "'_', '-')",
        validator=_safe_name,
    )
    description: str = param("", help="free text, kept in the run file")
    seed: int = param(
        0,
        help="root seed in 0..2^64-1; every component's generator derives from it",
        validator=between(0, 2**64 - 1),
    )
    steps: int = param(
        10_000, help="run length", unit="steps", validator=between(1, 2**53)
    )
    sample_every: int = param(
        100, help="interval between logged samples", unit="steps", validator=at_least(1)
    )
    checkpoint_every: int = param(
        50_000,
        help="steps between checkpoints of the whole simulation, from which an "
        "interrupted or killed run resumes (0 = none; each costs a copy of the "
        "run file, see docs/reliability.md)",
        unit="steps",
        validator=at_least(0),
    )
    replicates: int = param(
        1,
        help="replicates per condition (used by the sweep runner)",
        validator=between(1, 100_000),
    )
    plugins: tuple[str, ...] = param(
        (), help="extra plugin modules to import and register for this scenario"
    )
    block: tuple[str, ...] = param(
        (), help="plugin names (entry point or module) to block"
    )


@attrs.frozen
class Setup:
    """The components a scenario assembles (one table each)."""

    world: ComponentSpec = component("world", "rectangular-arena", help="the arena")
    robot: ComponentSpec = component("body", "circular", help="the robot body")
    sensors: tuple[ComponentSpec, ...] = component(
        "sensor", help="sensors, in input order", many=True
    )
    actuators: tuple[ComponentSpec, ...] = component(
        "actuator",
        ("differential-drive",),
        help="actuators; the controller's outputs are split among them in order",
        many=True,
    )
    controller: ComponentSpec = component(
        "controller", "recurrent-perceptron", help="genome family and phenotype"
    )
    task: ComponentSpec = component("task", "item-collection", help="rewards")
    communication: ComponentSpec = component(
        "communication", "ray-contact", help="who can send genomes to whom"
    )
    evolution: ComponentSpec = component(
        "strategy", "two-phase-medea", help="the on-board evolutionary algorithm"
    )
    record: ComponentSpec = component(
        "observer",
        "recorder",
        help="what of the swarm's behaviour the run file records, and how often "
        "(poses, genomes, fitness, per-robot states, items)",
    )
    observers: tuple[ComponentSpec, ...] = component(
        "observer", help="extra observers of run events", many=True
    )


TOP_LEVEL = (
    "scenario",
    "sweep",
    "schedule",
    *(f.name for f in attrs.fields(Setup)),
)


@attrs.frozen
class Scenario:
    """A validated scenario: metadata, components, sweep axes, source."""

    source: str
    meta: ScenarioMeta
    setup: Setup
    sweep: dict[str, tuple]
    registry: Registry = attrs.field(eq=False, repr=False)
    schedule: tuple[ScheduleEntry, ...] = ()

    def to_dict(self) -> dict:
        """The resolved scenario (defaults filled in) as a TOML-ready dict."""
        out: dict[str, Any] = {"scenario": params_to_dict(self.meta)}
        if self.sweep:
            out["sweep"] = {k: list(v) for k, v in self.sweep.items()}
        if self.schedule:
            out["schedule"] = [copy.deepcopy(e.table) for e in self.schedule]
        for f in attrs.fields(Setup):
            value = getattr(self.setup, f.name)
            if isinstance(value, tuple):
                out[f.name] = [spec_to_dict(v) for v in value]
            else:
                out[f.name] = spec_to_dict(value)
        return out

    def to_toml(self) -> str:
        """The resolved scenario as TOML text."""
        return tomli_w.dumps(self.to_dict())


#: resolved keys that do not change what a run computes
NOT_IDENTITY = ("checkpoint_every",)


def run_identity(toml_text: str, registry: Registry | None = None) -> str:
    """What makes two runs the same: the resolved scenario without the keys
    that do not change results (the checkpoint interval).

    With `registry` (the current run's) the text is first resolved again by
    today's code, so a parameter added since — whose default keeps the old
    behaviour — does not make a run written before look different. The
    registry is used as it is: nothing the text names is imported.
    """
    try:
        data = tomllib.loads(toml_text)
    except tomllib.TOMLDecodeError:
        return toml_text
    if registry is not None:
        # not resolvable by today's code (a removed key): compare as written
        with contextlib.suppress(Exception):
            data = tomllib.loads(_build(data, "<run file>", registry).to_toml())
    meta = data.get("scenario")
    if isinstance(meta, dict):
        for key in NOT_IDENTITY:
            meta.pop(key, None)
    return tomli_w.dumps(data)


MAX_SCENARIO_BYTES = 16 * 2**20


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file; errors name the file, line and column.

    Only regular files are read: a FIFO or a device is refused at once
    (opening one could block forever), and so is a file over 16 MiB.
    """
    path = Path(path)
    try:
        text = _read_regular(path)
    except FileNotFoundError:
        raise ScenarioError(
            str(path), None, "no such scenario file. Check the path."
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), None, f"cannot be read: {exc}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(
            str(path), None, f"is not valid TOML: {exc}. Fix the syntax there."
        ) from None


def _read_regular(path: Path) -> str:
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO must not block
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError(f"{path} is a folder, not a scenario file")
        if not stat.S_ISREG(st.st_mode):
            raise OSError(
                "it is not a regular file (a FIFO, device or socket); a scenario "
                "must be a TOML file"
            )
        if st.st_size > MAX_SCENARIO_BYTES:
            raise OSError(f"it is {st.st_size} bytes; scenarios are at most 16 MiB")
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read(MAX_SCENARIO_BYTES + 1)
    finally:
        os.close(fd)
    return data.decode("utf-8")


def parse_override(text: str, source: str = "--set") -> tuple[str, Any]:
    """Parse `key=value`; the value is read as TOML, else kept as a string."""
    if "=" not in text:
        raise ScenarioError(source, text, "must have the form key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ScenarioError(source, text, "has an empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def set_dotted(data: dict, key: str, value: Any, source: str) -> None:
    """Set `data[a][b][c] = value` for key 'a.b.c' (tables created as needed).

    A number selects an element of an array of tables: `actuators.1.encoding`.
    Setting a component's `type` to a different one drops the parameters of
    the old type from its table (they would not be valid for the new one).
    """
    parts = key.split(".")
    node: Any = data
    for i, part in enumerate(parts):
        where = ".".join(parts[: i + 1])
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError(
                    source, where, f"must index the array (0 to {len(node) - 1})"
                )
            if last:
                node[int(part)] = value
                return
            node = node[int(part)]
            continue
        if not isinstance(node, dict):
            raise ScenarioError(source, ".".join(parts[:i]), "is a value, not a table")
        if last:
            if part == "type" and node.get("type", value) != value:
                node.clear()  # the old type's parameters do not apply to the new
            node[part] = value
            return
        node = node.setdefault(part, {})


def load_scenario(
    scenario: str | Path | dict,
    overrides: dict[str, Any] | list[str] | None = None,
    *,
    registry: Registry | None = None,
) -> Scenario:
    """Read, override and validate a scenario (a path or a dict).

    :param overrides: dotted key -> value, or a list of "key=value" strings.
    :param registry: use this registry instead of building one from the
        scenario's plugin list (tests use it to register plugins directly).
    """
    if isinstance(scenario, dict):
        source, data = "<scenario dict>", copy.deepcopy(scenario)
    else:
        source, data = str(scenario), read_toml(scenario)
    for key, value in _overrides(overrides):
        set_dotted(data, key, value, source)
    return _build(data, source, registry)


def _overrides(overrides) -> list[tuple[str, Any]]:
    if not overrides:
        return []
    if isinstance(overrides, dict):
        return list(overrides.items())
    return [parse_override(o) for o in overrides]


def _build(data: dict, source: str, registry: Registry | None) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(source, None, "must be a table at the top level")
    if not data:
        raise ScenarioError(
            source,
            None,
            "is empty: a scenario needs at least a [scenario] table and usually "
            "[world], [robot], [task] and [evolution] (see "
            "scenarios/quickstart.toml).",
        )
    for key in data:
        if key not in TOP_LEVEL:
            raise ScenarioError(
                source,
                key,
                "is not a known top-level table."
                + closest(key, TOP_LEVEL)
                + f" Known: {', '.join(TOP_LEVEL)}.",
            )
    meta_table = data.get("scenario", {})
    if not isinstance(meta_table, dict):
        raise ScenarioError(source, "scenario", "must be a table")
    meta = build_params(ScenarioMeta, meta_table, "scenario", source, _no_component)
    if registry is None:
        try:
            registry = build_registry(make_manager(meta.plugins, meta.block))
        except PluginError as exc:
            raise ScenarioError(source, "scenario.plugins", str(exc)) from None

    def resolve(kind: str, table: Any, where: str) -> ComponentSpec:
        if not isinstance(table, dict):
            raise ScenarioError(
                source, where, f"must be a table with a 'type' ({kind})"
            )
        table = dict(table)
        name = table.pop("type", None)
        if name is None:
            raise ScenarioError(
                source,
                f"{where}.type",
                f"is missing; known {kind} types: {', '.join(registry.names(kind))}.",
            )
        try:
            entry = registry.get(kind, name)
        except KeyError as exc:
            raise ScenarioError(source, f"{where}.type", exc.args[0]) from None
        params = build_params(entry.cls.Params, table, where, source, resolve)
        return ComponentSpec(kind, name, params, entry.plugin)

    def build_setup(table: dict) -> Setup:
        body = {k: v for k, v in table.items() if k not in NOT_COMPONENTS}
        return build_params(Setup, body, "", source, resolve)

    setup = build_setup(data)
    from .feasibility import check_feasible

    check_feasible(setup, source, registry)
    sweep = _check_sweep(data, source, registry)
    schedule = check_schedule(data, source, build_setup, registry)
    return Scenario(source, meta, setup, sweep, registry, schedule)


NOT_COMPONENTS = ("scenario", "sweep", "schedule")


def _no_component(kind, table, where):
    raise AssertionError("the scenario table has no components")


def _check_sweep(data: dict, source: str, registry: Registry) -> dict[str, tuple]:
    sweep = data.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ScenarioError(source, "sweep", "must be a table of dotted key = [values]")
    out = {}
    for key, values in dotted_items(sweep):
        where = f"sweep.{key}"
        if not isinstance(values, list) or not values:
            raise ScenarioError(source, where, "must be a non-empty array of values")
        if key.split(".")[0] in NOT_COMPONENTS and key != "scenario.seed":
            raise ScenarioError(source, where, "cannot sweep the scenario table")
        for k, value in enumerate(values):
            if any(type(v) is type(value) and v == value for v in values[:k]):
                raise ScenarioError(
                    source, where, f"lists {value!r} twice: each value is one "
                    "condition, with run files of its own"
                )  # fmt: skip
        for value in values:
            trial = copy.deepcopy(data)
            trial.pop("sweep")
            trial.pop("schedule", None)  # checked once, against the base values
            set_dotted(trial, key, value, source)
            try:
                _build(trial, source, registry)
            except ScenarioError as exc:
                raise ScenarioError(
                    source, where, f"value {value!r} is invalid: {exc.detail}"
                ) from None
        out[key] = tuple(values)
    return out
