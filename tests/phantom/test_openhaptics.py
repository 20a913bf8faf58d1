"""OpenHaptics stylus: missing-library errors, and rendering through the fake HD layer
(the same HDLayer interface the pyOpenHaptics adapter implements)."""

import importlib.util
import math
import sys

import numpy as np
import pytest
from lbg_net.devices.phantom.base import FAULT_FORCE, FAULT_STALE
from lbg_net.devices.phantom.openhaptics import OpenHapticsParams, OpenHapticsStylus

from lbg_net.errors import DeviceError
from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.bus.registry import DRIVERS
from lbg_net.testing import FakeHD

HD_COMM_ERROR = 0x0302
HD_EXCEEDED_MAX_VELOCITY = 0x0203
PATH_Y0 = (-0.05, 0.0, 0.0, 0.05, 0.0, 0.0)  # along x through the origin


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def command(k=100.0, b=0.0, limit=3.3, stamp=0.0, valid_for=0.1, path=PATH_Y0):
    return StylusImpedanceCommand(seq=1, stamp_s=stamp, stiffness=k, damping=b, force_limit=limit,
                                  valid_until_s=stamp + valid_for, path_m=path)


def opened(params=OpenHapticsParams(ramp_s=0.0), **fake):
    hd, clock = FakeHD(**fake), Clock()
    dev = OpenHapticsStylus(params, hd=hd, clock=clock)
    dev.open()
    return dev, hd, clock


@pytest.mark.skipif(importlib.util.find_spec("pyOpenHaptics") is not None, reason="pyOpenHaptics installed")
def test_missing_pyopenhaptics_is_a_device_error_naming_it():
    with pytest.raises(DeviceError, match="pyOpenHaptics"):
        OpenHapticsStylus(OpenHapticsParams())
    # the registry imports the driver module without touching the library
    assert DRIVERS["phantom"].load("openhaptics") is OpenHapticsStylus


def test_missing_libhd_is_a_device_error_naming_it(tmp_path, monkeypatch):
    pkg = tmp_path / "pyOpenHaptics"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    # what pyOpenHaptics.hd does at import: load the HD library
    (pkg / "hd.py").write_text("from ctypes import CDLL\n_lib_hd = CDLL('libHD_absent_for_test.so')\n")
    (pkg / "hd_define.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [m for m in sys.modules if m.startswith("pyOpenHaptics")]:
        monkeypatch.delitem(sys.modules, name)
    try:
        with pytest.raises(DeviceError, match="libHD"):
            OpenHapticsStylus(OpenHapticsParams())
    finally:
        for name in [m for m in sys.modules if m.startswith("pyOpenHaptics")]:
            del sys.modules[name]


def test_limits_read_from_the_device_and_capped():
    dev, _, _ = opened(max_force_n=1.5, max_continuous_force_n=0.5, max_stiffness_n_mm=0.1, max_damping_ns_mm=0.001)
    lim = dev.limits
    assert (lim.force_peak, lim.force_continuous, lim.k_max, lim.b_max) == (1.5, 0.5, 100.0, 1.0)
    dev.close()
    dev, _, _ = opened()  # Touch-like figures: 1.26 N/mm is above the 222 N/m ceiling
    assert (dev.limits.force_peak, dev.limits.k_max, dev.limits.b_max) == (3.3, 222.0, 2.0)
    dev.close()


def test_renders_in_the_scheduler_callback_mm_to_m():
    dev, hd, clock = opened()
    hd.place((20.0, 10.0, -5.0), velocity_mm_s=(0.0, 0.0, 0.0))
    dev.set_command(command(k=100.0), clock())
    assert hd.forces == [hd.last_force] and np.allclose(hd.last_force, 0.0)  # only the start tick so far
    hd.tick()
    # x = (0.02, 0.01, -0.005) m, x_d = (0.02, 0, 0): f = -100 * (0, 0.01, -0.005)
    assert np.allclose(hd.last_force, (0.0, -1.0, 0.5))
    s = dev.read()
    assert np.allclose(s.position_m, (0.02, 0.01, -0.005)) and s.fault == 0
    assert np.allclose(dev.last_force_n, hd.last_force)
    dev.close()


def test_velocity_damping_uses_the_device_velocity():
    dev, hd, clock = opened()
    hd.place((0.0, 0.0, 0.0), velocity_mm_s=(100.0, 0.0, 0.0))
    dev.set_command(command(k=0.0, b=1.5), clock())
    hd.tick()
    assert np.allclose(hd.last_force, (-0.15, 0.0, 0.0))
    dev.close()


def test_force_clamped_to_the_devices_nominal_max():
    dev, hd, clock = opened(max_force_n=1.5)
    hd.place((0.0, 50.0, 0.0))  # 5 cm off: 222 N/m would ask for 11 N
    dev.set_command(command(k=500.0, limit=10.0), clock())
    hd.tick()
    assert math.isclose(np.linalg.norm(hd.last_force), 1.5) and hd.last_force[1] < 0
    assert max(np.linalg.norm(f) for f in hd.forces) <= 1.5 + 1e-12
    dev.close()


def test_zero_force_on_stale_command():
    dev, hd, clock = opened()
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=0.1), clock())
    clock.t += 0.05
    hd.tick()
    assert np.allclose(hd.last_force, (0.0, -1.0, 0.0))
    clock.t += 0.1  # 0.15 s after receipt: past validity + the 20 ms fade
    hd.tick()
    assert np.array_equal(hd.last_force, np.zeros(3))
    dev.close()


def test_force_ramps_up_after_start():
    dev, hd, clock = opened(OpenHapticsParams(ramp_s=0.5))
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=10.0), clock())
    hd.tick()
    assert np.allclose(hd.last_force, 0.0)              # t = start
    clock.t += 0.25
    hd.tick()
    assert np.allclose(hd.last_force, (0.0, -0.5, 0.0))  # half-way up the ramp
    clock.t += 0.5
    hd.tick()
    assert np.allclose(hd.last_force, (0.0, -1.0, 0.0))
    dev.close()


def test_close_writes_zero_in_a_frame_and_releases_the_device():
    dev, hd, clock = opened()
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=10.0), clock())
    hd.tick()
    assert not np.allclose(hd.last_force, 0.0)
    dev.close()
    assert np.array_equal(hd.last_force, np.zeros(3))
    assert not hd.scheduler_running and not hd.device_open and hd.pop_error() is None
    hd.tick()  # nothing scheduled any more
    dev.close()  # twice is fine


def test_init_failure_raises_device_error_with_the_hd_error():
    dev = OpenHapticsStylus(OpenHapticsParams(), hd=FakeHD(init_error=HD_COMM_ERROR))
    with pytest.raises(DeviceError, match="HD_COMM_ERROR"):
        dev.open()
    dev.close()


def test_error_in_the_servo_loop_latches_a_fault_and_zero_force():
    dev, hd, clock = opened()
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=10.0), clock())
    hd.tick()
    hd.inject_error(HD_EXCEEDED_MAX_VELOCITY)
    hd.tick()  # the error is seen after this frame
    hd.tick()
    assert np.array_equal(hd.last_force, np.zeros(3))
    s = dev.read()
    assert s.fault & FAULT_FORCE and "HD_EXCEEDED_MAX_VELOCITY" in dev.fault_detail
    dev.close()


def test_stale_servo_loop_is_flagged():
    dev, _, clock = opened()
    assert dev.read().fault == 0
    clock.t += 0.2  # no scheduler tick for 200 ms
    assert dev.read().fault & FAULT_STALE
    dev.close()


def test_threaded_fake_runs_the_servo_loop_at_its_rate():
    import time

    hd = FakeHD(threaded=True)
    dev = OpenHapticsStylus(OpenHapticsParams(ramp_s=0.0), hd=hd)
    dev.open()
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=10.0, stamp=time.monotonic()), time.monotonic())
    time.sleep(0.3)
    n = hd.ticks
    dev.close()
    assert n > 150 and np.array_equal(hd.last_force, np.zeros(3))
    assert any(np.allclose(f, (0.0, -1.0, 0.0)) for f in hd.forces)
    with pytest.raises(RuntimeError):
        dev.servo(0.0)


def test_bad_nominal_limit_fails_open_and_releases_the_device():
    hd = FakeHD(max_force_n=0.0)
    dev = OpenHapticsStylus(OpenHapticsParams(), hd=hd)
    with pytest.raises(DeviceError, match="HD_NOMINAL_MAX_FORCE"):
        dev.open()
    assert not hd.device_open and not hd.scheduler_running


def test_reopen_after_close_renders_again():
    dev, hd, clock = opened()
    dev.close()
    dev.open()
    hd.place((0.0, 10.0, 0.0))
    dev.set_command(command(valid_for=10.0), clock())
    hd.tick()
    assert np.allclose(hd.last_force, (0.0, -1.0, 0.0))
    dev.close()
