"""Run state as plain data: what a checkpoint saves and a resume puts back.

A component's state is a *state tree*: a dict from names to values that are
NumPy arrays, NumPy or Python scalars, strings, None, generators
(`numpy.random.Generator`), objects with their own `checkpoint_state()` and
`restore_state()` methods, or lists, tuples and dicts (string or integer keys) of these.
Nothing else is allowed, so a checkpoint holds only numbers and text, and
reading one never runs code (no pickle; see `swarmkit.store.checkpoint`).

`default_state(component)` is the tree of every attribute the component's
class assigns, except references (other components, the run, parameters,
functions) and the names the class lists in `transient`. `restore_into` puts a saved
tree back into the live objects of a freshly set-up run, in place where it
can, so arrays that two components share stay shared.
"""

from __future__ import annotations

import dis
import functools
import types
from collections.abc import Callable
from typing import Any

import attrs
import numpy as np

from .errors import SwarmkitError

_MISSING = object()

#: dtypes a checkpoint may hold (nothing that could carry objects)
ARRAY_KINDS = "biuf"


class CheckpointError(SwarmkitError):
    """A component's state cannot be saved, or a saved state does not fit."""


def is_reference(value: Any) -> bool:
    """Whether an attribute value points at something that is not state.

    Other components (saved under their own role), the run, functions,
    classes and modules are rebuilt by set-up. (Parameters, `self.params`,
    are left out by name: a scheduled change is replayed, not saved.)
    """
    from .components import Component

    if isinstance(value, Component) or getattr(type(value), "_not_state", False):
        return True
    return isinstance(
        value, types.FunctionType | types.MethodType | types.ModuleType | type
    ) or (callable(value) and not hasattr(value, "restore_state"))


def transient_names(cls: type) -> frozenset[str]:
    """Every name listed in `transient` along the class's MRO."""
    names: set[str] = set()
    for klass in cls.__mro__:
        names |= set(getattr(klass, "transient", ()) or ())
    return frozenset(names)


@functools.cache
def assigned_names(cls: type) -> tuple[str, ...]:
    """Every attribute name the class's own code assigns (`x.name = ...`).

    Read from the bytecode of the methods along the MRO (nested functions
    included), in first-seen order. The instance's `__dict__` is never
    touched: on CPython 3.11+ reading it turns the object's fast inline
    attributes into a plain dict, which slowed every later step of a run by
    2-3 % (measured on the chapter 5 setup).
    """
    names: dict[str, None] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        for value in klass.__dict__.values():
            for code in _codes(value):
                for ins in dis.get_instructions(code):
                    if ins.opname == "STORE_ATTR":
                        names.setdefault(ins.argval, None)
    return tuple(names)


def _codes(value):
    if isinstance(value, staticmethod | classmethod):
        value = value.__func__
    if isinstance(value, property):
        for f in (value.fget, value.fset, value.fdel):
            if f is not None:
                yield from _codes(f)
        return
    code = getattr(value, "__code__", None)
    if isinstance(code, types.CodeType):
        yield from _nested(code)


def _nested(code: types.CodeType):
    yield code
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _nested(const)


def default_state(obj: Any, label: str) -> dict[str, Any]:
    """The state tree of `obj`: its attributes, references and transients left out.

    The attributes are those its class's code assigns (`assigned_names`);
    one assigned only from outside the class is not seen.

    :param label: how errors name the component ("task 'item-collection'").
    :raises CheckpointError: an attribute holds something a tree cannot.
    """
    cls = type(obj)
    skip = transient_names(cls) | {"params"}
    out = {}
    for name in assigned_names(cls):
        if name in skip or _is_property(cls, name):
            continue
        value = getattr(obj, name, _MISSING)
        if value is _MISSING or is_reference(value):
            continue
        check_tree(value, f"{label}: attribute '{name}'")
        out[name] = value
    return out


def _is_property(cls: type, name: str) -> bool:
    return isinstance(getattr(cls, name, None), property)


def check_tree(value: Any, where: str, objects: bool = True) -> None:
    """Raise CheckpointError unless `value` is a valid state tree.

    :param objects: whether objects with `checkpoint_state()` and
        `restore_state()` may appear (their own trees must be plain data).
    """
    if value is None or isinstance(value, bool | int | float | str | np.generic):
        if isinstance(value, np.generic) and value.dtype.kind not in ARRAY_KINDS:
            _unsupported(value, where)
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in ARRAY_KINDS:
            raise CheckpointError(
                f"{where} is an array of dtype {value.dtype}, which a checkpoint "
                f"cannot hold (only booleans, integers and floats)."
            )
        return
    if isinstance(value, np.random.Generator):
        return
    if isinstance(value, list | tuple):
        for i, v in enumerate(value):
            check_tree(v, f"{where}[{i}]", objects)
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(k, bool) or not isinstance(k, int | str):
                raise CheckpointError(
                    f"{where} is a dict with a key of type {type(k).__name__}; "
                    f"state dicts need string or integer keys."
                )
            check_tree(v, f"{where}[{k!r}]", objects)
        return
    if objects and _stateful(value):
        check_tree(
            value.checkpoint_state(), f"{where}.checkpoint_state()", objects=False
        )
        return
    _unsupported(value, where)


def _unsupported(value, where):
    raise CheckpointError(
        f"{where} holds a {type(value).__name__}, which a checkpoint cannot save. "
        f"List the attribute in the class's `transient` if set-up rebuilds it, "
        f"give that object checkpoint_state() and restore_state() methods, or "
        f"give the component its own (plugin guide, 'Run state')."
    )


def expand(value: Any) -> Any:
    """The tree with every stateful object replaced by `{"$object": state}`."""
    if isinstance(value, list):
        return [expand(v) for v in value]
    if isinstance(value, tuple):
        return tuple(expand(v) for v in value)
    if isinstance(value, dict):
        return {k: expand(v) for k, v in value.items()}
    if _stateful(value):
        return StatefulState(value.checkpoint_state())
    return value


def _stateful(value: Any) -> bool:
    return not isinstance(value, np.ndarray | np.random.Generator) and (
        callable(getattr(value, "checkpoint_state", None))
        and callable(getattr(value, "restore_state", None))
    )


@attrs.frozen
class StatefulState:
    """The saved state of an object with its own checkpoint_state()."""

    tree: Any


def restore_into(current: Any, saved: Any, where: str) -> Any:
    """Return `saved` put into `current` (in place where the types match).

    Arrays of the same shape and dtype are copied into the live array (so
    is a list of equal rows saved where the live object is now one array),
    dicts and lists are refilled, generators get their saved bit-generator state,
    and stateful objects their `restore_state(tree)`; anything else is replaced.
    """
    if isinstance(saved, StatefulState):
        if current is _MISSING or not callable(getattr(current, "restore_state", None)):
            raise CheckpointError(
                f"{where}: the checkpoint holds an object's state but the freshly "
                f"set-up run has no object there to restore it into."
            )
        current.restore_state(saved.tree)
        return current
    if isinstance(saved, np.ndarray):
        if (
            isinstance(current, np.ndarray)
            and current.shape == saved.shape
            and current.dtype == saved.dtype
            and current.flags.writeable
        ):
            current[...] = saved
            return current
        return saved
    if isinstance(saved, list) and isinstance(current, np.ndarray) and saved:
        rows = _as_array(saved)  # a list of rows saved before they became one array
        if rows is not None and rows.shape == current.shape:
            current[...] = rows
            return current
    if isinstance(saved, np.random.Generator):
        if isinstance(current, np.random.Generator) and type(
            current.bit_generator
        ) is type(saved.bit_generator):
            current.bit_generator.state = saved.bit_generator.state
            return current
        return saved
    if isinstance(saved, dict):
        if isinstance(current, dict):
            items = {
                k: restore_into(current.get(k, _MISSING), v, f"{where}[{k!r}]")
                for k, v in saved.items()
            }
            current.clear()
            current.update(items)
            return current
        return {
            k: restore_into(_MISSING, v, f"{where}[{k!r}]") for k, v in saved.items()
        }
    if isinstance(saved, list):
        old = current if isinstance(current, list) else []
        items = [
            restore_into(old[i] if i < len(old) else _MISSING, v, f"{where}[{i}]")
            for i, v in enumerate(saved)
        ]
        if isinstance(current, list):
            current[:] = items
            return current
        return items
    if isinstance(saved, tuple):
        old = current if isinstance(current, tuple) else ()
        return tuple(
            restore_into(old[i] if i < len(old) else _MISSING, v, f"{where}[{i}]")
            for i, v in enumerate(saved)
        )
    return saved


def _as_array(rows: list) -> np.ndarray | None:
    """`rows` (equal-length numeric arrays) as one array, else None."""
    if not all(isinstance(r, np.ndarray) and r.dtype.kind in "fiub" for r in rows):
        return None
    try:
        return np.stack(rows)
    except ValueError:  # rows of different lengths
        return None


def default_restore(obj: Any, state: dict[str, Any], label: str) -> None:
    """Put a saved state tree back into `obj`'s attributes."""
    for name, value in state.items():
        current = getattr(obj, name, _MISSING)
        setattr(obj, name, restore_into(current, value, f"{label}: '{name}'"))


def map_tree(value: Any, leaf: Callable[[Any], Any]) -> Any:
    """Apply `leaf` to every non-container value of a tree."""
    if isinstance(value, list):
        return [map_tree(v, leaf) for v in value]
    if isinstance(value, tuple):
        return tuple(map_tree(v, leaf) for v in value)
    if isinstance(value, dict):
        return {k: map_tree(v, leaf) for k, v in value.items()}
    if isinstance(value, StatefulState):
        return StatefulState(map_tree(value.tree, leaf))
    return leaf(value)
