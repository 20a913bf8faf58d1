"""Logitech FF wheel over evdev: the device-free logic against python-evdev's real
structures, and the error paths when there is no device (this machine has no
/dev/input or /dev/uinput)."""

from __future__ import annotations

import ctypes
import math
import sys

import pytest

evdev = pytest.importorskip("evdev")
from evdev import ecodes, ff
from lbg_net.devices.wheel_pedal.evdev import (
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

from lbg_net.config import build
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
        assert dev.pedal_limits.torque_max == 0.0
