"""Phantom Omni / Geomagic Touch over OpenHaptics (HD API) through pyOpenHaptics.

The servo loop is the HD scheduler (about 1 kHz, its own high-priority thread): the
driver schedules one asynchronous callback that, inside an HD frame, reads the tool
transform, velocity and buttons, renders the latest impedance command with the
shared :class:`~lbg_net.control.stylus_render.StylusRenderer`, and sets the force.
The service thread only swaps in new commands (:meth:`set_command`) and reads the
latest sample; nothing on the network path is inside the servo loop.

Safety:

* limits come from the device at :meth:`open` (``HD_NOMINAL_MAX_FORCE``,
  ``HD_NOMINAL_MAX_CONTINUOUS_FORCE``, ``HD_NOMINAL_MAX_STIFFNESS``,
  ``HD_NOMINAL_MAX_DAMPING``; stiffness and damping are reported per mm), capped by
  the configured ceilings (222 N/m: the stable range of the thesis);
* the force ramps from zero over ``ramp_s`` after start;
* commands expire on the device (fade to zero), so a dead guidance service, bus or
  process means no force;
* :meth:`close` has the scheduler write a zero force before it is stopped;
* pyOpenHaptics prints HD errors instead of raising: every call made here is
  followed by ``hdGetError`` and a failure raises :class:`DeviceError` (outside the
  servo loop) or latches a fault bit (inside it, where raising would kill the loop).

The HD calls go through a small :class:`HDLayer` interface: :class:`PyOpenHapticsLayer`
is the real one; :class:`lbg_net.testing.FakeHD` is the test double.

Compiled servo (:meth:`OpenHapticsStylus.use_compiled_servo`, the phantom service's
default): instead of a ctypes thunk into Python, the driver schedules the numba
``cfunc`` of :mod:`lbg_net.devices.phantom.hd_servo`, which calls libHD directly and
never takes the GIL; commands and samples cross through seqlock blocks. It needs an
HD layer that can give the HD functions' addresses (``servo_symbols``) and schedule a
C callback (``schedule_compiled``); a layer without them keeps the Python callback.
The compiled callback stamps samples and runs the ramp on CLOCK_MONOTONIC (the
``clock`` argument only drives the Python callback).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from lbg_net.devices.phantom.base import (
    FAULT_DEVICE,
    FAULT_FORCE,
    FAULT_STALE,
    ZERO3,
    StylusDevice,
    StylusSample,
)

from lbg_net.control.limits import StylusLimits
from lbg_net.control.servo.config import ServoConfig
from lbg_net.errors import DeviceError

# OpenHaptics HD API constants (HD/hdDefines.h)
HD_SUCCESS = 0x0000
HD_INVALID_HANDLE = 0xFFFFFFFF
HD_CURRENT_BUTTONS = 0x2000
HD_CURRENT_VELOCITY = 0x2051
HD_CURRENT_TRANSFORM = 0x2052
HD_NOMINAL_MAX_STIFFNESS = 0x2602     # N/mm
HD_NOMINAL_MAX_FORCE = 0x2603         # N
HD_NOMINAL_MAX_CONTINUOUS_FORCE = 0x2604
HD_NOMINAL_MAX_DAMPING = 0x2609       # N·s/mm
HD_FORCE_OUTPUT = 0x4000
HD_ERROR_NAMES = {
    0x0100: "HD_INVALID_ENUM", 0x0101: "HD_INVALID_VALUE", 0x0103: "HD_INVALID_OPERATION",
    0x0104: "HD_BAD_HANDLE", 0x0200: "HD_WARM_MOTORS", 0x0201: "HD_EXCEEDED_MAX_FORCE",
    0x0202: "HD_EXCEEDED_MAX_FORCE_IMPULSE", 0x0203: "HD_EXCEEDED_MAX_VELOCITY",
    0x0204: "HD_FORCE_ERROR", 0x0300: "HD_DEVICE_FAULT", 0x0301: "HD_DEVICE_ALREADY_INITIATED",
    0x0302: "HD_COMM_ERROR", 0x0303: "HD_COMM_CONFIG_ERROR", 0x0304: "HD_TIMER_ERROR",
    0x0400: "HD_ILLEGAL_BEGIN", 0x0401: "HD_ILLEGAL_END", 0x0402: "HD_FRAME_ERROR",
    0x0500: "HD_INVALID_PRIORITY", 0x0501: "HD_SCHEDULER_FULL", 0x0600: "HD_INVALID_LICENSE",
}
_FORCE_ERRORS = range(0x0200, 0x0300)
MM = 1e-3


def describe_hd_error(code: int, internal: int = 0) -> str:
    name = HD_ERROR_NAMES.get(code, "unknown HD error")
    return f"{name} (0x{code:04x}, internal {internal})"


class HDLayer(Protocol):
    """The HD API calls the driver needs. Units are OpenHaptics' own (mm, mm/s, N)."""

    def init_device(self, name: str | None) -> int: ...
    def close_device(self, handle: int) -> None: ...
    def enable_force(self) -> None: ...
    def start_scheduler(self) -> None: ...
    def stop_scheduler(self) -> None: ...
    def schedule_async(self, callback: Callable[[], bool]) -> int:
        """Run ``callback`` every scheduler tick while it returns True; returns a handle."""
    def unschedule(self, handle: int) -> None: ...
    def run_sync(self, callback: Callable[[], None]) -> None:
        """Run ``callback`` once in the scheduler thread and wait for it (hdScheduleSynchronous)."""
    def begin_frame(self, handle: int) -> None: ...
    def end_frame(self, handle: int) -> None: ...
    def get_double(self, code: int) -> float: ...
    def get_transform(self) -> Sequence[Sequence[float]]:
        """4×4 transform, OpenHaptics layout: ``m[3][0:3]`` is the tip position (mm)."""
    def get_velocity(self) -> Sequence[float]: ...
    def get_buttons(self) -> int: ...
    def set_force(self, force_n: Sequence[float]) -> None: ...
    def pop_error(self) -> tuple[int, int] | None:
        """The oldest pending error as (code, internal code), or None."""
    # optional, for the compiled servo callback:
    #   servo_symbols() -> {HD function name: address} for hd_servo.SYMBOLS
    #   schedule_compiled(address, user_data) -> handle: hdScheduleAsynchronous of a C callback


class PyOpenHapticsLayer:
    """:class:`HDLayer` over pyOpenHaptics (which loads libHD when imported)."""

    def __init__(self):
        try:
            from pyOpenHaptics import hd, hd_define
        except ModuleNotFoundError as exc:
            raise DeviceError(
                f"the openhaptics stylus driver needs pyOpenHaptics ({exc}); install it with "
                "`pip install pyOpenHaptics` and the OpenHaptics SDK (libHD) with the Touch device drivers"
            ) from None
        except OSError as exc:
            raise DeviceError(
                f"pyOpenHaptics could not load libHD, the OpenHaptics HD library ({exc}); install the "
                "OpenHaptics SDK and put libHD.so on LD_LIBRARY_PATH"
            ) from None
        import ctypes

        self._hd, self._def, self._ct = hd, hd_define, ctypes
        lib = hd._lib_hd  # the wrapper drops scheduler handles: call these two directly
        self._callback_type = ctypes.CFUNCTYPE(hd_define.HDCallbackCode, ctypes.POINTER(ctypes.c_void_p))
        lib.hdScheduleAsynchronous.argtypes = [self._callback_type, ctypes.c_void_p, ctypes.c_ushort]
        lib.hdScheduleAsynchronous.restype = ctypes.c_ulong
        lib.hdUnschedule.argtypes = [ctypes.c_ulong]
        lib.hdUnschedule.restype = None
        lib.hdScheduleSynchronous.argtypes = [self._callback_type, ctypes.c_void_p, ctypes.c_ushort]
        lib.hdScheduleSynchronous.restype = None
        self._lib = lib
        self._callbacks: dict[int, object] = {}  # keep ctypes thunks alive while scheduled

    def init_device(self, name: str | None) -> int:
        handle = self._hd.init_device(name or "Default Device")
        return self._def.HD_INVALID_HANDLE if handle is None else int(handle)

    def close_device(self, handle: int) -> None:
        self._hd.close_device(handle)

    def enable_force(self) -> None:
        self._hd.enable_force()

    def start_scheduler(self) -> None:
        self._hd.start_scheduler()

    def stop_scheduler(self) -> None:
        self._hd.stop_scheduler()

    def schedule_async(self, callback: Callable[[], bool]) -> int:
        d = self._def

        def thunk(_user_data):
            return d.HD_CALLBACK_CONTINUE if callback() else d.HD_CALLBACK_DONE

        c_thunk = self._callback_type(thunk)
        handle = int(self._lib.hdScheduleAsynchronous(c_thunk, None, d.HD_MAX_SCHEDULER_PRIORITY))
        self._callbacks[handle] = c_thunk
        return handle

    def unschedule(self, handle: int) -> None:
        self._lib.hdUnschedule(handle)
        self._callbacks.pop(handle, None)

    def servo_symbols(self) -> dict[str, int]:
        from lbg_net.devices.phantom.hd_servo import SYMBOLS

        ct = self._ct
        return {name: ct.cast(getattr(self._lib, name), ct.c_void_p).value for name in SYMBOLS}

    def schedule_compiled(self, address: int, user_data: int) -> int:
        d = self._def
        fn = self._callback_type(address)   # a C function pointer: no Python thunk
        handle = int(self._lib.hdScheduleAsynchronous(fn, user_data, d.HD_MAX_SCHEDULER_PRIORITY))
        self._callbacks[handle] = fn
        return handle

    def run_sync(self, callback: Callable[[], None]) -> None:
        d = self._def

        def thunk(_user_data):
            callback()
            return d.HD_CALLBACK_DONE

        c_thunk = self._callback_type(thunk)  # alive until the blocking call returns
        self._lib.hdScheduleSynchronous(c_thunk, None, d.HD_MAX_SCHEDULER_PRIORITY)

    def begin_frame(self, handle: int) -> None:
        self._hd.begin_frame(handle)

    def end_frame(self, handle: int) -> None:
        self._hd.end_frame(handle)

    def get_double(self, code: int) -> float:
        return float(self._hd._get_doublev(code, self._def.HDdouble).value)

    def get_transform(self):
        return self._hd.get_transform()

    def get_velocity(self):
        from pyOpenHaptics.hdu_matrix import hduVector3Dd

        return self._hd._get_doublev(HD_CURRENT_VELOCITY, hduVector3Dd)

    def get_buttons(self) -> int:
        return int(self._hd.get_buttons())

    def set_force(self, force_n) -> None:
        self._hd.set_force([float(f) for f in force_n])

    def pop_error(self) -> tuple[int, int] | None:
        info = self._hd._get_error()  # hdGetError: pops the error stack, never prints
        return None if info.errorCode == HD_SUCCESS else (int(info.errorCode), int(info.internalErrorCode))


@dataclass(frozen=True)
class OpenHapticsParams:
    device_name: str = "Default Device"
    ramp_s: float = 0.5                   # force ramps 0 -> 1 over this after start
    stiffness_max_n_m: float = 222.0      # ceiling on top of the device's nominal max stiffness
    damping_max_ns_m: float = 2.0         # ceiling on top of the device's nominal max damping
    force_peak_n: float = 3.3             # ceiling on top of the device's nominal max force
    stale_s: float = 0.05                 # a sample older than this flags FAULT_STALE
    first_sample_timeout_s: float = 1.0


class OpenHapticsStylus(StylusDevice):
    """Phantom Omni / Touch over OpenHaptics; renders in the HD scheduler callback."""

    Params = OpenHapticsParams
    self_servo = True

    @classmethod
    def force_peak_max(cls, params: OpenHapticsParams) -> float:
        return params.force_peak_n   # capped again at open by the nominal force the device reports

    def __init__(self, params: OpenHapticsParams = OpenHapticsParams(), *,
                 hd: HDLayer | None = None, clock: Callable[[], float] = time.monotonic):
        self.params = params
        self.hd = hd if hd is not None else PyOpenHapticsLayer()
        self.clock = clock
        self.limits = StylusLimits(k_max=params.stiffness_max_n_m, b_max=params.damping_max_ns_m,
                                   force_peak=params.force_peak_n, force_continuous=min(0.88, params.force_peak_n))
        self.init_rendering()
        self.handle: int | None = None
        self.model = ""
        self.fault = 0
        self.fault_detail = ""
        self._sched: int | None = None
        self._scheduler_running = False
        self._t_start = math.inf
        self._latest: StylusSample | None = None
        self._stopping = False
        self._servo_config: ServoConfig | None = None
        self._hd_mem = None
        self._sample_buf = None

    # -- compiled servo ----------------------------------------------------------
    def use_compiled_servo(self, config: ServoConfig) -> bool:
        """Schedule the compiled callback instead of the Python one from :meth:`open` on;
        False (nothing changes) if the HD layer cannot give the HD functions' addresses."""
        if not (hasattr(self.hd, "servo_symbols") and hasattr(self.hd, "schedule_compiled")):
            return False
        from lbg_net.control.servo.renderers import StylusCommandSlot

        self._servo_config = config
        self.renderer = StylusCommandSlot(config.max_valid_s)   # set_command() now feeds the callback
        return True

    def _schedule_compiled(self) -> int:
        from lbg_net.control.passivity import STYLUS_TANK
        from lbg_net.control.servo.kernels import STYLUS_SAMPLE, stylus_limits
        from lbg_net.devices.phantom import hd_servo

        cfg, lim = self._servo_config, self.limits
        try:
            hd_servo.bind_symbols(self.hd.servo_symbols())
        except (AttributeError, ValueError) as exc:
            raise DeviceError(f"OpenHaptics compiled servo: libHD does not export what it needs ({exc})") from None
        callback = hd_servo.make_servo_callback()
        tank = cfg.tank_for(STYLUS_TANK)
        mem = hd_servo.HDServoMemory(self.renderer.block, stylus_limits(
            lim.k_max, lim.b_max, lim.force_peak, cfg.fade_s, cfg.max_valid_s, tank, 1.0 / cfg.rate_hz), tank)
        c = mem.control
        c[hd_servo.C_HANDLE], c[hd_servo.C_RAMP_S], c[hd_servo.C_T_START] = self.handle, self.params.ramp_s, time.monotonic()
        self._hd_mem, self._sample_buf = mem, np.zeros(STYLUS_SAMPLE)
        self.set_estop(self.estop_latched)   # a latch taken before open holds in the callback too
        if self.live_force_max_n < lim.force_peak:   # and so does a live ceiling set before open
            mem.live.set_force_max(self.live_force_max_n)
        return self.hd.schedule_compiled(callback.address, mem.user_data)

    def set_estop(self, latched: bool) -> None:
        """The base latch (zero in :meth:`write_force`, the Python callback's path) and,
        under the compiled callback, its kernel's e-stop word."""
        super().set_estop(latched)
        if self._hd_mem is not None:   # only set by the compiled callback, which loaded numba already
            from lbg_net.control.servo.kernels import set_estop_word

            set_estop_word(self._hd_mem.lim, latched)

    def _set_compiled_force_limit(self, force_n: float) -> None:
        """Under the compiled callback, its limits record's live ceiling (from the next tick)."""
        if self._hd_mem is not None:
            self._hd_mem.live.set_force_max(force_n)

    def _compiled_ticks(self) -> int:
        from lbg_net.devices.phantom.hd_servo import C_TICKS

        return 0 if self._hd_mem is None else int(self._hd_mem.control[C_TICKS])

    def _read_compiled(self) -> StylusSample:
        from lbg_net.control.servo.kernels import SS_TANK
        from lbg_net.devices.phantom import hd_servo
        from lbg_net.devices.phantom.servo_sample import read_stylus_sample

        s, force, _ = read_stylus_sample(self._hd_mem.sample_block, self._sample_buf)
        c = self._hd_mem.control
        self.fault |= int(c[hd_servo.C_FAULT])
        if c[hd_servo.C_ERROR] and not self.fault_detail:
            self.fault_detail = describe_hd_error(int(c[hd_servo.C_ERROR]), int(c[hd_servo.C_ERROR_INTERNAL]))
        if s is None:
            return StylusSample(np.full(3, np.nan), np.full(3, np.nan), 0, FAULT_STALE, 0.0)
        self.last_force_n = force
        self.compiled_tank_j = float(self._sample_buf[SS_TANK])
        if time.monotonic() - s.stamp_s > self.params.stale_s:
            return StylusSample(s.position_m, s.velocity_m_s, s.buttons, s.fault | FAULT_STALE, s.stamp_s)
        return s

    # -- errors ----------------------------------------------------------------
    def _errors(self) -> list[tuple[int, int]]:
        out = []
        for _ in range(16):  # the HD error stack is short; bound the loop anyway
            err = self.hd.pop_error()
            if err is None:
                break
            out.append(err)
        return out

    def _check(self, what: str) -> None:
        errs = self._errors()
        if errs:
            raise DeviceError(f"OpenHaptics {what} failed on {self.params.device_name!r}: "
                              + "; ".join(describe_hd_error(*e) for e in errs))

    def _nominal(self, code: int, name: str, scale: float = 1.0) -> float:
        value = self.hd.get_double(code)
        self._check(f"reading {name}")
        if not (math.isfinite(value) and value > 0):
            raise DeviceError(f"OpenHaptics device {self.params.device_name!r} reports {name} = {value}")
        return value * scale

    # -- lifecycle -------------------------------------------------------------
    def open(self) -> None:
        """Initialise the device, read its limits, start the servo callback; on any
        failure release what was acquired and raise DeviceError."""
        try:
            self._open()
        except DeviceError:
            self.close()
            raise

    def _open(self) -> None:
        p, hd = self.params, self.hd
        self.fault, self.fault_detail, self._stopping, self._latest = 0, "", False, None
        self._hd_mem = None
        handle = hd.init_device(p.device_name)
        self._check(f"hdInitDevice({p.device_name!r})")
        if handle is None or handle == HD_INVALID_HANDLE:
            raise DeviceError(f"OpenHaptics hdInitDevice({p.device_name!r}) returned no device "
                              "(is the Touch connected and configured in Touch Setup?)")
        self.handle = handle
        peak = self._nominal(HD_NOMINAL_MAX_FORCE, "HD_NOMINAL_MAX_FORCE")
        cont = self._nominal(HD_NOMINAL_MAX_CONTINUOUS_FORCE, "HD_NOMINAL_MAX_CONTINUOUS_FORCE")
        k = self._nominal(HD_NOMINAL_MAX_STIFFNESS, "HD_NOMINAL_MAX_STIFFNESS", 1e3)  # N/mm -> N/m
        b = self._nominal(HD_NOMINAL_MAX_DAMPING, "HD_NOMINAL_MAX_DAMPING", 1e3)      # N·s/mm -> N·s/m
        force_peak = min(peak, p.force_peak_n)
        self.limits = StylusLimits(k_max=min(k, p.stiffness_max_n_m), b_max=min(b, p.damping_max_ns_m),
                                   force_peak=force_peak, force_continuous=min(cont, force_peak))
        if self._servo_config is None:
            self.init_rendering(self.renderer.fade_s, self.rendering_tank)
        hd.enable_force()
        self._check("hdEnable(HD_FORCE_OUTPUT)")
        self._t_start = self.clock()
        self._sched = hd.schedule_async(self._servo_callback) if self._servo_config is None else self._schedule_compiled()
        self._check("hdScheduleAsynchronous")
        hd.start_scheduler()
        self._scheduler_running = True
        self._check("hdStartScheduler")
        deadline = time.monotonic() + p.first_sample_timeout_s
        while self._latest is None and not self._compiled_ticks() and time.monotonic() < deadline:
            time.sleep(0.002)
        if self._latest is None and not self._compiled_ticks():
            raise DeviceError(f"OpenHaptics scheduler ran no servo callback within {p.first_sample_timeout_s} s")

    def close(self) -> None:
        """Have the servo callback write zero force, then stop the scheduler and release
        the device. Safe to call twice and on a device that never opened."""
        self.renderer.clear()
        self._stopping = True  # from now on the servo callback writes zero
        if self._hd_mem is not None:
            from lbg_net.devices.phantom.hd_servo import C_STOPPING

            self._hd_mem.control[C_STOPPING] = 1.0
        if self._scheduler_running:
            self.hd.run_sync(self._zero_frame)
        if self._sched is not None:
            self.hd.unschedule(self._sched)
            self._sched = None
        if self._scheduler_running:
            self.hd.stop_scheduler()
            self._scheduler_running = False
        if self.handle is not None:
            self.hd.close_device(self.handle)
            self.handle = None
        self._errors()  # drained: nothing to do about them while closing

    # -- servo (HD scheduler thread) --------------------------------------------
    def ramp_gain(self, now: float) -> float:
        r = self.params.ramp_s
        return 1.0 if r <= 0 else min(1.0, max(0.0, (now - self._t_start) / r))

    def _servo_callback(self) -> bool:
        hd, handle = self.hd, self.handle
        try:
            hd.begin_frame(handle)
            now = self.clock()
            m = hd.get_transform()
            x = np.array([m[3][0], m[3][1], m[3][2]], dtype=float) * MM
            v = np.array(hd.get_velocity()[:3], dtype=float) * MM
            sample = StylusSample(x, v, hd.get_buttons(), self.fault, now)
            if self._stopping or self.fault:
                force = ZERO3
            else:
                force = self.renderer.force(x, v, now) * self.ramp_gain(now)
            self.write_force(force)
            hd.end_frame(handle)
            self._latch(self._errors())
            self._latest = sample
        except Exception as exc:  # noqa: BLE001 - raising here would stop the servo loop with force on
            self._latch([], f"servo callback: {exc!r}")
            try:
                hd.set_force((0.0, 0.0, 0.0))
                hd.end_frame(handle)
            except Exception:  # noqa: BLE001 - nothing more can be done in this tick
                pass
        return True

    def _zero_frame(self) -> None:
        """One frame with zero force (run in the scheduler thread on close)."""
        self.hd.begin_frame(self.handle)
        self.write_force(ZERO3)
        self.hd.end_frame(self.handle)

    def _latch(self, errors: list[tuple[int, int]], detail: str = "") -> None:
        """Latch fault bits (force stays zero until the device is reopened)."""
        for code, internal in errors:
            self.fault |= FAULT_FORCE if code in _FORCE_ERRORS else FAULT_DEVICE
            detail = detail or describe_hd_error(code, internal)
        if detail and not errors:
            self.fault |= FAULT_DEVICE
        if detail and not self.fault_detail:
            self.fault_detail = detail

    def _write_force(self, force_n: np.ndarray) -> None:
        self.hd.set_force(force_n)

    # -- service side -------------------------------------------------------------
    def read(self) -> StylusSample:
        """The latest sample of the servo callback (FAULT_STALE if it stopped updating)."""
        if self._hd_mem is not None:
            return self._read_compiled()
        s = self._latest
        if s is None:
            return StylusSample(np.full(3, np.nan), np.full(3, np.nan), 0, FAULT_STALE, 0.0)
        if self.clock() - s.stamp_s > self.params.stale_s:
            return StylusSample(s.position_m, s.velocity_m_s, s.buttons, s.fault | FAULT_STALE, s.stamp_s)
        return s

    def servo(self, now: float):
        raise RuntimeError("the OpenHaptics stylus servos itself in the HD scheduler; read() its state")
