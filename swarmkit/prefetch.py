"""Software prefetch for kernels that visit rows in an order memory does not.

At large N (10⁵ robots) a robot's own rows — its position, heading, ray
outputs, near lists — no longer fit in the cache, and a kernel that visits
robots in grid order (`geometry.cast_rays`) or follows a robot's list of
neighbours (`geometry.move_robots`) misses the cache at each of them. The
processor overlaps a few such misses on its own, but not across the
hundreds of instructions one robot's work takes. A kernel that knows which
rows it will need a few robots ahead asks for them now (`prefetch`,
LLVM's `llvm.prefetch`): a hint, which changes no result and cannot fault
(an address out of range is ignored by the processor).
"""

from __future__ import annotations

import numba
from llvmlite import ir
from numba.core import cgutils, types
from numba.core.extending import intrinsic

#: bytes per cache line on the x86-64 and ARM machines swarmkit runs on
LINE_BYTES = 64


@intrinsic
def prefetch(typingctx, array, index):
    """Ask the processor to bring `array[index]` into the cache (`index` a
    tuple of one integer per dimension); no bounds check, no effect on
    results."""
    if not isinstance(array, types.Array) or not isinstance(index, types.BaseTuple):
        return None
    if len(index) != array.ndim or not all(isinstance(t, types.Integer) for t in index):
        return None

    def codegen(context, builder, signature, args):
        array_type, index_type = signature.args
        data = context.make_array(array_type)(context, builder, args[0])
        indices = cgutils.unpack_tuple(builder, args[1], len(index_type))
        indices = [
            context.cast(builder, value, t, types.intp)
            for value, t in zip(indices, index_type, strict=True)
        ]
        pointer = cgutils.get_item_pointer(
            context, builder, array_type, data, indices, wraparound=False
        )
        # numba's IR has typed pointers; the intrinsic takes a byte pointer
        pointer = builder.bitcast(pointer, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        function_type = ir.FunctionType(ir.VoidType(), [pointer.type, i32, i32, i32])
        hint = cgutils.get_or_insert_function(
            builder.module, function_type, "llvm.prefetch.p0"
        )
        # read, keep in every cache level, data (not instructions)
        builder.call(hint, [pointer, i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return types.void(array, index), codegen


@numba.njit(cache=True, inline="always")
def prefetch_row(array, i):
    """Prefetch every cache line of row `i` of a C-contiguous 2-D array."""
    columns = array.shape[1]
    step = max(LINE_BYTES // array.itemsize, 1)
    for c in range(0, columns, step):
        prefetch(array, (i, c))
    if columns:  # a row that starts mid-line ends in one line more
        prefetch(array, (i, columns - 1))
