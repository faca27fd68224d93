"""The CPU time of the calling thread, for the per-case budget of the step loop.

:func:`thread_cpu_ns` reads ``clock_gettime(CLOCK_THREAD_CPUTIME_ID)``: the time this thread has
run, not the wall clock, so a case's budget is not eaten by other processes or by the threads
of the other cases. The call is compiled as a direct call to the C library's symbol (resolved
when a kernel is linked, also when it is loaded from numba's cache) and costs a few tens of
nanoseconds through the vDSO.
"""

from __future__ import annotations

import sys
import time

from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic, overload

from ..._jit import overload_options

#: ``CLOCK_THREAD_CPUTIME_ID`` of ``<time.h>`` on the platforms that have it.
_THREAD_CLOCK_IDS = {"linux": 3, "darwin": 16}
THREAD_CLOCK_ID = _THREAD_CLOCK_IDS.get(sys.platform, -1)
#: Whether :func:`thread_cpu_ns` works on this platform (else a budget cannot be set).
HAS_THREAD_CLOCK = THREAD_CLOCK_ID >= 0


def thread_cpu_ns() -> int:
    """CPU time of the calling thread in nanoseconds (the plain-Python path)."""
    return time.thread_time_ns()


@intrinsic
def _clock_gettime_ns(typingctx, clock_id):
    """``clock_gettime(clock_id, &ts)`` as ``ts.tv_sec * 10**9 + ts.tv_nsec`` (int64)."""
    if not isinstance(clock_id, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        i32, i64 = ir.IntType(32), ir.IntType(64)
        timespec = ir.LiteralStructType([i64, i64])
        function = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(i32, [i32, timespec.as_pointer()]), "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(function, [builder.trunc(args[0], i32), ts])
        seconds = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nanoseconds = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.add(builder.mul(seconds, ir.Constant(i64, 1_000_000_000)), nanoseconds)

    return types.int64(clock_id), codegen


@overload(thread_cpu_ns, inline="always", jit_options=overload_options())
def _thread_cpu_ns_kernel():
    clock_id = THREAD_CLOCK_ID

    def implementation():
        return _clock_gettime_ns(clock_id)
    return implementation
