"""The OpenHaptics driver's compiled servo callback (a numba cfunc scheduled with
hdScheduleAsynchronous) against a fake libHD made of cfuncs: what it writes to the
device is the Python renderer's force, errors latch faults, bad commands and close
mean zero force."""

from __future__ import annotations

import math
import subprocess
import sys
import time

import numpy as np
import pytest

from lbg_net.bus.messages import StylusImpedanceCommand
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import seqlock_write
from lbg_net.control.servo.config import ServoConfig
from lbg_net.control.stylus_render import StylusRenderer
from lbg_net.devices.phantom.base import FAULT_FORCE
from lbg_net.devices.phantom.openhaptics import OpenHapticsParams, OpenHapticsStylus
from lbg_net.testing import FakeHD

from .hd_fakes import CompiledFakeHD


def command(now: float, **over) -> StylusImpedanceCommand:
    base = dict(seq=1, stamp_s=now, stiffness=150.0, damping=0.8, force_limit=3.0, valid_until_s=now + 10.0,
                path_m=(0.0, 0.0, 0.0, 0.04, 0.0, 0.0, 0.04, 0.03, 0.0))
    return StylusImpedanceCommand(**{**base, **over})


def guide(dev, hd) -> float:
    """A command, the tool off the path, one tick: the callback pushes (> 1 N)."""
    now = time.monotonic()
    dev.set_command(command(now), now)
    hd.place((20.0, 10.0, 0.0))
    hd.tick()
    assert np.linalg.norm(hd.compiled_force) > 1.0
    return now


@pytest.fixture
def device():
    hd = CompiledFakeHD()
    dev = OpenHapticsStylus(OpenHapticsParams(ramp_s=0.0), hd=hd)
    assert dev.use_compiled_servo(ServoConfig(fade_s=0.02))
    dev.open()
    yield dev, hd
    dev.close()


def test_compiled_callback_writes_the_python_renderers_force(device):
    dev, hd = device
    ref = StylusRenderer(dev.limits, fade_s=0.02)
    rng = np.random.default_rng(5)
    now = time.monotonic()
    cmd = command(now)
    dev.set_command(cmd, now)
    ref.set_command(cmd, now)
    nonzero = 0
    for _ in range(200):
        x_mm, v_mm = rng.uniform(-60, 60, 3), rng.normal(0, 200, 3)
        hd.place(x_mm, v_mm)
        hd.tick()
        s = dev.read()
        want = dev.limits.clamp_force(ref.force(x_mm * 1e-3, v_mm * 1e-3, s.stamp_s))
        np.testing.assert_allclose(hd.compiled_force, want, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.position_m, x_mm * 1e-3, rtol=0, atol=1e-15)
        nonzero += bool(want.any())
    assert nonzero > 150 and dev.fault == 0


def test_force_error_latches_a_fault_and_zero_force(device):
    dev, hd = device
    guide(dev, hd)
    hd.inject_error(0x0201, 7)   # HD_EXCEEDED_MAX_FORCE
    hd.tick(3)
    s = dev.read()
    assert s.fault & FAULT_FORCE and "HD_EXCEEDED_MAX_FORCE" in dev.fault_detail and "internal 7" in dev.fault_detail
    assert np.all(hd.compiled_force == 0.0)


def test_nan_command_in_the_block_is_zero_force_and_a_command_fault(device):
    dev, hd = device
    now = guide(dev, hd)
    rec = np.zeros(k.STYLUS_RECORD)
    rec[[k.S_PRESENT, k.S_STIFFNESS, k.S_DAMPING, k.S_FORCE_LIMIT, k.S_RECEIVED, k.S_EXPIRES, k.S_N_POINTS]] = (
        1.0, math.nan, 0.5, 3.0, now, now + 1.0, 1.0)
    seqlock_write(dev.renderer.block, rec)
    hd.tick()
    assert np.all(hd.compiled_force == 0.0) and dev.read().fault & k.FAULT_COMMAND


def test_close_writes_zero_force_and_unschedules(device):
    dev, hd = device
    guide(dev, hd)
    dev.close()
    assert np.all(hd.compiled_force == 0.0) and not hd._callbacks and not hd.scheduler_running


def test_layer_without_symbols_keeps_the_python_callback():
    dev = OpenHapticsStylus(OpenHapticsParams(), hd=FakeHD())
    assert dev.use_compiled_servo(ServoConfig()) is False


def test_compiling_the_callback_before_binding_libhd_is_refused():
    code = ("from lbg_net.devices.phantom import hd_servo\n"
            "try:\n    hd_servo.make_servo_callback()\nexcept RuntimeError as e:\n    print('refused:', e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert "refused: bind the HD symbols" in out.stdout, out.stderr


def test_a_live_force_ceiling_reaches_the_compiled_callback(device):
    """Set on the open device: the next tick renders at most it (also while a command runs);
    above the nominal force the device read at open: refused, nothing changed."""
    dev, hd = device
    guide(dev, hd)
    hd.place((20.0, 60.0, 0.0))   # 36 mm off the path: 5.4 N asked
    hd.tick()
    assert np.linalg.norm(hd.compiled_force) == pytest.approx(3.0)   # the command's own 3 N limit
    assert dev.set_force_limit(1.25) == 1.25
    hd.tick()
    assert np.linalg.norm(hd.compiled_force) == pytest.approx(1.25)
    with pytest.raises(ValueError, match=r"force_limit_n must be in \[0, 3\.3\] \(got 4"):
        dev.set_force_limit(4.0)
    hd.tick()
    assert np.linalg.norm(hd.compiled_force) == pytest.approx(1.25) and dev.live_force_max_n == 1.25


@pytest.mark.parametrize("compiled", [True, False])
def test_a_force_ceiling_set_before_open_holds_after_it(compiled):
    """The driver learns its limits (and makes its renderer or callback memory) at open: a
    ceiling set before it still holds, on the compiled and the Python callback."""
    hd = CompiledFakeHD() if compiled else FakeHD()
    dev = OpenHapticsStylus(OpenHapticsParams(ramp_s=0.0), hd=hd)
    if compiled:
        assert dev.use_compiled_servo(ServoConfig(fade_s=0.02))
    dev.set_force_limit(0.7)
    dev.open()
    try:
        now = time.monotonic()
        dev.set_command(command(now), now)
        hd.place((20.0, 60.0, 0.0))
        hd.tick(2)
        force = hd.compiled_force if compiled else hd.last_force
        assert np.linalg.norm(force) == pytest.approx(0.7)
    finally:
        dev.close()
