"""The wheel/pedal device role: one interface for the haptic steering wheel and gas
pedal, whatever the backend (simulation, CAN, evdev)."""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from lbg_net.control.limits import AxisLimits, EstopLatchable, clamp_scalar_force, live_ceiling
from lbg_net.control.passivity import WHEEL_TANK, TankParams
from lbg_net.control.render import ImpedanceRenderer

AXES = ("steer", "pedal")


@dataclass(frozen=True)
class WheelPedalSample:
    """One reading: angles in rad (steer + left, pedal + pressed), rates in rad/s;
    ``fault`` is 0 when healthy (bit field, see the driver)."""

    steer_rad: float
    steer_rate_rad_s: float
    pedal_rad: float
    pedal_rate_rad_s: float
    fault: int = 0


class WheelPedalDevice(EstopLatchable, ABC):
    """Base class of wheel/pedal drivers. ``Params`` is the driver's typed config.

    Torques sent through :meth:`write_torque` are clamped here, at the device, to
    ``steer_limits``/``pedal_limits`` (the driver's own) and to the live ceilings of
    :meth:`set_torque_limits`; NaN becomes zero; zero while the e-stop latch is set
    (:meth:`set_estop`)."""

    Params: ClassVar[type]
    servo_rate_hz: float = 500.0
    steer_limits: AxisLimits
    pedal_limits: AxisLimits
    #: live (steer, pedal) torque ceilings (N·m) below the driver's limits (inf: its own)
    live_torque_max_nm: tuple[float, float] = (math.inf, math.inf)
    #: per axis, the Python renderer of :meth:`init_rendering` (None: none made)
    renderers: dict[str, ImpedanceRenderer] | None = None

    @classmethod
    def torque_maxima(cls, params) -> tuple[float, float] | None:
        """The (steer, pedal) torque limits (N·m) a driver made with ``params`` will have,
        so a setup can be checked before anything opens; None: known only once made."""
        return None

    @property
    def output_limits(self) -> tuple[AxisLimits, AxisLimits]:
        """(steer, pedal) limits the device renders and clamps to: the driver's own, their
        torque ceilings lowered by a live setting."""
        return tuple(lim.with_force_max(min(live, lim.force_max))   # type: ignore[return-value]
                     for lim, live in zip((self.steer_limits, self.pedal_limits), self.live_torque_max_nm))

    def init_rendering(self, fade_s: float = 0.01, tank: TankParams | None = WHEEL_TANK,
                       period_s: float | None = None) -> dict[str, ImpedanceRenderer]:
        """Make the Python renderers of both axes (:attr:`renderers`, for a servo loop in
        Python; ``tank`` None: no passivity control) within :attr:`output_limits`."""
        period = period_s or 1.0 / self.servo_rate_hz
        self.renderers = {axis: ImpedanceRenderer(lim, fade_s, tank=tank, period_s=period)
                          for axis, lim in zip(AXES, self.output_limits)}
        return self.renderers

    def torque_ceilings(self, steer_nm: float | None = None, pedal_nm: float | None = None) -> tuple[float, float]:
        """The (steer, pedal) ceilings :meth:`set_torque_limits` would set (None: the driver's
        own); ValueError for one above the driver's limit. Changes nothing."""
        return checked_torque_ceilings(steer_nm, pedal_nm, (self.steer_limits.force_max, self.pedal_limits.force_max))

    def set_torque_limits(self, steer_nm: float | None = None, pedal_nm: float | None = None) -> tuple[float, float]:
        """Lower (or, None, restore) the steer and pedal torque ceilings of a running device
        (N·m; docs/parameters.md), for the clamp here, the Python renderers and a compiled
        servo loop (from its next cycle). A value above the driver's own limit raises
        ValueError in the config loader's words and changes nothing. Returns the ceilings."""
        steer, pedal = self.torque_ceilings(steer_nm, pedal_nm)
        loop = getattr(self, "servo_loop", None)
        if loop is not None:
            loop.set_force_limits(steer, pedal)
        self.live_torque_max_nm = (steer, pedal)
        if self.renderers is not None:
            for axis, lim in zip(AXES, self.output_limits):
                self.renderers[axis].set_limits(lim)
        return steer, pedal

    def open(self) -> None:
        """Acquire the hardware (no-op for simulations)."""

    def close(self) -> None:
        """Zero the torques and release the hardware. Must be safe to call twice."""
        self.write_torque(0.0, 0.0)

    @abstractmethod
    def read(self) -> WheelPedalSample:
        """Latest angles and rates."""

    def write_torque(self, steer_nm: float, pedal_nm: float) -> tuple[float, float]:
        """Command torques (N·m), clamped to the device limits; returns what was sent."""
        if self.estop_latched:
            steer_nm = pedal_nm = 0.0
        live_s, live_p = self.live_torque_max_nm
        s = clamp_scalar_force(steer_nm, min(live_s, self.steer_limits.force_max))
        p = clamp_scalar_force(pedal_nm, min(live_p, self.pedal_limits.force_max))
        self._write_torque(s, p)
        return s, p

    @abstractmethod
    def _write_torque(self, steer_nm: float, pedal_nm: float) -> None:
        """Send already-clamped torques to the hardware."""

    def step(self, dt: float) -> None:
        """Advance by ``dt`` seconds: simulations integrate here; hardware does nothing."""

    @classmethod
    def probe(cls, params) -> str:
        """Open, read a few samples with zero torque, close; report (``lbg-net probe``)."""
        return probe_device(cls(params))


def checked_torque_ceilings(steer_nm: float | None, pedal_nm: float | None,
                            maxima: tuple[float, float]) -> tuple[float, float]:
    """(steer, pedal) live torque ceilings within a driver's ``maxima`` (None: the maximum);
    ValueError in the config loader's words for one above it."""
    return (live_ceiling("steer_torque_limit_nm", steer_nm, maxima[0], "N·m"),
            live_ceiling("pedal_torque_limit_nm", pedal_nm, maxima[1], "N·m"))


def finite_or_zero(x: float) -> float:
    return x if math.isfinite(x) else 0.0


def probe_device(dev: WheelPedalDevice, samples: int = 50, period_s: float = 0.002) -> str:
    """Read ``samples`` samples ``period_s`` apart (stepping simulations, torque zero).

    Drivers may define ``describe() -> list[str]`` for extra lines (bus, device name,
    counters); it may raise :class:`~lbg_net.errors.DeviceError` when what it sees is
    not a working device."""
    dev.open()
    try:
        seen: list[WheelPedalSample] = []
        for _ in range(samples):
            dev.write_torque(0.0, 0.0)
            dev.step(period_s)
            seen.append(dev.read())
            time.sleep(period_s)
        describe = getattr(dev, "describe", None)
        extra = describe() if describe is not None else []
    finally:
        dev.close()
    return "\n".join([f"{type(dev).__name__}: {len(seen)} samples"] + extra + [summarize(seen)])


def summarize(seen: list[WheelPedalSample]) -> str:
    last = seen[-1]
    faults = sorted({s.fault for s in seen})
    steer = [s.steer_rad for s in seen]
    pedal = [s.pedal_rad for s in seen]
    return (f"steer {last.steer_rad:+.4f} rad ({min(steer):+.4f}..{max(steer):+.4f}), "
            f"rate {last.steer_rate_rad_s:+.3f} rad/s; pedal {last.pedal_rad:+.4f} rad "
            f"({min(pedal):+.4f}..{max(pedal):+.4f}), rate {last.pedal_rate_rad_s:+.3f} rad/s; "
            f"fault {' '.join(f'0x{f:x}' for f in faults)}" + ("" if faults == [0] else " (see the driver's fault bits)"))
