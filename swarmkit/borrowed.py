"""Borrowed arrays: the composed pass's arrays without reference counting.

Numba counts references to every array a compiled function holds: a
function that calls another one (not inlined) or allocates takes a
reference to each array it was given on entry and drops it on exit, each
an atomic operation on the array's counter, and a row view passed to such
a call takes one more. In the fused steps of a 50-robot swarm that was
about 400 atomic operations a step, near a quarter of its time, for arrays
that the fused call's caller (Python) holds for the whole call anyway.

`borrow(a)` is `a` without its reference counter (and without its Python
owner): the same data, shape and strides, and references to it cost
nothing. The composed pass and steps (`swarmkit.kernels`) borrow every
array argument first, so none of the kernels they call counts references.
A borrowed array — and any view of it — must not outlive the call that
borrowed it: kernels write into the arrays they are given and return
numbers, which is the kernel contract; a kernel that returned one of its
arrays to Python, or kept it in a container that outlives the call, would
keep memory that its owner may free.

Borrow one value per statement (`x = borrow(x)`): numba's dead-code
removal drops a store into an array that nothing in the function reads
afterwards unless the array is (an alias of) an argument. This module
tells it that a borrowed value aliases its argument, which it can follow
through an assignment but not through a tuple built of several borrows.
"""

from __future__ import annotations

from numba.core import cgutils, ir_utils, types
from numba.core.extending import intrinsic, overload


def _borrowed_type(ty):
    """Whether `ty` is an array or a tuple holding one (what `borrow` changes)."""
    if isinstance(ty, types.Array):
        return True
    return isinstance(ty, types.BaseTuple) and any(_borrowed_type(t) for t in ty)


def _build(context, builder, ty, value):
    """`value` of type `ty` with each array in it borrowed; anything else
    in a tuple with a new reference (the result is one)."""
    if isinstance(ty, types.Array):
        source = context.make_array(ty)(context, builder, value=value)
        out = context.make_array(ty)(context, builder)
        out.meminfo = cgutils.get_null_value(out.meminfo.type)
        out.parent = cgutils.get_null_value(out.parent.type)
        for field in ("nitems", "itemsize", "data", "shape", "strides"):
            setattr(out, field, getattr(source, field))
        return out._getvalue()
    if isinstance(ty, types.BaseTuple):
        items = [
            _build(context, builder, t, builder.extract_value(value, k))
            for k, t in enumerate(ty)
        ]
        return context.make_tuple(builder, ty, items)
    if context.enable_nrt:
        context.nrt.incref(builder, ty, value)
    return value


@intrinsic
def _borrow_value(typingctx, value):
    """`value`, its arrays without meminfo and parent (`_build`)."""
    if not _borrowed_type(value):
        return None

    def codegen(context, builder, signature, args):
        return _build(context, builder, value, args[0])

    return value(value), codegen


def borrow(value):
    """`value` itself; in compiled code, an array without reference
    counting (module docstring), a tuple with each array in it so, and
    anything else unchanged."""
    return value


@overload(borrow)
def _borrow(value):
    if _borrowed_type(value):
        return lambda value: _borrow_value(value)
    return lambda value: value


def _aliases_its_argument(lhs, args, alias_map, arg_aliases) -> None:
    """Numba's dead-code removal drops a store into an array that it
    believes nothing reads afterwards and that is not (an alias of) an
    argument; a borrowed array is its argument's memory, so say so."""
    ir_utils._add_alias(lhs, args[0].name, alias_map, arg_aliases)


# by name and module, as `find_callname` reports a call: `borrow` before
# its overload is inlined, `_borrow_value` after
for _name in ("borrow", "_borrow_value"):
    ir_utils.alias_func_extensions[(_name, __name__)] = _aliases_its_argument
