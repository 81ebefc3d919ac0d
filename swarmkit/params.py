"""Component parameters: declared once as frozen attrs classes, built from TOML.

A component declares its parameters as a frozen attrs class whose fields
carry a default, a help text and a unit (`param`), a range (`between`,
`at_least`) or a set of choices (`typing.Literal`). The same declaration
validates scenarios, fills in defaults for the resolved scenario, and
renders the scenario reference and `swarmkit plugins`.

A field may also hold another component (`component`): its TOML value is a
table with a `type` key naming a registered component of that kind, plus that
component's own parameters. Strategies use this for their selection and
variation operators.
"""

from __future__ import annotations

import math
import types
import typing
from typing import Any, Literal

import attrs

from .errors import ScenarioError, closest

_MISSING = attrs.NOTHING


def param(default: Any = _MISSING, *, help: str, unit: str = "", validator=None):
    """Declare one parameter with its default, help text and unit."""
    metadata = {"help": help, "unit": unit}
    if default is _MISSING:
        return attrs.field(metadata=metadata, validator=validator)
    if isinstance(default, list):
        default = _freeze(default)
    return attrs.field(default=default, metadata=metadata, validator=validator)


def component(kind: str, default=None, *, help: str, many=False):
    """Declare a field that holds a component of `kind` (a TOML table).

    `default` is a type name, or a table with a `type` and preset
    parameters (a table the scenario writes without a `type` is laid over
    the preset). With `many=True` the value is an array of tables (e.g. the
    sensor list) and `default` a tuple of type names used when the key is
    absent.
    The built value is a `ComponentSpec` (or a tuple of them).
    """
    metadata = {"help": help, "unit": "", "component": kind, "many": many}
    if many:
        metadata["default_types"] = tuple(default or ())
        return attrs.field(factory=tuple, metadata=metadata)
    if default is None:
        return attrs.field(metadata=metadata)
    return attrs.field(default=default, metadata=metadata)


@attrs.frozen
class ComponentSpec:
    """A component chosen by a scenario: its kind, type name and parameters."""

    kind: str
    type: str
    params: Any
    plugin: str = ""


class InvalidParam(ValueError):
    """A parameter value failed its validator; `field` names the parameter."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def _num(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def between(lo: float, hi: float):
    """Validator: a number in the closed interval [lo, hi]."""

    def check(instance, attribute, value):
        if not (lo <= value <= hi):
            raise InvalidParam(
                attribute.name,
                f"must be a number in [{_num(lo)}, {_num(hi)}]; got {value!r}",
            )

    return check


def at_least(lo: float, *, strict: bool = False):
    """Validator: a number >= lo (or > lo with strict=True)."""

    def check(instance, attribute, value):
        if value < lo or (strict and value == lo):
            sign = ">" if strict else ">="
            raise InvalidParam(
                attribute.name, f"must be a number {sign} {_num(lo)}; got {value!r}"
            )

    return check


def _freeze(value):
    if isinstance(value, list | tuple):
        return tuple(_freeze(v) for v in value)
    return value


def describe_type(tp) -> str:
    """A short human name for a parameter's type, for errors and docs."""
    origin = typing.get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"array of {describe_type(args[0])}"
        return "array [" + ", ".join(describe_type(a) for a in args) + "]"
    if origin in (types.UnionType, typing.Union):  # X | None: None = "not set"
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return " or ".join(describe_type(a) for a in args)
    return {bool: "boolean", int: "integer", float: "number", str: "string"}.get(
        tp, getattr(tp, "__name__", str(tp))
    )


def convert(value: Any, tp, where: str, source: str):
    """Check and convert one TOML value to the declared type."""

    def bad():
        raise ScenarioError(
            source,
            where,
            f"must be {describe_type(tp)}; got {value!r} ({type(value).__name__})",
        )

    origin = typing.get_origin(tp)
    if tp is type(None):  # TOML has no null: a None default means "not set"
        bad()
    if tp is bool:
        if not isinstance(value, bool):
            bad()
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            bad()
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            bad()
        try:
            value = float(value)
        except OverflowError:  # an integer beyond any float
            bad()
        if not math.isfinite(value):
            raise ScenarioError(
                source, where, f"must be a finite number; got {value!r}"
            )
        return value
    if tp is str:
        if not isinstance(value, str):
            bad()
        return value
    if origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices:
            raise ScenarioError(
                source,
                where,
                f"must be {describe_type(tp)}; got {value!r}."
                + closest(str(value), [str(c) for c in choices]),
            )
        return value
    if origin in (types.UnionType, typing.Union):
        for arg in typing.get_args(tp):
            try:
                return convert(value, arg, where, source)
            except ScenarioError:
                continue
        bad()
    if origin is tuple:
        if not isinstance(value, list | tuple):
            bad()
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(
                convert(v, args[0], f"{where}[{i}]", source)
                for i, v in enumerate(value)
            )
        if len(value) != len(args):
            raise ScenarioError(
                source,
                where,
                f"must be {describe_type(tp)} ({len(args)} values); got {value!r}",
            )
        return tuple(
            convert(v, a, f"{where}[{i}]", source)
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    raise TypeError(f"unsupported parameter type {tp!r} at {where}")


def fields_of(cls) -> tuple[attrs.Attribute, ...]:
    """The attrs fields of a parameter class with their types resolved."""
    attrs.resolve_types(cls)
    return attrs.fields(cls)


def build_params(cls, table: dict, where: str, source: str, resolve_component):
    """Build a parameter class from a TOML table, with errors naming the key.

    `resolve_component(kind, table, where)` builds a nested component.
    """
    table = dict(table)
    known = {f.name for f in fields_of(cls)}
    for key in table:
        if key not in known:
            raise ScenarioError(
                source,
                _join(where, key),
                "is not a known key."
                + closest(key, known)
                + (f" Known keys: {', '.join(sorted(known))}." if known else ""),
            )
    kwargs = {}
    for f in fields_of(cls):
        key = _join(where, f.name)
        kind = f.metadata.get("component")
        if f.name not in table:
            if kind and f.default is not _MISSING and isinstance(f.default, str):
                kwargs[f.name] = resolve_component(kind, {"type": f.default}, key)
            elif kind and isinstance(f.default, dict):
                kwargs[f.name] = resolve_component(kind, dict(f.default), key)
            elif kind and f.metadata.get("many"):
                kwargs[f.name] = tuple(
                    resolve_component(kind, {"type": t}, f"{key}[{i}]")
                    for i, t in enumerate(f.metadata["default_types"])
                )
            elif f.default is _MISSING:
                raise ScenarioError(
                    source, key, f"is required ({f.metadata.get('help', '')})"
                )
            continue
        value = table[f.name]
        if kind and f.metadata.get("many"):
            if not isinstance(value, list):
                raise ScenarioError(source, key, "must be an array of tables")
            kwargs[f.name] = tuple(
                resolve_component(kind, v, f"{key}[{i}]") for i, v in enumerate(value)
            )
        elif kind:
            if isinstance(value, str):
                value = {"type": value}
            elif (
                isinstance(value, dict)
                and "type" not in value
                and isinstance(f.default, str)
            ):  # a table may omit its default type
                value = {"type": f.default, **value}
            elif (
                isinstance(value, dict)
                and isinstance(f.default, dict)
                and value.get("type", f.default["type"]) == f.default["type"]
            ):
                value = {**f.default, **value}  # over the preset
            kwargs[f.name] = resolve_component(kind, value, key)
        elif isinstance(f.type, type) and attrs.has(f.type):
            if not isinstance(value, dict):
                raise ScenarioError(source, key, "must be a table")
            kwargs[f.name] = build_params(f.type, value, key, source, resolve_component)
        else:
            kwargs[f.name] = convert(value, f.type, key, source)
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:
        name = getattr(exc, "field", None)
        if len(exc.args) > 1 and isinstance(exc.args[1], attrs.Attribute):
            name = exc.args[1].name
        raise ScenarioError(
            source, _join(where, name) if name else where, str(exc)
        ) from None


def params_to_dict(params) -> dict:
    """The parameters as a TOML-ready dict (nested components included)."""
    out = {}
    for f in fields_of(type(params)):
        value = getattr(params, f.name)
        out[f.name] = _to_toml(value)
    return out


def spec_to_dict(spec: ComponentSpec) -> dict:
    """A component spec as its resolved TOML table (type first)."""
    return {"type": spec.type, **params_to_dict(spec.params)}


def _to_toml(value):
    if isinstance(value, ComponentSpec):
        return spec_to_dict(value)
    if isinstance(value, tuple):
        return [_to_toml(v) for v in value]
    if attrs.has(type(value)):
        return params_to_dict(value)
    return value


def _join(where: str, key: str | None) -> str:
    if not key:
        return where
    return f"{where}.{key}" if where else key


def dotted_items(table: dict, prefix: str = ""):
    """(dotted key, value) pairs of a table whose keys may be quoted dotted
    keys or nested tables (`[sweep]`, a schedule's `set` and `cycle`)."""
    for key, value in table.items():
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            yield from dotted_items(value, full)
        else:
            yield full, value
