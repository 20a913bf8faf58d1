"""The compiled servo loops: the seqlock under a concurrent writer, loops that keep
cycling while Python holds the GIL, safe stop, and the services running them."""

from __future__ import annotations

import math
import sys
import threading
import time

import numpy as np
import pytest
from numba import njit

from lbg_net.bus import messages as m
from lbg_net.bus.transport import Bus
from lbg_net.control.servo import kernels as k
from lbg_net.control.servo.block import new_block, seqlock_read, seqlock_write
from lbg_net.control.servo.config import ServoConfig
from lbg_net.control.servo.loop import T_CYCLES
from lbg_net.devices.phantom.sim import SimStylus
from lbg_net.devices.wheel.sim import SimWheelPedal
from lbg_net.testing import connector_config, listener_config, wait_for


@njit(nogil=True)
def _read_until(block, out, stop, n_reads):
    """Read the block until stop[0] is set: counts consistent reads and torn ones
    (fields that disagree although the sequence word said the copy was whole)."""
    torn = 0
    reads = 0
    while stop[0] == 0.0 and reads < n_reads:
        if seqlock_read(block, out, 64) >= 0.0:
            reads += 1
            for i in range(1, out.size):
                if out[i] != out[0]:
                    torn += 1
                    break
    return reads, torn


def test_seqlock_reader_never_sees_a_half_written_record():
    block, out = new_block(400), np.zeros(400)
    stop, result = np.zeros(1), {}
    reader = threading.Thread(target=lambda: result.update(r=_read_until(block, out, stop, 2_000_000)))
    _read_until(block, out, np.ones(1), 1)   # compile before the race
    reader.start()
    rec = np.zeros(400)
    for i in range(1, 20001):
        rec[:] = i
        seqlock_write(block, rec)
    stop[0] = 1.0
    reader.join(10)
    reads, torn = result["r"]
    assert reads > 1000 and torn == 0


def test_stylus_loop_cycles_while_python_holds_the_gil():
    dev = SimStylus()
    # SCHED_FIFO where permitted (else a warning): the test host may be heavily loaded
    dev.use_compiled_servo(ServoConfig(rate_hz=1000.0, realtime_priority=10))
    dev.open()
    try:
        old = sys.getswitchinterval()
        sys.setswitchinterval(5.0)   # this thread keeps the GIL through the busy loop
        try:
            c0 = dev.servo_loop.thread.timing[T_CYCLES]
            t_end = time.monotonic() + 0.5
            while time.monotonic() < t_end:
                pass
            c1 = dev.servo_loop.thread.timing[T_CYCLES]
        finally:
            sys.setswitchinterval(old)
        # a loop that needed the GIL would have run no cycle at all (500 on an idle host)
        assert c1 - c0 > 50
    finally:
        dev.close()


def test_stylus_loop_renders_and_stops_with_zero_force():
    dev = SimStylus()
    dev.use_compiled_servo(ServoConfig(rate_hz=1000.0, fade_s=0.02))
    dev.open()
    now = time.monotonic()
    dev.set_command(m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=100.0, damping=0.5, force_limit=3.3,
                                             valid_until_s=now + 10.0, path_m=(0.0, 0.02, 0.0, 0.05, 0.02, 0.0)), now)
    assert wait_for(lambda: dev.read().position_m[1] > 0.005, timeout=2.0)   # pulled up to the line
    assert dev.read().fault == 0 and dev.last_force_n[1] > 0.0
    dev.close()
    s, force = dev.servo_loop.read()
    assert np.all(force == 0.0)                                          # the loop's last word
    assert dev.plant.x[1] == pytest.approx(s.position_m[1], abs=1e-3)   # the state is given back
    assert not dev.servo_loop.thread.running


def test_wheel_loop_flags_a_nan_command_and_never_writes_nan():
    dev = SimWheelPedal()
    dev.use_compiled_servo(ServoConfig(rate_hz=500.0, late_threshold_s=1e-3, fade_s=0.01))
    dev.open()
    try:
        slot = dev.command_slots["steer"]
        now = time.monotonic()
        good = dict(seq=1, stamp_s=now, axis="steer", stiffness=10.0, damping=1.0, setpoint_rad=0.5,
                    setpoint_rate_rad_s=0.0, force_limit=3.0, valid_until_s=now + 10.0)
        slot.set_command(m.ImpedanceCommand(**good), now)
        assert wait_for(lambda: dev.read().steer_rad > 0.05, timeout=2.0)
        slot.set_command(m.ImpedanceCommand(**{**good, "seq": 2, "stiffness": math.nan}), time.monotonic())
        assert wait_for(lambda: dev.read().fault & k.FAULT_COMMAND, timeout=1.0)
        for _ in range(20):
            s = dev.read()
            assert dev.last_torques == (0.0, 0.0) and math.isfinite(s.steer_rad)
            time.sleep(0.002)
        assert "steer: non-finite field" in dev.servo_loop.reason
    finally:
        dev.close()


@pytest.fixture
def bus():
    cfg, endpoint = listener_config()
    observer = Bus.open(cfg, "test")
    yield observer, endpoint
    observer.close()


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_phantom_service_renders_with_either_servo(bus, servo):
    from lbg_net.services.phantom import PhantomParams, PhantomService

    observer, endpoint = bus
    states = observer.subscriber(m.STYLUS_STATE)
    healths = observer.subscriber(m.health_topic("phantom"))
    svc = PhantomService("phantom", "test", PhantomParams(servo=servo), Bus.open(connector_config(endpoint), "test"),
                         SimStylus())
    thread = threading.Thread(target=svc.run)
    thread.start()
    try:
        assert wait_for(lambda: states.count > 10, timeout=10)
        assert svc.device.self_servo == (servo == "compiled")
        pub = observer.publisher(m.IMPEDANCE_STYLUS)
        forces = []
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            now = time.monotonic()
            pub.put(m.StylusImpedanceCommand(seq=1, stamp_s=now, stiffness=100.0, damping=0.5, force_limit=3.3,
                                             valid_until_s=now + 0.1, path_m=(0.0, 0.01, 0.0, 0.05, 0.01, 0.0)))
            forces.append(states.latest().msg.force_n)
            time.sleep(0.02)
        assert max(f[1] for f in forces) > 0.5   # pulled up towards the line (1 N at the start)
        assert wait_for(lambda: healths.count > 0 and healths.latest().msg.cycles > 500, timeout=3)
    finally:
        svc.request_stop()
        thread.join(5)
    assert not thread.is_alive()
    assert np.all(np.asarray(svc.device.last_force_n) == 0.0)


@pytest.mark.parametrize("servo", ["compiled", "python"])
def test_wheel_service_renders_with_either_servo(bus, servo):
    from lbg_net.services.wheel import WheelPedalParams, WheelPedalService

    observer, endpoint = bus
    states = observer.subscriber(m.WHEEL_STATE)
    svc = WheelPedalService("wheel", "test", WheelPedalParams(servo=servo), Bus.open(connector_config(endpoint), "test"),
                            SimWheelPedal())
    thread = threading.Thread(target=svc.run)
    thread.start()
    try:
        assert wait_for(lambda: states.count > 10, timeout=10)
        assert (svc.device.servo_loop is not None) == (servo == "compiled")
        pub = observer.publisher(m.IMPEDANCE_STEER)
        torques = []
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            now = time.monotonic()
            pub.put(m.ImpedanceCommand(seq=1, stamp_s=now, axis="steer", stiffness=10.0, damping=0.5,
                                       setpoint_rad=0.3, setpoint_rate_rad_s=0.0, force_limit=2.0,
                                       valid_until_s=now + 0.1))
            torques.append(states.latest().msg.steer_torque_nm)
            time.sleep(0.02)
        assert max(torques) > 1.0                      # 10 N·m/rad towards 0.3 rad: 2 N·m (the limit) at first
        assert states.latest().msg.steer_rad > 0.05    # and the wheel turned
    finally:
        svc.request_stop()
        thread.join(5)
    assert not thread.is_alive()
