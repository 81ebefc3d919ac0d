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
"""

from __future__ import annotations

from numba.core import cgutils, types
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


@overload(borrow, inline="always")
def _borrow(value):
    if _borrowed_type(value):
        return lambda value: _borrow_value(value)
    return lambda value: value
