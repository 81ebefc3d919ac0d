"""Software prefetch: ask the processor for memory a kernel will read soon.

At large N (10⁵ robots) the move (`geometry.move_robots`) reads, for each
robot, the positions of the robots and items on its near lists: rows
scattered over arrays far larger than the cache, each read a miss that
the processor cannot overlap across the hundreds of instructions one
robot's move takes. The move asks for a block of robots' neighbours at
once (`prefetch`, LLVM's `llvm.prefetch`): a hint, which changes no
result and cannot fault.
"""

from __future__ import annotations

from llvmlite import ir
from numba.core import cgutils, types
from numba.core.extending import intrinsic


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
