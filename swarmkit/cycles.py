"""The processor's cycle counter, read from compiled code.

A developer's tool: with ``SWARMKIT_STAGE_CLOCK=1`` the composed steps
(`swarmkit.kernels.compose_steps`) add up the cycles each of their parts
takes (`swarmkit.kernels.stage_cycles`), which `benchmarks/step_throughput.py
--stages` prints per robot-step. Reading the counter costs tens of cycles,
a few times per step; on x86-64 it is the time-stamp counter, which runs at
a constant rate (`cycles_per_second`).
"""

from __future__ import annotations

import platform
import time

import numba
from llvmlite import ir
from numba.core import cgutils, types
from numba.core.extending import intrinsic

from .errors import SwarmkitError

#: the machines whose counter user code may read (elsewhere it can trap)
SUPPORTED = ("x86_64", "AMD64")


def check_supported() -> None:
    """Refuse, with a clear error, a machine whose counter may trap."""
    if platform.machine() not in SUPPORTED:
        raise SwarmkitError(
            f"the stage clock (SWARMKIT_STAGE_CLOCK=1, benchmark --stages) "
            f"reads the x86-64 time-stamp counter; this machine is "
            f"{platform.machine()}: unset the variable, or leave out --stages"
        )


@intrinsic
def cycles(typingctx):
    """The cycle counter now (`llvm.readcyclecounter`), an int64."""

    def codegen(context, builder, signature, args):
        function_type = ir.FunctionType(ir.IntType(64), [])
        counter = cgutils.get_or_insert_function(
            builder.module, function_type, "llvm.readcyclecounter"
        )
        return builder.call(counter, [])

    return types.int64(), codegen


@numba.njit(cache=True)
def now() -> int:
    """The cycle counter, read from Python through compiled code."""
    return cycles()


def cycles_per_second(seconds: float = 0.2) -> float:
    """The counter's rate, measured against `time.perf_counter`."""
    now()  # compiled (or loaded) before the measurement
    c0, t0 = now(), time.perf_counter()
    time.sleep(seconds)
    c1, t1 = now(), time.perf_counter()
    return (c1 - c0) / (t1 - t0)
