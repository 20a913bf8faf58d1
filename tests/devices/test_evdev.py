"""Logitech FF wheel over evdev: the device-free logic against python-evdev's real
structures, and the error paths when there is no device (this machine has no
/dev/input or /dev/uinput)."""

from __future__ import annotations

import ctypes
import errno
import math
import sys

import pytest

evdev = pytest.importorskip("evdev")
from evdev import ecodes, ff
from lbg_net.devices.wheel.evdev import (
    DIRECTION_WHEEL,
    FAULT_CLOSED,
    LEVEL_MAX,
    AxisCalibration,
    EvdevWheelPedal,
    EvdevWheelPedalParams,
    RateEstimator,
    abs_code,
    check_ff_capabilities,
    constant_force_effect,
    match_devices,
    resolve_axis,
    torque_to_level,
)

from lbg_net.bus.config import build
from lbg_net.errors import ConfigError, DeviceError

G29_STEER = AxisCalibration("ABS_X", invert=True, angle_range_rad=math.radians(900.0))


class TestCalibration:
    def test_wheel_900_degrees_lock_to_lock(self):
        m = resolve_axis(G29_STEER, 0, 65535, rest="middle")
        # raw grows to the right; + is left: full left is +450°, full right -450°
        assert m.angle(0) == pytest.approx(math.radians(450.0))
        assert m.angle(65535) == pytest.approx(math.radians(-450.0))
        assert m.angle(32767) == pytest.approx(0.0, abs=2e-4)  # half a count off the middle
        # a quarter turn right of centre
        assert m.angle(32767.5 + 65535 / 900 * 90) == pytest.approx(math.radians(-90.0))

    def test_pedal_rests_at_zero_and_grows_when_pressed(self):
        cal = AxisCalibration("ABS_Z", invert=True, angle_range_rad=0.35)
        m = resolve_axis(cal, 0, 255, rest="released")
        assert m.angle(255) == 0.0            # released
        assert m.angle(0) == pytest.approx(0.35)  # floored
        assert m.angle(128) == pytest.approx(0.35 * 127 / 255)

    def test_explicit_range_and_centre_override_the_device_and_clamp(self):
        cal = AxisCalibration("ABS_X", raw_min=1000, raw_max=3000, centre=1500, angle_range_rad=2.0)
        m = resolve_axis(cal, 0, 65535, rest="middle")
        assert m.angle(1500) == 0.0
        assert m.angle(2500) == pytest.approx(1.0)
        assert m.angle(60000) == pytest.approx(1.5)   # clamped to raw_max
        assert m.angle(-5) == pytest.approx(-0.5)     # clamped to raw_min

    def test_bad_calibration_is_a_config_error(self):
        with pytest.raises(ConfigError, match="empty"):
            resolve_axis(AxisCalibration(raw_min=10, raw_max=10), 0, 255, rest="middle")
        with pytest.raises(ConfigError, match="centre"):
            resolve_axis(AxisCalibration(centre=300), 0, 255, rest="middle")
        with pytest.raises(ConfigError, match="ABS_"):
            build(EvdevWheelPedalParams, {"steer": {"code": "KEY_A"}}, key="device")
        with pytest.raises(ConfigError, match="ABS_WHATEVER"):
            abs_code("ABS_WHATEVER")
        assert abs_code("ABS_RZ") == ecodes.ABS_RZ

    def test_rate_estimate_follows_a_ramp(self):
        est = RateEstimator(cutoff_hz=30.0)
        rate = 0.0
        for i in range(200):  # 0.4 s of 1.5 rad/s at 2 ms
            t = i * 0.002
            rate = est.update(1.5 * t, t)
        assert rate == pytest.approx(1.5, rel=1e-3)
        assert est.update(1.5 * 0.398, 0.398) == rate  # no time passed: no change

    def test_rate_estimate_filters_a_step(self):
        est = RateEstimator(cutoff_hz=30.0)
        est.update(0.0, 0.0)
        first = est.update(0.01, 0.002)       # a 0.01 rad jump in 2 ms is 5 rad/s raw
        assert 0.0 < first < 5.0 * 0.5        # low-passed: tau = 5.3 ms > dt


class TestForceFeedback:
    def test_torque_to_level_scales_clamps_and_never_wraps(self):
        assert torque_to_level(2.3, 2.3) == LEVEL_MAX
        assert torque_to_level(-2.3, 2.3) == -LEVEL_MAX
        assert torque_to_level(1.15, 2.3) == round(LEVEL_MAX / 2)
        assert torque_to_level(4.6, 2.3) == LEVEL_MAX      # 2× full scale saturates, keeps its sign
        assert torque_to_level(-1e9, 2.3) == -LEVEL_MAX
        assert torque_to_level(math.inf, 2.3) == LEVEL_MAX
        assert torque_to_level(math.nan, 2.3) == 0
        assert torque_to_level(1.0, 2.3, invert=True) == -torque_to_level(1.0, 2.3)

    def test_constant_effect_structure(self):
        e = constant_force_effect(12345)
        assert e.type == ecodes.FF_CONSTANT
        assert e.id == -1                      # new effect: the kernel assigns the id
        assert e.direction == DIRECTION_WHEEL == 0x4000
        assert (e.ff_replay.length, e.ff_replay.delay) == (0, 0)  # infinite, immediate
        assert e.u.ff_constant_effect.level == 12345
        env = e.u.ff_constant_effect.ff_envelope
        assert (env.attack_length, env.attack_level, env.fade_length, env.fade_level) == (0, 0, 0, 0)
        # the kernel's struct ff_effect (linux/input.h) is 48 bytes on 64-bit
        assert ctypes.sizeof(e) == 48 if ctypes.sizeof(ctypes.c_void_p) == 8 else True
        assert constant_force_effect(-7, effect_id=3).id == 3

    def test_effect_level_is_clamped_before_the_s16_field(self):
        # the raw ctypes field wraps silently: +40000 would become a strong *negative* force
        assert ff.Constant(40000, ff.Envelope(0, 0, 0, 0)).level == 40000 - 65536
        assert constant_force_effect(40000).u.ff_constant_effect.level == LEVEL_MAX
        assert constant_force_effect(-40000).u.ff_constant_effect.level == -LEVEL_MAX

    def test_capabilities_must_offer_constant_force(self):
        with pytest.raises(DeviceError, match="EV_FF"):
            check_ff_capabilities({ecodes.EV_ABS: [ecodes.ABS_X]}, "Some Joystick")
        with pytest.raises(DeviceError, match="FF_CONSTANT") as info:
            check_ff_capabilities({ecodes.EV_FF: [ecodes.FF_RUMBLE, ecodes.FF_GAIN]}, "Gamepad")
        assert "FF_RUMBLE" in str(info.value) and "Gamepad" in str(info.value)
        caps = {ecodes.EV_FF: [ecodes.FF_CONSTANT, ecodes.FF_AUTOCENTER, ecodes.FF_GAIN]}
        assert check_ff_capabilities(caps, "G29") == {ecodes.FF_CONSTANT, ecodes.FF_AUTOCENTER, ecodes.FF_GAIN}


class TestDeviceSelection:
    CANDIDATES = (("/dev/input/event3", "Logitech USB Receiver Mouse"),
                  ("/dev/input/event7", "Logitech G29 Driving Force Racing Wheel"))

    def test_match_by_substring_or_path(self):
        assert match_devices("g29", self.CANDIDATES) == ["/dev/input/event7"]
        assert match_devices("Logitech", self.CANDIDATES) == ["/dev/input/event3", "/dev/input/event7"]
        assert match_devices("Thrustmaster", self.CANDIDATES) == []
        assert match_devices("/dev/input/by-id/usb-wheel-event-joystick", []) == [
            "/dev/input/by-id/usb-wheel-event-joystick"]

    def test_missing_path_is_a_device_error(self):
        dev = EvdevWheelPedal(EvdevWheelPedalParams(device="/dev/input/event-lbg-none"))
        with pytest.raises(DeviceError, match="no input device /dev/input/event-lbg-none"):
            dev.open()
        assert dev.read().fault == FAULT_CLOSED
        assert dev.write_torque(1.0, 1.0) == (0.0, 0.0)
        dev.close()  # harmless when never opened

    def test_missing_device_by_name_is_a_device_error(self):
        with pytest.raises(DeviceError, match="/dev/input|no force-feedback input device matching"):
            EvdevWheelPedal(EvdevWheelPedalParams(device="No Such Wheel")).open()

    def test_missing_package_names_the_extra(self, monkeypatch):
        monkeypatch.setitem(sys.modules, "evdev", None)  # import evdev now raises ImportError
        with pytest.raises(DeviceError, match=r"lbg-net\[hw\]"):
            EvdevWheelPedal(EvdevWheelPedalParams(device="/dev/input/event0")).open()

    def test_params_refuse_a_torque_the_wheel_cannot_render(self):
        with pytest.raises(ConfigError, match="full_scale"):
            build(EvdevWheelPedalParams, {"steer_torque_max_nm": 5.0, "full_scale_torque_nm": 2.3}, key="device")
        p = build(EvdevWheelPedalParams, {"device": "G29", "pedal": {"code": "ABS_Y", "angle_range_rad": 0.5}})
        assert p.pedal.code == "ABS_Y" and p.pedal.angle_range_rad == 0.5

    def test_pedal_torque_is_ignored(self):
        dev = EvdevWheelPedal()
        assert dev.pedal_limits.force_max == 0.0


# ----------------------------------------------------------------------------- driver lifecycle

class FakeWheel:
    """Stands in for the ``evdev.InputDevice`` of a G29 (no /dev/input here): python-evdev's
    real AbsInfo/InputEvent/ff structures go through it, and it records what the driver
    asks of the kernel."""

    name = "Logitech G29 Driving Force Racing Wheel"
    path = "/dev/input/event7"
    phys = "usb-0000:00:14.0-1/input0"
    ff_effects_count = 16

    def __init__(self, ff_codes=(ecodes.FF_CONSTANT, ecodes.FF_AUTOCENTER, ecodes.FF_GAIN),
                 axes=(ecodes.ABS_X, ecodes.ABS_Y, ecodes.ABS_Z, ecodes.ABS_RZ)):
        self.ff_codes, self.axes = list(ff_codes), list(axes)
        self.writes, self.uploads, self.erased, self.events = [], [], [], []
        self.closed = self.gone = False

    def capabilities(self, absinfo=True):
        return {ecodes.EV_ABS: self.axes, ecodes.EV_FF: self.ff_codes}

    def absinfo(self, code):
        return evdev.AbsInfo(value=32767, min=0, max=65535, fuzz=0, flat=0, resolution=0) if code == ecodes.ABS_X \
            else evdev.AbsInfo(value=255, min=0, max=255, fuzz=0, flat=0, resolution=0)

    def _alive(self):
        if self.gone:
            raise OSError(errno.ENODEV, "No such device")

    def write(self, etype, code, value):
        self._alive()
        self.writes.append((etype, code, value))

    def upload_effect(self, effect):
        self._alive()
        assert isinstance(effect, ff.Effect)
        eid = 0 if effect.id == -1 else effect.id
        self.uploads.append((eid, effect.type, effect.direction, effect.u.ff_constant_effect.level))
        return eid

    def erase_effect(self, eid):
        self._alive()
        self.erased.append(eid)

    def read(self):
        self._alive()
        if not self.events:
            raise BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable")
        events, self.events = self.events, []
        yield from events

    def close(self):
        self.closed = True


def ev(code, value):
    return evdev.InputEvent(0, 0, ecodes.EV_ABS, code, value)


class TestDriverLifecycle:
    @pytest.fixture
    def wheel(self):
        return FakeWheel()

    @pytest.fixture
    def dev(self, wheel):
        d = EvdevWheelPedal(EvdevWheelPedalParams(full_scale_torque_nm=2.3, steer_torque_max_nm=2.0))
        d.attach(wheel)
        yield d
        d.close()

    def test_open_turns_autocentre_off_and_starts_a_zero_effect(self, dev, wheel):
        assert (ecodes.EV_FF, ecodes.FF_AUTOCENTER, 0) in wheel.writes
        assert (ecodes.EV_FF, ecodes.FF_GAIN, 0xFFFF) in wheel.writes
        assert wheel.uploads == [(0, ecodes.FF_CONSTANT, 0x4000, 0)]
        assert wheel.writes[-1] == (ecodes.EV_FF, 0, 1)  # play effect 0
        s = dev.read()
        assert s.fault == 0 and abs(s.steer_rad) < 1e-3 and s.pedal_rad == 0.0

    def test_events_are_calibrated(self, dev, wheel):
        wheel.events = [ev(ecodes.ABS_X, 0), ev(ecodes.ABS_Z, 0), ev(ecodes.ABS_Y, 17)]
        s = dev.read()
        assert s.steer_rad == pytest.approx(math.radians(450.0))  # full left
        assert s.pedal_rad == pytest.approx(0.35)                 # floored
        assert dev.read().steer_rad == s.steer_rad                # no new events: same position

    def test_torque_becomes_a_clamped_constant_force_level(self, dev, wheel):
        sent = dev.write_torque(1.15, 5.0)
        assert wheel.uploads[-1] == (0, ecodes.FF_CONSTANT, 0x4000, round(0x7FFF / 2))
        assert sent[0] == pytest.approx(1.15, abs=1e-4) and sent[1] == 0.0  # no pedal motor
        dev.write_torque(100.0, 0.0)  # clamped at the device limit 2.0 N·m first
        assert wheel.uploads[-1][3] == round(2.0 / 2.3 * 0x7FFF)
        n = len(wheel.uploads)
        dev.write_torque(2.0 - 0.001, 0.0)  # < min_level_step: not worth a USB transfer
        assert len(wheel.uploads) == n
        dev.write_torque(-2.0, 0.0)
        assert wheel.uploads[-1][3] == -round(2.0 / 2.3 * 0x7FFF)
        assert all(u[0] == 0 for u in wheel.uploads)  # always updates the one effect

    def test_unplugging_faults_and_zeroes(self, dev, wheel):
        dev.write_torque(1.0, 0.0)
        wheel.gone = True
        assert dev.read().fault == 1  # FAULT_DISCONNECTED
        assert wheel.closed
        assert dev.write_torque(1.0, 0.0) == (0.0, 0.0)

    def test_close_stops_erases_and_restores_autocentre(self, dev, wheel):
        dev.write_torque(1.0, 0.0)
        dev.close()
        assert wheel.uploads[-1][3] == 0  # zero force first, then stop the effect, then autocentre back
        i_stop = wheel.writes.index((ecodes.EV_FF, 0, 0))
        i_auto = wheel.writes.index((ecodes.EV_FF, ecodes.FF_AUTOCENTER, 0xFFFF))
        assert i_stop < i_auto
        assert wheel.erased == [0] and wheel.closed
        assert dev.read().fault == FAULT_CLOSED
        dev.close()  # twice is fine

    def test_devices_without_constant_force_or_the_axis_are_refused(self):
        rumble = FakeWheel(ff_codes=(ecodes.FF_RUMBLE,))
        with pytest.raises(DeviceError, match="FF_CONSTANT"):
            EvdevWheelPedal().attach(rumble)
        assert rumble.closed and rumble.uploads == []
        no_pedal = FakeWheel(axes=(ecodes.ABS_X,))
        with pytest.raises(DeviceError, match="no axis ABS_Z"):
            EvdevWheelPedal().attach(no_pedal)
        assert no_pedal.closed
