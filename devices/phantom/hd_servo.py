"""The OpenHaptics servo callback in compiled code: a numba ``cfunc`` the HD scheduler
calls at its rate (``hdScheduleAsynchronous``) that never enters the interpreter.

Each tick, inside one HD frame: read the tool transform, velocity and buttons, take
a new command from the seqlock block if one was published, render it
(:func:`~lbg_net.control.servo.kernels.stylus_force`) times the start-up ramp, clamp
to the device's peak force, ``hdSetDoublev(HD_CURRENT_FORCE)``, end the frame, drain
``hdGetError`` (a force error latches FAULT_FORCE, any other FAULT_DEVICE; a latched
fault or a stop request means zero force; so does the e-stop word of the limits
record, inside :func:`~lbg_net.control.servo.kernels.stylus_force`), publish the sample.
A live force ceiling arrives through the limits record's live-limits seqlock
(:attr:`HDServoMemory.live`; taken in ``poll_stylus``, and the final clamp uses it; this
file was touched so numba's cache recompiles the tick with it).
The energy tank pays for the force before the start-up ramp scales it down: during
the ramp it is debited for more than was injected and credited for more than was
absorbed (at most ``ramp_s`` after start, docs/passivity.md).

The HD functions are called by symbol (declared here with the HD API signatures of
``HD/hd.h``; ``HHD``, ``HDenum`` are ``unsigned int``, ``HDErrorInfo`` is ``{HDerror
errorCode; int internalErrorCode; HHD hHD;}``, returned by value — in RAX:RDX on
x86-64 System V, hence the ``{i64, i32}`` return type). :func:`bind_symbols` must
give LLVM their addresses (from the loaded libHD) *before* :func:`make_servo_callback`
compiles anything: code linked against a missing symbol would jump to address 0.
"""

from __future__ import annotations

import numpy as np
from llvmlite import binding as llvm
from llvmlite import ir
from numba import carray, cfunc, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from lbg_net.control.passivity import STYLUS_TANK, TankParams
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import seqlock_write
from lbg_net.control.servo.machine import monotonic_ns

HD_CURRENT_BUTTONS = 0x2000
HD_CURRENT_VELOCITY = 0x2051
HD_CURRENT_TRANSFORM = 0x2052
HD_CURRENT_FORCE = 0x2700
HD_CALLBACK_CONTINUE = 1
#: the HD functions the servo callback calls
SYMBOLS = ("hdBeginFrame", "hdEndFrame", "hdGetDoublev", "hdGetIntegerv", "hdSetDoublev", "hdGetError")
FAULT_DEVICE, FAULT_FORCE = 1 << 0, 1 << 1      # as lbg_net.devices.phantom.base
MM = 1e-3

# control record (float64), shared with Python
C_HANDLE, C_STOPPING, C_FAULT, C_T_START, C_RAMP_S, C_ERROR, C_ERROR_INTERNAL, C_TICKS = range(8)
CONTROL_FIELDS = 8
# the pointer table handed to the callback as its user data
P_CONTROL, P_CMD, P_ACTIVE, P_SCRATCH, P_LIMITS, P_SAMPLE, P_WORK = range(7)
POINTERS = 7
W_TRANSFORM, W_VELOCITY, W_FORCE, W_X, W_V, W_SAMPLE = 0, 16, 19, 22, 25, 28
WORK_FIELDS = W_SAMPLE + k.STYLUS_SAMPLE

_U32, _I32, _I64 = ir.IntType(32), ir.IntType(32), ir.IntType(64)
_F64P = ir.DoubleType().as_pointer()


def bind_symbols(addresses: dict[str, int]) -> None:
    """Tell LLVM where the HD functions are (name -> address); all of :data:`SYMBOLS`."""
    missing = [s for s in SYMBOLS if not addresses.get(s)]
    if missing:
        raise ValueError(f"no address for {', '.join(missing)}")
    for name in SYMBOLS:
        llvm.add_symbol(name, int(addresses[name]))


def symbols_bound() -> bool:
    return all(llvm.address_of_symbol(s) for s in SYMBOLS)


def _declare(builder, name, ret, args):
    return cgutils.get_or_insert_function(builder.module, ir.FunctionType(ret, args), name)


@intrinsic
def _f64_ptr(typingctx, addr):
    def codegen(context, builder, sig, args):
        return builder.inttoptr(args[0], _F64P)

    return types.CPointer(types.float64)(types.int64), codegen


@intrinsic
def _hd_frame(typingctx, begin, handle):
    """hdBeginFrame(handle) if ``begin`` else hdEndFrame(handle)."""

    def codegen(context, builder, sig, args):
        h = builder.trunc(args[1], _U32)
        with builder.if_else(builder.icmp_unsigned("!=", args[0], ir.Constant(args[0].type, 0))) as (then, other):
            with then:
                builder.call(_declare(builder, "hdBeginFrame", ir.VoidType(), [_U32]), [h])
            with other:
                builder.call(_declare(builder, "hdEndFrame", ir.VoidType(), [_U32]), [h])
        return context.get_dummy_value()

    return types.void(types.boolean, types.int64), codegen


@intrinsic
def _hd_doublev(typingctx, set_, code, arr, offset):
    """hdSetDoublev(code, &arr[offset]) if ``set_`` else hdGetDoublev(code, &arr[offset])."""

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[2])(context, builder, args[2])
        ptr = builder.gep(ary.data, [args[3]])
        c = builder.trunc(args[1], _U32)
        with builder.if_else(builder.icmp_unsigned("!=", args[0], ir.Constant(args[0].type, 0))) as (then, other):
            with then:
                builder.call(_declare(builder, "hdSetDoublev", ir.VoidType(), [_U32, _F64P]), [c, ptr])
            with other:
                builder.call(_declare(builder, "hdGetDoublev", ir.VoidType(), [_U32, _F64P]), [c, ptr])
        return context.get_dummy_value()

    return types.void(types.boolean, types.int64, arr, types.int64), codegen


@intrinsic
def _hd_get_integer(typingctx, code):
    """hdGetIntegerv(code, &value) for one HDint."""

    def codegen(context, builder, sig, args):
        slot = cgutils.alloca_once_value(builder, ir.Constant(_I32, 0))
        builder.call(_declare(builder, "hdGetIntegerv", ir.VoidType(), [_U32, _I32.as_pointer()]),
                     [builder.trunc(args[0], _U32), slot])
        return builder.sext(builder.load(slot), _I64)

    return types.int64(types.int64), codegen


@intrinsic
def _hd_get_error(typingctx):
    """hdGetError(): (errorCode, internalErrorCode) of the oldest pending error."""

    def codegen(context, builder, sig, args):
        ret = _declare(builder, "hdGetError", ir.LiteralStructType([_I64, _I32]), [])
        first = builder.extract_value(builder.call(ret, []), 0)   # errorCode | internal << 32
        code = builder.and_(first, ir.Constant(_I64, 0xFFFFFFFF))
        internal = builder.sext(builder.trunc(builder.lshr(first, ir.Constant(_I64, 32)), _I32), _I64)
        return context.make_tuple(builder, sig.return_type, [code, internal])

    return types.UniTuple(types.int64, 2)(), codegen


@njit(nogil=True, cache=True)
def servo_tick(ptrs):
    """One HD scheduler tick (see the module doc); returns HD_CALLBACK_CONTINUE."""
    ctrl = carray(_f64_ptr(ptrs[P_CONTROL]), CONTROL_FIELDS)
    cmd = carray(_f64_ptr(ptrs[P_CMD]), 1 + k.STYLUS_RECORD)
    active = carray(_f64_ptr(ptrs[P_ACTIVE]), k.STYLUS_ACTIVE)
    scratch = carray(_f64_ptr(ptrs[P_SCRATCH]), k.STYLUS_RECORD)
    lim = carray(_f64_ptr(ptrs[P_LIMITS]), k.STYLUS_LIMITS)
    sample_block = carray(_f64_ptr(ptrs[P_SAMPLE]), 1 + k.STYLUS_SAMPLE)
    work = carray(_f64_ptr(ptrs[P_WORK]), WORK_FIELDS)
    handle = np.int64(ctrl[C_HANDLE])
    _hd_frame(True, handle)
    now = monotonic_ns() * 1e-9
    _hd_doublev(False, HD_CURRENT_TRANSFORM, work, W_TRANSFORM)
    _hd_doublev(False, HD_CURRENT_VELOCITY, work, W_VELOCITY)
    buttons = _hd_get_integer(HD_CURRENT_BUTTONS)
    x, v, force = work[W_X:W_X + 3], work[W_V:W_V + 3], work[W_FORCE:W_FORCE + 3]
    for d in range(3):
        x[d] = work[W_TRANSFORM + 12 + d] * MM     # m[3][0:3]: the tip, mm
        v[d] = work[W_VELOCITY + d] * MM
    k.poll_stylus(cmd, scratch, lim, now, active)
    fault = np.int64(ctrl[C_FAULT])
    if ctrl[C_STOPPING] != 0.0 or fault != 0:
        force[0] = force[1] = force[2] = 0.0
    else:
        k.stylus_force(active, lim, x, v, now, force)
        ramp = 1.0
        if ctrl[C_RAMP_S] > 0.0:
            ramp = min(1.0, max(0.0, (now - ctrl[C_T_START]) / ctrl[C_RAMP_S]))
        for d in range(3):
            force[d] *= ramp
        k.clamp_vector3(force, lim[k.SL_FORCE_PEAK])
    _hd_doublev(True, HD_CURRENT_FORCE, work, W_FORCE)
    _hd_frame(False, handle)
    for _ in range(16):   # the HD error stack is short; bound the loop anyway
        code, internal = _hd_get_error()
        if code == 0:
            break
        fault |= FAULT_FORCE if 0x0200 <= code < 0x0300 else FAULT_DEVICE
        if ctrl[C_ERROR] == 0.0:
            ctrl[C_ERROR], ctrl[C_ERROR_INTERNAL] = code, internal
    ctrl[C_FAULT] = fault
    sample = work[W_SAMPLE:W_SAMPLE + k.STYLUS_SAMPLE]
    k.fill_stylus_sample(sample, now, x, v, force, buttons, fault, active)
    seqlock_write(sample_block, sample)
    ctrl[C_TICKS] += 1.0
    return HD_CALLBACK_CONTINUE


_callback = None


def make_servo_callback():
    """The ``HDCallbackCode (*)(void *)`` cfunc (compiled once, after :func:`bind_symbols`)."""
    global _callback
    if _callback is None:
        if not symbols_bound():
            raise RuntimeError("bind the HD symbols (bind_symbols) before compiling the servo callback")

        @cfunc(types.uint32(types.voidptr))
        def tick(user_data):
            return servo_tick(carray(user_data, POINTERS, np.int64))

        _callback = tick
    return _callback


class HDServoMemory:
    """The arrays the callback works on (kept alive here) and the pointer table to them."""

    def __init__(self, cmd_block: np.ndarray, lim: np.ndarray, tank: TankParams | None = STYLUS_TANK):
        self.control = np.zeros(CONTROL_FIELDS)
        self.cmd_block = cmd_block
        self.active = k.new_stylus_active(tank)
        self.scratch = np.zeros(k.STYLUS_RECORD)
        self.lim = lim
        #: Python's writer of the live force ceiling (at most the peak ``lim`` was made with)
        self.live = k.LiveLimits(lim)
        self.sample_block = k.new_stylus_sample_block()
        self.work = np.zeros(WORK_FIELDS)
        arrays = (self.control, self.cmd_block, self.active, self.scratch, self.lim, self.sample_block, self.work)
        self.pointers = np.array([a.ctypes.data for a in arrays], dtype=np.int64)

    @property
    def user_data(self) -> int:
        return int(self.pointers.ctypes.data)
