"""A fake libHD for the compiled OpenHaptics callback: the servo-rate HD functions as
numba cfuncs over one shared float64 array (no compiler, no hardware), and a
:class:`~lbg_net.testing.FakeHD` whose scheduler calls the compiled C callback.

Bound once per process (LLVM links the callback to these addresses)."""

from __future__ import annotations

import ctypes
import functools

import numpy as np
from numba import carray, cfunc, njit, types

from lbg_net.devices.phantom import hd_servo
from lbg_net.testing import HD_FRAME_ERROR, HD_ILLEGAL_END, HD_INVALID_OPERATION, FakeHD

# fake device memory
F_POS, F_VEL, F_BUTTONS, F_FORCE, F_BEGIN, F_END, F_IN_FRAME, F_N_FORCES, F_ERR_N, F_ERRS = 0, 3, 6, 7, 10, 11, 12, 13, 14, 15
F_ERR_SLOTS = 8
F_SIZE = F_ERRS + 2 * F_ERR_SLOTS
MEMORY = np.zeros(F_SIZE)


@njit
def _push_error(f, code, internal):
    n = int(f[F_ERR_N])
    if n < F_ERR_SLOTS:
        f[F_ERRS + 2 * n], f[F_ERRS + 2 * n + 1] = code, internal
        f[F_ERR_N] = n + 1


@functools.cache
def fake_symbols() -> dict[str, int]:
    addr = int(MEMORY.ctypes.data)
    ptr = hd_servo._f64_ptr

    @cfunc(types.void(types.uint32))
    def begin(handle):
        f = carray(ptr(addr), F_SIZE)
        if f[F_IN_FRAME] != 0.0:
            _push_error(f, HD_FRAME_ERROR, 0)
        f[F_IN_FRAME] = 1.0
        f[F_BEGIN] += 1.0

    @cfunc(types.void(types.uint32))
    def end(handle):
        f = carray(ptr(addr), F_SIZE)
        if f[F_IN_FRAME] == 0.0:
            _push_error(f, HD_ILLEGAL_END, 0)
        f[F_IN_FRAME] = 0.0
        f[F_END] += 1.0

    @cfunc(types.void(types.uint32, types.CPointer(types.float64)))
    def get_doublev(code, out):
        f = carray(ptr(addr), F_SIZE)
        if code == hd_servo.HD_CURRENT_TRANSFORM:   # identity rotation, tip at m[3][0:3]
            for i in range(16):
                out[i] = 1.0 if i % 5 == 0 else 0.0
            for d in range(3):
                out[12 + d] = f[F_POS + d]
        elif code == hd_servo.HD_CURRENT_VELOCITY:
            for d in range(3):
                out[d] = f[F_VEL + d]

    @cfunc(types.void(types.uint32, types.CPointer(types.int32)))
    def get_integerv(code, out):
        f = carray(ptr(addr), F_SIZE)
        if code == hd_servo.HD_CURRENT_BUTTONS:
            out[0] = np.int32(f[F_BUTTONS])

    @cfunc(types.void(types.uint32, types.CPointer(types.float64)))
    def set_doublev(code, values):
        f = carray(ptr(addr), F_SIZE)
        if f[F_IN_FRAME] == 0.0:
            _push_error(f, HD_INVALID_OPERATION, 0)
            return
        if code == hd_servo.HD_CURRENT_FORCE:
            for d in range(3):
                f[F_FORCE + d] = values[d]
            f[F_N_FORCES] += 1.0

    @cfunc(types.int64())
    def get_error():   # HDErrorInfo in RAX: errorCode | internalErrorCode << 32
        f = carray(ptr(addr), F_SIZE)
        n = int(f[F_ERR_N])
        if n == 0:
            return 0
        code, internal = np.int64(f[F_ERRS]), np.int64(f[F_ERRS + 1])
        for i in range(2 * (n - 1)):
            f[F_ERRS + i] = f[F_ERRS + 2 + i]
        f[F_ERR_N] = n - 1
        return code | (internal << 32)

    fakes = {"hdBeginFrame": begin, "hdEndFrame": end, "hdGetDoublev": get_doublev,
             "hdGetIntegerv": get_integerv, "hdSetDoublev": set_doublev, "hdGetError": get_error}
    fake_symbols.keep = fakes   # alive as long as the process
    return {name: fn.address for name, fn in fakes.items()}


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_uint32, ctypes.c_void_p)


class CompiledFakeHD(FakeHD):
    """FakeHD whose scheduler also runs compiled C callbacks (against the fake libHD
    above); ``place``/``inject_error`` reach the fake device memory too."""

    def __init__(self, **kw):
        super().__init__(**kw)
        MEMORY[:] = 0.0

    def servo_symbols(self) -> dict[str, int]:
        return fake_symbols()

    def schedule_compiled(self, address: int, user_data: int) -> int:
        fn = _CALLBACK(address)
        return self.schedule_async(lambda: fn(user_data) == hd_servo.HD_CALLBACK_CONTINUE)

    def place(self, position_mm, velocity_mm_s=(0.0, 0.0, 0.0)) -> None:
        super().place(position_mm, velocity_mm_s)
        MEMORY[F_POS:F_POS + 3], MEMORY[F_VEL:F_VEL + 3] = self.position_mm, self.velocity_mm_s

    def inject_error(self, code: int, internal: int = 0) -> None:
        n = int(MEMORY[F_ERR_N])
        MEMORY[F_ERRS + 2 * n], MEMORY[F_ERRS + 2 * n + 1] = code, internal
        MEMORY[F_ERR_N] = n + 1

    def set_force(self, force_n) -> None:   # the Python layer's frames reach the same device
        super().set_force(force_n)
        if self.in_frame:
            MEMORY[F_FORCE:F_FORCE + 3] = np.asarray(force_n, dtype=float).reshape(3)

    @property
    def compiled_force(self) -> np.ndarray:
        return MEMORY[F_FORCE:F_FORCE + 3].copy()
