"""Python side of the compiled renderers: command slots that Python writes, and
renderers with the API of :class:`~lbg_net.control.render.ImpedanceRenderer` /
:class:`~lbg_net.control.stylus_render.StylusRenderer` that render through the
compiled kernels (for lock-step use and for the tests against the Python ones).

A *slot* is what a bus thread touches: :meth:`set_command` converts the command's
validity to this device's clock (:class:`~lbg_net.control.render.CommandClock`) and
publishes one record into the seqlock block the servo loop reads; nothing else.

numba's cache does not follow calls into other files: a cached ``_axis_cycle`` here
keeps the kernels it was compiled with until this file changes (so a change to
:mod:`.kernels` that callers must see goes with a touch of its callers; last: the live
limits polled in ``poll_axis`` / ``poll_stylus``).
"""

from __future__ import annotations

import threading

import numpy as np
from numba import njit

from lbg_net.bus.messages import ImpedanceCommand, StylusImpedanceCommand
from lbg_net.control.limits import AxisLimits, StylusLimits
from lbg_net.control.passivity import STYLUS_TANK, WHEEL_TANK, TankParams
from lbg_net.control.render import MAX_VALID_S, CommandClock
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import seqlock_write
from lbg_net.control.stylus_render import path_points


class _Slot:
    def __init__(self, block: np.ndarray, max_valid_s: float):
        self.block = block
        self.clock = CommandClock(max_valid_s)
        self._record = np.zeros(block.size - 1)
        self._lock = threading.Lock()   # Python writers only; the servo loop never takes it

    def _expiry(self, cmd, received_s: float) -> float:
        return self.clock.expiry(cmd.stamp_s, max(cmd.valid_until_s, cmd.stamp_s), received_s)

    def clear(self) -> None:
        """Drop the command: zero force from the loop's next cycle."""
        with self._lock:
            self._record[:] = 0.0
            seqlock_write(self.block, self._record)


class AxisCommandSlot(_Slot):
    """Where one axis's :class:`ImpedanceCommand` enters its compiled servo loop."""

    def __init__(self, max_valid_s: float = MAX_VALID_S):
        super().__init__(k.new_axis_block(), max_valid_s)

    def set_command(self, cmd: ImpedanceCommand, received_s: float) -> None:
        with self._lock:
            r = self._record
            r[k.A_PRESENT] = 1.0
            r[k.A_STIFFNESS], r[k.A_DAMPING] = cmd.stiffness, cmd.damping
            r[k.A_SETPOINT], r[k.A_SETPOINT_RATE] = cmd.setpoint_rad, cmd.setpoint_rate_rad_s
            r[k.A_FORCE_LIMIT] = cmd.force_limit
            r[k.A_RECEIVED] = received_s
            r[k.A_EXPIRES] = self._expiry(cmd, received_s)
            seqlock_write(self.block, r)


class StylusCommandSlot(_Slot):
    """Where a :class:`StylusImpedanceCommand` enters the compiled servo loop.

    :meth:`set_command` raises ValueError for a malformed path (as the Python
    renderer does; the previous command then stays)."""

    def __init__(self, max_valid_s: float = MAX_VALID_S):
        super().__init__(k.new_stylus_block(), max_valid_s)

    def set_command(self, cmd: StylusImpedanceCommand, received_s: float) -> None:
        pts = path_points(cmd).reshape(-1)
        if pts.size > 3 * k.MAX_PATH_POINTS:
            raise ValueError(f"path_m holds {pts.size // 3} points, at most {k.MAX_PATH_POINTS} fit the servo block")
        with self._lock:
            r = self._record
            r[k.S_PRESENT] = 1.0
            r[k.S_STIFFNESS], r[k.S_DAMPING], r[k.S_FORCE_LIMIT] = cmd.stiffness, cmd.damping, cmd.force_limit
            r[k.S_RECEIVED] = received_s
            r[k.S_EXPIRES] = self._expiry(cmd, received_s)
            r[k.S_N_POINTS] = pts.size // 3
            r[k.S_PATH:k.S_PATH + pts.size] = pts
            seqlock_write(self.block, r)


@njit(nogil=True, cache=True)
def _axis_cycle(block, scratch, lim, active, angle, rate, now):
    k.poll_axis(block, scratch, lim, now, active)
    return k.axis_torque(active, lim, angle, rate, now)


@njit(nogil=True, cache=True)
def _stylus_cycle(block, scratch, lim, active, x, v, now, out):
    k.poll_stylus(block, scratch, lim, now, active)
    k.stylus_force(active, lim, x, v, now, out)


class _RejectionState:
    """``fault``/``reason`` of the latest command and the tank level, read from the active record."""

    active: np.ndarray
    _REASON: int
    _TANK: int

    @property
    def tank_j(self) -> float:
        """Energy left in the tank (J); NaN without one."""
        return float(self.active[self._TANK])

    @property
    def fault(self) -> int:
        """:data:`~lbg_net.control.servo.kernels.FAULT_COMMAND` if the latest command was rejected."""
        return k.FAULT_COMMAND if self.active[self._REASON] else 0

    @property
    def reason(self) -> str:
        return k.REASON_NAMES[int(self.active[self._REASON])]


class CompiledAxisRenderer(_RejectionState, AxisCommandSlot):
    """:class:`~lbg_net.control.render.ImpedanceRenderer`'s API over the compiled kernel."""

    _REASON, _TANK = k.A_REASON, k.A_TANK

    def __init__(self, limits: AxisLimits, fade_s: float = 0.01, max_valid_s: float = MAX_VALID_S,
                 tank: TankParams | None = WHEEL_TANK, period_s: float = 0.002):
        super().__init__(max_valid_s)
        self.lim = k.axis_limits(limits.k_max, limits.b_max, limits.force_max, fade_s, max_valid_s, tank, period_s)
        self.live = k.LiveLimits(self.lim)
        self.active = k.new_axis_active(tank)
        self._scratch = np.zeros(k.AXIS_RECORD)
        self.last_torque = 0.0

    def set_limits(self, limits: AxisLimits) -> None:
        """A live torque ceiling (``limits.force_max``, at most the one it was made with;
        ValueError otherwise), taken by the kernel at its next cycle."""
        self.live.set_force_max(limits.force_max)

    def torque(self, angle: float, rate: float, now: float) -> float:
        self.last_torque = _axis_cycle(self.block, self._scratch, self.lim, self.active,
                                       float(angle), float(rate), float(now))
        return self.last_torque


class CompiledStylusRenderer(_RejectionState, StylusCommandSlot):
    """:class:`~lbg_net.control.stylus_render.StylusRenderer`'s API over the compiled kernel."""

    _REASON, _TANK = k.S_REASON, k.S_TANK

    def __init__(self, limits: StylusLimits, fade_s: float = 0.02, max_valid_s: float = MAX_VALID_S,
                 tank: TankParams | None = STYLUS_TANK, period_s: float = 0.001):
        super().__init__(max_valid_s)
        self.lim = k.stylus_limits(limits.k_max, limits.b_max, limits.force_peak, fade_s, max_valid_s, tank, period_s)
        self.live = k.LiveLimits(self.lim)
        self.active = k.new_stylus_active(tank)
        self._scratch = np.zeros(k.STYLUS_RECORD)
        self.last_force = np.zeros(3)

    def set_limits(self, limits: StylusLimits) -> None:
        """A live force ceiling (``limits.force_peak``, at most the one it was made with;
        ValueError otherwise), taken by the kernel at its next cycle."""
        self.live.set_force_max(limits.force_peak)

    def force(self, x: np.ndarray, v: np.ndarray, now: float) -> np.ndarray:
        out = np.zeros(3)
        _stylus_cycle(self.block, self._scratch, self.lim, self.active, np.asarray(x, dtype=float).reshape(3),
                      np.asarray(v, dtype=float).reshape(3), float(now), out)
        self.last_force = out
        return out
