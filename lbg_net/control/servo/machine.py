"""LLVM intrinsics for nopython code: a full memory fence and the monotonic clock.

``clock_gettime``/``clock_nanosleep`` are declared as external C symbols (resolved
from libc when the code is linked), not called through ctypes: a ctypes pointer
would be baked into the machine code as a constant and numba could not cache it.
CLOCK_MONOTONIC is the clock of :func:`time.monotonic`, so times stamped by the
servo loop and by Python compare directly.
"""

from __future__ import annotations

import ctypes
import ctypes.util

from lbg_net.control.servo import ensure_cache_dir

ensure_cache_dir()   # before any kernel module's cache=True decorator (they all import this first)

from llvmlite import ir  # noqa: E402
from numba import types  # noqa: E402
from numba.core import cgutils  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
_NS = 1_000_000_000
_PR_SET_TIMERSLACK = 29

_I32 = ir.IntType(32)
_I64 = ir.IntType(64)
_TIMESPEC = ir.LiteralStructType([_I64, _I64])  # struct timespec on LP64 Linux


@intrinsic
def fence(typingctx):
    """Sequentially consistent fence: neither the compiler nor the CPU moves a load or
    store across it (the seqlock's ordering)."""

    def codegen(context, builder, sig, args):
        builder.fence("seq_cst")
        return context.get_dummy_value()

    return types.void(), codegen


@intrinsic
def monotonic_ns(typingctx):
    """CLOCK_MONOTONIC in ns (int64)."""

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(_I32, [_I32, _TIMESPEC.as_pointer()]), "clock_gettime")
        ts = cgutils.alloca_once(builder, _TIMESPEC)
        builder.call(fn, [ir.Constant(_I32, CLOCK_MONOTONIC), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.add(builder.mul(sec, ir.Constant(_I64, _NS)), nsec)

    return types.int64(), codegen


@intrinsic
def sleep_until_ns(typingctx, deadline_ns):
    """Sleep until CLOCK_MONOTONIC reaches ``deadline_ns`` (absolute; int64); returns
    clock_nanosleep's result (0, or EINTR after a signal: the caller re-checks time)."""

    def codegen(context, builder, sig, args):
        fn = cgutils.get_or_insert_function(
            builder.module,
            ir.FunctionType(_I32, [_I32, _I32, _TIMESPEC.as_pointer(), _TIMESPEC.as_pointer()]),
            "clock_nanosleep")
        ts = cgutils.alloca_once(builder, _TIMESPEC)
        ns = ir.Constant(_I64, _NS)
        builder.store(builder.sdiv(args[0], ns), cgutils.gep_inbounds(builder, ts, 0, 0))
        builder.store(builder.srem(args[0], ns), cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.call(fn, [ir.Constant(_I32, CLOCK_MONOTONIC), ir.Constant(_I32, TIMER_ABSTIME),
                                 ts, _TIMESPEC.as_pointer()(None)])

    return types.int32(types.int64), codegen


def set_timer_slack_ns(slack_ns: int) -> bool:
    """Timer slack of the calling thread (Linux ``prctl(PR_SET_TIMERSLACK)``): a normal
    thread's sleeps may overrun by 50 µs by default. Returns False where unsupported."""
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return False
    try:
        libc = ctypes.CDLL(libc_name, use_errno=True)
        return libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
