"""A simulated device keeps time with the wall clock when its servo loop stalls."""

import pytest

from lbg_net.bus.runtime import SubstepClock


def test_one_step_per_cycle_and_the_missed_ones_after_a_stall():
    clock = SubstepClock(0.002, max_steps=25)
    assert clock.due(10.0) == 1
    assert clock.due(10.0021) == 1  # jitter rounds to the cycle
    assert clock.due(10.0120) == 5  # four skipped cycles + this one
    assert clock.due(10.0141) == 1
    assert clock.due(11.0) == 25  # a 1 s stall: capped, the rest is dropped
    assert clock.due(11.002) == 1  # and the clock resynchronised
    assert clock.due(11.0025) == 1  # early: never zero steps


def test_wheel_sim_after_a_stall_is_where_an_unstalled_one_is(bus_pair):
    from lbg_net.devices.wheel.sim import SimWheelPedal
    from lbg_net.services.wheel import WheelPedalParams, WheelPedalService

    a, b, _ = bus_pair
    steady = WheelPedalService("w1", "test", WheelPedalParams(rate_hz=500.0, servo="python"), a, SimWheelPedal())
    stalled = WheelPedalService("w2", "test", WheelPedalParams(rate_hz=500.0, servo="python"), b, SimWheelPedal())
    for svc in (steady, stalled):
        svc.setup()
        svc.device.apply_human(0.5, 10.0)  # a constant hand torque and foot force
    t0, dt = 100.0, 0.002
    for k in range(31):
        steady.step(t0 + k * dt)
    for k in (*range(10), 30):  # cycles 10-29 skipped (40 ms), then one late cycle
        stalled.step(t0 + k * dt)
    a_state, b_state = steady.device.read(), stalled.device.read()
    assert a_state.steer_rad > 0.001  # it moved
    assert b_state.steer_rad == pytest.approx(a_state.steer_rad, rel=1e-9)
    assert b_state.pedal_rad == pytest.approx(a_state.pedal_rad, rel=1e-9)
