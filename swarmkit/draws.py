"""Draws from a NumPy generator in compiled code, without unboxing it.

numba can take a `numpy.random.Generator` argument, but unboxing one
costs about 15 µs a call (it reads the bit generator's ctypes interface
through Python), far more than the draws a small kernel makes; a kernel
called once per birth paid it on every birth. `source(rng)` reads that
interface once into three addresses (the state's and those of
its `next_uint32` and `next_double` functions), and the functions here
draw through them, with NumPy's algorithms: the same numbers, and the
generator left in the same state, as the `Generator` methods they name
(tests hold them equal). A source is valid while its generator lives
and is not replaced; setting `bit_generator.state` keeps it valid.
"""

from __future__ import annotations

import ctypes

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic


def source(rng: np.random.Generator) -> np.ndarray:
    """The addresses the compiled draws read `rng`'s bit generator through:
    the state's, `next_uint32`'s and `next_double`'s (an array, which numba
    takes faster than a tuple)."""
    c = rng.bit_generator.ctypes
    as_int = ctypes.c_void_p
    return np.array(
        [
            c.state_address,
            ctypes.cast(c.next_uint32, as_int).value,
            ctypes.cast(c.next_double, as_int).value,
        ],
        np.uint64,
    )


def _caller(result):
    """An intrinsic calling `result f(void *state)` at an address."""

    @intrinsic
    def call(typingctx, address, state):
        def codegen(context, builder, signature, args):
            void_p = ir.IntType(8).as_pointer()
            fnty = ir.FunctionType(context.get_value_type(result), [void_p])
            fn = builder.inttoptr(args[0], fnty.as_pointer())
            return builder.call(fn, [builder.inttoptr(args[1], void_p)])

        return result(types.uintp, types.uintp), codegen

    return call


_uint32_at = _caller(types.uint32)
_double_at = _caller(types.float64)


@numba.njit(cache=True, inline="always")
def next_uint32(src):
    """The bit generator's next 32 bits (`next_uint32`)."""
    return _uint32_at(numba.uintp(src[1]), numba.uintp(src[0]))


@numba.njit(cache=True, inline="always")
def random(src):
    """`rng.random()`: a double in [0, 1)."""
    return _double_at(numba.uintp(src[2]), numba.uintp(src[0]))


@numba.njit(cache=True, inline="always")
def integers(src, low, high):
    """`rng.integers(low, high)` for a range of at most 2**32 - 1 values
    (NumPy's Lemire rejection on 32-bit draws; no draw for one value)."""
    span = np.uint64(high - low - 1)
    if span == 0:
        return low
    excl = span + np.uint64(1)
    m = np.uint64(next_uint32(src)) * excl
    leftover = m & np.uint64(0xFFFFFFFF)
    if leftover < excl:
        threshold = (np.uint64(0xFFFFFFFF) - span) % excl
        while leftover < threshold:
            m = np.uint64(next_uint32(src)) * excl
            leftover = m & np.uint64(0xFFFFFFFF)
    return low + np.int64(m >> np.uint64(32))


@numba.njit(cache=True, inline="always")
def two_of(src, m):
    """`rng.choice(m, 2, replace=False)` for m >= 2: Floyd's sampling of a
    pair, then a Fisher-Yates shuffle of it."""
    a = integers(src, 0, m - 1)
    b = integers(src, 0, m)
    if b == a:
        b = m - 1
    if integers(src, 0, 2) == 0:
        a, b = b, a
    return a, b
