"""ImpedanceRenderer / CommandClock: validity on the device's clock, fade, horizon cap.

Times are chosen by hand: the sender's clock runs 90 s behind the device's (stamps
near 10 s, arrivals near 100 s), commands are valid 0.1 s, the fade takes 10 ms."""

import math

import pytest

from lbg_net.control.limits import AxisLimits
from lbg_net.control.render import CommandClock, ImpedanceRenderer, fade_gain
from lbg_net.errors import DecodeError
from lbg_net.bus.messages import ImpedanceCommand, decode, encode

LIMITS = AxisLimits(k_max=10.0, b_max=1.0, force_max=2.0)


def command(stamp, valid_for=0.1, k=4.0, setpoint=0.25, limit=2.0, seq=1):
    return ImpedanceCommand(seq=seq, stamp_s=stamp, axis="steer", stiffness=k, damping=0.0, setpoint_rad=setpoint,
                            setpoint_rate_rad_s=0.0, force_limit=limit, valid_until_s=stamp + valid_for)


def test_full_torque_while_valid_then_linear_fade_to_zero():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01)
    r.set_command(command(10.0), received_s=100.0)
    # -k (angle - setpoint) = -4 * (0 - 0.25) = 1.0 N·m
    assert r.torque(0.0, 0.0, 100.099) == pytest.approx(1.0)
    assert r.torque(0.0, 0.0, 100.105) == pytest.approx(0.5)   # half-way through the 10 ms fade
    assert r.torque(0.0, 0.0, 100.1075) == pytest.approx(0.25)
    assert r.torque(0.0, 0.0, 100.1101) == 0.0


def test_a_late_command_is_not_valid_longer_than_one_that_came_on_time():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01)
    r.set_command(command(10.00, seq=1), received_s=100.000)   # on time: offset 90 s
    r.set_command(command(10.02, seq=2), received_s=100.060)   # delivered 40 ms late
    # valid until 10.12 on the sender's clock = 100.12 here, not arrival + 0.1 = 100.16
    assert r.expires_s == pytest.approx(100.12)
    assert r.torque(0.0, 0.0, 100.119) == pytest.approx(1.0)
    assert r.torque(0.0, 0.0, 100.131) == 0.0


def test_a_command_that_arrives_after_its_validity_renders_nothing():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01)
    r.set_command(command(10.00, seq=1), received_s=100.000)
    r.set_command(command(10.02, seq=2), received_s=100.500)   # a hung sender's queued command
    assert r.torque(0.0, 0.0, 100.500) == 0.0


def test_validity_capped_on_the_device_whatever_the_sender_claims():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01, max_valid_s=0.25)
    r.set_command(command(10.0, valid_for=3600.0), received_s=100.0)
    assert r.torque(0.0, 0.0, 100.249) == pytest.approx(1.0)
    assert r.torque(0.0, 0.0, 100.261) == 0.0


def test_valid_until_before_stamp_expires_on_arrival():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01)
    r.set_command(command(10.0, valid_for=-1.0), received_s=100.0)
    assert r.torque(0.0, 0.0, 100.0) == pytest.approx(1.0)     # the fade starts at arrival
    assert r.torque(0.0, 0.0, 100.011) == 0.0


def test_sender_clock_jumping_back_gives_no_force_then_recovers():
    clock = CommandClock(window_s=1.0)
    for i in range(10):                                        # offset 90 s for 0.5 s
        clock.expiry(10.0 + 0.05 * i, 10.1 + 0.05 * i, 100.0 + 0.05 * i)
    # the sender's host restarts: its clock is now 95 s behind ours
    t = 100.5
    assert clock.expiry(t - 95.0, t - 95.0 + 0.1, t) < t       # expired on arrival: no force
    # after two windows of its commands the old offset is forgotten
    while t < 103.0:
        t += 0.02
        expiry = clock.expiry(t - 95.0, t - 95.0 + 0.1, t)
    assert expiry == pytest.approx(t + 0.1)


def test_offset_follows_a_faster_delivery_at_once():
    clock = CommandClock()
    assert clock.expiry(10.0, 10.1, 100.003) == pytest.approx(100.103)
    assert clock.expiry(10.02, 10.12, 100.0205) == pytest.approx(100.1205)
    assert clock.offset_s == pytest.approx(90.0005)


def test_no_command_and_cleared_command_render_nothing():
    r = ImpedanceRenderer(LIMITS)
    assert r.torque(0.0, 0.0, 0.0) == 0.0 and r.expires_s == -math.inf
    r.set_command(command(10.0), received_s=100.0)
    r.clear()
    assert r.torque(0.0, 0.0, 100.01) == 0.0


def test_gains_and_torque_clamped_to_the_device():
    r = ImpedanceRenderer(LIMITS, fade_s=0.01)
    r.set_command(command(10.0, k=1000.0, limit=50.0), received_s=100.0)
    # k clipped to 10: -10 * (-1 - 0.25) = 12.5, clamped to the device's 2.0 N·m
    assert r.torque(-1.0, 0.0, 100.01) == pytest.approx(2.0)


def test_fade_gain_ramp():
    assert fade_gain(1.0, 0.01, 0.99) == 1.0
    assert fade_gain(1.0, 0.01, 1.0025) == pytest.approx(0.75)
    assert fade_gain(1.0, 0.01, 1.01) == 0.0
    assert fade_gain(1.0, 0.0, 1.0000001) == 0.0


def test_negative_fade_rejected():
    with pytest.raises(ValueError, match="fade_s"):
        ImpedanceRenderer(LIMITS, fade_s=-0.01)


def test_an_endless_validity_cannot_come_over_the_bus():
    # the renderer reads valid_until_s = inf as "until replaced" (in-process owners only)
    payload = encode(command(10.0, valid_for=math.inf))
    with pytest.raises(DecodeError) as info:
        decode(payload, ImpedanceCommand)
    assert info.value.kind == "nonfinite"
