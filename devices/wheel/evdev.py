"""Logitech force-feedback wheels (G25/G27/G29/G920/DFGT, kernel driver hid-lg4ff) over
Linux evdev, with python-evdev (``pip install 'lbg-net[hw]'``, imported only when this
driver is used).

Reading: the wheel axis (``ABS_X``) and one pedal axis (``ABS_Z`` by default; ``ABS_Y``
or ``ABS_RZ`` on other models/pedals) are calibrated to radians (:class:`AxisCalibration`);
rates are filtered finite differences, since evdev reports positions only.

Torque: lg4ff implements only a constant force and the autocentre spring, so springs and
dampers are rendered upstream (:class:`~lbg_net.control.render.ImpedanceRenderer`) and
this driver turns the resulting torque into one FF_CONSTANT effect whose level it
updates at the servo rate. The level is clamped to ±0x7fff *before* it goes into the
effect's signed 16-bit field (an overflow there would flip the torque direction).
Autocentre is turned off while rendering and restored on close; the effect is erased.

The pedal has no motor: pedal torque is ignored (its limit is 0 N·m, so
``write_torque`` reports 0 for it).

``sample.fault`` bits: ``FAULT_DISCONNECTED`` (the device went away: unplugged, USB
reset; zero torque, reopened by path about once a second), ``FAULT_CLOSED``.

The pure parts (calibration, torque -> level, effect construction, capability checks,
device matching) are module functions, testable without a device.
"""

from __future__ import annotations

import errno
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from lbg_net.devices.wheel.base import WheelPedalDevice, WheelPedalSample

from lbg_net.bus.config import positive
from lbg_net.control.limits import AxisLimits
from lbg_net.errors import ConfigError, DeviceError

FAULT_DISCONNECTED = 1 << 0
FAULT_CLOSED = 1 << 4

LEVEL_MAX = 0x7FFF          # |level| of ff_constant_effect (s16; -0x8000 left out to stay symmetric)
DIRECTION_WHEEL = 0x4000    # 90°: ff-memless puts level·sin(direction) on the wheel's axis
REOPEN_EVERY_S = 1.0


def import_evdev():
    """python-evdev, or a DeviceError saying how to install it."""
    try:
        import evdev
    except ImportError as exc:
        raise DeviceError(f"the evdev wheel driver needs python-evdev ({exc}): "
                          "pip install 'lbg-net[hw]' (Linux only)") from None
    return evdev


# ----------------------------------------------------------------------------- calibration

@dataclass(frozen=True)
class AxisCalibration:
    """How one evdev axis maps to an angle.

    ``raw_min``/``raw_max``: the raw range (None: the device's own absinfo). ``centre``:
    the raw value at 0 rad (None: the middle for the wheel, the released end for the
    pedal). ``angle_range_rad``: the angle that the whole raw range spans (wheel: lock to
    lock, e.g. 900° = 15.708 rad; pedal: full travel). ``invert``: the raw value grows
    the other way (Logitech wheels grow to the right, pedals grow when released)."""

    code: str = "ABS_X"
    raw_min: int | None = None
    raw_max: int | None = None
    centre: int | None = None
    invert: bool = False
    angle_range_rad: float = math.radians(900.0)

    def __post_init__(self) -> None:
        if not self.code.startswith("ABS_"):
            raise ValueError(f"code must name an absolute axis such as ABS_X (got {self.code!r})")
        positive("angle_range_rad", self.angle_range_rad)


@dataclass(frozen=True)
class AxisMap:
    """A resolved calibration: raw value -> rad."""

    raw_min: int
    raw_max: int
    centre: float
    sign: float
    rad_per_count: float

    def angle(self, raw: int) -> float:
        raw = min(max(raw, self.raw_min), self.raw_max)
        return self.sign * (raw - self.centre) * self.rad_per_count


def resolve_axis(cal: AxisCalibration, device_min: int, device_max: int, *, rest: str, key: str = "") -> AxisMap:
    """Fill what ``cal`` leaves open from the device's range. ``rest`` is where 0 rad sits
    when ``centre`` is not given: ``middle`` (wheel) or ``released`` (pedal: the high end
    if ``invert`` else the low end)."""
    lo = device_min if cal.raw_min is None else cal.raw_min
    hi = device_max if cal.raw_max is None else cal.raw_max
    if hi <= lo:
        raise ConfigError(f"raw range is empty: raw_min {lo} >= raw_max {hi}", key=key or None)
    if cal.centre is not None:
        centre = cal.centre
    elif rest == "middle":
        centre = (lo + hi) / 2
    else:
        centre = hi if cal.invert else lo
    if not lo <= centre <= hi:
        raise ConfigError(f"centre {centre} outside the raw range [{lo}, {hi}]", key=key or None)
    return AxisMap(lo, hi, centre, -1.0 if cal.invert else 1.0, cal.angle_range_rad / (hi - lo))


class RateEstimator:
    """Angular rate from positions: finite difference through a first-order low-pass
    (cut-off ``cutoff_hz``). Evdev has no rate channel; the raw difference of a
    quantised angle at 2 ms is too noisy to damp with."""

    def __init__(self, cutoff_hz: float):
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self.rate = 0.0
        self._last: tuple[float, float] | None = None

    def update(self, angle: float, t: float) -> float:
        if self._last is not None:
            dt = t - self._last[1]
            if dt > 0.0:
                raw = (angle - self._last[0]) / dt
                self.rate += dt / (dt + self.tau) * (raw - self.rate)
        self._last = (angle, t)
        return self.rate


# ----------------------------------------------------------------------------- force feedback

def torque_to_level(torque_nm: float, full_scale_nm: float, invert: bool = False) -> int:
    """FF_CONSTANT level for a torque: ±``full_scale_nm`` -> ±0x7fff, clamped, NaN -> 0."""
    if math.isnan(torque_nm):
        return 0
    x = torque_nm / full_scale_nm * LEVEL_MAX
    x = -x if invert else x
    return round(min(max(x, -LEVEL_MAX), LEVEL_MAX))


def constant_force_effect(level: int, effect_id: int = -1, direction: int = DIRECTION_WHEEL):
    """An infinite FF_CONSTANT ``ff.Effect`` (``effect_id`` -1 uploads a new one, an id
    updates it). The level is clamped here too, so no caller can overflow the s16."""
    evdev = import_evdev()
    ff, ecodes = evdev.ff, evdev.ecodes
    level = int(min(max(level, -LEVEL_MAX), LEVEL_MAX))
    return ff.Effect(
        ecodes.FF_CONSTANT, effect_id, direction,
        ff.Trigger(0, 0),
        ff.Replay(0, 0),  # length 0 = until stopped
        ff.EffectType(ff_constant_effect=ff.Constant(level, ff.Envelope(0, 0, 0, 0))),
    )


def check_ff_capabilities(caps: dict[int, list], name: str) -> set[int]:
    """The FF codes a device offers; DeviceError unless it has EV_FF with FF_CONSTANT."""
    ecodes = import_evdev().ecodes
    ff_codes = set(caps.get(ecodes.EV_FF, ()))
    if not ff_codes:
        raise DeviceError(f"{name}: no force feedback (EV_FF) on this device: not a FF wheel, or the "
                          "kernel driver (hid-logitech / hid-lg4ff) is not bound to it")
    if ecodes.FF_CONSTANT not in ff_codes:
        have = ", ".join(sorted(str(ecodes.FF.get(c, c)) for c in ff_codes))
        raise DeviceError(f"{name}: force feedback without FF_CONSTANT (has: {have})")
    return ff_codes


def abs_code(name: str) -> int:
    ecodes = import_evdev().ecodes
    code = ecodes.ecodes.get(name)
    if code is None or not name.startswith("ABS_"):
        raise ConfigError(f"unknown evdev axis {name!r} (e.g. ABS_X, ABS_Y, ABS_Z, ABS_RZ)")
    return code


def match_devices(spec: str, candidates: Sequence[tuple[str, str]]) -> list[str]:
    """Paths among ``(path, name)`` that ``spec`` names: a /dev path, or a case-insensitive
    substring of the device name."""
    if spec.startswith("/dev/"):
        return [spec]
    needle = spec.lower()
    return [path for path, name in candidates if needle in name.lower()]


def find_device(spec: str):
    """Open the FF device that ``spec`` names (path or name substring)."""
    evdev = import_evdev()
    if spec.startswith("/dev/"):
        return _open_input(evdev, spec)
    if not os.path.isdir("/dev/input"):
        raise DeviceError("no /dev/input: this machine has no evdev input devices (container? not Linux?)")
    candidates = []
    for path in sorted(evdev.list_devices()):
        try:
            d = evdev.InputDevice(path)
        except OSError:
            continue
        candidates.append((path, d.name, d))
    matches = set(match_devices(spec, [(p, n) for p, n, _ in candidates]))
    chosen = None
    for path, name, d in candidates:
        if chosen is None and path in matches and evdev.ecodes.EV_FF in d.capabilities():
            chosen = d
        else:
            d.close()
    if chosen is None:
        seen = "; ".join(f"{p}: {n}" for p, n, _ in candidates) or "none readable"
        raise DeviceError(f"no force-feedback input device matching {spec!r} (devices: {seen}); "
                          "plugged in? readable? (`ls -l /dev/input/event*`, group input, docs/hardware.md)")
    return chosen


def _open_input(evdev, path: str):
    try:
        return evdev.InputDevice(path)
    except FileNotFoundError:
        raise DeviceError(f"no input device {path} (unplugged? `ls /dev/input/by-id/`)") from None
    except PermissionError:
        raise DeviceError(f"permission denied opening {path} for read/write: add the user to group input "
                          "or install the udev rule in docs/hardware.md") from None
    except OSError as exc:
        raise DeviceError(f"cannot open {path}: {exc}") from None


# ----------------------------------------------------------------------------- the driver

@dataclass(frozen=True)
class EvdevWheelPedalParams:
    device: str = "Logitech"          # /dev/input/eventN (or by-id link), or a name substring
    steer: AxisCalibration = AxisCalibration("ABS_X", invert=True, angle_range_rad=math.radians(900.0))
    pedal: AxisCalibration = AxisCalibration("ABS_Z", invert=True, angle_range_rad=0.35)
    full_scale_torque_nm: float = 2.3  # torque at level 0x7fff (G29 ≈ 2.2-2.3 N·m)
    torque_invert: bool = False        # set when + torque turns the wheel right
    steer_torque_max_nm: float = 2.0
    stiffness_max: float = 30.0
    damping_max: float = 3.0
    gain: float = 1.0                  # FF_GAIN, 0..1
    autocenter_restore: float = 1.0    # FF_AUTOCENTER on close, 0..1 of full strength
    rate_filter_hz: float = 30.0
    min_level_step: int = 64           # re-upload the effect only when the level moves this much
    grab: bool = False                 # exclusive access (other programs stop seeing the wheel)

    def __post_init__(self) -> None:
        positive("full_scale_torque_nm", self.full_scale_torque_nm)
        positive("rate_filter_hz", self.rate_filter_hz)
        if self.steer_torque_max_nm > self.full_scale_torque_nm:
            raise ValueError(f"steer_torque_max_nm {self.steer_torque_max_nm} exceeds full_scale_torque_nm "
                             f"{self.full_scale_torque_nm}: the wheel cannot render it")
        for name in ("gain", "autocenter_restore"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be within 0..1 (got {getattr(self, name)})")
        if self.min_level_step < 1:
            raise ValueError(f"min_level_step must be >= 1 (got {self.min_level_step})")


class EvdevWheelPedal(WheelPedalDevice):
    Params = EvdevWheelPedalParams

    @classmethod
    def torque_maxima(cls, params: EvdevWheelPedalParams) -> tuple[float, float]:
        return params.steer_torque_max_nm, 0.0   # no pedal motor

    def __init__(self, params: EvdevWheelPedalParams = EvdevWheelPedalParams()):
        self.params = p = params
        self.steer_limits = AxisLimits(k_max=p.stiffness_max, b_max=p.damping_max, force_max=p.steer_torque_max_nm)
        self.pedal_limits = AxisLimits(k_max=0.0, b_max=0.0, force_max=0.0)  # no pedal motor
        self._dev: Any = None
        self._path: str | None = None
        self._codes: dict[str, int] = {}
        self._maps: dict[str, AxisMap] = {}
        self._raw: dict[int, int] = {}
        self._rates = {"steer": RateEstimator(p.rate_filter_hz), "pedal": RateEstimator(p.rate_filter_hz)}
        self._effect_id: int | None = None
        self._level = 0
        self._fault = FAULT_CLOSED
        self._next_reopen = 0.0
        self.ff_codes: set[int] = set()

    def open(self) -> None:
        if self._dev is not None:
            return
        self.attach(find_device(self.params.device))

    def attach(self, dev) -> None:
        """Take over an open ``evdev.InputDevice`` (what :meth:`open` found, or e.g. a
        uinput test device): check it, calibrate, autocentre off, start the effect."""
        evdev = import_evdev()
        ecodes = evdev.ecodes
        p = self.params
        try:
            self.ff_codes = check_ff_capabilities(dev.capabilities(), dev.name)
            self._codes = {"steer": abs_code(p.steer.code), "pedal": abs_code(p.pedal.code)}
            abs_axes = set(dev.capabilities(absinfo=False).get(ecodes.EV_ABS, []))
            for axis, cal in (("steer", p.steer), ("pedal", p.pedal)):
                code = self._codes[axis]
                if code not in abs_axes:
                    raise DeviceError(f"{dev.name}: no axis {cal.code} (set device.{axis}.code)")
                info = dev.absinfo(code)
                self._maps[axis] = resolve_axis(cal, info.min, info.max, key=f"device.{axis}",
                                                rest="middle" if axis == "steer" else "released")
                self._raw[code] = info.value
            if p.grab:
                dev.grab()
            if ecodes.FF_GAIN in self.ff_codes:
                dev.write(ecodes.EV_FF, ecodes.FF_GAIN, int(p.gain * 0xFFFF))
            if ecodes.FF_AUTOCENTER in self.ff_codes:
                dev.write(ecodes.EV_FF, ecodes.FF_AUTOCENTER, 0)  # our torque only, while we render
            self._level = 0
            self._effect_id = dev.upload_effect(constant_force_effect(0))
            dev.write(ecodes.EV_FF, self._effect_id, 1)
        except OSError as exc:
            dev.close()
            raise DeviceError(f"{dev.path}: force feedback setup failed: {exc}") from None
        except Exception:
            dev.close()
            raise
        self._dev, self._path, self._fault = dev, dev.path, 0

    def close(self) -> None:
        dev = self._dev
        if dev is None:
            self._fault = FAULT_CLOSED
            return
        ecodes = import_evdev().ecodes
        steps = [lambda: self._upload(0)]
        if self._effect_id is not None:
            steps += [lambda: dev.write(ecodes.EV_FF, self._effect_id, 0), lambda: dev.erase_effect(self._effect_id)]
        if ecodes.FF_AUTOCENTER in self.ff_codes:
            steps.append(lambda: dev.write(ecodes.EV_FF, ecodes.FF_AUTOCENTER,
                                           int(self.params.autocenter_restore * 0xFFFF)))
        if self.params.grab:
            steps.append(dev.ungrab)
        for step in steps:
            try:
                step()
            except OSError:
                pass  # unplugged: nothing left to reset
        dev.close()
        self._dev, self._effect_id, self._fault = None, None, FAULT_CLOSED

    # -- reading ----------------------------------------------------------------
    def read(self) -> WheelPedalSample:
        now = time.monotonic()
        if self._fault & FAULT_DISCONNECTED:
            self._try_reopen(now)
        if self._dev is not None and not self._fault:
            self._drain()
        out = []
        for axis in ("steer", "pedal"):
            m = self._maps.get(axis)
            angle = m.angle(self._raw.get(self._codes[axis], m.centre)) if m is not None else 0.0
            out += [angle, self._rates[axis].update(angle, now)]
        return WheelPedalSample(*out, fault=self._fault)

    def _drain(self) -> None:
        ev_abs = import_evdev().ecodes.EV_ABS
        try:
            for ev in self._dev.read():
                if ev.type == ev_abs:
                    self._raw[ev.code] = ev.value
        except BlockingIOError:
            pass  # nothing new since the last cycle
        except OSError as exc:
            self._disconnected(exc)

    def _disconnected(self, exc: OSError) -> None:
        if exc.errno not in (errno.ENODEV, errno.EIO, errno.EBADF):
            raise DeviceError(f"{self._path}: {exc}") from None
        self._fault |= FAULT_DISCONNECTED
        self._next_reopen = time.monotonic() + REOPEN_EVERY_S
        dev, self._dev, self._effect_id, self._level = self._dev, None, None, 0
        try:
            dev.close()
        except OSError:
            pass  # the kernel already dropped it

    def _try_reopen(self, now: float) -> None:
        if now < self._next_reopen:
            return
        self._next_reopen = now + REOPEN_EVERY_S
        try:
            self.attach(_open_input(import_evdev(), self._path))
        except DeviceError:
            pass  # still gone: stay faulted, try again later

    # -- torque -------------------------------------------------------------------
    def write_torque(self, steer_nm: float, pedal_nm: float) -> tuple[float, float]:
        super().write_torque(steer_nm, pedal_nm)
        return self._level / LEVEL_MAX * self.params.full_scale_torque_nm * (-1 if self.params.torque_invert else 1), 0.0

    def _write_torque(self, steer_nm: float, pedal_nm: float) -> None:
        if self._dev is None or self._fault:
            self._level = 0
            return
        level = torque_to_level(steer_nm, self.params.full_scale_torque_nm, self.params.torque_invert)
        if abs(level - self._level) >= self.params.min_level_step or (level == 0 and self._level != 0):
            try:
                self._upload(level)
            except OSError as exc:
                self._level = 0
                self._disconnected(exc)

    def _upload(self, level: int) -> None:
        if self._effect_id is not None:
            self._dev.upload_effect(constant_force_effect(level, self._effect_id))
        self._level = level

    # -- probe ----------------------------------------------------------------------
    def describe(self) -> list[str]:
        ecodes = import_evdev().ecodes
        dev = self._dev
        ff = ", ".join(sorted(str(ecodes.FF.get(c, c)) for c in self.ff_codes if c in ecodes.FF))
        lines = [f"{dev.path}: {dev.name} (phys {dev.phys or '?'}, effects {dev.ff_effects_count})", f"FF: {ff}"]
        for axis in ("steer", "pedal"):
            m = self._maps[axis]
            raw = self._raw.get(self._codes[axis])
            lines.append(f"{axis}: {getattr(self.params, axis).code} raw {raw} in [{m.raw_min}, {m.raw_max}], "
                         f"centre {m.centre}, {m.rad_per_count * 1e3:.4f} mrad/count")
        return lines
