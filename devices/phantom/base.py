"""The haptic stylus device role: one interface for a 3-DoF force-feedback stylus
(Phantom Omni / Geomagic Touch), whatever the backend (simulation, OpenHaptics).

Frame and units: the device frame of the thesis (ch. 2): x right, y up, z out of
the screen towards the user; positions in m, velocities in m/s, forces in N.

Two kinds of driver:

* ordinary drivers (the simulation): the service's 1 kHz loop calls
  :meth:`StylusDevice.servo` (read, render, write) and :meth:`StylusDevice.step`;
* self-servoing drivers (``self_servo = True``, OpenHaptics): the device's own
  scheduler runs :meth:`StylusDevice.servo` at its rate; the service only swaps in
  new commands (:meth:`StylusDevice.set_command`) and reads the latest state.

Either way the impedance is rendered by the same :class:`StylusRenderer`, and every
force goes through :meth:`StylusDevice.write_force`, which clamps it at the device.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lbg_net.control.limits import PHANTOM_OMNI, EstopLatchable, StylusLimits, clamp_force_vector, live_ceiling
from lbg_net.control.passivity import STYLUS_TANK, TankParams
from lbg_net.control.stylus_render import StylusRenderer
from lbg_net.bus.messages import StylusImpedanceCommand

#: ``fault`` bits of a :class:`StylusSample`
FAULT_DEVICE = 1 << 0        # the driver reported a device error (see the driver's detail)
FAULT_FORCE = 1 << 1         # the driver reported a force error (max force / impulse / velocity)
FAULT_STALE = 1 << 2         # the device's servo loop stopped updating the state


@dataclass(frozen=True)
class StylusSample:
    """One reading of the tool tip.

    Attributes
    ----------
    position_m : ndarray (3,), m
    velocity_m_s : ndarray (3,), m/s
    buttons : int, bit field (bit 0 = first button)
    fault : int, 0 when healthy (``FAULT_*`` bits)
    stamp_s : float, monotonic time of the reading (0 if the driver does not know)
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    buttons: int = 0
    fault: int = 0
    stamp_s: float = 0.0


def checked_force_ceiling(force_n: float | None, peak_n: float) -> float:
    """A live force ceiling within a driver's peak ``peak_n`` (None: the peak); ValueError in
    the config loader's words for one above it."""
    return live_ceiling("force_limit_n", force_n, peak_n, "N")


ZERO3 = np.zeros(3)
ZERO3.setflags(write=False)


class StylusDevice(EstopLatchable, ABC):
    """Base class of stylus drivers. ``Params`` is the driver's typed config.

    Forces sent through :meth:`write_force` are clamped here, at the device: the
    vector is scaled to at most ``limits.force_peak`` (the driver's own) and the live
    ceiling of :meth:`set_force_limit`, keeping its direction; a vector with any NaN/inf
    component becomes zero; so does every force while the e-stop latch is set
    (:meth:`set_estop`)."""

    Params: ClassVar[type]
    servo_rate_hz: float = 1000.0
    #: the device's own scheduler runs :meth:`servo` (the service must not)
    self_servo: ClassVar[bool] = False
    limits: StylusLimits = PHANTOM_OMNI

    #: the renderer's energy tank (None: passivity off), kept for a re-init with the real limits
    rendering_tank: TankParams | None = STYLUS_TANK
    #: tank level (J) a compiled servo loop reported with its latest sample
    compiled_tank_j: float = math.nan
    #: live force ceiling (N) below the driver's peak (inf: its own)
    live_force_max_n: float = math.inf

    @classmethod
    def force_peak_max(cls, params) -> float | None:
        """The most peak force (N) a driver made with ``params`` can have, so a setup can be
        checked before anything opens (the device may report less at open); None: unknown."""
        return None

    @property
    def output_limits(self) -> StylusLimits:
        """The limits the device renders and clamps to: the driver's own, the peak lowered
        by a live setting."""
        lim = self.limits
        return lim if self.live_force_max_n >= lim.force_peak else lim.with_force_peak(self.live_force_max_n)

    def force_ceiling(self, force_n: float | None = None) -> float:
        """The ceiling :meth:`set_force_limit` would set (None: the driver's peak); ValueError
        for one above the driver's peak. Changes nothing."""
        return checked_force_ceiling(force_n, self.limits.force_peak)

    def set_force_limit(self, force_n: float | None = None) -> float:
        """Lower (or, None, restore) the force ceiling of a running device (N;
        docs/parameters.md), for the clamp here, the Python renderer and a compiled servo
        loop (from its next cycle). A value above the driver's peak raises ValueError in the
        config loader's words and changes nothing. Returns the ceiling."""
        f = self.force_ceiling(force_n)
        self._set_compiled_force_limit(f)
        self.live_force_max_n = f
        set_limits = getattr(self.renderer, "set_limits", None)   # a compiled loop's command slot has none
        if set_limits is not None:
            set_limits(self.output_limits)
        return f

    def _set_compiled_force_limit(self, force_n: float) -> None:
        """Hand the ceiling to a compiled servo loop, if one runs the rendering."""
        loop = getattr(self, "servo_loop", None)
        if loop is not None:
            loop.set_force_limit(force_n)

    def init_rendering(self, fade_s: float = 0.02, tank: TankParams | None = STYLUS_TANK,
                       period_s: float | None = None) -> None:
        """Create the renderer (with ``tank``, None: no passivity control, accounted per
        servo period ``period_s``, default this device's); drivers call this in ``__init__``
        once ``limits`` is known (and again if they learn the real limits from the hardware)."""
        self.rendering_tank = tank
        self.renderer = StylusRenderer(self.output_limits, fade_s, tank=tank,
                                       period_s=period_s or 1.0 / self.servo_rate_hz)
        self.last_force_n = ZERO3

    @property
    def tank_j(self) -> float:
        """Energy left in the renderer's tank (J); NaN without one."""
        level = getattr(self.renderer, "tank_j", None)   # a compiled loop's command slot has none
        return self.compiled_tank_j if level is None else level

    def open(self) -> None:
        """Acquire the hardware (no-op for simulations)."""

    def close(self) -> None:
        """Drop the command, zero the force and release the hardware. Safe to call twice."""
        self.renderer.clear()
        self.write_force(ZERO3)

    @abstractmethod
    def read(self) -> StylusSample:
        """Latest tool-tip state."""

    def write_force(self, force_n: np.ndarray) -> np.ndarray:
        """Command a force (N, shape (3,)), clamped to the device limits; returns what was sent."""
        ceiling = min(self.live_force_max_n, self.limits.force_peak)
        f = ZERO3 if self.estop_latched else clamp_force_vector(np.asarray(force_n, dtype=float).reshape(3), ceiling)
        self._write_force(f)
        self.last_force_n = f
        return f

    @abstractmethod
    def _write_force(self, force_n: np.ndarray) -> None:
        """Send an already-clamped force (3,) to the hardware."""

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds: simulations integrate here; hardware does nothing."""

    # -- rendering -------------------------------------------------------------
    def set_command(self, cmd: StylusImpedanceCommand, received_s: float) -> None:
        """Swap in a new impedance command (any thread); raises ValueError if malformed."""
        self.renderer.set_command(cmd, received_s)

    def servo(self, now: float) -> tuple[StylusSample, np.ndarray]:
        """One servo cycle: read, render the latest command, write the clamped force.
        Returns the sample read and the force sent (N, (3,))."""
        s = self.read()
        f = self.renderer.force(s.position_m, s.velocity_m_s, now)
        return s, self.write_force(f)
