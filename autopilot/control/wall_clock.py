"""Wall time inside compiled code: `monotonic_s()` reads the clock `time.perf_counter` reads (POSIX
clock_gettime(CLOCK_MONOTONIC), resolved by name when numba loads the code, so the function stays cacheable;
numba's objmode would work too, but its first call in a process costs ~0.1-0.2 s of compilation). The flight
kernel times each MPC step it takes with it, as AdaptivePidMpc._update_compiled times its own with
perf_counter (the solve_ms statistics, the wall-time budget of a real-time vehicle)."""

from __future__ import annotations

import time

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

CLOCK_ID = int(getattr(time, "CLOCK_MONOTONIC", 1))


@intrinsic
def monotonic_s(typingctx):
    """Seconds of the monotonic clock (a float64), from compiled code."""
    sig = types.float64()

    def codegen(context, builder, signature, args):
        i64, i32, d = ir.IntType(64), ir.IntType(32), ir.DoubleType()
        timespec = ir.LiteralStructType([i64, i64])  # time_t tv_sec, long tv_nsec (64-bit POSIX)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]),
                                            "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, CLOCK_ID), ts])
        sec = builder.load(builder.gep(ts, [ir.Constant(i32, 0), ir.Constant(i32, 0)]))
        nsec = builder.load(builder.gep(ts, [ir.Constant(i32, 0), ir.Constant(i32, 1)]))
        return builder.fadd(builder.sitofp(sec, d), builder.fmul(builder.sitofp(nsec, d), ir.Constant(d, 1e-9)))

    return sig, codegen
