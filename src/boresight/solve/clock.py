"""``time.perf_counter()`` read from compiled code (numba), for the solve's deadline and
its stages' times.

Numba has no clock of its own.  Reading Python's through ``numba.objmode`` takes the
GIL and boxes a float: about 2 µs a reading, and over 10 µs when that code is cold,
as it is for a frame fresh from a camera; a solve reads the clock a dozen times.
Where ``perf_counter`` is ``clock_gettime(CLOCK_MONOTONIC)`` (Linux), :func:`clock`
calls that C function itself (tens of nanoseconds, no GIL) and returns the same
seconds; elsewhere it reads Python's clock as before.

>>> import time
>>> abs(clock() - time.perf_counter()) < 0.01
True
"""

import struct
import time

import numba
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

CLOCK_MONOTONIC = 1
"""Linux's clock id of the monotonic clock, ``time.CLOCK_MONOTONIC``."""

NATIVE = (time.get_clock_info("perf_counter").implementation == "clock_gettime(CLOCK_MONOTONIC)"
          and struct.calcsize("P") == 8)
"""Whether :func:`clock` calls ``clock_gettime`` itself (a 64-bit Linux)."""


@intrinsic
def _monotonic(typingctx):
    """``clock_gettime(CLOCK_MONOTONIC)`` in seconds (a timespec of two 64-bit integers,
    as on 64-bit Linux); the function is linked by name, so the compiled code caches."""

    def codegen(context, builder, signature, args):
        i32, i64, f64 = ir.IntType(32), ir.IntType(64), ir.DoubleType()
        timespec = ir.LiteralStructType([i64, i64])
        gettime = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]), "clock_gettime")
        spec = cgutils.alloca_once(builder, timespec)
        builder.call(gettime, [ir.Constant(i32, CLOCK_MONOTONIC), spec])
        seconds = builder.load(cgutils.gep_inbounds(builder, spec, 0, 0))
        nanoseconds = builder.load(cgutils.gep_inbounds(builder, spec, 0, 1))
        return builder.fadd(builder.sitofp(seconds, f64),
                            builder.fmul(builder.sitofp(nanoseconds, f64), ir.Constant(f64, 1e-9)))

    return types.float64(), codegen


@numba.njit(cache=True)
def _native_clock():
    return _monotonic()


@numba.njit(cache=True)
def _python_clock():
    with numba.objmode(now="float64"):
        now = time.perf_counter()
    return now


if numba.config.DISABLE_JIT:  # numba's pure-Python mode (debugging), where no intrinsic runs
    clock = time.perf_counter
else:
    clock = _native_clock if NATIVE else _python_clock
"""``time.perf_counter()``, seconds, from compiled code (see the module docstring)."""
