"""Scheduled parameter changes during a run: the `[[schedule]]` tables.

    [[schedule]]
    every = 30                                # or: at = [30, 90, 150]
    unit = "generations"                      # or "steps" (the default)
    cycle = { "task.target" = [2, 1] }        # firing k takes value k mod 2
    set = { "evolution.selection.pressure" = 0.5 }   # the same at every firing

An entry fires after the step (or generation) it names has completed, so
`at = [3000]` changes what step 3001 sees. Every key and value is validated
when the scenario loads, exactly like an override; a key must name a
parameter its component lists in `live_params` (changing anything else
mid-run would be silently ignored or inconsistent).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator
from typing import Any

import attrs

from .errors import ScenarioError
from .params import ComponentSpec, dotted_items

UNITS = ("steps", "generations")
_ENTRY_KEYS = ("at", "every", "start", "unit", "set", "cycle")


@attrs.frozen
class Change:
    """One scheduled key: where it lands and its value(s)."""

    key: str  # the dotted scenario key, as written
    role: str  # engine role of the component ("task", "sensors[0]", ...)
    path: tuple[str, ...]  # parameter path inside that component
    values: tuple  # validated values; firing k takes values[k % len]
    raw: tuple  # the values as written (logged in the run file)
    where: str = attrs.field(default="", eq=False)  # e.g. "schedule.0.set.<key>"


@attrs.frozen
class ScheduleEntry:
    """One `[[schedule]]` table, validated."""

    unit: str
    at: tuple[int, ...]
    every: int
    start: int
    changes: tuple[Change, ...]
    table: dict = attrs.field(eq=False, repr=False)  # as written, for the dump

    def times(self) -> Iterator[int]:
        """Firing times in the entry's unit (unbounded for `every`)."""
        if self.at:
            yield from self.at
            return
        t = self.start
        while True:
            yield t
            t += self.every


def evolve_path(params: Any, path: tuple[str, ...], value: Any) -> Any:
    """A copy of the attrs `params` with `path` (nested fields) set to `value`."""
    head, *rest = path
    new = evolve_path(getattr(params, head), tuple(rest), value) if rest else value
    return attrs.evolve(params, **{head: new})


def _locate(setup, parts: list[str]) -> tuple[str, ComponentSpec, tuple[str, ...]]:
    """The component role, spec and parameter path a dotted key names."""
    node = getattr(setup, parts[0])
    role, i = parts[0], 1
    if isinstance(node, tuple):
        if len(parts) < 2 or not parts[1].isdigit():
            raise ValueError(f"{parts[0]} is an array: index it ({parts[0]}.0...)")
        index = int(parts[1])
        node, role, i = node[index], f"{parts[0]}[{index}]", 2
    while i < len(parts):
        value = getattr(node.params, parts[i], None)
        if not isinstance(value, ComponentSpec):
            break
        node, role, i = value, f"{role}.{parts[i]}", i + 1
    return role, node, tuple(parts[i:])


def _leaf(params: Any, path: tuple[str, ...]) -> Any:
    for name in path:
        params = getattr(params, name)
    return params


def check_schedule(
    data: dict, source: str, build: Callable[[dict], Any], registry
) -> tuple[ScheduleEntry, ...]:
    """Validate the `[[schedule]]` array of a scenario dict.

    :param build: builds a Setup from a scenario dict (raises ScenarioError).
    """
    tables = data.get("schedule", [])
    if isinstance(tables, dict):
        tables = [tables]
    if not isinstance(tables, list):
        raise ScenarioError(source, "schedule", "must be an array of tables")
    base = {k: v for k, v in data.items() if k not in ("sweep", "schedule")}
    return tuple(
        _entry(t, f"schedule.{i}", source, base, build, registry)
        for i, t in enumerate(tables)
    )


def _entry(table, where, source, base, build, registry) -> ScheduleEntry:
    if not isinstance(table, dict):
        raise ScenarioError(source, where, "must be a table")
    for key in table:
        if key not in _ENTRY_KEYS:
            raise ScenarioError(
                source,
                f"{where}.{key}",
                f"is not a schedule key; known: {', '.join(_ENTRY_KEYS)}.",
            )
    unit = table.get("unit", "steps")
    if unit not in UNITS:
        raise ScenarioError(
            source, f"{where}.unit", f"must be one of {', '.join(UNITS)}; got {unit!r}"
        )
    at, every, start = _times(table, where, source)
    changes = []
    for part in ("set", "cycle"):
        values = table.get(part, {})
        if not isinstance(values, dict):
            raise ScenarioError(
                source, f"{where}.{part}", "must be a table of dotted key = value"
            )
        for key, value in dotted_items(values):
            changes.append(
                _change(key, value, part, f"{where}.{part}.{key}", source, base, build)
            )
    if not changes:
        raise ScenarioError(source, where, "needs a `set` or a `cycle` table")
    _check_live(changes, source, build(base), registry)
    return ScheduleEntry(unit, at, every, start, tuple(changes), copy.deepcopy(table))


def _times(table, where, source) -> tuple[tuple[int, ...], int, int]:
    def positive_int(value, key) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ScenarioError(
                source, f"{where}.{key}", f"must be a positive integer; got {value!r}"
            )
        return value

    if ("at" in table) == ("every" in table):
        raise ScenarioError(source, where, "needs exactly one of `at` or `every`")
    if "at" in table:
        raw = table["at"] if isinstance(table["at"], list) else [table["at"]]
        at = tuple(positive_int(v, "at") for v in raw)
        if not at or list(at) != sorted(set(at)):
            raise ScenarioError(
                source, f"{where}.at", "must be increasing positive integers"
            )
        if "start" in table:
            raise ScenarioError(source, f"{where}.start", "only goes with `every`")
        return at, 0, 0
    every = positive_int(table["every"], "every")
    start = positive_int(table.get("start", every), "start")
    return (), every, start


def _change(key, value, part, where, source, base, build) -> Change:
    parts = key.split(".")
    if parts[0] in ("scenario", "sweep", "schedule"):
        raise ScenarioError(source, where, "can only change component parameters")
    values = value if part == "cycle" else [value]
    if part == "cycle" and (not isinstance(value, list) or not value):
        raise ScenarioError(source, where, "must be a non-empty array of values")
    from .scenario import set_dotted

    resolved, role, path = [], None, ()
    for v in values:
        trial = copy.deepcopy(base)
        set_dotted(trial, key, v, source)
        try:
            setup = build(trial)
        except ScenarioError as exc:
            raise ScenarioError(
                source, where, f"value {v!r} is invalid: {exc.detail}"
            ) from None
        try:
            role, spec, path = _locate(setup, parts)
        except ValueError as exc:
            raise ScenarioError(source, where, str(exc)) from None
        if not path or path == ("type",):
            raise ScenarioError(
                source,
                where,
                "must name one parameter of a component; a component's type or "
                "whole table cannot change during a run",
            )
        resolved.append(_leaf(spec.params, path))
    return Change(key, role, path, tuple(resolved), tuple(values), where)


def _check_live(changes, source, setup, registry) -> None:
    for ch in changes:
        _, spec, _ = _locate(setup, ch.key.split("."))
        cls = registry.get(spec.kind, spec.type).cls
        if ch.path[0] not in cls.live_params:
            live = ", ".join(sorted(cls.live_params)) or "none"
            raise ScenarioError(
                source,
                ch.where,
                f"cannot change during a run: {spec.kind} '{spec.type}' allows "
                f"changing only: {live}.",
            )


class Scheduler:
    """Fires a run's schedule entries at their steps or generations."""

    def __init__(self, entries: tuple[ScheduleEntry, ...]):
        self.entries = entries
        self._iters = [e.times() for e in entries]
        self._count = [0] * len(entries)
        self._next = [next(it) for it in self._iters]

    def due(self, step: int, generations: int | None) -> list[tuple[Change, int]]:
        """Changes to apply now, as (change, value index), in entry order."""
        out = []
        for i, entry in enumerate(self.entries):
            now = step if entry.unit == "steps" else generations
            while (
                self._next[i] is not None and now is not None and now >= self._next[i]
            ):
                k = self._count[i]
                out += [(ch, k % len(ch.values)) for ch in entry.changes]
                self._count[i] += 1
                self._next[i] = next(self._iters[i], None)
        return out

    def state(self) -> dict:
        """How many times each entry fired (enough to resume it)."""
        return {"count": list(self._count)}

    def restore(self, state: dict) -> None:
        """Fast-forward every entry to a saved `state()`."""
        counts = state.get("count", [])
        if len(counts) != len(self.entries):
            raise ValueError("the checkpoint's schedule has a different entry count")
        for i, count in enumerate(counts):
            self._iters[i] = self.entries[i].times()
            self._next[i] = next(self._iters[i])
            for _ in range(int(count)):
                self._next[i] = next(self._iters[i], None)
            self._count[i] = int(count)

    @property
    def next_step(self) -> float:
        """The earliest step-unit firing still to come (inf if none)."""
        steps = [
            t
            for e, t in zip(self.entries, self._next, strict=True)
            if e.unit == "steps" and t is not None
        ]
        return min(steps, default=float("inf"))

    @property
    def by_generation(self) -> bool:
        """Whether any entry counts generations."""
        return any(e.unit == "generations" for e in self.entries)
